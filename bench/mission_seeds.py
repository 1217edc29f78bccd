"""The default mission over seeds 0 to 7: result, wrap time, line closed, per seed.

`python bench/mission_seeds.py [--subdivisions N] [--duration S] [--scheme S] [--seeds A B]
[--out FILE]` prints JSON (and writes bench/results/mission_seeds.json, or FILE): for each
seed the outcome's result, `wrap_time_s`, `closed_s`, first contact, the residual rate and
detumble time (when the run is long enough to have them), the deepest tether-tether overlap
(`deepest_per_interval_m`: the 99th percentile of each record interval's deepest, and the
deepest of the run; `overlapping_pairs`: every SAMPLE_S from the wrap on, the pairs that
overlap, how many per sample, their depth's 99th percentile and maximum) and the wall time of
the run's stepping (config/default.yaml, 10 s by default, seeds 0 to 7,
contact.scheme reference). Compare two such files with `--compare BEFORE AFTER`: per seed,
the same result, wrap within 0.05 s, line closed within 0.3 s (the bar a change of the
contact scheme has to meet).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402
from tethernet_ros.physics.contact import S_MAX_PENETRATION, closest_params, point  # noqa: E402
from tethernet_ros.physics.model import tether_properties  # noqa: E402

SEEDS = range(8)
WRAP_TOLERANCE_S = 0.05
CLOSED_TOLERANCE_S = 0.3


SAMPLE_S = 0.1  # the overlaps of every tether pair, every this after the wrap


@njit(cache=True)
def overlaps(x, elem_i, elem_j, radius, folded):
    """The overlap depth (m) of every pair of unfolded elements sharing no node that overlap."""
    out = []
    for e1 in range(elem_i.shape[0]):
        for e2 in range(e1 + 1, elem_i.shape[0]):
            a, b, c, d = elem_i[e1], elem_j[e1], elem_i[e2], elem_j[e2]
            if folded[e1] or folded[e2] or a == c or a == d or b == c or b == d:
                continue
            s, u = closest_params(point(x, a), point(x, b), point(x, c), point(x, d))
            gap = np.sqrt(np.sum(((1 - s) * x[a] + s * x[b] - (1 - u) * x[c] - u * x[d]) ** 2))
            gap -= radius[e1] + radius[e2]
            if gap < 0.0:
                out.append(-gap)
    return out


def fly(seed: int, subdivisions: int, duration_s: float, scheme: str = 'reference') -> dict:
    """One seeded run of the default mission: its outcome's headline fields."""
    cfg = load_config(ROOT / 'config/default.yaml', [f'solver.duration_s={duration_s}',
                                                      f'net.subdivisions={subdivisions}',
                                                      f'contact.scheme={scheme}'])
    run = CaptureRun(cfg, seed=seed)
    run.launch()
    s, m = run.solver, run.model
    radius = 0.5 * tether_properties(cfg)[0][m.elem_type]
    stats, deepest, depths, sampled = s.contact_stats, [], [], 0
    every = max(1, int(round(SAMPLE_S / (run.stride * s.dt_s))))
    wall = 0.0
    while not run.finished:
        start = time.perf_counter()
        run.advance(run.stride)
        wall += time.perf_counter() - start
        deepest.append(stats[S_MAX_PENETRATION])
        stats[S_MAX_PENETRATION] = 0.0  # each record interval's own deepest overlap
        if run.wrap_time_s is not None and len(deepest) % every == 0:
            depths += overlaps(s.x, m.elem_i, m.elem_j, radius, s.folded)
            sampled += 1
    out = run.outcome()
    return {'seed': seed, 'scheme': scheme, 'result': out['result'],
            'wrap_time_s': out['wrap_time_s'], 'closed_s': out['closed_s'],
            'first_contact_s': out.get('first_contact_s'),
            'residual_rate_deg_s': out.get('residual_rate_deg_s'),
            'detumbled_s': out.get('detumbled_s'),
            'deepest_per_interval_m': {'p99': float(np.percentile(deepest, 99)),
                                       'max': float(max(deepest))},
            'overlapping_pairs': _overlap_summary(depths, sampled),
            'wall_s': wall, 'real_time_factor': duration_s / wall}


def _overlap_summary(depths: list, samples: int) -> dict:
    """The overlapping pairs every SAMPLE_S from the wrap: per sample, depth p99 and max."""
    if not depths:
        return {'samples': samples, 'per_sample': 0.0, 'p99_m': 0.0, 'max_m': 0.0}
    return {'samples': samples, 'per_sample': len(depths) / max(samples, 1),
            'p99_m': float(np.percentile(depths, 99)), 'max_m': float(max(depths))}


def _within(before: float | None, after: float | None, tolerance: float) -> bool:
    """Both absent, or both present and at most `tolerance` apart."""
    if before is None or after is None:
        return before is after
    return abs(after - before) <= tolerance


def compare(before: dict, after: dict) -> list[dict]:
    """Per seed: whether `after` keeps `before`'s result, wrap and closing times."""
    rows = []
    for b, a in zip(before['runs'], after['runs']):
        same = (b['result'] == a['result']
                and _within(b['wrap_time_s'], a['wrap_time_s'], WRAP_TOLERANCE_S)
                and _within(b['closed_s'], a['closed_s'], CLOSED_TOLERANCE_S))
        rows.append({'seed': b['seed'], 'result': (b['result'], a['result']),
                     'wrap_time_s': (b['wrap_time_s'], a['wrap_time_s']),
                     'closed_s': (b['closed_s'], a['closed_s']), 'same': same})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--subdivisions', type=int, default=1)
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--scheme', choices=('reference', 'fast'), default='reference')
    ap.add_argument('--seeds', nargs=2, type=int, default=(SEEDS.start, SEEDS.stop),
                    metavar=('FIRST', 'STOP'), help='seeds FIRST to STOP - 1')
    ap.add_argument('--out', type=Path, default=ROOT / 'bench/results/mission_seeds.json')
    ap.add_argument('--compare', nargs=2, type=Path, metavar=('BEFORE', 'AFTER'))
    args = ap.parse_args()
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.compare)
        rows = compare(before, after)
        print(json.dumps({'all_same': all(r['same'] for r in rows), 'seeds': rows}, indent=2))
        return
    kernels.warm_up()
    runs = [fly(seed, args.subdivisions, args.duration, args.scheme)
            for seed in range(*args.seeds)]
    report = {'benchmark': 'mission_seeds', 'config': 'default.yaml',
              'subdivisions': args.subdivisions, 'duration_s': args.duration,
              'scheme': args.scheme, 'runs': runs}
    text = json.dumps(report, indent=2)
    args.out.write_text(text + '\n')
    print(text)


if __name__ == '__main__':
    main()
