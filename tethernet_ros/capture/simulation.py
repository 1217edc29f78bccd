"""One deployment run, recorded every record interval, and the seeds of ensembles.

A run's record instants go by one at a time (`Frame`): the summary (deployment indices,
tensions) is accumulated from every one of them, in blocks of BLOCK_FRAMES (the geometry
vectorised over a block), and the run keeps only the frames its caller asks for (`keep`):
every one, or a bounded number for the figures, so a long run's memory stays flat. Callers
that need every instant (the bag, the CSV) take them as they come (`on_frame`, `on_block`).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tethernet_ros.capture.metrics import (
    DeploymentIndices,
    TensionPeaks,
    geometry_series,
)
from tethernet_ros.capture.run import DIVERGED, CaptureRun
from tethernet_ros.config import Config
from tethernet_ros.physics.model import NetModel
from tethernet_ros.physics.rigging import Rigging, tether_ends

Progress = Callable[[float], None]  # called with simulated seconds advanced
BLOCK_FRAMES = 128  # frames summarised together (about 2 MB of copies at subdivisions 1)


@dataclass
class Frame:
    """One record instant, copied out of the run (what `record` recorded there; a frame
    not whole has k, time_s, x, v and tension, the rest None)."""

    k: int                     # its index, 0 at launch
    time_s: float              # k record intervals
    x: np.ndarray              # (n, 3) m
    v: np.ndarray              # (n, 3) m/s
    tension: np.ndarray        # (e,) N
    momentum: np.ndarray | None  # (3,) kg m/s
    energy: dict[str, float] | None
    tstate: np.ndarray | None  # (13,), target on
    events: np.ndarray | None  # (N_EVENTS,), target on
    rig: dict | None           # closing line and tether metrics, when present
    chaser: np.ndarray | None  # (13,), tether on
    control: dict | None       # CaptureRun.control_state(), tether on


@dataclass
class Block:
    """Consecutive frames and their geometry series (geometry_series' keys, (B,) each)."""

    frames: list[Frame]
    series: dict[str, np.ndarray]


@dataclass
class RunResult:
    """One run: its indices and summary from every record instant, and the frames it kept
    (every one unless `simulate(keep=...)` bounded them; K of the run's frames)."""

    config: Config
    seed: int
    model: NetModel
    dt_s: float
    stable_dt_s: float
    element_wave_dt_s: float
    frame_index: np.ndarray   # (K,) the kept frames' record instants (0 at launch)
    time_s: np.ndarray        # (K,)
    positions: np.ndarray     # (K, n, 3) m
    velocities: np.ndarray    # (K, n, 3) m/s
    tension: np.ndarray       # (K, e) N, element tensions at each frame
    energy: dict[str, np.ndarray]
    momentum: np.ndarray      # (K, 3) kg m/s
    series: dict[str, np.ndarray]
    indices: dict
    peak_tension_n: dict[str, float]
    peak_tension_time_s: dict[str, float]
    fig9_tension_n: dict[str, float]
    fig9_tension_time_s: dict[str, float]
    block_speed_at_max_area_mps: list[float]
    wall_s: float
    contact: dict | None = None          # broad/narrow phase statistics (self-contact on)
    target_states: np.ndarray | None = None  # (K, 13), target on
    target_boxes: np.ndarray | None = None   # (nb, 7) body-frame boxes, target on
    events_history: np.ndarray | None = None  # (K, N_EVENTS) contact events, target on
    outcome: dict | None = None          # capture outcome, target on
    rig_history: list[dict] | None = None  # closing line and tether metrics, when present
    #                                        (the line's rest length, CaptureRun.out_of_reach
    #                                        and sleep_metrics)
    chaser_states: np.ndarray | None = None  # (K, 13), tether on
    control_history: list[dict] | None = None  # CaptureRun.control_state(), tether on

    @cached_property
    def _rig_parts(self) -> Rigging:
        return Rigging(self.config, self.model)  # the run's line path, bridle and spool point

    def rig_geometry(self, k: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Kept frame k's closing line path (m, 3) and main tether (2, 3: spool, bridle);
        None for a part the run does not have."""
        if self.rig_history is None:
            return None, None
        chaser = None if self.chaser_states is None else self.chaser_states[k]
        return rig_geometry(self._rig_parts, self.positions[k], chaser)

    def summary(self) -> dict:
        """The JSON object `tethernet simulate --json` prints for one run."""
        return {**self.indices, 'peak_tension_n': self.peak_tension_n,
                'peak_tension_time_s': self.peak_tension_time_s,
                'fig9_tension_n': self.fig9_tension_n,
                'fig9_tension_time_s': self.fig9_tension_time_s,
                'block_speed_at_max_area_mps': self.block_speed_at_max_area_mps,
                'stable_dt_s': self.stable_dt_s, 'element_wave_dt_s': self.element_wave_dt_s,
                'dt_s': self.dt_s, 'elements': self.model.n_elements,
                'nodes': self.model.n_nodes, 'seed': self.seed, 'wall_s': self.wall_s,
                **({'contact': self.contact} if self.contact else {}),
                **({'outcome': self.outcome} if self.outcome else {})}


def rig_geometry(parts: Rigging, x: np.ndarray, chaser: np.ndarray | None
                 ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The closing line path (m, 3; None without a line) and the main tether (2, 3: spool,
    bridle; None without one) of the net at x and the chaser state `chaser`."""
    tether = None if chaser is None else tether_ends(x, chaser, parts.attach_body, parts.bridle)
    return parts.line_points(x), tether


def simulate(cfg: Config, *, seed: int | None = None, progress: Progress | None = None,
             block_mass_kg=None, block_speed_mps=None, keep: int | None = None) -> RunResult:
    """Run one deployment from the stowed state for solver.duration_s (optionally with
    per-block masses and muzzle speeds), recording a frame every record interval (`keep`:
    see `simulate_run`); raises DivergenceError if the run diverges."""
    return simulate_run(CaptureRun(cfg, seed=seed, block_mass_kg=block_mass_kg,
                                   block_speed_mps=block_speed_mps),
                        progress=progress, keep=keep)


def simulate_run(run: CaptureRun, *, progress: Progress | None = None, keep: int | None = None,
                 on_frame: Sequence[Callable[[Frame], None]] = (),
                 on_block: Sequence[Callable[[Block], None]] = ()) -> RunResult:
    """Launch `run` and record it to its end: each frame goes to every `on_frame` at its
    instant, each block of frames with its geometry to every `on_block`. The result keeps
    every frame (keep None) or at most keep + 1: the first keep // 2, then every 2^j-th
    frame after them, j the smallest keeping at most keep - keep // 2 of those, and the last.
    wall_s: the stepping and recording, without the callbacks. Raises DivergenceError if
    the run diverges (the frames until then have gone to the callbacks)."""
    recording = _Recording(run, keep, on_block)
    sunk = bool(on_frame or on_block)  # every frame whole, else only those kept and the last
    last = run.n_frames - 1
    outside = 0.0
    start = time.perf_counter()
    for k in frames(run):
        frame = record(run, k, whole=sunk or k == last or recording.keeps(k))
        recording.add(frame)
        if on_frame:
            t0 = time.perf_counter()
            for sink in on_frame:
                sink(frame)
            outside += time.perf_counter() - t0
        if k and progress is not None:
            progress(run.stride * run.solver.dt_s)
    outside += recording.flush()
    return recording.result(time.perf_counter() - start - outside)


def record(run: CaptureRun, k: int, *, whole: bool = True) -> Frame:
    """Frame k of `run`, at its record instant; with `whole` False only what a run's
    summary reads of a frame it does not keep (k, time, positions, velocities, tensions),
    its other fields None (the energies, metrics and control are the costly part)."""
    s = run.solver
    if not whole:
        return Frame(k=k, time_s=float(k * run.stride) * s.dt_s, x=s.x.copy(), v=s.v.copy(),
                     tension=s.tension.copy(), momentum=None, energy=None, tstate=None,
                     events=None, rig=None, chaser=None, control=None)
    targeted = s.target is not None
    rig = None
    if s.rig.present:
        rig = s.rig.metrics(s.x, s.tstate if targeted else None, closed=run.closed_s is not None)
        if s.rig.line is not None:  # for the closing line's state topic
            rig['closing_rest_length_m'] = s.rig.line_rest_m
        rig.update(run.out_of_reach())  # for ~/metrics (from the line's closing)
        rig.update(run.sleep_metrics())  # and the net asleep (towing.net_model rigid)
    tethered = s.rig.tether is not None
    at, now = s.last_energy  # computed by the advance that ended here, if one did
    return Frame(k=k, time_s=float(k * run.stride) * s.dt_s, x=s.x.copy(), v=s.v.copy(),
                 tension=s.tension.copy(), momentum=s.momentum(),
                 energy=dict(now if at == s.steps else s.energy()),
                 tstate=s.tstate.copy() if targeted else None,
                 events=s.events.copy() if targeted else None, rig=rig,
                 chaser=s.rig.chaser.copy() if tethered else None,
                 control=run.control_state() if tethered else None)


class _Recording:
    """The summary of every frame, and the frames kept (`simulate_run`'s keep)."""

    def __init__(self, run: CaptureRun, keep: int | None, on_block):
        self.run, self.model = run, run.model
        self._on_block = on_block
        self._block: list[Frame] = []
        self._first: np.ndarray | None = None  # frame 0's positions: the launch distance's 0
        self._indices = DeploymentIndices(run.cfg.net.length_m * run.cfg.net.width_m)
        self._tension = TensionPeaks(run.model)
        self._speeds: list[float] = []
        self._kept = _Kept(run, keep)

    def keeps(self, k: int) -> bool:
        """Whether frame k will be kept (`simulate_run`'s keep)."""
        return self._kept.keeps(k)

    def add(self, frame: Frame) -> None:
        self._block.append(frame)
        if len(self._block) == BLOCK_FRAMES:
            self.flush()

    def flush(self) -> float:
        """Summarise the frames added since the last flush; returns the on_block wall time."""
        frames, self._block = self._block, []
        if not frames:
            return 0.0
        x = np.stack([f.x for f in frames])
        if self._first is None:
            self._first = x[:1].copy()
        # frame 0 ahead of every block: the launch distance from it, the same numbers as the
        # whole run's series
        series = {k: v[1:] for k, v in geometry_series(
            self.model, np.concatenate([self._first, x])).items()}
        rows = [{k: v[i] for k, v in series.items()} for i in range(len(frames))]
        for f, row in zip(frames, rows):
            if self._indices.add(f.time_s, row):
                self._speeds = np.linalg.norm(f.v[self.model.block_nodes], axis=1).tolist()
            self._kept.add(f, row)
        self._tension.add(np.array([f.time_s for f in frames]),
                          np.stack([f.tension for f in frames]))
        t0 = time.perf_counter()
        for sink in self._on_block:
            sink(Block(frames, series))
        return time.perf_counter() - t0

    def result(self, wall_s: float) -> RunResult:
        run, s = self.run, self.run.solver
        peak, peak_time, fig9, fig9_time = self._tension.peaks()
        kept = self._kept.arrays()
        return RunResult(
            config=run.cfg, seed=run.seed, model=run.model, dt_s=s.dt_s,
            stable_dt_s=s.stable.dt_s, element_wave_dt_s=s.stable.element_wave_dt_s,
            **kept, indices=self._indices.indices(), peak_tension_n=peak,
            peak_tension_time_s=peak_time, fig9_tension_n=fig9, fig9_tension_time_s=fig9_time,
            block_speed_at_max_area_mps=[round(v, 3) for v in self._speeds], wall_s=wall_s,
            contact=s.contact_summary(), target_boxes=s.boxes if s.target is not None else None,
            outcome=run.outcome())


class _Kept:
    """The kept frames, in arrays of fixed capacity (`simulate_run`'s keep); the newest
    frame, kept or not, in the slot after them, so the last one is there at the end."""

    def __init__(self, run: CaptureRun, keep: int | None):
        n = run.n_frames
        self.head = n if keep is None else keep // 2
        self.tail = 0 if keep is None else keep - keep // 2
        self.step = 1  # of the tail frames kept
        cap = min(n, self.head + self.tail + 1)
        s, m = run.solver, run.model
        self.k = np.empty(cap, np.int64)
        self.t = np.empty(cap)
        self.x = np.empty((cap, m.n_nodes, 3))
        self.v = np.empty_like(self.x)
        self.tension = np.empty((cap, m.n_elements))
        self.momentum = np.empty((cap, 3))
        self.energy: dict[str, np.ndarray] = {}
        self.series: dict[str, np.ndarray] = {}
        self.tstate = np.empty((cap, 13)) if s.target is not None else None
        self.events = np.empty((cap, s.events.size)) if s.target is not None else None
        self.chaser = np.empty((cap, 13)) if s.rig.tether is not None else None
        self.rig = [None] * cap if s.rig.present else None
        self.control = [None] * cap if s.rig.tether is not None else None
        self.count = 0     # frames kept, in slots 0 .. count - 1
        self.newest = False  # slot `count` holds the newest frame (not kept)

    def keeps(self, k: int) -> bool:
        """Whether frame k, added next, will be kept."""
        return k < self.head or self.tail > 0 and (k - self.head) % self.step == 0

    def add(self, f: Frame, series: dict[str, float]) -> None:
        if f.energy is None:  # not whole (`record`): neither kept nor the last
            self.newest = False
            return
        i = self.count
        self.k[i], self.t[i], self.x[i], self.v[i] = f.k, f.time_s, f.x, f.v
        self.tension[i], self.momentum[i] = f.tension, f.momentum
        for name, values in ((self.energy, f.energy), (self.series, series)):
            for key, value in values.items():
                if key not in name:
                    name[key] = np.empty(len(self.k))
                name[key][i] = value
        for array, value in ((self.tstate, f.tstate), (self.events, f.events),
                             (self.chaser, f.chaser)):
            if array is not None:
                array[i] = value
        for history, value in ((self.rig, f.rig), (self.control, f.control)):
            if history is not None:
                history[i] = value
        kept = self.keeps(f.k)
        self.newest = not kept
        if kept:
            self.count += 1
            if self.count - self.head > self.tail:
                self._thin()

    def _thin(self) -> None:
        """Every other tail frame dropped: the tail's step doubled."""
        self.step *= 2
        slots = np.flatnonzero((self.k[:self.count] < self.head)
                               | ((self.k[:self.count] - self.head) % self.step == 0))
        for array in (self.k, self.t, self.x, self.v, self.tension, self.momentum,
                      *self.energy.values(), *self.series.values(), self.tstate, self.events,
                      self.chaser):
            if array is not None:
                array[:slots.size] = array[slots]
        for history in (self.rig, self.control):
            if history is not None:
                history[:slots.size] = [history[i] for i in slots]
        self.count = slots.size

    def arrays(self) -> dict:
        """The RunResult fields of the kept frames (and the newest, the run's last)."""
        n = self.count + self.newest
        cut = lambda a: None if a is None else a[:n]  # noqa: E731
        return {'frame_index': self.k[:n], 'time_s': self.t[:n], 'positions': self.x[:n],
                'velocities': self.v[:n], 'tension': self.tension[:n],
                'energy': {k: v[:n] for k, v in self.energy.items()},
                'momentum': self.momentum[:n],
                'series': {k: v[:n] for k, v in self.series.items()},
                'target_states': cut(self.tstate), 'events_history': cut(self.events),
                'rig_history': cut(self.rig), 'chaser_states': cut(self.chaser),
                'control_history': cut(self.control)}


def campaign_run(cfg: Config, *, seed: int | None = None, block_mass_kg=None,
                 block_speed_mps=None) -> tuple[dict, dict | None]:
    """What a campaign keeps of `simulate`: the run's deployment indices and its outcome, the
    same bit for bit, from the positions alone (nothing kept per frame); raises
    DivergenceError likewise."""
    run = CaptureRun(cfg, seed=seed, block_mass_kg=block_mass_kg,
                     block_speed_mps=block_speed_mps)
    indices = DeploymentIndices(cfg.net.length_m * cfg.net.width_m)
    first, block, times = None, [], []

    def summarise() -> None:
        series = geometry_series(run.model, np.concatenate([first, np.stack(block)]))
        for i, t in enumerate(times):
            indices.add(t, {key: v[i + 1] for key, v in series.items()})
        block.clear()
        times.clear()
    for k in frames(run):
        if first is None:
            first = run.solver.x[None].copy()
        block.append(run.solver.x.copy())
        times.append(float(k * run.stride) * run.solver.dt_s)
        if len(block) == BLOCK_FRAMES:
            summarise()
    if block:
        summarise()
    return indices.indices(), run.outcome()


def frames(run: CaptureRun) -> Iterator[int]:
    """Launch `run` and step it from record instant to record instant, yielding each frame's
    index (0 at launch) there; raises DivergenceError if the run diverges."""
    run.launch()
    yield 0
    for k in range(1, run.n_frames):
        run.advance(run.stride)
        if run.state == DIVERGED:
            raise run.divergence
        yield k


def ensemble_seeds(seed: int, n: int) -> list[int]:
    """Member seeds, derived deterministically from the run seed."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]
