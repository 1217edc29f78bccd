"""PNG figures of runs (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import AREA_LIMIT_M2_FRACTION  # noqa: E402
from .reference import PAPER_BASELINE  # noqa: E402
from .simulation import RunResult  # noqa: E402


def deployment_panels(results: Sequence[RunResult], path: Path) -> Path:
    """Fig. 15-style panels: launch distance, long side, short side, area against time."""
    ref = PAPER_BASELINE
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    panels = [('launch_distance_m', 'launch distance (m)', None),
              ('long_side_m', 'long side A-B (m)', ref['max_long_side_m']),
              ('short_side_m', 'short side C-D (m)', ref['max_short_side_m']),
              ('area_m2', 'deployment area (m$^2$)', ref['max_area_m2'])]
    for ax, (key, label, ref_max) in zip(axes.flat, panels):
        for k, res in enumerate(results):
            ax.plot(res.time_s, res.series[key], lw=1.0, alpha=0.8,
                    label=f'seed {res.seed}' if k < 8 and key == 'launch_distance_m' else None)
        if ref_max is not None:
            ax.axhline(ref_max, color='k', ls='--', lw=0.8, label='paper maximum')
        ax.axvline(ref['time_of_max_area_s'], color='grey', ls=':', lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    nominal = results[0].config.net.length_m * results[0].config.net.width_m
    axes[1, 1].axhline(AREA_LIMIT_M2_FRACTION * nominal, color='r', ls=':', lw=0.8,
                       label='80 % of nominal')
    axes[0, 0].plot([ref['time_of_max_area_s']], [ref['deployment_distance_m']], 'k*', ms=9,
                    label='paper deployment point')
    for ax in axes[1]:
        ax.set_xlabel('time after launch (s)')
    axes[0, 0].legend(fontsize=7, loc='upper left')
    axes[1, 1].legend(fontsize=7, loc='upper right')
    cfg = results[0].config
    fig.suptitle(f'Deployment, {cfg.launch.block_mass_kg * 1e3:.0f} g blocks at '
                 f'{cfg.launch.speed_mps:g} m/s, {len(results)} seeded run(s)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _box_edges(result: RunResult, frame: int) -> list[np.ndarray]:
    """World-frame edges (2, 3) of every target box at a frame."""
    from .outcome import _rotations
    from .target import EDGES
    state = result.target_states[frame]
    rot = _rotations(state[None, 6:10])[0]
    edges = []
    for box in result.target_boxes:
        signs = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)]) * 2 - 1
        corners = state[0:3] + (box[:3] + signs * box[3:6]) @ rot.T
        edges += [corners[list(e)] for e in EDGES]
    return edges


def snapshot_times(result: RunResult) -> list[float]:
    """Four instants: before contact, first contact, wrap (or +0.5 s), end of run."""
    out = result.outcome or {}
    end = float(result.time_s[-1])
    first = out.get('first_contact_s') or float(result.time_s[np.argmax(result.series['area_m2'])])
    wrap = out.get('wrap_time_s') or min(first + 0.5, end)
    return [max(first - 0.4, 0.0), first, wrap, end]


def capture_snapshots(result: RunResult, path: Path) -> Path:
    """Fig. 14-style series: the net and target from the side (x-z) and from the launcher
    (y-z) at four instants."""
    from matplotlib.collections import LineCollection
    m = result.model
    times = snapshot_times(result)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5), sharex='row', sharey='row')
    for col, t in enumerate(times):
        k = int(np.argmin(np.abs(result.time_s - t)))
        x = result.positions[k]
        segs = np.stack([x[m.elem_i], x[m.elem_j]], axis=1)
        for row, (a, b, label) in enumerate(((0, 2, 'x (m), side view'), (1, 2, 'y (m), from the launcher'))):
            ax = axes[row, col]
            ax.add_collection(LineCollection(segs[:, :, [a, b]], colors='tab:blue', lw=0.6))
            ax.plot(x[m.block_nodes, a], x[m.block_nodes, b], 'o', color='tab:orange', ms=3)
            if result.target_states is not None:
                for edge in _box_edges(result, k):
                    ax.plot(edge[:, a], edge[:, b], color='k', lw=0.8)
            ax.set_aspect('equal', adjustable='box')
            ax.autoscale_view()
            ax.set_xlabel(label)
            ax.set_ylabel('z (m)')
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(f't = {result.time_s[k]:.2f} s')
    out = result.outcome
    if out:
        first = out['first_contact_s']
        title = (f"outcome: {out['result']}; first contact "
                 + (f'{first:.2f} s' if first is not None else 'none')
                 + f"; spin {out['spin_before_deg_s']:.1f} -> {out['spin_after_deg_s']:.1f} deg/s")
    else:
        title = 'no target'
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
