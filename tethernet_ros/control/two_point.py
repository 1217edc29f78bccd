"""The built-in law for the two-point rig (tether.attachments 2; docs/gnc.md, "Two
attachments"; docs/model.md, section 12): two tethers from spools c_1, c_2 on the chaser to
bridles b_1, b_2 on the net, each with its own winch.

Tether i pulls T_i along u_i (bridle i to spool i) at b_i; its power on the body's rotation
is T_i s_i, s_i = u_i . (omega x r_i) (r_i = b_i - centre). One tether reaches no rotation
about the centre-to-bridle axis; two do when their lines are twisted about it: for a
rotation omega_u about the line u, s_i = omega_u |b| |c| sin(psi) / d_i, where psi is the
angle (about u) from the bridle pair b_1 - b_2 to the spool pair c_1 - c_2, |b| and |c| their
half spacings (a bifilar suspension). Three parts:

- Winches: each tether the single law's swing on its own s_i, about half its mean with half
  its swing, T_i = (T_0 - dT clip(s_i / s_pair, -1, 1)) / 2: the pair pulls as the single
  tether does (so its thrust along the line holds the separation unchanged), high where the
  rotation moves a bridle away from its spool (the winch pays out under load), low where
  toward; with the lines twisted the two pull differently when the body swings about
  b_1 - b_2's normal, and together against the rotation about the line. s_pair
  (`detumble.pair_swing_speed_mps`) is small, so the swing is full down to a small
  libration: what the pair leaves is the body swinging about b_1 - b_2 (a plane libration,
  the other axes held), whose s_i is second order in its amplitude (|r| theta theta'), so a
  proportional swing's power falls as the amplitude's fourth power and the libration stalls;
  a full swing takes out a fixed share of its energy each period.
- Roll: the chaser turns about the line to hold psi = -90 deg clip(omega_u / OMEGA_REF) (the
  pair untwisted at no rotation about the line): then both bridles move away from their
  spools while the body turns about the line, and the winches take that rotation out
  continually, with the torque (T_1 + T_2) |b| |c| / d about the line (the chaser, whose roll
  follows the body's, takes the reaction on its attitude control).
- Force and the spool face's pointing: the single law's (detumble.detumble_command) on the
  pair's midpoints.
"""
from __future__ import annotations

import math

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.control.command import Command
from tethernet_ros.control.detumble import detumble_command
from tethernet_ros.control.sense import Pair, Sense

OMEGA_REF_RAD_S = math.radians(1.0)  # rate about the line at which the twist is full (90 deg)


def swings(s: Sense, pair: Pair) -> np.ndarray:
    """(2,) each tether's s_i = u_i . (omega x r_i): its bridle's speed toward its spool from
    the body's rotation (m/s)."""
    out = np.empty(2)
    for i in range(2):
        span = pair.spool_m[i] - pair.bridle_m[i]
        u = span / max(float(np.linalg.norm(span)), 1e-12)
        out[i] = u @ np.cross(s.target_omega_rad_s, pair.bridle_m[i] - s.target_position_m)
    return out


def _across(v: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """`v`'s part normal to the unit `u`, made unit (None when along it)."""
    w = v - (v @ u) * u
    n = float(np.linalg.norm(w))
    return w / n if n > 1e-9 else None


def twist_error_rad(s: Sense, pair: Pair, u: np.ndarray) -> float:
    """The chaser's roll error about the line u (rad): from the spool pair's direction to the
    one wanted, psi = -90 deg clip(omega_u / OMEGA_REF_RAD_S) from the bridle pair's (both
    seen along u); 0 when either pair lies along the line."""
    b = _across(pair.bridle_m[0] - pair.bridle_m[1], u)
    c = _across(pair.spool_m[0] - pair.spool_m[1], u)
    if b is None or c is None:
        return 0.0
    omega_u = float(s.target_omega_rad_s @ u)
    psi = -0.5 * math.pi * min(1.0, max(-1.0, omega_u / OMEGA_REF_RAD_S))
    want = math.cos(psi) * b + math.sin(psi) * np.cross(u, b)
    return math.atan2(float(u @ np.cross(c, want)), float(c @ want))


def two_point_command(cfg: Config, s: Sense, pair: Pair, separation_ref_m: float) -> Command:
    """The command of the law above (`s` on the pair's midpoints, `pair` their ends: Sense.pair;
    not saturated)."""
    d = cfg.detumble
    base = detumble_command(cfg, s, separation_ref_m)
    swing = np.clip(swings(s, pair) / d.pair_swing_speed_mps, -1.0, 1.0)
    setpoints = 0.5 * (d.mean_tension_n - d.tension_swing_n * swing)
    span = s.spool_m - s.bridle_m
    u = span / max(float(np.linalg.norm(span)), 1e-12)
    roll = s.chaser_inertia_kg_m2 * (d.attitude_gain_per_s2 * twist_error_rad(s, pair, u)
                                     + d.attitude_damping_per_s * float(s.target_omega_rad_s @ u))
    # the single law's torque damps the chaser's roll to zero; here the roll follows the body's
    return Command(base.force_n, base.torque_nm + roll * u, float(setpoints[0]),
                   float(setpoints[1]))
