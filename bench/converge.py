"""Mesh convergence of the paper's case: the deployment indices against element length.

`python bench/converge.py [--subdivisions 1,2,4,8,16] [--ensemble 4] [--trends 1,4]` runs
config/paper_deployment.yaml at each `net.subdivisions` as a seeded ensemble (the same seeds
at every resolution), prints one JSON object and writes bench/results/converge.json, the
Markdown table bench/results/converge.md (docs/validation.md's) and the plot
bench/results/converge.png; and the paper's block-mass and launch-speed sweeps (6 s runs, as
test/test_reproduction.py) at each resolution of `--trends`, in
bench/results/converge_trends.md. Ensembles are small (4 by default): the machine is shared.
"""
import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tethernet_ros.capture.metrics import fig9_tensions  # noqa: E402
from tethernet_ros.capture.simulation import ensemble_seeds, simulate  # noqa: E402
from tethernet_ros.capture.statistics import ensemble_summary  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402
from tethernet_ros.reference import PAPER_BASELINE  # noqa: E402

CONFIG = ROOT / 'config' / 'paper_deployment.yaml'
OUT = ROOT / 'bench' / 'results'
INDICES = (('max_long_side_m', 'long side (m)'), ('max_short_side_m', 'short side (m)'),
           ('max_area_m2', 'area (m^2)'), ('deployment_distance_m', 'deployment distance (m)'))
KINDS = ('main', 'side', 'towing')
LAUNCH_S = 0.5  # s: Fig. 9 tensions are also taken on the frames after the launch transient
TREND_CASES = ((0.15, 30.0), (0.17, 30.0), (0.19, 30.0), (0.17, 20.0), (0.17, 40.0))  # kg, m/s


def row(subdivisions: int, ensemble: int, sets: tuple[str, ...] = ()) -> dict:
    """The ensemble summary at one resolution, and what it cost."""
    cfg = load_config(CONFIG, [f'net.subdivisions={subdivisions}', *sets])
    start = time.perf_counter()
    results = [simulate(cfg, seed=s) for s in ensemble_seeds(cfg.run.seed, ensemble)]
    wall = (time.perf_counter() - start) / ensemble
    members = [r.summary() for r in results]
    late = [fig9_tensions(r.model, r.time_s[r.time_s > LAUNCH_S], r.tension[r.time_s > LAUNCH_S])
            for r in results]
    s = ensemble_summary(members)
    out = {'subdivisions': subdivisions, 'element_length_m': cfg.net.mesh_m / subdivisions,
           'elements': members[0]['elements'], 'dt_s': members[0]['dt_s'],
           'wall_s_per_run': wall, 'ensemble': ensemble}
    for key, _ in INDICES:
        out[key] = {'mean': s[key]['mean'], 'sd': s[key]['sd']}
    sp = s['shape_preserving_m']
    out['shape_preserving_m'] = None if sp is None else [
        {'mean': b['mean'], 'sd': b['sd'], 'count': b['count']} for b in sp]
    out['rebound_time_s'] = s['rebound_time_s'] and {
        'max': s['rebound_time_s']['max'], 'count': s['rebound_time_s']['count']}
    for name in ('fig9_tension_n', 'fig9_tension_time_s', 'peak_tension_n'):
        out[name] = {k: s[name][k]['mean'] for k in KINDS}
    for name, part in (('fig9_after_launch_n', 0), ('fig9_after_launch_time_s', 1)):
        out[name] = {k: sum(m[part][k] for m in late) / len(late) for k in KINDS}
    return out


def changes(rows: list[dict]) -> list[dict]:
    """Between successive resolutions: relative change of each index, shift of the bounds."""
    out = []
    for a, b in zip(rows, rows[1:]):
        c = {'from': a['subdivisions'], 'to': b['subdivisions']}
        for key, _ in INDICES:
            c[key + '_change'] = b[key]['mean'] / a[key]['mean'] - 1.0
        if a['shape_preserving_m'] and b['shape_preserving_m']:
            c['shape_preserving_shift_m'] = [q['mean'] - p['mean'] for p, q in
                                             zip(a['shape_preserving_m'], b['shape_preserving_m'])]
        out.append(c)
    return out


