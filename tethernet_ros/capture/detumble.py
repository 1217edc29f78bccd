"""The built-in detumble controller: one pure law from the state to a command (docs/gnc.md,
"The built-in detumble controller"; docs/model.md, section 12).

Once the line has closed the target hangs on the main tether: the pull T acts at the bridle
point b (the net's centre, wrapped on the body) along u, the unit vector from the bridle to
the chaser's spool. Its torque on the body is T r x u (r = b - c, c the body's centre), and
its power on the body's rotation is T u . (omega x r): the tether reaches no rotation about u
(the pull's line) nor about r (the centre-to-bridle axis). Four parts, coordinated:

- Winch (dissipation; after Pikalov and Aslanov 2020, Cheng, Shan and Shi 2025): the
  setpoint swings about a mean, T_set = T_0 - dT clip(s / s_ref, -1, 1), with
  s = u . (omega x r) the speed at which the body's rotation moves the bridle toward the
  chaser. High tension while the bridle swings away (the winch pays out under load), low
  while it swings back (it reels in slack): the libration's energy goes into the spool.
- Thrust along the line (the separation held): F_u = (1 + m_c / m_t) T_0 holds the
  chaser's acceleration equal to the target's at the mean tension, plus a PD on the
  separation d of the two centres about d_ref (its value when the controller starts).
- Thrust across the line (the pull's line moved): a PD on the chaser's offset from the plane
  through the target's centre normal to the target's angular momentum H, along H. The tether
  then pulls in that plane: the spin lies across both u and r (the body librates in the
  plane, every part of it within the winch's reach) instead of about the line, where the
  tether cannot act.
- Torque: a PD holds the chaser's spool face toward the bridle and damps its rotation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tethernet_ros.config import Config, DetumbleConfig
from tethernet_ros.control.command import Command

ENVELOPE_S = 10.0  # residual_rate_deg_s, axial_rate_deg_s: the largest over this last span
SHARES_EVERY_S = 1.0  # the outcome's series of the momentum shares (the bag: every instant)


@dataclass(frozen=True)
class Sense:
    """What the law reads, launcher frame, SI (ground truth here; an estimator's output in a
    user's own controller)."""

    target_position_m: np.ndarray
    target_velocity_mps: np.ndarray
    target_omega_rad_s: np.ndarray
    target_momentum: np.ndarray     # angular momentum about its centre (kg m^2/s)
    chaser_position_m: np.ndarray
    chaser_velocity_mps: np.ndarray
    chaser_omega_rad_s: np.ndarray
    spool_m: np.ndarray             # the tether's end on the chaser
    spool_axis: np.ndarray          # unit: the chaser's spool face normal (toward the net)
    bridle_m: np.ndarray            # the tether's end on the net
    target_mass_kg: float
    chaser_mass_kg: float
    chaser_inertia_kg_m2: float


def _norm(v: np.ndarray) -> float:
    """|v| of a 3-vector, as np.linalg.norm computes it (sqrt of the dot), without its
    overhead (the law runs at every record instant)."""
    return math.sqrt(v.dot(v))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cross product a x b of 3-vectors, np.cross's arithmetic, without its overhead."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def line_and_swing(s: Sense) -> tuple[np.ndarray, float]:
    """The pull's line u (unit, bridle to spool) and the swing s = u . (omega x r), the
    bridle's speed toward the chaser from the body's rotation (m/s)."""
    span = s.spool_m - s.bridle_m
    u = span / max(float(_norm(span)), 1e-12)
    r = s.bridle_m - s.target_position_m
    return u, float(u @ _cross(s.target_omega_rad_s, r))


def detumble_command(cfg: Config, s: Sense, separation_ref_m: float) -> Command:
    """The command of the law above (not saturated: CaptureRun saturates every command)."""
    d = cfg.detumble
    u, swing = line_and_swing(s)
    setpoint = d.mean_tension_n - d.tension_swing_n * min(1.0, max(-1.0, swing / d.swing_speed_mps))
    rel = s.chaser_position_m - s.target_position_m
    rel_v = s.chaser_velocity_mps - s.target_velocity_mps
    e_sep = rel / max(float(_norm(rel)), 1e-12)
    # where the chaser is wanted: at separation_ref_m, on the current line turned into the
    # plane through the target's centre normal to its angular momentum H
    h = s.target_momentum
    h_hat = h / max(float(_norm(h)), 1e-300)
    e_ref = e_sep - float(e_sep @ h_hat) * h_hat
    e_ref = e_ref / n if (n := float(_norm(e_ref))) > 1e-9 else e_sep
    wanted = separation_ref_m * e_ref
    if d.law == 'lever':
        wanted = wanted + lever_offset_m(s, e_sep, h_hat, d)
    m_c = s.chaser_mass_kg
    force = ((1.0 + m_c / s.target_mass_kg) * d.mean_tension_n * e_sep
             - m_c * (d.hold_gain_per_s2 * (rel - wanted) + d.hold_damping_per_s * rel_v))
    if (push := float(force @ e_sep)) < 0.0:  # never thrust toward the target
        force = force - push * e_sep
    inertia = s.chaser_inertia_kg_m2
    torque = inertia * (d.attitude_gain_per_s2 * _cross(s.spool_axis, -u)
                        - d.attitude_damping_per_s * s.chaser_omega_rad_s)
    return Command(force, torque, setpoint)


def lever_offset_m(s: Sense, e_sep: np.ndarray, h_hat: np.ndarray, d: DetumbleConfig
                   ) -> np.ndarray:
    """The lever law's offset of the chaser across the line (m), at most d.lever_offset_m:
    toward where the centre-to-bridle axis a points (the body's hanging line, so the pull
    does not turn the body back), plus f d.lever_offset_m along -(h x a), where the torque
    T r x u has the largest component against H (H . (r x u) = u . (H x r)); f = |omega| /
    lever_rate_deg_s, at most 1. Both parts across e_sep (the chaser's direction from the
    target)."""
    a = _bridle_axis(s)
    rate = float(_norm(s.target_omega_rad_s))
    full = math.radians(d.lever_rate_deg_s)
    f = min(1.0, rate / full) if full > 0.0 else 1.0
    distance = _norm(s.chaser_position_m - s.target_position_m)
    lever = distance * a - f * d.lever_offset_m * _cross(h_hat, a)
    lever = lever - float(lever @ e_sep) * e_sep
    size = float(_norm(lever))
    return lever * (d.lever_offset_m / size) if size > d.lever_offset_m else lever


def _bridle_axis(s: Sense) -> np.ndarray:
    """The centre-to-bridle axis r / |r| (unit)."""
    r = s.bridle_m - s.target_position_m
    return r / max(float(_norm(r)), 1e-12)


def momentum_shares(s: Sense) -> dict[str, float]:
    """The shares of the target's angular momentum (|H . a| / |H|) along the pull's line u
    and along the centre-to-bridle axis r: the parts the tether alone cannot reach."""
    u, _ = line_and_swing(s)
    h = s.target_momentum
    norm = float(_norm(h))
    if norm == 0.0:
        return {'along_line': 0.0, 'along_bridle_axis': 0.0}
    return {'along_line': abs(float(h @ u)) / norm,
            'along_bridle_axis': abs(float(h @ _bridle_axis(s))) / norm}


def axial_rate_deg_s(s: Sense) -> float:
    """The target's rate about the centre-to-bridle axis, |omega . r| / |r| (deg/s): the part
    of its spin on which no tension of a single tether acts directly (its torque T r x u is
    normal to r)."""
    return float(np.degrees(abs(float(s.target_omega_rad_s @ _bridle_axis(s)))))


# out_of_reach's names (and ~/metrics')
REACH_KEYS = ('momentum_along_line', 'momentum_along_bridle_axis', 'target_axial_rate_deg_s')


def out_of_reach(s: Sense) -> dict[str, float]:
    """What a single tether does not reach, by its `~/metrics` names: momentum_along_line
    and momentum_along_bridle_axis (momentum_shares), target_axial_rate_deg_s."""
    shares = momentum_shares(s)
    return {'momentum_along_line': shares['along_line'],
            'momentum_along_bridle_axis': shares['along_bridle_axis'],
            'target_axial_rate_deg_s': axial_rate_deg_s(s)}


def reach_outcome(time_s: np.ndarray, samples: dict[str, np.ndarray], every: int) -> dict:
    """From out_of_reach at the record instants `time_s` since the line closed (`samples`:
    an array per REACH_KEYS name): axial_rate_deg_s, the largest target_axial_rate_deg_s over
    the last ENVELOPE_S (as residual_rate_deg_s); momentum_shares, every `every`-th instant's
    shares {time_s, along_line, along_bridle_axis}; both None without samples (the line
    never closed)."""
    if not len(time_s):
        return {'axial_rate_deg_s': None, 'momentum_shares': None}
    return {'axial_rate_deg_s': last_span_max(time_s, samples['target_axial_rate_deg_s']),
            'momentum_shares': {
                'time_s': [float(t) for t in time_s[::every]],
                'along_line': [float(v) for v in samples['momentum_along_line'][::every]],
                'along_bridle_axis': [float(v) for v in
                                      samples['momentum_along_bridle_axis'][::every]]}}


def last_span_max(time_s: np.ndarray, values: np.ndarray) -> float:
    """The largest value over the last ENVELOPE_S of the instants (the last one is now)."""
    return float(values[time_s >= time_s[-1] - ENVELOPE_S - 1e-9].max())


def rate_envelope(time_s: np.ndarray, rate_deg_s: np.ndarray, done_deg_s: float) -> dict:
    """From the target's rate at the record instants so far (the last one is now):
    residual_rate_deg_s, the largest rate over the last ENVELOPE_S (a libration's rate passes
    through zero: one instant says little), and detumbled_s, the instant from which that
    envelope stays below `done_deg_s` (ENVELOPE_S after the rate was last at or above it;
    None if that is still to come)."""
    now = float(time_s[-1])
    above = np.flatnonzero(rate_deg_s >= done_deg_s)
    since = float(time_s[above[-1]]) + ENVELOPE_S if above.size else float(time_s[0])
    return {'residual_rate_deg_s': last_span_max(time_s, rate_deg_s),
            'detumbled_s': since if since <= now + 1e-9 else None}
