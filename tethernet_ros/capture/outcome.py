"""The capture criteria at one instant of a run: pure functions of the solver's arrays.

`CaptureRun` (run.py) evaluates them and its docstring states the rules; the log export
applies `metric_values` to recorded frames. Here: the body's far face and the blocks behind
it, the wrap condition, the result rule, the outcome dict and the `~/metrics` values.
"""
from __future__ import annotations

import math

import numpy as np

from tethernet_ros.capture.metrics import frame_geometry
from tethernet_ros.config import Config
from tethernet_ros.interface import METRIC_NAMES
from tethernet_ros.physics.model import NetModel
from tethernet_ros.physics.target import (
    E_FIRST_CONTACT,
    E_FIRST_WING,
    E_LAST_BODY,
    E_LONGEST_STREAK,
    E_PEAK_FORCE,
    E_STREAK_START,
    E_WING_X,
    E_WING_Y,
    E_WING_Z,
    STREAK_GAP_S,
    T_IX,
    T_IY,
    T_IZ,
    TargetModel,
    rotation,
)

CAPTURED, WING_STRIKE, MISSED, NO_WRAP = 'captured', 'wing strike', 'missed', \
    'contact without wrap'
SECURED, RELEASED = 'secured', 'released'
CQI_SCALE = 0.8  # capture quality samples the body at this fraction of its half extents
HULL_TOLERANCE_M = 1e-9  # a sample point this close outside a hull facet counts as inside


def rotations(quats: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of (T, 4) quaternions (w, x, y, z)."""
    if len(quats) == 1:  # one attitude (every record instant): the kernel, the same arithmetic
        return rotation(np.ascontiguousarray(quats[0]))[None]
    w, x, y, z = quats.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def blocks_behind(model: NetModel, target: TargetModel, x: np.ndarray,
                  tstate: np.ndarray) -> int:
    """How many blocks are beyond the body's far face along the launch axis a: its farthest
    corner lies at c . a + sum_j h_j |(R^T a)_j| (c the centre, h the half extents, R the
    attitude: the largest over the eight corners, in one sum)."""
    axis = model.launch_axis
    spread = np.abs(rotation(np.ascontiguousarray(tstate[6:10])).T @ axis)
    far = tstate[0:3] @ axis + spread @ target.boxes[0, 3:6]
    return int(np.count_nonzero(x[model.block_nodes] @ axis > far))


def spin_deg_s(target: TargetModel, state: np.ndarray) -> float:
    """The target's spin rate |omega| (deg/s) in state `state`."""
    rot = rotations(state[None, 6:10])[0]
    inertia = np.array([target.params[T_IX], target.params[T_IY], target.params[T_IZ]])
    omega = rot @ ((rot.T @ state[10:13]) / inertia)
    return math.degrees(float(np.linalg.norm(omega)))


def wrap_condition(cfg: Config, behind: int, time_s: float, events: np.ndarray) -> bool:
    """Enough blocks behind the body while body contact has lasted, with no break over
    STREAK_GAP_S, at least `capture.wrap_contact_s`."""
    touching = events[E_LAST_BODY] >= 0 and time_s - events[E_LAST_BODY] <= STREAK_GAP_S
    streak = time_s - events[E_STREAK_START] if touching else 0.0
    return bool(behind >= cfg.capture.wrap_blocks and streak >= cfg.capture.wrap_contact_s)


def result(events: np.ndarray, wrap_time_s: float | None, *, closed_s: float | None = None,
           released_s: float | None = None) -> str:
    """The result rule: a wing strike fails the capture whatever else happened; a net that
    wrapped or closed and then lost the body is released; closed and holding is secured;
    wrapped and holding (no closing line, or not yet closed) is captured; else missed if
    the net never touched the body, contact without wrap otherwise."""
    if events[E_FIRST_WING] >= 0:
        return WING_STRIKE
    if released_s is not None:
        return RELEASED
    if closed_s is not None:
        return SECURED
    if wrap_time_s is not None:
        return CAPTURED
    return MISSED if events[E_LAST_BODY] < 0 else NO_WRAP


def body_gap_s(time_s: float, events: np.ndarray) -> float:
    """Seconds since the net last touched the main body (inf if it never did)."""
    last = events[E_LAST_BODY]
    return time_s - last if last >= 0 else math.inf


def capture_quality(model: NetModel, target: TargetModel, x: np.ndarray,
                    tstate: np.ndarray) -> float:
    """Capture quality index in [0, 1]: the fraction of 27 sample points of the main body
    (its centre, face centres, edge midpoints and corners at CQI_SCALE of the half extents)
    inside the convex hull of the net's nodes (blocks excluded), tested against the hull's
    facet planes (a Delaunay triangulation gives the same answer, 1000x slower on a net
    bunched on the body)."""
    from scipy.spatial import ConvexHull, QhullError

    net = np.delete(x, model.block_nodes, axis=0)
    lattice = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)])
    body = lattice * CQI_SCALE * target.boxes[0, 3:6] + target.boxes[0, 0:3]
    world = tstate[0:3] + body @ rotations(tstate[None, 6:10])[0].T
    try:
        planes = ConvexHull(net).equations  # outward normals n and offsets d: n.x + d <= 0
    except QhullError:  # a flat or collapsed net encloses nothing
        return 0.0
    inside = np.all(world @ planes[:, :3].T + planes[:, 3] <= HULL_TOLERANCE_M, axis=1)
    return float(np.mean(inside))


