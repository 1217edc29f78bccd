"""What a replay and the plots draw of the tow and the detumble, from a run log's arrays (no I/O).

From the bag as logged: the target's rate (|body rate| of `~/target/odom`) and its envelope
(the largest rate over the last ENVELOPE_S, as the run's residual_rate_deg_s, here on the
logged instants), the main tether's tension and paid-out length (`~/tether/state`), the two
centres' separation (the two odometries), the bodies' attitudes, and the target's angular
momentum H = R I w (I from the logged configuration's target) and its shares along the pull's
line and the centre-to-bridle axis (the main tether marker's ends).

Not in the bag: the winch's setpoint, the chaser's commanded and applied force and the
controller's mode. They are recomputed here from the logged state: the mode from the result's
instants (closed_s, detumble_start_s) and the commands' counts in /diagnostics; the setpoint
and the force by the built-in law itself (capture/detumble.py, then the run's saturation), on
the instants where the markers and both odometries were logged together. That is what flew
while the built-in law held the control: from the first external command counted in
/diagnostics on, the recomputed series stop (NaN) and the mode says `external`. The
limits (tension, thrust, safe distance) are the logged configuration's.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tethernet_ros.capture.command import control_limits, saturate_norm, saturate_setpoint
from tethernet_ros.capture.detumble import ENVELOPE_S, Sense, detumble_command, momentum_shares
from tethernet_ros.capture.outcome import rotations
from tethernet_ros.logs.reader import LogData
from tethernet_ros.physics.target import T_IX, T_IY, T_IZ, build_target
from tethernet_ros.physics.tether import thrust_n

# the controller's mode, a step series: its codes and names
BRAKE, TOW_SCHEDULE, DETUMBLE, EXTERNAL = 0, 1, 2, 3
MODE_NAMES = ('brake (deployment, closing)', 'towing schedule', 'detumble law', 'external')
SAME_INSTANT_S = 1e-6  # messages of one tick carry one stamp (simulated time)


@dataclass
class PostCapture:
    """The post-capture series of one log, times in simulated s, SI units."""

    tension_limit_n: float
    max_force_n: float
    safe_distance_m: float
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the odometries' instants
    rate_deg_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    envelope_deg_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    separation_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    momentum_dir: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # unit H
    tether_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tension_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    paid_out_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # at the instants with markers and both odometries (the law's inputs)
    law_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    setpoint_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force_commanded_n: np.ndarray = field(default_factory=lambda: np.zeros(0))  # |F|
    force_applied_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    share_along_line: np.ndarray = field(default_factory=lambda: np.zeros(0))
    share_along_bridle_axis: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mode_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mode: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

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
    """The series above from `data` (empty ones where the log has no target, chaser or
    tether)."""
    cfg = data.config
    out = PostCapture(cfg.tether.tension_limit_n, cfg.chaser.max_force_n,
                      cfg.chaser.safe_distance_m)
    out.tether_t, out.tension_n, out.paid_out_m = (data.tether_t, data.tether_tension_n,
                                                   data.tether_paid_out_m)
    if not len(data.target_t) or not len(data.chaser_t):
        return out
    both = np.intersect1d(data.target_t, data.chaser_t)
    ti, ci = (np.searchsorted(t, both) for t in (data.target_t, data.chaser_t))
    tpose, ttwist = data.target_pose[ti], data.target_twist[ti]
    cpose, ctwist = data.chaser_pose[ci], data.chaser_twist[ci]
    out.t = both
    out.rate_deg_s = np.degrees(np.linalg.norm(ttwist[:, 3:6], axis=1))
    out.envelope_deg_s = envelope(both, out.rate_deg_s)
    out.separation_m = np.linalg.norm(cpose[:, :3] - tpose[:, :3], axis=1)
    target = build_target(cfg).params
    t_rot, c_rot = _rot(tpose), _rot(cpose)
    inertia = target[[T_IX, T_IY, T_IZ]]
    momentum = np.einsum('kij,kj->ki', t_rot, inertia * ttwist[:, 3:6])
    norm = np.linalg.norm(momentum, axis=1, keepdims=True)
    out.momentum_dir = momentum / np.where(norm > 0, norm, 1.0)
    _law(out, data, (tpose, ttwist, t_rot, momentum), (cpose, ctwist, c_rot), float(target[0]))
    return out


def _law(out: PostCapture, data: LogData, tgt: tuple, chs: tuple, target_mass_kg: float) -> None:
    """The built-in law's setpoint and force, the momentum shares and the mode, at the
    instants where the markers were logged with both odometries."""
    cfg, outcome = data.config, data.outcome or {}
    tpose, ttwist, t_rot, momentum = tgt
    cpose, ctwist, c_rot = chs
    closed, start = outcome.get('closed_s'), outcome.get('detumble_start_s')
    counts = sum(data.diagnostics.get(k, np.zeros(len(data.diag_t)))
                 for k in ('wrench_received', 'winch_received'))
    first_external = (float(data.diag_t[np.flatnonzero(counts > 0)[0]])
                      if np.any(counts > 0) else np.inf)
    limits = control_limits(cfg)
    # d_ref: the separation when the law started (between the logged instants about it)
    d_ref = float(np.interp(start, out.t, out.separation_m)) if start is not None else 0.0
    rows = []
    for k, t in enumerate(data.marker_t):
        j = int(np.searchsorted(out.t, t - SAME_INSTANT_S))
        ends = data.tethers[k]
        if ends is None or j >= len(out.t) or abs(out.t[j] - t) > SAME_INSTANT_S:
            continue
        sense = Sense(tpose[j, :3], t_rot[j] @ ttwist[j, :3], t_rot[j] @ ttwist[j, 3:6],
                      momentum[j], cpose[j, :3], c_rot[j] @ ctwist[j, :3],
                      c_rot[j] @ ctwist[j, 3:6], ends[0], ends[0] - ends[1], ends[1],
                      target_mass_kg, cfg.chaser.mass_kg, 1.0)  # torque: not drawn
        shares = momentum_shares(sense)
        mode = (EXTERNAL if t >= first_external else BRAKE if closed is None or t < closed
                else DETUMBLE if start is not None and t >= start - SAME_INSTANT_S
                else TOW_SCHEDULE)
        if mode == DETUMBLE:
            law = detumble_command(cfg, sense, d_ref)
            force, setpoint = np.linalg.norm(law.force_n), law.winch_tension_n
        elif mode == TOW_SCHEDULE:
            force = thrust_n(t, closed + cfg.towing.delay_s, cfg.towing.ramp_s,
                             cfg.towing.force_n)
            setpoint = cfg.tether.tension_setpoint_n
        else:  # the brake holds the spool (no setpoint acts), or an unknown command
            force = 0.0 if mode == BRAKE else np.nan
            setpoint = np.nan
        applied = saturate_norm(np.array([force, 0.0, 0.0]), limits['max_force_n'])[0][0]
        if np.isfinite(setpoint):
            setpoint = saturate_setpoint(setpoint, limits)[0]
        rows.append((t, setpoint, force, applied, shares['along_line'],
                     shares['along_bridle_axis'], mode))
    if rows:
        cols = np.array(rows).T
        (out.law_t, out.setpoint_n, out.force_commanded_n, out.force_applied_n,
         out.share_along_line, out.share_along_bridle_axis) = cols[:6]
        out.mode_t, out.mode = cols[0], cols[6].astype(int)
