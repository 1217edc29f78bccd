"""Deployment indices (docs/model.md section 6) from recorded positions. Pure numpy."""
from __future__ import annotations

import numpy as np

from tethernet_ros.physics.model import TETHER_TYPES, NetModel

AREA_LIMIT_M2_FRACTION = 0.8  # shape-preserving threshold: 80 % of the nominal area
TENSION_WINDOW_S = 0.1  # moving average of the Fig. 9 tensions: longer than a node's ringing


def geometry_series(model: NetModel, positions: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame long side |AB|, short side |CD|, area and launch distance.

    positions: (T, n, 3) m. Area is |AB x CD| projected on the plane normal to the launch
    axis (twice the area of quadrangle ACBD); `perimeter_area_m2` is the area enclosed by
    the projected net perimeter (shoelace).
    """
    idx = model.index_nodes
    axis = model.launch_axis
    ab = positions[:, idx['B']] - positions[:, idx['A']]
    cd = positions[:, idx['D']] - positions[:, idx['C']]
    area = np.abs(np.cross(ab, cd) @ axis)
    centre = positions[:, model.centre_node] @ axis
    ring = positions[:, model.perimeter_nodes]
    ring_p = ring - (ring @ axis)[..., None] * axis          # projection on the net plane
    e1, e2 = _plane_basis(axis)
    py, pz = ring_p @ e1, ring_p @ e2
    shoelace = 0.5 * np.abs(np.sum(py * np.roll(pz, -1, axis=1) - np.roll(py, -1, axis=1) * pz,
                                   axis=1))
    return {'launch_distance_m': centre - centre[0],
            'long_side_m': np.linalg.norm(ab, axis=1),
            'short_side_m': np.linalg.norm(cd, axis=1),
            'area_m2': area,
            'perimeter_area_m2': shoelace}


def _plane_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _crossing(x: np.ndarray, y: np.ndarray, k0: int, k1: int, level: float) -> float:
    """X where y crosses `level` between samples k0 and k1 (linear interpolation)."""
    y0, y1 = y[k0], y[k1]
    if y1 == y0:
        return float(x[k1])
    return float(x[k0] + (level - y0) / (y1 - y0) * (x[k1] - x[k0]))


def deployment_indices(time_s: np.ndarray, series: dict[str, np.ndarray],
                       nominal_area_m2: float) -> dict:
    """The paper's indices from the geometry series (floats, or None where undefined)."""
    area = series['area_m2']
    dist = series['launch_distance_m']
    k = int(np.argmax(area))
    level = AREA_LIMIT_M2_FRACTION * nominal_area_m2
    shape = None
    if area[k] > level:
        lo = k
        while lo > 0 and area[lo - 1] > level:
            lo -= 1
        hi = k
        while hi < len(area) - 1 and area[hi + 1] > level:
            hi += 1
        start = _crossing(dist, area, lo - 1, lo, level) if lo > 0 else float(dist[lo])
        end = _crossing(dist, area, hi, hi + 1, level) if hi < len(area) - 1 else float(dist[hi])
        shape = [start, end]
    after = area[k:]
    below = np.nonzero(after < 0.25 * area[k])[0]
    return {
        'max_long_side_m': float(series['long_side_m'].max()),
        'distance_at_max_long_side_m': float(dist[np.argmax(series['long_side_m'])]),
        'max_short_side_m': float(series['short_side_m'].max()),
        'distance_at_max_short_side_m': float(dist[np.argmax(series['short_side_m'])]),
        'max_area_m2': float(area[k]),
        'max_area_fraction': float(area[k] / nominal_area_m2),
        'max_perimeter_area_m2': float(series['perimeter_area_m2'].max()),
        'time_of_max_area_s': float(time_s[k]),
        'deployment_distance_m': float(dist[k]),
        'shape_preserving_m': shape,
        'min_area_after_max_m2': float(after.min()),
        'rebound_time_s': float(time_s[k + below[0]]) if below.size else None,
    }


def peak_tensions(model: NetModel, time_s: np.ndarray, tension: np.ndarray
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """Largest element tension of each tether type over the frames, and when it occurred.

    tension: (T, e) N, instantaneous element tensions sampled every record interval (no
    averaging; ringing between frames is not seen).
    """
    peak, when = {}, {}
    for code, name in enumerate(TETHER_TYPES):
        per_frame = tension[:, model.elem_type == code].max(axis=1, initial=0.0)
        k = int(np.argmax(per_frame))
        peak[name], when[name] = float(per_frame[k]), float(time_s[k])
    return peak, when


def fig9_tensions(model: NetModel, time_s: np.ndarray, tension: np.ndarray
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """The paper's Fig. 9 way: per tether kind, the tension history of its most loaded element,
    each element's frames averaged over a centred TENSION_WINDOW_S window; its peak and when.

    The window takes out the millisecond ringing of single lumped nodes (the sampled spikes
    `peak_tensions` reports) and keeps the loads of the deployment (0.1 s and longer).
    """
    step = float(time_s[1] - time_s[0]) if time_s.size > 1 else 1.0
    width = max(1, int(round(TENSION_WINDOW_S / step)))
    cumulative = np.vstack([np.zeros((1, tension.shape[1])), np.cumsum(tension, axis=0)])
    k = np.arange(tension.shape[0])
    lo, hi = np.maximum(k - width // 2, 0), np.minimum(k - width // 2 + width, tension.shape[0])
    smooth = (cumulative[hi] - cumulative[lo]) / (hi - lo)[:, None]
    peak, when = {}, {}
    for code, name in enumerate(TETHER_TYPES):
        kind = smooth[:, model.elem_type == code]
        if kind.size == 0:
            peak[name], when[name] = 0.0, 0.0
            continue
        frame, _ = np.unravel_index(int(np.argmax(kind)), kind.shape)
        peak[name], when[name] = float(kind.max()), float(time_s[frame])
    return peak, when


def block_speeds(model: NetModel, velocities: np.ndarray) -> np.ndarray:
    """(T, 10) m/s speeds of blocks 1..10."""
    return np.linalg.norm(velocities[:, model.block_nodes], axis=2)