def outcome_fields(target: TargetModel, events: np.ndarray, wrap_time_s: float | None,
                   state_before: np.ndarray, state_after: np.ndarray, *,
                   closed_s: float | None = None, released_s: float | None = None,
                   phases: dict | None = None) -> dict:
    """The outcome keys of `tethernet simulate --json` but blocks_behind_* and
    capture_quality, so far. `phases` (closing line or tether on): closing_start_s,
    closed_s and the peak tensions, as CaptureRun tracks them."""
    wing = bool(events[E_FIRST_WING] >= 0)
    missed = bool(events[E_LAST_BODY] < 0)
    wrapped = wrap_time_s is not None
    res = result(events, wrap_time_s, closed_s=closed_s, released_s=released_s)
    return {
        'first_contact_s': float(events[E_FIRST_CONTACT]) if events[E_FIRST_CONTACT] >= 0
        else None,
        'wrapped': wrapped,
        'wrap_time_s': wrap_time_s,
        'wing_strike': wing,
        'wing_strike_time_s': float(events[E_FIRST_WING]) if wing else None,
        'wing_strike_point_m': [float(events[k]) for k in (E_WING_X, E_WING_Y, E_WING_Z)]
        if wing else None,
        'missed': missed,
        'captured': wrapped and not wing,
        'secured': res == SECURED,
        'released_s': released_s,
        'result': res,
        'longest_body_contact_s': float(events[E_LONGEST_STREAK]),
        'spin_before_deg_s': spin_deg_s(target, state_before),
        'spin_after_deg_s': spin_deg_s(target, state_after),
        'peak_contact_force_n': float(events[E_PEAK_FORCE]),
        'target_speed_after_mps': float(np.linalg.norm(state_after[3:6])),
        **(phases or {}),
    }


def metric_values(model: NetModel, target: TargetModel | None, x: np.ndarray,
                  tstate: np.ndarray | None, events: np.ndarray | None, *, time_s: float,
                  wrap_time_s: float | None, finished: bool,
                  rig: dict[str, float] | None = None) -> dict[str, float]:
    """The `~/metrics` values (keys: interface.METRIC_NAMES) at one instant: flags 0/1
    (wrapped from the wrap time on, missed once the run is finished without body contact),
    -1 for a time not reached and for the fields of parts the run does not have. `rig`: the
    closing line and tether values of the instant (closing_tension_n, closed, ...)."""
    values = frame_geometry(model, x)
    values['launch_distance_m'] = float(x[model.centre_node] @ model.launch_axis
                                        - model.x0[model.centre_node] @ model.launch_axis)
    if target is not None:
        values.update(first_contact_s=float(events[E_FIRST_CONTACT]),
                      wrapped=float(wrap_time_s is not None and time_s >= wrap_time_s),
                      wing_strike=float(events[E_FIRST_WING] >= 0),
                      missed=float(finished and events[E_LAST_BODY] < 0),
                      target_spin_deg_s=spin_deg_s(target, tstate),
                      peak_contact_force_n=float(events[E_PEAK_FORCE]))
    values.update(rig or {})
    return {name: values.get(name, -1.0) for name in METRIC_NAMES}
