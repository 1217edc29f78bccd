"""One capture run: the solver, the run's state, its outcome and its metrics. No I/O.

`tethernet simulate`, capture_node and the log export all run the capture through
`CaptureRun`, so they apply the same rules at the same simulated instants:

- the run lasts `n_frames - 1` record intervals (`solver.record_interval_s` rounded up to
  whole steps), the record instant nearest `solver.duration_s`; then it is finished;
- first contact and wing strike are the kernel's events, read after every `advance`;
- the wrap condition (outcome.wrap_condition: at least `capture.wrap_blocks` blocks beyond
  the body's far face while body contact has lasted `capture.wrap_contact_s`) is evaluated
  at every record instant of simulated time, however the caller chunks its steps; the wrap
  is recorded the first time it holds, whatever happened before (a wing strike included);
- `wing_strike` is its own flag; the result is 'wing strike' whenever a wing was struck,
  else 'captured' if wrapped, else 'missed' if the net never touched the body, else
  'contact without wrap';
- with a closing line (closing.enabled): closing starts at the trigger (closing.trigger:
  closing.delay_s after first contact, closing.trigger_blocks blocks behind the far face once
  the net has touched the target, or
  `close()`), evaluated at record instants; the line has closed when its winches stall
  (tension within closing.closed_speed_fraction of the stall tension) or reach
  closing.min_length_m; then the main tether's winch takes over (tension control) and the
  towing thrust starts towing.delay_s later, ramped over towing.ramp_s;
- released: a wrapped or closed net out of contact with the body for capture.release_s
  (it slid off); settled, it stays released. secured: closed and never released;
- the result: 'wing strike' whenever a wing was struck, else 'released', 'secured',
  'captured' (wrapped and holding, not closed), 'missed' or 'contact without wrap';
- control (docs/gnc.md): at every record instant the chaser's force and torque and the main
  tether winch's setpoint are set from the built-in behaviour (the detumble controller when
  detumble.enabled, else the towing schedule and tether.tension_setpoint_n), each part
  replaced by the external `command()` given for it, if any, until `release_command()`; the
  result is saturated at `control_limits`;
- states: idle, then (launched) deploying, contact, captured, closing, secured, towing,
  released or wing strike as the flags say; when finished, the state is the result ('ended'
  for contact without wrap); a DivergenceError stops the run in state 'diverged'. `paused`
  and `finished` are flags.
"""
from __future__ import annotations

import math
from array import array
from dataclasses import replace

import numpy as np

from tethernet_ros.capture.detumble_outcome import (
    REACH_KEYS,
    SHARES_EVERY_S,
    momentum_shares,
    out_of_reach,
    rate_envelope,
    reach_outcome,
)
from tethernet_ros.capture.outcome import CAPTURED as R_CAPTURED
from tethernet_ros.capture.outcome import MISSED as R_MISSED
from tethernet_ros.capture.outcome import (
    NO_WRAP,
    blocks_behind,
    body_gap_s,
    capture_quality,
    metric_values,
    outcome_fields,
    result,
    wrap_condition,
)
from tethernet_ros.capture.outcome import RELEASED as R_RELEASED
from tethernet_ros.capture.outcome import SECURED as R_SECURED
from tethernet_ros.capture.outcome import WING_STRIKE as R_WING_STRIKE
from tethernet_ros.config import Config, detumble_refusal
from tethernet_ros.control.command import Command, checked, control_limits, saturate, saturate_parts
from tethernet_ros.control.law import builtin_law
from tethernet_ros.control.sense import Sense, omega, sense_of
from tethernet_ros.control.towing import towing_command
from tethernet_ros.errors import DivergenceError, RunStateError
from tethernet_ros.interface import CONTROL_MODES
from tethernet_ros.physics.model import build_model
from tethernet_ros.physics.solver import Solver, steps_per_interval
from tethernet_ros.physics.target import E_FIRST_CONTACT, spin_rate_deg_s, target_state

IDLE, DEPLOYING, CONTACT, CAPTURED, WING_STRIKE, MISSED, DIVERGED, ENDED = (
    'idle', 'deploying', 'contact', 'captured', 'wing strike', 'missed', 'diverged', 'ended')
