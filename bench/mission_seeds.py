"""The default mission over seeds 0 to 7: result, wrap time, line closed, per seed.

`python bench/mission_seeds.py [--subdivisions N] [--duration S] [--scheme S] [--seeds A B]
[--out FILE]` prints JSON (and writes bench/results/mission_seeds.json, or FILE): for each
seed the outcome's result, `wrap_time_s`, `closed_s`, first contact, the residual rate and
detumble time (when the run is long enough to have them), the deepest tether-tether overlap
(`overlap_m`: the 99th percentile of each record interval's deepest, and the deepest of the
run) and the wall time of the run (config/default.yaml, 10 s by default, seeds 0 to 7,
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402
from tethernet_ros.physics.contact import S_MAX_PENETRATION  # noqa: E402

SEEDS = range(8)
WRAP_TOLERANCE_S = 0.05
CLOSED_TOLERANCE_S = 0.3


def fly(seed: int, subdivisions: int, duration_s: float, scheme: str = 'reference') -> dict:
    """One seeded run of the default mission: its outcome's headline fields."""
    cfg = load_config(ROOT / 'config/default.yaml', [f'solver.duration_s={duration_s}',
                                                      f'net.subdivisions={subdivisions}',
                                                      f'contact.scheme={scheme}'])
    run = CaptureRun(cfg, seed=seed)
    run.launch()
    stats, deepest = run.solver.contact_stats, []
    start = time.perf_counter()
    while not run.finished:
        run.advance(run.stride)
        deepest.append(stats[S_MAX_PENETRATION])
        stats[S_MAX_PENETRATION] = 0.0  # each record interval's own deepest overlap
    wall = time.perf_counter() - start
    out = run.outcome()
    return {'seed': seed, 'scheme': scheme, 'result': out['result'],
            'wrap_time_s': out['wrap_time_s'], 'closed_s': out['closed_s'],
            'first_contact_s': out.get('first_contact_s'),
            'residual_rate_deg_s': out.get('residual_rate_deg_s'),
            'detumbled_s': out.get('detumbled_s'),
            'overlap_m': {'p99': float(np.percentile(deepest, 99)), 'max': float(max(deepest))},
            'wall_s': wall, 'real_time_factor': duration_s / wall}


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
