"""What a law reads (`Sense`), how a run builds it from the solver's state (`sense_of`), and
the geometry every law and reach metric shares: the pull's line and the bridle's swing.

One observation type for every law (docs/gnc.md, "Your own law"): the built-in controller
reads the ground truth through `sense_of`, a GNC node (ros/gnc_example.py) builds the same
Sense from its estimate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tethernet_ros.physics.target import T_IX, T_MASS, body_omega, norm3, rotation


@dataclass(frozen=True)
class Pair:
    """The two tethers' ends, launcher frame (m): spool_m (2, 3) on the chaser, bridle_m
    (2, 3) on the net, row i tether i."""

    spool_m: np.ndarray
    bridle_m: np.ndarray


@dataclass(frozen=True)
class Sense:
    """What the law reads, launcher frame, SI (ground truth here; an estimator's output in a
    user's own controller). With two tethers spool_m and bridle_m are the pair's midpoints
    and `pair` their ends (None with one)."""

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
    pair: Pair | None = None


def sense_of(rig, x: np.ndarray, tstate: np.ndarray, target_params: np.ndarray) -> Sense:
    """The Sense of a run's state: its rig (physics/rigging.py, with a tether), the net's
    positions x (n, 3), the target's state (13,) and params."""
    c = rig.chaser
    spool, bridle = rig.tether_end_points(x)
    pair = None
    if rig.tether2 is not None:  # the pair's midpoints
        spool2, bridle2 = rig.tether2_end_points(x)
        pair = Pair(np.array([spool, spool2]), np.array([bridle, bridle2]))
        spool, bridle = 0.5 * (spool + spool2), 0.5 * (bridle + bridle2)
    axis = rotation(np.ascontiguousarray(c[6:10])) @ rig.chaser_model.attach_body
    return Sense(tstate[0:3].copy(), tstate[3:6].copy(), omega(tstate, target_params),
                 tstate[10:13].copy(), c[0:3].copy(), c[3:6].copy(),
                 omega(c, rig.chaser_params), spool,
                 axis / max(norm3(axis), 1e-12), bridle,
                 float(target_params[T_MASS]), float(rig.chaser_params[T_MASS]),
                 float(rig.chaser_params[T_IX]), pair)


def omega(state: np.ndarray, params: np.ndarray) -> np.ndarray:
    """A rigid body's angular velocity (rad/s, launcher frame) from its state."""
    return body_omega(np.ascontiguousarray(state[6:10]), np.ascontiguousarray(state[10:13]),
                      params)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of two 3-vectors, to the same bits (its products and differences, in its
    order), without its general case's cost (about 20x: the law and the example's filter
    call it at every record instant and substep)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def line_and_swing(s: Sense) -> tuple[np.ndarray, float]:
    """The pull's line u (unit, bridle to spool) and the swing s = u . (omega x r), the
    bridle's speed toward the chaser from the body's rotation (m/s)."""
    span = s.spool_m - s.bridle_m
    u = span / max(float(norm3(span)), 1e-12)
    r = s.bridle_m - s.target_position_m
    return u, float(u @ cross3(s.target_omega_rad_s, r))


def bridle_axis(s: Sense) -> np.ndarray:
    """The centre-to-bridle axis r / |r| (unit)."""
    r = s.bridle_m - s.target_position_m
    return r / max(float(norm3(r)), 1e-12)
