"""One deployment run, recorded every record interval, and the seeds of ensembles."""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tethernet_ros.capture.metrics import (
    block_speeds,
    deployment_indices,
    fig9_tensions,
    geometry_series,
    peak_tensions,
)
from tethernet_ros.capture.run import DIVERGED, CaptureRun
from tethernet_ros.config import Config
from tethernet_ros.physics.model import NetModel
from tethernet_ros.physics.rigging import Rigging, tether_ends

Progress = Callable[[float], None]  # called with simulated seconds advanced


@dataclass
class RunResult:
    """Everything one run recorded, sampled every `record interval` (T frames)."""

    config: Config
    seed: int
    model: NetModel
    dt_s: float
    stable_dt_s: float
    element_wave_dt_s: float
    time_s: np.ndarray        # (T,)
    positions: np.ndarray     # (T, n, 3) m
    velocities: np.ndarray    # (T, n, 3) m/s
    tension: np.ndarray       # (T, e) N, element tensions at each frame
    energy: dict[str, np.ndarray]
    momentum: np.ndarray      # (T, 3) kg m/s
    series: dict[str, np.ndarray]
    indices: dict
    peak_tension_n: dict[str, float]
    peak_tension_time_s: dict[str, float]
    fig9_tension_n: dict[str, float]
    fig9_tension_time_s: dict[str, float]
    wall_s: float
    contact: dict | None = None          # broad/narrow phase statistics (self-contact on)
    target_states: np.ndarray | None = None  # (T, 13), target on
    target_boxes: np.ndarray | None = None   # (nb, 7) body-frame boxes, target on
    events_history: np.ndarray | None = None  # (T, N_EVENTS) contact events, target on
    outcome: dict | None = None          # capture outcome, target on
    rig_history: list[dict] | None = None  # closing line and tether metrics, when present
    #                                        (the line's rest length, CaptureRun.out_of_reach
    #                                        and sleep_metrics)
    chaser_states: np.ndarray | None = None  # (T, 13), tether on
    control_history: list[dict] | None = None  # CaptureRun.control_state(), tether on

    @cached_property
    def _rig_parts(self) -> Rigging:
        return Rigging(self.config, self.model)  # the run's line path, bridle and spool point

    def rig_geometry(self, k: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Recorded frame k's closing line path (m, 3) and main tether (2, 3: spool, bridle);
        None for a part the run does not have."""
        if self.rig_history is None:
            return None, None
        parts, x = self._rig_parts, self.positions[k]
        tether = None if self.chaser_states is None else tether_ends(
            x, self.chaser_states[k], parts.attach_body, parts.bridle)
        return parts.line_points(x), tether

    def summary(self) -> dict:
        """The JSON object `tethernet simulate --json` prints for one run."""
        speeds = block_speeds(self.model, self.velocities)
        k = int(np.argmax(self.series['area_m2']))
        return {**self.indices, 'peak_tension_n': self.peak_tension_n,
                'peak_tension_time_s': self.peak_tension_time_s,
                'fig9_tension_n': self.fig9_tension_n,
                'fig9_tension_time_s': self.fig9_tension_time_s,
                'block_speed_at_max_area_mps': [round(float(s), 3) for s in speeds[k]],
                'stable_dt_s': self.stable_dt_s, 'element_wave_dt_s': self.element_wave_dt_s,
                'dt_s': self.dt_s, 'elements': self.model.n_elements,
                'nodes': self.model.n_nodes, 'seed': self.seed, 'wall_s': self.wall_s,
                **({'contact': self.contact} if self.contact else {}),
                **({'outcome': self.outcome} if self.outcome else {})}


def simulate(cfg: Config, *, seed: int | None = None, progress: Progress | None = None,
             block_mass_kg=None, block_speed_mps=None) -> RunResult:
    """Run one deployment from the stowed state for solver.duration_s (optionally with
    per-block masses and muzzle speeds), recording a frame every record interval; raises
    DivergenceError if the run diverges."""
    run = CaptureRun(cfg, seed=seed, block_mass_kg=block_mass_kg,
                     block_speed_mps=block_speed_mps)
    solver, model, n_frames = run.solver, run.model, run.n_frames
    pos = np.empty((n_frames, model.n_nodes, 3))
    vel = np.empty_like(pos)
    tension = np.empty((n_frames, model.n_elements))
    momentum = np.empty((n_frames, 3))
    energy = {k: np.empty(n_frames) for k in solver.energy()}

    targeted = solver.target is not None
    states = np.empty((n_frames, 13)) if targeted else None
    events = np.empty((n_frames, solver.events.size)) if targeted else None

    rigged = solver.rig.present
    rig = [] if rigged else None
    chaser = np.empty((n_frames, 13)) if solver.rig.tether is not None else None
    control = [] if chaser is not None else None

    def record(k: int) -> None:
        pos[k], vel[k], tension[k] = solver.x, solver.v, solver.tension
        if rigged:
            rig.append(solver.rig.metrics(solver.x, solver.tstate if targeted else None,
                                          closed=run.closed_s is not None))
            if solver.rig.line is not None:  # for the closing line's state topic
                rig[-1]['closing_rest_length_m'] = solver.rig.line_rest_m
            rig[-1].update(run.out_of_reach())  # for ~/metrics (from the line's closing)
            rig[-1].update(run.sleep_metrics())  # and the net asleep (towing.net_model rigid)
        if chaser is not None:
            chaser[k] = solver.rig.chaser
            control.append(run.control_state())
        momentum[k] = solver.momentum()
        if targeted:
            states[k], events[k] = solver.tstate, solver.events
        at, now = solver.last_energy  # computed by the advance that ended here, if one did
        for key, value in (now if at == solver.steps else solver.energy()).items():
            energy[key][k] = value

    start = time.perf_counter()
    for k in frames(run):
        record(k)
        if k and progress is not None:
            progress(run.stride * solver.dt_s)
    wall = time.perf_counter() - start
    t, series, indices = _deployment(run, pos)
    peak, peak_time = peak_tensions(model, t, tension)
    fig9, fig9_time = fig9_tensions(model, t, tension)
    return RunResult(
        config=cfg, seed=run.seed, model=model, dt_s=solver.dt_s,
        stable_dt_s=solver.stable.dt_s, element_wave_dt_s=solver.stable.element_wave_dt_s,
        time_s=t, positions=pos, velocities=vel, tension=tension, energy=energy,
        momentum=momentum, series=series, indices=indices,
        peak_tension_n=peak, peak_tension_time_s=peak_time, fig9_tension_n=fig9,
        fig9_tension_time_s=fig9_time, wall_s=wall,
        contact=solver.contact_summary(), target_states=states,
        target_boxes=solver.boxes if targeted else None, events_history=events,
        outcome=run.outcome(), rig_history=rig, chaser_states=chaser,
        control_history=control)


def campaign_run(cfg: Config, *, seed: int | None = None, block_mass_kg=None,
                 block_speed_mps=None) -> tuple[dict, dict | None]:
    """What a campaign keeps of `simulate`: the run's deployment indices and its outcome, the
    same bit for bit, with only the positions recorded; raises DivergenceError likewise."""
    run = CaptureRun(cfg, seed=seed, block_mass_kg=block_mass_kg,
                     block_speed_mps=block_speed_mps)
    pos = np.empty((run.n_frames, run.model.n_nodes, 3))
    for k in frames(run):
        pos[k] = run.solver.x
    return _deployment(run, pos)[2], run.outcome()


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


def _deployment(run: CaptureRun, positions: np.ndarray) -> tuple[np.ndarray, dict, dict]:
    """The frame times, geometry series and deployment indices of recorded positions."""
    t = np.arange(run.n_frames) * run.stride * run.solver.dt_s
    series = geometry_series(run.model, positions)
    nominal = run.cfg.net.length_m * run.cfg.net.width_m
    return t, series, deployment_indices(t, series, nominal)


def ensemble_seeds(seed: int, n: int) -> list[int]:
    """Member seeds, derived deterministically from the run seed."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]