def markdown(rows: list[dict], steps: list[dict]) -> str:
    def sp(r):
        b = r['shape_preserving_m']
        return 'never above 80 %' if b is None else f"{b[0]['mean']:.1f} to {b[1]['mean']:.1f}"
    head = ('| subdivisions | element (m) | ' + ' | '.join(t for _, t in INDICES)
            + ' | shape-preserving (m) | Fig. 9 tension main / side / towing (N) at (s) '
            f'| the same after {LAUNCH_S:g} s | wall s per run |')
    lines = [head, '|' + '---|' * (len(INDICES) + 6)]

    def tensions(r, value, when):
        return (' / '.join(f"{r[value][k]:.1f}" for k in KINDS) + ' at '
                + ' / '.join(f"{r[when][k]:.2f}" for k in KINDS))
    for r in rows:
        lines.append(f"| {r['subdivisions']} | {r['element_length_m']:.2f} | "
                     + ' | '.join(f"{r[k]['mean']:.2f} +- {r[k]['sd']:.2f}" for k, _ in INDICES)
                     + f" | {sp(r)} | {tensions(r, 'fig9_tension_n', 'fig9_tension_time_s')} | "
                     + tensions(r, 'fig9_after_launch_n', 'fig9_after_launch_time_s')
                     + f" | {r['wall_s_per_run']:.2f} |")
    p = PAPER_BASELINE
    lines.append(f"| paper | | {p['max_long_side_m']} | {p['max_short_side_m']} | "
                 f"{p['max_area_m2']} | {p['deployment_distance_m']} | "
                 f"{p['shape_preserving_m'][0]} to {p['shape_preserving_m'][1]} | "
                 f"{' / '.join(str(p['peak_tension_n'][k]) for k in KINDS)} at 1.28-1.57 | | |")
    lines.append('')
    for c in steps:
        parts = [f"{t.split(' (')[0]} {100 * c[k + '_change']:+.1f} %" for k, t in INDICES]
        if 'shape_preserving_shift_m' in c:
            lo, hi = c['shape_preserving_shift_m']
            parts.append(f'shape-preserving bounds {lo:+.1f} / {hi:+.1f} m')
        lines.append(f"- subdivisions {c['from']} to {c['to']}: " + ', '.join(parts))
    return '\n'.join(lines) + '\n'


def trend_rows(subdivisions: int, ensemble: int) -> list[dict]:
    """The paper's sweeps at one resolution: block mass at 30 m/s, launch speed at 170 g."""
    out = []
    for mass_kg, speed_mps in TREND_CASES:
        r = row(subdivisions, ensemble, (f'launch.block_mass_kg={mass_kg}',
                                         f'launch.speed_mps={speed_mps}', 'solver.duration_s=6'))
        out.append({**r, 'block_mass_kg': mass_kg, 'speed_mps': speed_mps})
    return out


def trends_markdown(rows: list[dict]) -> str:
    lines = ['| subdivisions | case | ' + ' | '.join(t for _, t in INDICES)
             + ' | shape-preserving (m) |', '|' + '---|' * (len(INDICES) + 3)]
    for r in rows:
        b = r['shape_preserving_m']
        sp = 'never above 80 %' if b is None else f"{b[0]['mean']:.1f} to {b[1]['mean']:.1f}"
        lines.append(f"| {r['subdivisions']} | {1000 * r['block_mass_kg']:.0f} g, "
                     f"{r['speed_mps']:.0f} m/s | "
                     + ' | '.join(f"{r[k]['mean']:.2f}" for k, _ in INDICES) + f' | {sp} |')
    return '\n'.join(lines) + '\n'


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    length = [r['element_length_m'] for r in rows]
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.4))
    for ax, (key, title) in zip(axes, INDICES):
        ax.errorbar(length, [r[key]['mean'] for r in rows], [r[key]['sd'] for r in rows],
                    marker='o', capsize=3, label='ensemble mean +- sd')
        ax.axhline(PAPER_BASELINE[key], color='k', ls='--', lw=0.8, label='paper')
        ax.set_title(title)
    ax = axes[-1]
    for end, colour in ((0, 'C0'), (1, 'C1')):
        keep = [r for r in rows if r['shape_preserving_m']]
        ax.errorbar([r['element_length_m'] for r in keep],
                    [r['shape_preserving_m'][end]['mean'] for r in keep],
                    [r['shape_preserving_m'][end]['sd'] for r in keep], marker='o',
                    capsize=3, color=colour)
        ax.axhline(PAPER_BASELINE['shape_preserving_m'][end], color='k', ls='--', lw=0.8)
    ax.set_title('shape-preserving bounds (m)')
    for ax in axes:
        ax.set_xscale('log', base=2)
        ax.set_xticks(length, [f'{v:g}' for v in length])
        ax.invert_xaxis()
        ax.set_xlabel('element length (m)')
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--subdivisions', default='1,2,4,8,16')
    ap.add_argument('--ensemble', type=int, default=4)
    ap.add_argument('--trends', default='1,4', help='resolutions of the sweeps ("" for none)')
    args = ap.parse_args()
    kernels.warm_up()
    rows = [row(int(n), args.ensemble) for n in args.subdivisions.split(',')]
    steps = changes(rows)
    trends = [t for n in args.trends.split(',') if n for t in trend_rows(int(n), args.ensemble)]
    result = {'config': str(CONFIG.relative_to(ROOT)), 'rows': rows, 'changes': steps,
              'trends': trends}
    OUT.mkdir(parents=True, exist_ok=True)
    if trends:
        (OUT / 'converge_trends.md').write_text(trends_markdown(trends))
    (OUT / 'converge.json').write_text(json.dumps(result, indent=2) + '\n')
    (OUT / 'converge.md').write_text(markdown(rows, steps))
    plot(rows, OUT / 'converge.png')
    print(json.dumps(result))


if __name__ == '__main__':
    main()
