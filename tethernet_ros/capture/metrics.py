"""Deployment indices (docs/model.md section 6) from recorded positions, from whole series or
fed frame by frame as a run goes. Numpy (and one numba pass for a single frame)."""
from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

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
    e1, e2 = _plane_basis(tuple(axis))
    py, pz = ring_p @ e1, ring_p @ e2
    shoelace = 0.5 * np.abs(np.sum(py * np.roll(pz, -1, axis=1) - np.roll(py, -1, axis=1) * pz,
                                   axis=1))
    return {'launch_distance_m': centre - centre[0],
            'long_side_m': np.linalg.norm(ab, axis=1),
            'short_side_m': np.linalg.norm(cd, axis=1),
            'area_m2': area,
            'perimeter_area_m2': shoelace}


def frame_geometry(model: NetModel, x: np.ndarray) -> dict[str, float]:
    """`geometry_series` of one frame x (n, 3) m, but the launch distance: the same formulas
    in one compiled pass (the metrics of every record instant; numpy's calls on a single frame
    cost some 20 times more). Equal to the series' values to round-off."""
    idx = model.index_nodes
    e1, e2 = _plane_basis(tuple(model.launch_axis))
    long_m, short_m, area, ring_area = _frame_geometry(
        x, idx['A'], idx['B'], idx['C'], idx['D'], model.perimeter_nodes, model.launch_axis,
        e1, e2)
    return {'long_side_m': long_m, 'short_side_m': short_m, 'area_m2': area,
            'perimeter_area_m2': ring_area}


@njit(cache=True)
def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True)
def _frame_geometry(x, a, b, c, d, ring, axis, e1, e2):
    ab = x[b] - x[a]
    cd = x[d] - x[c]
    cross = np.array([ab[1] * cd[2] - ab[2] * cd[1], ab[2] * cd[0] - ab[0] * cd[2],
                      ab[0] * cd[1] - ab[1] * cd[0]])
    twice = 0.0
    m = len(ring)
    for i in range(m):
        p, q = x[ring[i]], x[ring[(i + 1) % m]]
        p = p - _dot(p, axis) * axis  # projected on the net plane
        q = q - _dot(q, axis) * axis
        twice += _dot(p, e1) * _dot(q, e2) - _dot(q, e1) * _dot(p, e2)
    return (math.sqrt(_dot(ab, ab)), math.sqrt(_dot(cd, cd)), abs(_dot(cross, axis)),
            0.5 * abs(twice))


