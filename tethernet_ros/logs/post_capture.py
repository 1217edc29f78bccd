"""What a replay and the plots draw of the tow and the detumble, from a run log's arrays (no I/O).

As logged: the main tether's tension and paid-out length (`~/tether/state`); the control in
force (`~/control/state`): the controller's mode, the winch setpoint as asked and as applied
with the tension limit, the chaser force as asked and as applied (saturated) with its limit,
whoever commanded them (the built-in law or a GNC node); from the line's closing on, the
shares of the target's angular momentum along the pull's line and the centre-to-bridle axis
and its rate about that axis (`~/metrics`: capture/detumble_outcome.py's out_of_reach); a GNC
node's estimate of the target's rate, if the log has it (the example node's, log.extra_topics).

Derived views of the logged state (not logged as such): the target's rate (|body rate| of
`~/target/odom`) and its envelope (the largest rate over the last ENVELOPE_S, as the run's
residual_rate_deg_s, here on the logged instants), the two centres' separation (the two
odometries), and the direction of the target's angular momentum H = R I w (I from the logged
configuration's target). The safe distance is the logged configuration's.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tethernet_ros.capture.detumble_outcome import ENVELOPE_S
from tethernet_ros.capture.outcome import rotations
from tethernet_ros.logs.reader import LogData
from tethernet_ros.physics.target import T_IX, T_IY, T_IZ, build_target


def _empty(*shape):
    return field(default_factory=lambda: np.zeros((0, *shape)))


@dataclass
class PostCapture:
    """The post-capture series of one log, times in simulated s, SI units."""

    safe_distance_m: float
    t: np.ndarray = _empty()  # the odometries' instants
    rate_deg_s: np.ndarray = _empty()
    envelope_deg_s: np.ndarray = _empty()
    separation_m: np.ndarray = _empty()
    momentum_dir: np.ndarray = _empty(3)  # unit H
    tether_t: np.ndarray = _empty()
    tension_n: np.ndarray = _empty()
    paid_out_m: np.ndarray = _empty()
    # ~/metrics from the line's closing on (out_of_reach)
    share_t: np.ndarray = _empty()
    share_along_line: np.ndarray = _empty()
    share_along_bridle_axis: np.ndarray = _empty()
    axial_rate_deg_s: np.ndarray = _empty()  # about the centre-to-bridle axis
    # a GNC node's estimate of the target's rate (log.extra_topics: the example node's)
    estimate_t: np.ndarray = _empty()
    estimate_rate_deg_s: np.ndarray = _empty()
    # ~/control/state as logged; forces as their norms (launcher frame)
    control_t: np.ndarray = _empty()
    mode: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # CONTROL_MODES index
    setpoint_cmd_n: np.ndarray = _empty()
    setpoint_n: np.ndarray = _empty()
    tension_limit_n: np.ndarray = _empty()
    force_cmd_n: np.ndarray = _empty()
    force_n: np.ndarray = _empty()
    max_force_n: np.ndarray = _empty()

    @property
    def present(self) -> bool:
        """The log has a target, a chaser and the main tether."""
        return len(self.t) > 0 and len(self.tether_t) > 0


def envelope(time_s: np.ndarray, rate: np.ndarray, span_s: float = ENVELOPE_S) -> np.ndarray:
    """At each instant the largest rate over the last `span_s` (the instant included)."""
    start = np.searchsorted(time_s, time_s - span_s - 1e-9)
    return np.array([rate[s:k + 1].max() for k, s in enumerate(start)])


def _rot(pose: np.ndarray) -> np.ndarray:
    """(k, 3, 3) body to launcher of poses (k, 7) (orientation x y z w)."""
    return rotations(pose[:, [6, 3, 4, 5]])


def post_capture(data: LogData) -> PostCapture:
    """The series above from `data` (empty ones where the log has no target, chaser, tether
    or control state)."""
    cfg = data.config
    out = PostCapture(cfg.chaser.safe_distance_m)
    out.tether_t, out.tension_n, out.paid_out_m = (data.tether_t, data.tether_tension_n,
                                                   data.tether_paid_out_m)
    out.estimate_t = data.estimate_t
    out.estimate_rate_deg_s = np.degrees(np.linalg.norm(data.estimate_twist[:, 3:6], axis=1))
    if len(data.control_t):
        c = data.control
        out.control_t, out.mode = data.control_t, c['mode'].astype(int)
        out.setpoint_cmd_n, out.setpoint_n, out.tension_limit_n, out.max_force_n = (
            c[k] for k in ('winch_setpoint_cmd_n', 'winch_setpoint_n', 'tension_limit_n',
                           'max_force_n'))
        out.force_cmd_n, out.force_n = (
            np.linalg.norm([c[f'{prefix}_{a}_n'] for a in 'xyz'], axis=0)
            for prefix in ('force_cmd', 'force'))
    if (along := data.metrics.get('momentum_along_line')) is not None:
        closed = along >= 0.0  # -1 before the line's closing (interface.METRIC_NAMES)
        out.share_t = data.metric_t[closed]
        out.share_along_line, out.share_along_bridle_axis, out.axial_rate_deg_s = (
            data.metrics[k][closed] for k in ('momentum_along_line',
                                              'momentum_along_bridle_axis',
                                              'target_axial_rate_deg_s'))
    if not len(data.target_t) or not len(data.chaser_t):
        return out
    both = np.intersect1d(data.target_t, data.chaser_t)
    ti, ci = (np.searchsorted(t, both) for t in (data.target_t, data.chaser_t))
    tpose, ttwist = data.target_pose[ti], data.target_twist[ti]
    cpose = data.chaser_pose[ci]
    out.t = both
    out.rate_deg_s = np.degrees(np.linalg.norm(ttwist[:, 3:6], axis=1))
    out.envelope_deg_s = envelope(both, out.rate_deg_s)
    out.separation_m = np.linalg.norm(cpose[:, :3] - tpose[:, :3], axis=1)
    t_rot = _rot(tpose)
    inertia = build_target(cfg).params[[T_IX, T_IY, T_IZ]]
    momentum = np.einsum('kij,kj->ki', t_rot, inertia * ttwist[:, 3:6])
    norm = np.linalg.norm(momentum, axis=1, keepdims=True)
    out.momentum_dir = momentum / np.where(norm > 0, norm, 1.0)
    return out
