"""PNG figures of runs and of run logs (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from tethernet_ros.capture.metrics import AREA_LIMIT_M2_FRACTION  # noqa: E402
from tethernet_ros.capture.outcome import rotations  # noqa: E402
from tethernet_ros.capture.simulation import RunResult  # noqa: E402
from tethernet_ros.colours import CLOSING_RGBA, TETHER_RGBA  # noqa: E402
from tethernet_ros.config import Config  # noqa: E402
from tethernet_ros.physics.target import EDGES  # noqa: E402
from tethernet_ros.reference import PAPER_BASELINE  # noqa: E402


@dataclass
class Curve:
    """One line of a panel: its time series and label."""

    label: str
    time_s: np.ndarray
    series: dict[str, np.ndarray]


@dataclass
class Snapshot:
    """The net, blocks and target at one instant, for the snapshot figure."""

    time_s: float
    segments: np.ndarray         # (e, 2, 3)
    blocks: np.ndarray           # (10, 3)
    box_edges: list[np.ndarray]  # each (2, 3)
    line: np.ndarray | None = None    # (m, 3) the closing line's loop
    tether: np.ndarray | None = None  # (2, 3) the main tether, spool to bridle


def _draw(ax, f: Snapshot, a: int, b: int, *, frame_wings: bool = True) -> None:
    """One view of a snapshot (axes a, b of the launcher frame), framed on the net and the
    target (its main body only if not `frame_wings`); the tether runs off the panel towards
    the chaser."""
    ax.add_collection(LineCollection(f.segments[:, :, [a, b]], colors='tab:blue', lw=0.6))
    ax.plot(f.blocks[:, a], f.blocks[:, b], 'o', color='tab:orange', ms=3)
    for edge in f.box_edges:
        ax.plot(edge[:, a], edge[:, b], color='k', lw=0.8)
    if f.line is not None:
        loop = np.vstack([f.line, f.line[:1]])
        ax.plot(loop[:, a], loop[:, b], color=CLOSING_RGBA, lw=1.2)
    edges = f.box_edges if frame_wings else f.box_edges[:len(EDGES)]  # the body's come first
    framed = np.concatenate([f.segments.reshape(-1, 3), f.blocks] + list(edges))
    lo, hi = framed.min(axis=0), framed.max(axis=0)
    centre = (lo + hi) / 2
    half = 0.54 * max(hi[a] - lo[a], hi[b] - lo[b], 1.0)  # square panels, 8 % margin
    if f.tether is not None:
        ax.plot(f.tether[:, a], f.tether[:, b], color=TETHER_RGBA, lw=1.2)
    ax.set_xlim(centre[a] - half, centre[a] + half)
    ax.set_ylim(centre[b] - half, centre[b] + half)
    ax.set_aspect('equal', adjustable='box')
    ax.grid(alpha=0.3)


def panels(curves: Sequence[Curve], cfg: Config, path: Path) -> Path:
    """Fig. 15-style panels: launch distance, long side, short side, area against time."""
    ref = PAPER_BASELINE
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    rows = [('launch_distance_m', 'launch distance (m)', None),
            ('long_side_m', 'long side A-B (m)', ref['max_long_side_m']),
            ('short_side_m', 'short side C-D (m)', ref['max_short_side_m']),
            ('area_m2', 'deployment area (m$^2$)', ref['max_area_m2'])]
    for ax, (key, label, ref_max) in zip(axes.flat, rows):
        for k, c in enumerate(curves):
            ax.plot(c.time_s, c.series[key], lw=1.0, alpha=0.8,
                    label=c.label if k < 8 and key == 'launch_distance_m' else None)
        if ref_max is not None:
            ax.axhline(ref_max, color='k', ls='--', lw=0.8, label='paper maximum')
        ax.axvline(ref['time_of_max_area_s'], color='grey', ls=':', lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    nominal = cfg.net.length_m * cfg.net.width_m
    axes[1, 1].axhline(AREA_LIMIT_M2_FRACTION * nominal, color='r', ls=':', lw=0.8,
                       label='80 % of nominal')
    axes[0, 0].plot([ref['time_of_max_area_s']], [ref['deployment_distance_m']], 'k*', ms=9,
                    label='paper deployment point')
    for ax in axes[1]:
        ax.set_xlabel('time after launch (s)')
    axes[0, 0].legend(fontsize=7, loc='upper left')
    axes[1, 1].legend(fontsize=7, loc='upper right')
    fig.suptitle(f'Deployment, {cfg.launch.block_mass_kg * 1e3:.0f} g blocks at '
                 f'{cfg.launch.speed_mps:g} m/s, {len(curves)} run(s)')
    return _save(fig, path, 110)


def snapshots(frames: Sequence[Snapshot], title: str, path: Path) -> Path:
    """Fig. 14-style series: net and target from the side (x-z) and from the launcher (y-z)."""
    fig, axes = plt.subplots(2, len(frames), figsize=(4 * len(frames), 7.5), squeeze=False)
    for col, f in enumerate(frames):
        for row, (a, b, label) in enumerate(((0, 2, 'x (m), side view'),
                                             (1, 2, 'y (m), from the launcher'))):
            ax = axes[row, col]
            _draw(ax, f, a, b)
            ax.set_xlabel(label)
            ax.set_ylabel('z (m)')
            if row == 0:
                ax.set_title(f't = {f.time_s:.2f} s')
    fig.suptitle(title)
    return _save(fig, path, 100)


def sequence(frames: Sequence[Snapshot], labels: Sequence[str], title: str,
             path: Path) -> Path:
    """Fig. 1-style sequence: side views (x-z) of the capture, four to a row, each titled
    with its time and what happens then; closing line red, main tether green."""
    cols = 4
    rows = -(-len(frames) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.6 * rows), squeeze=False)
    for ax, f, label in zip(axes.flat, frames, labels):
        _draw(ax, f, 0, 2, frame_wings=False)
        ax.set_title(f't = {f.time_s:.2f} s{": " + label if label else ""}', fontsize=10)
        ax.set_xlabel('x (m), down range')
        ax.set_ylabel('z (m)')
    for ax in axes.flat[len(frames):]:
        ax.set_visible(False)
    fig.suptitle(title)
    return _save(fig, path, 100)


def sequence_times(end_s: float, outcome: dict | None, cfg: Config) -> list[tuple[float, str]]:
    """The instants of the sequence: 1, 2, 3 and 4 s (the paper's Fig. 1), then the line
    closed, the towing thrust on, midway through the towing and the end; each with its
    label, those the run does not reach left out."""
    out = outcome or {}
    times = [(t, '') for t in (1.0, 2.0, 3.0, 4.0)]
    closed = out.get('closed_s')
    if closed is not None:
        times.append((closed, 'line closed'))
        if cfg.tether.enabled and cfg.towing.force_n > 0:
            tow = closed + cfg.towing.delay_s
            times += [(tow, 'towing starts'), ((tow + end_s) / 2, 'towing')]
    times.append((end_s, f"end ({out['result']})" if out.get('result') else 'end'))
    return [(t, label) for t, label in times[:-1] if t < end_s] + times[-1:]


def _save(fig, path: Path, dpi: int) -> Path:
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def box_edges(centre, half, rot) -> list[np.ndarray]:
    """The 12 world-frame edges (2, 3) of a box."""
    signs = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)]) * 2 - 1
    corners = np.asarray(centre) + (signs * np.asarray(half)) @ np.asarray(rot).T
    return [corners[list(e)] for e in EDGES]


def outcome_title(out: dict | None) -> str:
    """A one-line title from a capture outcome."""
    if not out:
        return 'no target'
    first = out.get('first_contact_s')
    return (f"outcome: {out['result']}; first contact "
            + (f'{first:.2f} s' if first is not None else 'none')
            + f"; spin {out['spin_before_deg_s']:.1f} -> {out['spin_after_deg_s']:.1f} deg/s")


def snapshot_times(time_s: np.ndarray, area: np.ndarray, out: dict | None) -> list[float]:
    """Four instants: before contact, first contact, wrap (or +0.5 s), end of run."""
    out = out or {}
    end = float(time_s[-1])
    first = out.get('first_contact_s') or float(time_s[np.argmax(area)])
    wrap = out.get('wrap_time_s') or min(first + 0.5, end)
    return [max(first - 0.4, 0.0), first, wrap, end]


def pressure_curve(shot, cfg: Config, path: Path) -> Path:
    """Chamber pressure and block speed against time in the bore (the paper's Fig. 18/20)."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(shot.time_s * 1e3, shot.pressure_pa / 1e6, color='tab:red', label='pressure')
    ax.set_xlabel('time after ignition (ms)')
    ax.set_ylabel('chamber pressure (MPa)', color='tab:red')
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    twin.plot(shot.time_s * 1e3, shot.speed_mps, color='tab:blue', label='block speed')
    twin.set_ylabel('block speed (m/s)', color='tab:blue')
    ax.set_title(f'Launcher: {cfg.launch.block_mass_kg * 1e3:.0f} g blocks, '
                 f'{shot.propellant_mass_kg * 1e3:.3g} g propellant, peak '
                 f'{shot.peak_pressure_pa / 1e6:.2f} MPa, muzzle {shot.muzzle_speed_mps:.1f} m/s')
    return _save(fig, path, 110)


def sweep_curves(curves, cfg: Config, path: Path) -> Path:
    """The paper's Figs. 17/19: area and launch distance of each sweep point (first seed)."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for label, res in curves:
        axes[0].plot(res.time_s, res.series['area_m2'], label=label)
        axes[1].plot(res.time_s, res.series['launch_distance_m'], label=label)
    nominal = cfg.net.length_m * cfg.net.width_m
    axes[0].axhline(AREA_LIMIT_M2_FRACTION * nominal, color='r', ls=':', lw=0.8)
    axes[0].set_ylabel('deployment area (m$^2$)')
    axes[1].set_ylabel('launch distance (m)')
    for ax in axes:
        ax.set_xlabel('time after launch (s)')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return _save(fig, path, 110)


def campaign_figure(report: dict, rows: list[dict], path: Path) -> Path:
    """Outcome breakdown and the distributions of the largest area and, when the runs have
    it, of the residual rate (the target's largest over each run's last 10 s)."""
    rates = [o['residual_rate_deg_s'] for o in (r.get('outcome') or {} for r in rows)
             if o.get('residual_rate_deg_s') is not None]
    fig, axes = plt.subplots(1, 3 if rates else 2, figsize=(16 if rates else 11, 4))
    names = list(report['outcomes'])
    axes[0].bar(names, [report['outcomes'][n] for n in names], color='tab:blue')
    lo, hi = report['capture_probability_95ci']
    axes[0].set_title(f"capture probability {report['capture_probability']:.2f} "
                      f'(95 % CI {lo:.2f}-{hi:.2f}), {report["runs"]} runs')
    axes[1].hist([r['indices']['max_area_m2'] for r in rows], bins=20, color='tab:green')
    axes[1].set_xlabel('max deployment area (m$^2$)')
    axes[1].set_ylabel('runs')
    if rates:
        axes[2].hist(rates, bins=20, color='tab:orange')
        axes[2].set_xlabel('residual rate, largest over the last 10 s (deg/s)')
        axes[2].set_ylabel('runs')
    return _save(fig, path, 110)


def capture_probability(rows: list[dict], keys: list[str], path: Path) -> Path:
    """Capture probability (fraction secured, Wilson 95 % bars) against the first swept key,
    one curve per value of the others."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups: dict[str, list[dict]] = {}
    for r in rows:
        label = ', '.join(f'{k}={r[k]:g}' for k in keys[1:])
        groups.setdefault(label, []).append(r)
    for label, group in groups.items():
        x = [r[keys[0]] for r in group]
        p = np.array([r['capture_probability'] for r in group])
        ci = np.array([r['capture_probability_95ci'] for r in group])
        ax.errorbar(x, p, yerr=[p - ci[:, 0], ci[:, 1] - p], fmt='o-', capsize=4,
                    label=label or None)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(keys[0])
    ax.set_ylabel('capture probability (secured)')
    ax.grid(alpha=0.3)
    if len(groups) > 1:
        ax.legend(fontsize=8)
    ax.set_title(f"Capture probability against {keys[0]} "
                 f"({sum(rows[0]['outcomes'].values())} runs a point, 95 % Wilson bars)")
    return _save(fig, path, 110)


def trade_off(rows: list[dict], key: str, path: Path) -> Path:
    """Deployment quality against recoil and chamber pressure along a sweep."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot([r['recoil_impulse_total_ns'] for r in rows], [r['max_area_m2'] for r in rows],
            'o-', label='max area vs recoil')
    for r in rows:
        ax.annotate(f"{r[key]:g}, {r['peak_pressure_mpa']:.2f} MPa",
                    (r['recoil_impulse_total_ns'], r['max_area_m2']), fontsize=7)
    ax.set_xlabel('recoil impulse, all ten blocks (N s)')
    ax.set_ylabel('max deployment area (m$^2$)')
    ax.grid(alpha=0.3)
    ax.set_title(f'Trade-off along {key} (labels: value, peak chamber pressure)')
    return _save(fig, path, 110)


# -- from a finished run --------------------------------------------------------------------
def deployment_panels(results: Sequence[RunResult], path: Path) -> Path:
    """Fig. 15-style panels of one or more runs, written to `path`."""
    return panels([Curve(f'seed {r.seed}', r.time_s, r.series) for r in results],
                  results[0].config, path)


def _result_frame(result: RunResult, t: float) -> Snapshot:
    """The recorded frame of `result` nearest to time t."""
    m = result.model
    k = int(np.argmin(np.abs(result.time_s - t)))
    x = result.positions[k]
    edges = []
    if result.target_states is not None:
        state = result.target_states[k]
        rot = rotations(state[None, 6:10])[0]
        for box in result.target_boxes:
            edges += box_edges(state[0:3] + rot @ box[0:3], box[3:6], rot)
    line, tether = result.rig_geometry(k)
    return Snapshot(float(result.time_s[k]), np.stack([x[m.elem_i], x[m.elem_j]], 1),
                    x[m.block_nodes], edges, line, tether)


def capture_snapshots(result: RunResult, path: Path) -> Path:
    """Fig. 14-style snapshots of a run, written to `path`."""
    frames = [_result_frame(result, t)
              for t in snapshot_times(result.time_s, result.series['area_m2'], result.outcome)]
    return snapshots(frames, outcome_title(result.outcome), path)


def capture_sequence(result: RunResult, path: Path) -> Path:
    """Fig. 1-style sequence of a run through closing and towing, written to `path`."""
    times = sequence_times(float(result.time_s[-1]), result.outcome, result.config)
    return sequence([_result_frame(result, t) for t, _ in times], [lab for _, lab in times],
                    outcome_title(result.outcome), path)
