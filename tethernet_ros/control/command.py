"""The command model: what a controller may ask of the chaser and the main tether's winch,
checked and saturated at the documented limits (docs/gnc.md, "Commands and limits"). Pure
functions; every law returns a Command, `CaptureRun` saturates the one in force and holds an
external one until replaced, control/intake.py checks a GNC node's commands with `vector` and
`scalar`.

A command is a chaser force and torque (3-vectors, launcher frame, N and N m, at the chaser's
centre of mass) and the winch's tension setpoint (N), with tether.attachments 2 the second
winch's too. Non-finite values or a wrong shape are
refused (InputError naming the field); values past a limit are saturated: a vector is scaled
down to its limit (its direction kept), the setpoint clipped into its range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.errors import InputError
from tethernet_ros.physics.target import norm3


@dataclass(frozen=True)
class Command:
    """A saturated command: force (3,) N, torque (3,) N m, winch setpoint (N); the second
    tether's winch setpoint (N; tether.attachments 2, else None)."""

    force_n: np.ndarray
    torque_nm: np.ndarray
    winch_tension_n: float
    winch2_tension_n: float | None = None


def control_limits(cfg: Config) -> dict[str, float]:
    """The limits a command is saturated at, from the config (chaser.*, tether.*)."""
    return {'max_force_n': cfg.chaser.max_force_n,
            'max_torque_nm': cfg.chaser.max_torque_nm,
            'winch_setpoint_min_n': cfg.tether.setpoint_min_n,
            'winch_setpoint_max_n': cfg.tether.tension_limit_n,
            'max_winch_speed_mps': cfg.tether.winch_speed_mps,
            'tension_limit_n': cfg.tether.tension_limit_n}


def vector(name: str, value) -> np.ndarray:
    """`value` as a finite float64 (3,) array, or InputError naming `name`."""
    try:
        out = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f'{name} = {value!r}: must be 3 finite numbers (x, y, z)') from None
    if out.shape != (3,):
        raise InputError(f'{name}: must be 3 numbers (x, y, z), got shape {out.shape}')
    if not np.isfinite(out).all():
        raise InputError(f'{name} = {out.tolist()}: must be finite (no NaN or infinity)')
    return out


def scalar(name: str, value) -> float:
    """`value` as a finite float, or InputError naming `name`."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f'{name} = {value!r}: must be a finite number') from None
    if not math.isfinite(out):
        raise InputError(f'{name} = {out}: must be finite (no NaN or infinity)')
    return out


def saturate_norm(v: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """`v` scaled down to magnitude `limit` if longer (direction kept); and whether it was."""
    norm = norm3(v)
    if norm <= limit:
        return v, False
    return v * (limit / norm), True


def saturate_setpoint(tension_n: float, limits: dict[str, float]) -> tuple[float, bool]:
    """The setpoint clipped into [winch_setpoint_min_n, winch_setpoint_max_n]; and whether."""
    lo, hi = limits['winch_setpoint_min_n'], limits['winch_setpoint_max_n']
    out = min(hi, max(lo, tension_n))
    return out, out != tension_n


def checked(*, force_n=None, torque_nm=None, winch_tension_n=None, winch2_tension_n=None
            ) -> dict[str, np.ndarray | float]:
    """The parts given (not None) by Command's field names, each checked (`vector`,
    `scalar`: InputError naming the field)."""
    asked: dict[str, np.ndarray | float] = {}
    if force_n is not None:
        asked['force_n'] = vector('force_n', force_n)
    if torque_nm is not None:
        asked['torque_nm'] = vector('torque_nm', torque_nm)
    if winch_tension_n is not None:
        asked['winch_tension_n'] = scalar('winch_tension_n', winch_tension_n)
    if winch2_tension_n is not None:
        asked['winch2_tension_n'] = scalar('winch2_tension_n', winch2_tension_n)
    return asked


def saturate_parts(asked: dict[str, np.ndarray | float], limits: dict[str, float]
                   ) -> tuple[dict[str, np.ndarray | float], dict[str, bool]]:
    """The parts of `checked` within the limits, and what was clipped (False for parts not
    given; either winch's clipping is `winch_clipped`)."""
    parts: dict[str, np.ndarray | float] = {}
    clipped = {'force_clipped': False, 'torque_clipped': False, 'winch_clipped': False}
    if 'force_n' in asked:
        parts['force_n'], clipped['force_clipped'] = saturate_norm(asked['force_n'],
                                                                   limits['max_force_n'])
    if 'torque_nm' in asked:
        parts['torque_nm'], clipped['torque_clipped'] = saturate_norm(asked['torque_nm'],
                                                                      limits['max_torque_nm'])
    if 'winch_tension_n' in asked:
        parts['winch_tension_n'], clipped['winch_clipped'] = saturate_setpoint(
            asked['winch_tension_n'], limits)
    if 'winch2_tension_n' in asked:
        parts['winch2_tension_n'], clip2 = saturate_setpoint(asked['winch2_tension_n'], limits)
        clipped['winch_clipped'] = clipped['winch_clipped'] or clip2
    return parts, clipped


def saturate(command: Command, limits: dict[str, float]) -> tuple[Command, dict[str, bool]]:
    """The command within the limits, and what was clipped ({'force_clipped': ...})."""
    force, f_clip = saturate_norm(command.force_n, limits['max_force_n'])
    torque, t_clip = saturate_norm(command.torque_nm, limits['max_torque_nm'])
    winch, w_clip = saturate_setpoint(command.winch_tension_n, limits)
    winch2 = command.winch2_tension_n
    if winch2 is not None:
        winch2, w2_clip = saturate_setpoint(winch2, limits)
        w_clip = w_clip or w2_clip
    return (Command(force, torque, winch, winch2),
            {'force_clipped': f_clip, 'torque_clipped': t_clip, 'winch_clipped': w_clip})
