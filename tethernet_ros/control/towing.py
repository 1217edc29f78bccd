"""The towing schedule: the built-in command when the detumble controller does not fly (its
mode `towing`): the chaser's thrust along -launch_axis from towing.delay_s after the line has
closed, ramped over towing.ramp_s to towing.force_n, no torque, the winch at
tether.tension_setpoint_n. A function of time, not a Law: it senses nothing.
"""
from __future__ import annotations

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.control.command import Command


def thrust_n(time_s: float, start_s: float, ramp_s: float, force_n: float) -> float:
    """The towing thrust profile: nothing before `start_s`, then a linear ramp over `ramp_s` to
    `force_n`, held."""
    if time_s <= start_s:
        return 0.0
    if ramp_s <= 0.0:
        return force_n
    return force_n * min(1.0, (time_s - start_s) / ramp_s)


def towing_command(cfg: Config, launch_axis: np.ndarray, time_s: float,
                   closed_s: float | None, *, two_tethers: bool) -> Command:
    """The schedule's command at `time_s` (`closed_s`: when the line closed, None before;
    `two_tethers`: both winches at the setpoint)."""
    tow, thrust = cfg.towing, 0.0
    if closed_s is not None:
        thrust = thrust_n(time_s, closed_s + tow.delay_s, tow.ramp_s, tow.force_n)
    setpoint = cfg.tether.tension_setpoint_n
    return Command(-thrust * launch_axis, np.zeros(3), setpoint,
                   setpoint if two_tethers else None)
