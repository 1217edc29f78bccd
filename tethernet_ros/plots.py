"""PNG figures of runs (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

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
