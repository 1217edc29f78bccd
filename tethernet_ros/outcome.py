"""The capture outcome of a run, from its recorded frames and the contact events.

Criteria (documented in the README):
- first contact: the first impulse between a tether and any target box.
- wing strike: any tether touching a wing, at any time: a failed capture.
- wrapped: at some frame, at least `capture.wrap_blocks` blocks are beyond the body's far
  face (their coordinate along the launch axis exceeds the body's farthest corner), while
  the net has been touching the body without a break of more than 20 ms for at least
  `capture.wrap_contact_s`.
- missed: the net never touched the main body.
- captured: wrapped and no wing strike.
"""
from __future__ import annotations

import math

import numpy as np

from .config import Config
from .model import NetModel
from .target import (E_FIRST_CONTACT, E_FIRST_WING, E_LAST_BODY, E_LONGEST_STREAK,
                     E_PEAK_FORCE, E_STREAK_START, E_WING_X, E_WING_Y, E_WING_Z,
                     STREAK_GAP_S, T_IX, T_IY, T_IZ, TargetModel)


def rotations(quats: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of (T, 4) quaternions (w, x, y, z)."""
    w, x, y, z = quats.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def body_far_face(target: TargetModel, states: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(T,) coordinate along `axis` of the main body's farthest corner at each frame."""
    half = target.boxes[0, 3:6]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = signs * half                                     # (8, 3) body frame
    rot = rotations(states[:, 6:10])                          # (T, 3, 3)
    world = np.einsum('tij,kj->tki', rot, corners)             # (T, 8, 3) about the centre
    return states[:, 0:3] @ axis + (world @ axis).max(axis=1)


def spin_deg_s(target: TargetModel, state: np.ndarray) -> float:
    rot = rotations(state[None, 6:10])[0]
    inertia = np.array([target.params[T_IX], target.params[T_IY], target.params[T_IZ]])
    omega = rot @ ((rot.T @ state[10:13]) / inertia)
    return math.degrees(float(np.linalg.norm(omega)))


def capture_outcome(cfg: Config, model: NetModel, target: TargetModel, time_s: np.ndarray,
                    positions: np.ndarray, states: np.ndarray, events: np.ndarray) -> dict:
    """The outcome dict; `events` (T, N_EVENTS) is the kernel's event record at each frame."""
    axis = model.launch_axis
    far = body_far_face(target, states, axis)
    behind = (positions[:, model.block_nodes] @ axis > far[:, None]).sum(axis=1)
    in_contact = (events[:, E_LAST_BODY] >= 0) & (time_s - events[:, E_LAST_BODY] <= STREAK_GAP_S)
    streak = np.where(in_contact, time_s - events[:, E_STREAK_START], 0.0)
    wrapped_frames = np.nonzero((behind >= cfg.capture.wrap_blocks)
                                & (streak >= cfg.capture.wrap_contact_s))[0]
    last = events[-1]
    first_contact = float(last[E_FIRST_CONTACT]) if last[E_FIRST_CONTACT] >= 0 else None
    wing = last[E_FIRST_WING] >= 0
    missed = bool(last[E_LAST_BODY] < 0)
    wrapped = wrapped_frames.size > 0
    return {
        'first_contact_s': first_contact,
        'wrapped': bool(wrapped),
        'wrap_time_s': float(time_s[wrapped_frames[0]]) if wrapped else None,
        'wing_strike': bool(wing),
        'wing_strike_time_s': float(last[E_FIRST_WING]) if wing else None,
        'wing_strike_point_m': [float(last[k]) for k in (E_WING_X, E_WING_Y, E_WING_Z)]
        if wing else None,
        'missed': missed,
        'captured': bool(wrapped and not wing),
        'result': ('wing strike' if wing else 'captured' if wrapped else 'missed' if missed
                   else 'contact without wrap'),
        'blocks_behind_max': int(behind.max()),
        'blocks_behind_at_end': int(behind[-1]),
        'longest_body_contact_s': float(last[E_LONGEST_STREAK]),
        'spin_before_deg_s': spin_deg_s(target, states[0]),
        'spin_after_deg_s': spin_deg_s(target, states[-1]),
        'peak_contact_force_n': float(last[E_PEAK_FORCE]),
        'target_speed_after_mps': float(np.linalg.norm(states[-1, 3:6])),
    }


def live_state(cfg: Config, model: NetModel, target: TargetModel, x: np.ndarray,
               tstate: np.ndarray, events: np.ndarray, time_s: float) -> str:
    """The capture state at this instant: 'deploying', 'contact', 'captured' or
    'wing strike' (the same criteria as `capture_outcome`)."""
    if events[E_FIRST_WING] >= 0:
        return 'wing strike'
    if events[E_FIRST_CONTACT] < 0:
        return 'deploying'
    far = body_far_face(target, tstate[None], model.launch_axis)[0]
    behind = int(np.sum(x[model.block_nodes] @ model.launch_axis > far))
    touching = events[E_LAST_BODY] >= 0 and time_s - events[E_LAST_BODY] <= STREAK_GAP_S
    streak = time_s - events[E_STREAK_START] if touching else 0.0
    if behind >= cfg.capture.wrap_blocks and streak >= cfg.capture.wrap_contact_s:
        return 'captured'
    return 'contact'
