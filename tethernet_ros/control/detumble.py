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

import numpy as np

from tethernet_ros.config import Config, DetumbleConfig
from tethernet_ros.control.command import Command
from tethernet_ros.control.sense import Sense, bridle_axis, cross3, line_and_swing
from tethernet_ros.physics.target import norm3


def detumble_command(cfg: Config, s: Sense, separation_ref_m: float) -> Command:
    """The command of the law above (not saturated: CaptureRun saturates every command;
    control/law.DetumbleLaw holds separation_ref_m)."""
    d = cfg.detumble
    u, swing = line_and_swing(s)
    setpoint = d.mean_tension_n - d.tension_swing_n * min(1.0, max(-1.0, swing / d.swing_speed_mps))
    rel = s.chaser_position_m - s.target_position_m
    rel_v = s.chaser_velocity_mps - s.target_velocity_mps
    e_sep = rel / max(float(norm3(rel)), 1e-12)
    # where the chaser is wanted: at separation_ref_m, on the current line turned into the
    # plane through the target's centre normal to its angular momentum H
    h = s.target_momentum
    h_hat = h / max(float(norm3(h)), 1e-300)
    e_ref = e_sep - float(e_sep @ h_hat) * h_hat
    e_ref = e_ref / n if (n := float(norm3(e_ref))) > 1e-9 else e_sep
    wanted = separation_ref_m * e_ref
    if d.law == 'lever':
        wanted = wanted + lever_offset_m(s, e_sep, h_hat, d)
    m_c = s.chaser_mass_kg
    force = ((1.0 + m_c / s.target_mass_kg) * d.mean_tension_n * e_sep
             - m_c * (d.hold_gain_per_s2 * (rel - wanted) + d.hold_damping_per_s * rel_v))
    if (push := float(force @ e_sep)) < 0.0:  # never thrust toward the target
        force = force - push * e_sep
    inertia = s.chaser_inertia_kg_m2
    torque = inertia * (d.attitude_gain_per_s2 * cross3(s.spool_axis, -u)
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
    a = bridle_axis(s)
    rate = float(norm3(s.target_omega_rad_s))
    full = math.radians(d.lever_rate_deg_s)
    f = min(1.0, rate / full) if full > 0.0 else 1.0
    distance = norm3(s.chaser_position_m - s.target_position_m)
    lever = distance * a - f * d.lever_offset_m * cross3(h_hat, a)
    lever = lever - float(lever @ e_sep) * e_sep
    size = float(norm3(lever))
    return lever * (d.lever_offset_m / size) if size > d.lever_offset_m else lever