CLOSING, SECURED, TOWING, RELEASED = 'closing', 'secured', 'towing', 'released'
PAUSABLE = (DEPLOYING, CONTACT, CAPTURED, WING_STRIKE, CLOSING, SECURED, TOWING, RELEASED)
STATE_OF_RESULT = {R_CAPTURED: CAPTURED, R_WING_STRIKE: WING_STRIKE, R_MISSED: MISSED,
                   NO_WRAP: ENDED, R_SECURED: SECURED, R_RELEASED: RELEASED}


class CaptureRun:
    """A run from the stowed state: `launch()`, then `advance(n_steps)` until finished."""

    def __init__(self, cfg: Config, *, seed: int | None = None, block_mass_kg=None,
                 block_speed_mps=None):
        self.cfg = cfg
        self.seed = cfg.run.seed if seed is None else seed
        self.model = build_model(cfg, self.seed, block_mass_kg=block_mass_kg,
                                 block_speed_mps=block_speed_mps)
        self.solver = Solver(self.model, cfg)  # may refuse the configuration (ModelError)
        self.target = self.solver.target
        self.stride = steps_per_interval(self.solver.dt_s, cfg.solver.record_interval_s)
        self.n_frames = int(round(cfg.solver.duration_s / (self.stride * self.solver.dt_s))) + 1
        self.end_step = (self.n_frames - 1) * self.stride
        self.state = IDLE
        self.paused = False
        self.finished = False
        self.error = ''
        self.divergence: DivergenceError | None = None
        self.wrap_time_s: float | None = None
        self.blocks_behind = 0
        self.blocks_behind_max = 0
        self.closing_start_s: float | None = None
        self.closed_s: float | None = None
        self.released_s: float | None = None
        self._external: dict[str, np.ndarray | float] = {}  # the held parts of command()
        self._asked: dict[str, np.ndarray | float] = {}  # the same parts as given, unsaturated
        self._control: tuple[str, Command, Command] | None = None  # mode, asked, applied
        self._limits = control_limits(cfg)
        self.detumble_refusal = detumble_refusal(cfg)  # why the controller will not start
        self.detumble_start_s: float | None = None
        self._law = builtin_law(cfg)  # the built-in detumble controller (control/law.py)
        self.momentum_shares_at_closing: dict[str, float] | None = None
        # per record instant, compact (an hour's tow: 360 000 instants, some 17 MB): the
        # target's rate (deg/s) for residual_rate_deg_s / detumbled_s; from the line's
        # closing (tether on) detumble.out_of_reach's values by REACH_KEYS
        self._rate_t, self._rate = array('d'), array('d')
        self._reach_t = array('d')
        self._reach = {k: array('d') for k in REACH_KEYS}
        self.closest_approach_m = math.inf  # chaser and target centres, record instants
        self._sensed: tuple[int, Sense] | None = None  # (solver steps, the Sense then)
        self._evaluate()  # the record instant t = 0

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self.solver.time_s

    @property
    def running(self) -> bool:
        """Launched, not paused and not finished."""
        return self.state in PAUSABLE and not self.paused and not self.finished

    def launch(self) -> None:
        """Fire the launcher (state idle only)."""
        if self.state != IDLE:
            raise RunStateError(f'cannot launch in state "{self.state}": the launcher is '
                                'fired once per run')
        self.state = DEPLOYING

    def pause(self, paused: bool) -> None:
        """True pauses, False resumes a launched run that has not finished."""
        if self.state not in PAUSABLE or self.finished:
            raise RunStateError(f'nothing to pause or resume in state "{self.state}"'
                                + (' (run finished)' if self.finished else ''))
        if paused == self.paused:
            raise RunStateError('already paused' if self.paused else 'not paused')
        self.paused = paused

    def close(self) -> None:
        """Start reeling the closing line in now (the `~/close` command)."""
        if not self.cfg.closing.enabled:
            raise RunStateError('no closing line: closing.enabled is false')
        if self.state == IDLE or self.finished or self.state == DIVERGED:
            raise RunStateError(f'cannot close in state "{self.state}"'
                                + (' (run finished)' if self.finished else ''))
        if self.closing_start_s is not None:
            raise RunStateError(f'already closing since t = {self.closing_start_s:.3f} s')
        self._start_closing()
        self.state = self._state_now()

    def _start_closing(self) -> None:
        self.solver.rig.start_closing(self.solver.x)
        self.closing_start_s = self.time_s

    def advance(self, n_steps: int) -> int:
        """Step up to n_steps (never past the end of the run) while running; returns the
        steps taken. Stops at every record instant to evaluate the wrap condition there."""
        if not self.running:
            return 0
        s = self.solver
        todo = min(n_steps, self.end_step - s.steps)
        taken = 0
        while taken < todo:
            chunk = todo - taken
            if self.target is not None:
                chunk = min(chunk, self.stride - s.steps % self.stride)
            try:
                s.advance(chunk)
            except DivergenceError as exc:
                self.state, self.error, self.divergence = DIVERGED, str(exc), exc
                return taken + chunk
            taken += chunk
            if s.steps % self.stride == 0:
                self._evaluate()
        self.finished = s.steps >= self.end_step
        self.state = self._state_now()
        return taken

    def _evaluate(self) -> None:
        """The record-instant criteria: blocks behind the body, the wrap."""
        if self.target is None:
            return
        s = self.solver
        self._rate_t.append(s.time_s)
        self._rate.append(spin_rate_deg_s(s.tstate, self.target.params))
        if s.rig.tether is not None and self.state != IDLE:
            self.closest_approach_m = min(self.closest_approach_m,
                                          s.rig.chaser_target_distance(s.tstate))
        self.blocks_behind = blocks_behind(self.model, self.target, s.x, s.tstate)
        self.blocks_behind_max = max(self.blocks_behind_max, self.blocks_behind)
        if self.wrap_time_s is None and wrap_condition(self.cfg, self.blocks_behind, s.time_s,
                                                       s.events):
            self.wrap_time_s = s.time_s
        held = self.wrap_time_s is not None or self.closed_s is not None
        if (held and self.released_s is None
                and body_gap_s(s.time_s, s.events) >= self.cfg.capture.release_s):
            self.released_s = s.time_s
        if s.rig.present:
            self._evaluate_phases()
        if self.closed_s is not None and s.rig.tether is not None:
            self._reach_t.append(s.time_s)
            for k, v in out_of_reach(self._sense()).items():
                self._reach[k].append(v)

    def _evaluate_phases(self) -> None:
        """Closing trigger, closed, tether winch and towing thrust at this instant."""
        s, c, t = self.solver, self.cfg.closing, self.time_s
        rig = s.rig
        if rig.line is not None and self.closing_start_s is None and self.state != IDLE:
            contact = s.events[E_FIRST_CONTACT]
            if (c.trigger == 'delay' and 0 <= contact <= t - c.delay_s
                    or c.trigger == 'blocks' and contact >= 0
                    and self.blocks_behind >= c.trigger_blocks):
                self._start_closing()
        if self.closing_start_s is not None and self.closed_s is None and (
                rig.line_rest_m <= c.min_length_m + 1e-9
                or rig.line_tension_n >= (1.0 - c.closed_speed_fraction) * c.stall_tension_n):
            self.closed_s = t
            if rig.tether is not None:
                rig.start_tether_winch()
                self.momentum_shares_at_closing = momentum_shares(self._sense())
        if rig.tether is not None:
            self._apply_control()
            if self.closed_s is not None:
                s.observe_sleep()

    def _builtin_command(self) -> tuple[Command, str]:
        """The built-in behaviour now, and its mode (interface.CONTROL_MODES): the detumble
        controller's law from towing.delay_s after closing if detumble.enabled (and it can
        start), else the towing schedule (control/towing.py)."""
        if (self.cfg.detumble.enabled and self.detumble_refusal is None
                and self.closed_s is not None
                and self.time_s >= self.closed_s + self.cfg.towing.delay_s):
            if self.detumble_start_s is None:
                self.detumble_start_s = self.time_s
            return self._law.command(self._sense()), 'detumble'
        return towing_command(self.cfg, self.model.launch_axis, self.time_s, self.closed_s,
                              two_tethers=self.solver.rig.tether2 is not None), 'towing'

    def _apply_control(self) -> None:
        """The command in force (external parts over the built-in ones), saturated, to the
        chaser and the winch."""
        builtin, mode = self._builtin_command()
        ext = self._external
        command, _ = saturate(replace(builtin, **ext) if ext else builtin, self._limits)
        asked = replace(builtin, **self._asked) if self._asked else builtin
        rig = self.solver.rig
        rig.set_wrench(command.force_n, command.torque_nm)
        rig.set_winch_setpoint(command.winch_tension_n)
        if command.winch2_tension_n is not None:
            rig.set_winch2_setpoint(command.winch2_tension_n)
        mode = 'external' if ext else 'brake' if rig.winch_mode == 'brake' else mode
        self._control = (mode, asked, command)

    def control_state(self) -> dict[str, float] | None:
        """The control in force (set at the last record instant or command), by CONTROL_NAMES
        (`~/control/state`): its mode's index in CONTROL_MODES, the winch setpoint asked and
        applied with the tension limit, the chaser force asked and applied (launcher frame)
        with its limit; None without a main tether."""
        if self._control is None:
            return None
        mode, asked, applied = self._control
        return {'mode': float(CONTROL_MODES.index(mode)),
                'winch_setpoint_cmd_n': asked.winch_tension_n,
                'winch_setpoint_n': applied.winch_tension_n,
                'tension_limit_n': self._limits['tension_limit_n'],
                **{f'force_cmd_{a}_n': float(v) for a, v in zip('xyz', asked.force_n)},
                **{f'force_{a}_n': float(v) for a, v in zip('xyz', applied.force_n)},
                'max_force_n': self._limits['max_force_n']}

    def _sense(self) -> Sense:
        """The state the detumble law and the reach metrics read (control/sense.sense_of);
        read once per step count (a record instant's control and samples share it)."""
        s = self.solver
        if self._sensed is None or self._sensed[0] != s.steps:
            self._sensed = (s.steps, sense_of(s.rig, s.x, s.tstate, self.target.params))
        return self._sensed[1]

    @property
    def control_limits(self) -> dict[str, float]:
        """The limits commands are saturated at (a copy; chaser.*, tether.* keys):
        max_force_n, max_torque_nm, winch_setpoint_min_n, winch_setpoint_max_n,
        max_winch_speed_mps, tension_limit_n."""
        return dict(self._limits)

    def command(self, *, force_n=None, torque_nm=None, winch_tension_n=None,
                winch2_tension_n=None) -> dict:
        """An external command, held until replaced: the chaser's force (N) and torque
        (N m), 3-vectors in the launcher frame at its centre of mass, and the main tether
        winch's tension setpoint (N; it acts once the winch has taken over from the brake),
        with tether.attachments 2 the second tether winch's (`winch2_tension_n`).
        None leaves that part as it is. Past a limit a part is saturated, not refused; returns
        {'force_clipped', 'torque_clipped', 'winch_clipped'} (False for parts not given).
        RunStateError before launch, after the run finished or without a chaser; InputError
        naming the field for NaN, infinities or a wrong shape (nothing changes then)."""
        self._check_commandable('command')
        asked = checked(force_n=force_n, torque_nm=torque_nm, winch_tension_n=winch_tension_n)
        if winch2_tension_n is not None:
            if self.solver.rig.tether2 is None:
                raise RunStateError('cannot command winch2_tension_n: one main tether '
                                    '(tether.attachments is 1)')
            asked.update(checked(winch2_tension_n=winch2_tension_n))
        parts, clipped = saturate_parts(asked, self._limits)
        self._external.update(parts)
        self._asked.update(asked)
        self._apply_control()
        return clipped

    def release_command(self) -> None:
        """Drop every external part: back to the built-in behaviour (RunStateError as
        `command`)."""
        self._check_commandable('release the command')
        self._external.clear()
        self._asked.clear()
        self._apply_control()

    @property
    def commanded(self) -> bool:
        """An external command holds some part of the control."""
        return bool(self._external)

    def _check_commandable(self, what: str) -> None:
        if self.solver.rig.tether is None:
            raise RunStateError(f'cannot {what}: no chaser (tether.enabled is false)')
        if self.state in (IDLE, DIVERGED) or self.finished:
            raise RunStateError(f'cannot {what} in state "{self.state}"'
                                + (' (run finished)' if self.finished else
                                   ': launch first' if self.state == IDLE else ''))

    def chaser_state(self) -> dict[str, np.ndarray] | None:
        """The chaser now, launcher frame: position_m, quaternion_xyzw (body to launcher),
        velocity_mps, angular_velocity_rad_s (None without a chaser)."""
        rig = self.solver.rig
        return _body_state(rig.chaser, rig.chaser_params) if rig.tether is not None else None

    def target_state(self) -> dict[str, np.ndarray] | None:
        """The target now, as `chaser_state` (None without a target)."""
        if self.target is None:
            return None
        return _body_state(self.solver.tstate, self.target.params)

    def tether_state(self) -> dict | None:
        """The main tether now: tension_n, paid_out_m, paid_out_rate_mps (last step; < 0
        reeling in), mode ('brake' or 'winch'), setpoint_n (None without a tether)."""
        rig = self.solver.rig
        if rig.tether is None:
            return None
        return {'tension_n': rig.tether_tension_n, 'paid_out_m': rig.tether_paid_out_m,
                'paid_out_rate_mps': rig.tether_paid_out_rate_mps, 'mode': rig.winch_mode,
                'setpoint_n': rig.winch_setpoint_n}

    def tether2_state(self) -> dict | None:
        """The second main tether now, as `tether_state` (None with one tether)."""
        rig = self.solver.rig
        second = rig.tether2_state_now()
        if second is None:
            return None
        return {**second, 'mode': rig.winch_mode}

    def line_state(self) -> dict | None:
        """The closing line now: tension_n (at the winches), rest_length_m, closed (None
        without a line)."""
        rig = self.solver.rig
        if rig.line is None:
            return None
        return {'tension_n': rig.line_tension_n, 'rest_length_m': rig.line_rest_m,
                'closed': self.closed_s is not None}

    def _result(self) -> str:
        return result(self.solver.events, self.wrap_time_s, closed_s=self.closed_s,
                      released_s=self.released_s)

    def _state_now(self) -> str:
        if self.target is None:
            return ENDED if self.finished else DEPLOYING
        res = self._result()
        if self.finished or res in (R_WING_STRIKE, R_RELEASED):
            return STATE_OF_RESULT[res]
        if res == R_SECURED:
            return TOWING if self.solver.rig.thrust_n > 0 else SECURED
        if self.closing_start_s is not None:
            return CLOSING
        if res == R_CAPTURED:
            return CAPTURED
        return CONTACT if self.solver.events[E_FIRST_CONTACT] >= 0 else DEPLOYING

    def rate_series(self) -> tuple[np.ndarray, np.ndarray]:
        """The record instants so far (s) and the target's spin rate at each (deg/s), copied
        (a view would hold the growing buffers)."""
        return np.array(self._rate_t), np.array(self._rate)

    def outcome(self) -> dict | None:
        """The capture outcome so far (None without a target): the `outcome` of
        `tethernet simulate --json`."""
        if self.target is None:
            return None
        s = self.solver
        return {**outcome_fields(self.target, s.events, self.wrap_time_s, self.target.state0,
                                 s.tstate, closed_s=self.closed_s,
                                 released_s=self.released_s, phases=self.phases()),
                'capture_quality': capture_quality(self.model, self.target, s.x, s.tstate),
                'blocks_behind_max': self.blocks_behind_max,
                'blocks_behind_at_end': self.blocks_behind,
                **self.detumble_outcome()}

    def detumble_outcome(self) -> dict:
        """residual_rate_deg_s: the target's largest rate over the last 10 s (record
        instants); detumbled_s: from when that envelope stays below detumble.done_rate_deg_s
        (0: 10 % of the initial rate) to now, None if it does not; with a chaser,
        closest_approach_m of the two centres and closest_approach_unsafe (below
        chaser.safe_distance_m), and at the line's closing the shares of the target's
        angular momentum along the pull's line and the centre-to-bridle axis; from the
        closing on (detumble.reach_outcome, None before): axial_rate_deg_s, the target's
        largest rate about the centre-to-bridle axis over the last 10 s, and momentum_shares,
        those two shares every SHARES_EVERY_S."""
        done = self.cfg.detumble.done_rate_deg_s or 0.1 * self.cfg.target.spin_rate_deg_s
        out = rate_envelope(np.asarray(self._rate_t), np.asarray(self._rate), done)
        if self.solver.rig.tether is not None:
            shares = self.momentum_shares_at_closing or {}
            out.update(closest_approach_m=self.closest_approach_m,
                       closest_approach_unsafe=bool(self.closest_approach_m
                                                    < self.cfg.chaser.safe_distance_m),
                       momentum_along_line_at_closing=shares.get('along_line'),
                       momentum_along_bridle_axis_at_closing=shares.get('along_bridle_axis'),
                       detumble_start_s=self.detumble_start_s, **self.sleep_outcome())
            every = max(1, int(round(SHARES_EVERY_S / (self.stride * self.solver.dt_s))))
            out.update(reach_outcome(np.asarray(self._reach_t),
                                     {k: np.asarray(v) for k, v in self._reach.items()}, every))
        return out

    def out_of_reach(self) -> dict[str, float]:
        """detumble.out_of_reach at the last record instant from the line's closing on (empty
        before it and without a tether)."""
        return {k: v[-1] for k, v in self._reach.items()} if self._reach_t else {}

    def sleep_outcome(self) -> dict:
        """net_asleep_share: the share of the run's simulated time the net rode the target
        asleep (0 with towing.net_model full); net_sleeps, net_wakes: how often it fell
        asleep and woke."""
        sleep = self.solver.net_sleep
        if sleep is None:
            return {'net_asleep_share': 0.0, 'net_sleeps': 0, 'net_wakes': 0}
        return {'net_asleep_share': sleep.asleep_s / max(self.time_s, 1e-12),
                'net_sleeps': sleep.sleeps, 'net_wakes': sum(sleep.wakes.values())}

    def sleep_metrics(self) -> dict[str, float]:
        """`~/metrics`' net_asleep (0/1) and net_asleep_share now; empty (-1 there) without
        the sleep model (towing.net_model full, no target or tether, gravity on)."""
        sleep = self.solver.net_sleep
        if sleep is None:
            return {}
        return {'net_asleep': float(sleep.asleep),
                'net_asleep_share': self.sleep_outcome()['net_asleep_share']}

    def wake_net(self) -> bool:
        """Wake the net if it sleeps on the target (the `command` cause); False if not."""
        return self.solver.wake_net('command')

    def phases(self) -> dict | None:
        """The outcome keys of the closing line and the tether (None without them)."""
        rig = self.solver.rig
        if not rig.present:
            return None
        return {'closing_start_s': self.closing_start_s, 'closed_s': self.closed_s,
                'closing_peak_tension_n': rig.line_peak_n if rig.line is not None else None,
                'tether_peak_tension_n': rig.tether_peak_n if rig.tether is not None else None}

    def metrics(self) -> dict[str, float]:
        """The `~/metrics` values now (keys: interface.METRIC_NAMES)."""
        s = self.solver
        return metric_values(self.model, self.target, s.x, s.tstate, s.events,
                             time_s=s.time_s, wrap_time_s=self.wrap_time_s,
                             finished=self.finished, rig={**s.rig.metrics(
                                 s.x, s.tstate if self.target is not None else None,
                                 closed=self.closed_s is not None), **self.out_of_reach(),
                                 **self.sleep_metrics()})



def _body_state(state: np.ndarray, params: np.ndarray) -> dict[str, np.ndarray]:
    """A rigid body's state (STATE_SIZE,) as read-outs, launcher frame (copies)."""
    body = target_state(state)
    return {'position_m': body.position.copy(),
            'quaternion_xyzw': body.quaternion[[1, 2, 3, 0]].copy(),
            'velocity_mps': body.velocity.copy(), 'angular_velocity_rad_s': omega(state, params)}