@functools.lru_cache(maxsize=8)
def _plane_basis(axis_xyz: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to the launch axis (computed once per
    axis: the metrics of every record instant use it)."""
    axis = np.array(axis_xyz)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    e1.flags.writeable = e2.flags.writeable = False  # shared by every call
    return e1, e2


def _crossing(x0: float, y0: float, x1: float, y1: float, level: float) -> float:
    """X where y crosses `level` between samples (x0, y0) and (x1, y1) (linear interpolation)."""
    if y1 == y0:
        return float(x1)
    return float(x0 + (level - y0) / (y1 - y0) * (x1 - x0))


class DeploymentIndices:
    """The paper's indices from the geometry series, fed frame by frame (`add`), read at any
    time (`indices`); keeps a few numbers, nothing per frame. `deployment_indices` on whole
    series is this fed every frame: the same numbers."""

    def __init__(self, nominal_area_m2: float):
        self.nominal_area_m2 = nominal_area_m2
        self._level = AREA_LIMIT_M2_FRACTION * nominal_area_m2
        self._prev: tuple[float, float] | None = None  # the last frame's (distance, area)
        self._last_distance = 0.0
        self._run_start: float | None = None  # the above-level run in progress: its start
        self._max: dict[str, tuple[float, float]] = {}  # series -> (max, distance there)
        self._peak: tuple[float, float, float] = (-math.inf, 0.0, 0.0)  # area, distance, t
        self._shape_start: float | None = None  # the peak's above-level run: start, end
        self._shape_end: float | None = None
        self._min_after = math.inf
        self._rebound_s: float | None = None

    def add(self, time_s: float, values: dict[str, float]) -> bool:
        """One frame's geometry (geometry_series' keys); True if its area is the largest so
        far (the first frame of a tie stays the peak)."""
        area, dist = float(values['area_m2']), float(values['launch_distance_m'])
        above = area > self._level
        if above and (self._prev is None or not self._prev[1] > self._level):
            self._run_start = dist if self._prev is None else _crossing(
                *self._prev, dist, area, self._level)
        for key in ('long_side_m', 'short_side_m', 'perimeter_area_m2'):
            v = float(values[key])
            if key not in self._max or v > self._max[key][0]:
                self._max[key] = (v, dist)
        peak = area > self._peak[0]
        if peak:
            self._peak = (area, dist, float(time_s))
            self._shape_start = self._run_start if above else None
            self._shape_end, self._min_after, self._rebound_s = None, area, None
        elif (not above and self._shape_start is not None and self._shape_end is None):
            self._shape_end = _crossing(*self._prev, dist, area, self._level)
        self._min_after = min(self._min_after, area)
        if self._rebound_s is None and area < 0.25 * self._peak[0]:
            self._rebound_s = float(time_s)
        self._prev, self._last_distance = (dist, area), dist
        return peak

    def indices(self) -> dict:
        """The indices of the frames so far (floats, or None where undefined)."""
        area, dist, time_s = self._peak
        shape = None
        if self._shape_start is not None:
            shape = [self._shape_start,
                     self._last_distance if self._shape_end is None else self._shape_end]
        return {
            'max_long_side_m': self._max['long_side_m'][0],
            'distance_at_max_long_side_m': self._max['long_side_m'][1],
            'max_short_side_m': self._max['short_side_m'][0],
            'distance_at_max_short_side_m': self._max['short_side_m'][1],
            'max_area_m2': area,
            'max_area_fraction': area / self.nominal_area_m2,
            'max_perimeter_area_m2': self._max['perimeter_area_m2'][0],
            'time_of_max_area_s': time_s,
            'deployment_distance_m': dist,
            'shape_preserving_m': shape,
            'min_area_after_max_m2': self._min_after,
            'rebound_time_s': self._rebound_s,
        }


def deployment_indices(time_s: np.ndarray, series: dict[str, np.ndarray],
                       nominal_area_m2: float) -> dict:
    """The paper's indices from the geometry series (floats, or None where undefined): the
    largest sides, areas and their distances; the interval of launch distance around the
    largest area where the area stays above AREA_LIMIT_M2_FRACTION of nominal (its ends
    interpolated); the smallest area after the largest, and when it first drops below a
    quarter of it."""
    acc = DeploymentIndices(nominal_area_m2)
    keys = ('area_m2', 'launch_distance_m', 'long_side_m', 'short_side_m', 'perimeter_area_m2')
    for k, t in enumerate(time_s):
        acc.add(t, {key: series[key][k] for key in keys})
    return acc.indices()


class TensionPeaks:
    """Per tether kind, the largest element tension sampled and the Fig. 9 peak (the most
    loaded element's frames averaged over a centred TENSION_WINDOW_S window), each with its
    time, fed block by block of frames (`add`); `peaks()` once every frame is in. Keeps the
    window's running sums, nothing per frame: the same numbers whatever the blocks."""

    def __init__(self, model: NetModel):
        self._kinds = [(name, model.elem_type == code) for code, name in enumerate(TETHER_TYPES)]
        self._sample = {name: (-math.inf, 0.0) for name, _ in self._kinds}  # value, time
        self._smooth = {name: (-math.inf, 0.0) for name, _ in self._kinds}
        self._frames = 0          # frames added
        self._width: int | None = None  # window frames, from the first two frames' spacing
        self._next = 0            # the next frame to average
        self._base = 0            # the cumulative sum's index of self._cum[0]
        self._cum: np.ndarray | None = None  # running sums from cumulative index _base on
        self._times = np.empty(0)  # times of the frames from _next on
        self._held: list[tuple[np.ndarray, np.ndarray]] = []  # blocks before the width

    def add(self, time_s: np.ndarray, tension: np.ndarray) -> None:
        """Frames (B,) s and their element tensions (B, e) N, in order."""
        time_s, tension = np.asarray(time_s, float), np.asarray(tension, float)
        for name, mask in self._kinds:
            per_frame = tension[:, mask].max(axis=1, initial=0.0)
            k = int(np.argmax(per_frame))
            if per_frame[k] > self._sample[name][0]:
                self._sample[name] = (float(per_frame[k]), float(time_s[k]))
        if self._width is None:
            self._held.append((time_s, tension))
            times = np.concatenate([t for t, _ in self._held])
            if times.size < 2:
                return
            self._width = _window_frames(times)
            held, self._held = self._held, []
            for t, x in held:
                self._accumulate(t, x)
            return
        self._accumulate(time_s, tension)

    def _accumulate(self, time_s: np.ndarray, tension: np.ndarray) -> None:
        if self._cum is None:
            self._cum = np.vstack([np.zeros((1, tension.shape[1])), np.cumsum(tension, axis=0)])
        else:  # continued from the last sum: the same additions, in the same order
            self._cum = np.vstack([self._cum, np.cumsum(np.vstack([self._cum[-1:], tension]),
                                                        axis=0)[1:]])
        self._times = np.concatenate([self._times, time_s])
        self._frames += time_s.size
        width = self._width
        self._average(self._frames - width + width // 2 + 1, self._frames)

    def _average(self, stop: int, frames: int) -> None:
        """Average frames _next .. stop - 1 (their windows' sums known, the run `frames`
        long so far) and drop the sums no later window needs."""
        width, half = self._width, self._width // 2
        if stop > self._next:
            k = np.arange(self._next, stop)
            lo = np.maximum(k - half, 0)
            hi = np.minimum(k - half + width, frames)
            smooth = (self._cum[hi - self._base] - self._cum[lo - self._base]) \
                / (hi - lo)[:, None]
            for name, mask in self._kinds:
                kind = smooth[:, mask]
                if kind.size == 0:
                    continue
                row, _ = np.unravel_index(int(np.argmax(kind)), kind.shape)
                if kind[row].max() > self._smooth[name][0]:
                    self._smooth[name] = (float(kind[row].max()), float(self._times[row]))
            self._times = self._times[stop - self._next:]
            self._next = stop
        keep = max(self._next - half, 0)
        self._cum = self._cum[keep - self._base:]
        self._base = keep

    def peaks(self) -> tuple[dict[str, float], dict[str, float], dict[str, float],
                             dict[str, float]]:
        """(largest sample, its time, Fig. 9 peak, its time), by kind: every frame in."""
        if self._width is None:  # a single frame: its own average
            self._width = 1
            held, self._held = self._held, []
            for t, x in held:
                self._accumulate(t, x)
        self._average(self._frames, self._frames)
        fig9 = {name: (0.0, 0.0) if not mask.any() else self._smooth[name]
                for name, mask in self._kinds}
        return ({n: v for n, (v, _) in self._sample.items()},
                {n: t for n, (_, t) in self._sample.items()},
                {n: v for n, (v, _) in fig9.items()}, {n: t for n, (_, t) in fig9.items()})


def _window_frames(time_s: np.ndarray) -> int:
    """Frames in TENSION_WINDOW_S at the spacing of the first two frames."""
    step = float(time_s[1] - time_s[0])
    return max(1, int(round(TENSION_WINDOW_S / step)))


def peak_tensions(model: NetModel, time_s: np.ndarray, tension: np.ndarray
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """Largest element tension of each tether type over the frames, and when it occurred.

    tension: (T, e) N, instantaneous element tensions sampled every record interval (no
    averaging; ringing between frames is not seen).
    """
    acc = TensionPeaks(model)
    acc.add(time_s, tension)
    return acc.peaks()[:2]


def fig9_tensions(model: NetModel, time_s: np.ndarray, tension: np.ndarray
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """The paper's Fig. 9 way: per tether kind, the tension history of its most loaded element,
    each element's frames averaged over a centred TENSION_WINDOW_S window; its peak and when.

    The window takes out the millisecond ringing of single lumped nodes (the sampled spikes
    `peak_tensions` reports) and keeps the loads of the deployment (0.1 s and longer).
    """
    acc = TensionPeaks(model)
    acc.add(time_s, tension)
    return acc.peaks()[2:]


def block_speeds(model: NetModel, velocities: np.ndarray) -> np.ndarray:
    """(T, 10) m/s speeds of blocks 1..10."""
    return np.linalg.norm(velocities[:, model.block_nodes], axis=2)
