"""A GNC node's commands to a run: checked, held, timed out and counted (capture_node's
intake; no ROS).

Two commands, each held until replaced (docs/gnc.md, "Commands"):
- the chaser's wrench: force (N) and torque (N m) in frame `launcher` or in the chaser's
  body axes (`chaser`, rotated with the chaser's attitude at every control period);
- the main tether winch's tension setpoint (N); with tether.attachments 2 the second
  tether winch's, a command of its own (held and timed out apart).
A command with a NaN or infinite value, an unknown frame, or one that arrives while the run
does not take commands (before launch, after its end) is refused and counted; the run is
left as it was. Values beyond the limits are saturated by the run (CaptureRun.command) and
the clipping counted. A held command older than `timeout_s` of simulated time (since it
arrived) falls back, part by part: to the built-in behaviour (`builtin`) or to `zero` (no
force or torque; the winch back to the mission's tension setpoint).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tethernet_ros.control.command import scalar, vector
from tethernet_ros.errors import InputError, RunStateError
from tethernet_ros.interface import CHASER_FRAME, FRAME_ID, WRENCH_FRAMES

BUILTIN, ZERO = 'builtin', 'zero'
COUNTERS = ('wrench_received', 'winch_received', 'rejected_not_finite', 'rejected_frame',
            'rejected_state', 'rejected_invalid', 'force_clipped', 'torque_clipped',
            'winch_clipped', 'timed_out')


@dataclass(eq=False)  # compared by identity
class _Held:
    """A command being held: its values as received and when it arrived (simulated s)."""

    force: np.ndarray | None
    torque: np.ndarray | None
    winch_n: float | None
    frame: str
    received_s: float
    second: bool = False  # the winch setpoint is the second tether's


class Commands:
    """The commands held for one run, and that run's counts (`counts`, keys COUNTERS)."""

    def __init__(self, mission_setpoint_n: float) -> None:
        self.counts = dict.fromkeys(COUNTERS, 0)
        self._mission_setpoint_n = mission_setpoint_n
        self._wrench: _Held | None = None
        self._winch: _Held | None = None
        self._winch2: _Held | None = None
        self.last_rejection = ''

    @property
    def rejected(self) -> int:
        """Commands refused so far."""
        return sum(v for k, v in self.counts.items() if k.startswith('rejected_'))

    def _reject(self, kind: str, why: str) -> str:
        self.counts[kind] += 1
        self.last_rejection = why
        return why

    def wrench(self, run, frame_id: str, force, torque, chaser_rotation: np.ndarray) -> str:
        """A wrench command received now; '' if taken, else why it was refused."""
        self.counts['wrench_received'] += 1
        try:
            force, torque = vector('force_n', force), vector('torque_nm', torque)
        except InputError as exc:
            return self._reject('rejected_not_finite', f'wrench refused: {exc}')
        if frame_id not in WRENCH_FRAMES:
            return self._reject('rejected_frame', f'wrench refused: frame_id "{frame_id}" '
                                f'unknown; allowed: {", ".join(WRENCH_FRAMES)}')
        held = _Held(force, torque, None, frame_id, run.time_s)
        why = self._send(run, held, chaser_rotation)
        if not why:
            self._wrench = held
        return why

    def winch(self, run, tension_n: float, *, second: bool = False) -> str:
        """A winch tension setpoint received now (`second`: the second tether's); '' if
        taken, else why it was refused."""
        self.counts['winch_received'] += 1
        try:
            tension_n = scalar('winch2_tension_n' if second else 'winch_tension_n', tension_n)
        except InputError as exc:
            return self._reject('rejected_not_finite', f'winch command refused: {exc}')
        held = _Held(None, None, tension_n, FRAME_ID, run.time_s, second)
        why = self._send(run, held, None)
        if not why:
            if second:
                self._winch2 = held
            else:
                self._winch = held
        return why

    def _send(self, run, held: _Held, chaser_rotation: np.ndarray | None) -> str:
        """Hand a received command to the run, counting its clipping."""
        try:
            clipped = run.command(**_arguments(held, chaser_rotation))
        except RunStateError as exc:
            return self._reject('rejected_state', f'command refused: {exc}')
        except InputError as exc:
            return self._reject('rejected_invalid', f'command refused: {exc}')
        for part in ('force_clipped', 'torque_clipped', 'winch_clipped'):
            self.counts[part] += bool(clipped.get(part))
        return ''

    def update(self, run, timeout_s: float, fallback: str, chaser_rotation: np.ndarray) -> None:
        """At a control period: time out stale commands, re-resolve a body-frame wrench."""
        now = run.time_s
        stale = [h for h in (self._wrench, self._winch, self._winch2)
                 if h is not None and now - h.received_s > timeout_s + 1e-12]
        if stale:
            self.counts['timed_out'] += len(stale)
            self._wrench = None if self._wrench in stale else self._wrench
            self._winch = None if self._winch in stale else self._winch
            self._winch2 = None if self._winch2 in stale else self._winch2
            self._fall_back(run, fallback, chaser_rotation, stale)
        elif self._wrench is not None and self._wrench.frame == CHASER_FRAME:
            run.command(**_arguments(self._wrench, chaser_rotation))

    def _fall_back(self, run, fallback: str, chaser_rotation: np.ndarray,
                   stale: list[_Held]) -> None:
        if fallback == BUILTIN:
            run.release_command()  # both parts; a part still fresh is sent again
            for held in (self._wrench, self._winch, self._winch2):
                if held is not None:
                    run.command(**_arguments(held, chaser_rotation))
            return
        zero: dict = {}
        for held in stale:
            if held.winch_n is not None:
                zero['winch2_tension_n' if held.second else 'winch_tension_n'] = (
                    self._mission_setpoint_n)
            else:
                zero.update(force_n=np.zeros(3), torque_nm=np.zeros(3))
        run.command(**zero)


def _arguments(held: _Held, chaser_rotation: np.ndarray | None) -> dict:
    """CaptureRun.command's keyword arguments for a held command, in the launcher frame."""
    if held.winch_n is not None:
        return {'winch2_tension_n' if held.second else 'winch_tension_n': held.winch_n}
    if held.frame == CHASER_FRAME:
        return {'force_n': chaser_rotation @ held.force, 'torque_nm': chaser_rotation @ held.torque}
    return {'force_n': held.force, 'torque_nm': held.torque}
