"""The detumble controller's acceptance figures and robustness table (issue 19).

Runs the default mission (config/default.yaml) for each case and seed through CaptureRun and
prints one JSON document (also written to bench/results/detumble.json, or --out):
per run the outcome's detumble keys, the largest rate over 50-60 s, the peak tether tension
against tether.tension_limit_n and the wing strike flag; per case the medians. At most two
processes (the machine is shared), run under `nice`.

    nice -n 5 .venv/bin/python bench/detumble.py                   # acceptance: 180 s, seeds 0-7
    nice -n 5 .venv/bin/python bench/detumble.py --table           # + the robustness cases
    nice -n 5 .venv/bin/python bench/detumble.py --law lever --seeds $(seq 0 15) --processes 1 \
        --out bench/results/detumble_lever.json                   # the lever law (issue 28)
    .venv/bin/python bench/detumble.py --cases base --seeds 0 1 --duration 60 --set k=v
    nice -n 5 .venv/bin/python bench/detumble.py --attachments 2 --seeds 0 1 2 3   # two tethers
    .venv/bin/python bench/detumble.py --markdown bench/results/detumble_robustness.json \
        bench/results/detumble_two_point_full_robustness.json   # the table from results, no runs

--markdown prints one Markdown table from result files: a row per case and rig (the files'
overrides, tether.attachments apart, name the rig), each seed counted once.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
RESULTS = ROOT / 'bench' / 'results' / 'detumble.json'
CASES = {
    'base': [],
    'uncontrolled': ['detumble.enabled=false'],
    'spin 5 deg/s': ['target.spin_rate_deg_s=5'],
    'spin 30 deg/s': ['target.spin_rate_deg_s=30'],
    'mass 750 kg': ['target.mass_kg=750'],
    'mass 3000 kg': ['target.mass_kg=3000'],
    'axis tilted 45 deg to launch axis': ['target.spin_axis_x=0.7071067811865476',
                                          'target.spin_axis_z=0.7071067811865476'],
}
TABLE = list(CASES)


def one(job: tuple[str, list[str], int, float]) -> dict:
    """One run: the case's overrides, a seed, a duration (s)."""
    case, overrides, seed, duration = job
    cfg = load_config(MISSION, [*overrides, f'solver.duration_s={duration}'])
    run = CaptureRun(cfg, seed=seed)
    run.launch()
    start = time.perf_counter()
    while not run.finished and run.state != 'diverged':
        run.advance(100 * run.stride)
    out = run.outcome()
    t, rate = run.rate_series()
    window = (t >= 50.0) & (t <= 60.0)
    return {'case': case, 'seed': seed, 'state': run.state, 'result': out['result'],
            'wing_strike': out['wing_strike'],
            'law': cfg.detumble.law, 'residual_rate_deg_s': out['residual_rate_deg_s'],
            'axial_rate_deg_s': out.get('axial_rate_deg_s'),
            'rate_50_60_deg_s': float(rate[window].max()) if window.any() else None,
            'detumbled_s': out['detumbled_s'],
            'closest_approach_m': out.get('closest_approach_m'),
            'tether_peak_tension_n': out.get('tether_peak_tension_n'),
            'tension_limit_n': cfg.tether.tension_limit_n,
            'momentum_along_line_at_closing': out.get('momentum_along_line_at_closing'),
            'momentum_along_bridle_axis_at_closing':
                out.get('momentum_along_bridle_axis_at_closing'),
            'closed_s': out.get('closed_s'), 'spin_before_deg_s': out['spin_before_deg_s'],
            'rate_every_10_s': [float(rate[(t >= a) & (t < a + 10)].max())
                                for a in np.arange(0.0, t[-1], 10.0)],
            'wall_s': time.perf_counter() - start}


def summary(rows: list[dict]) -> dict:
    def med(key):
        vals = [r[key] for r in rows if r[key] is not None]
        return statistics.median(vals) if vals else None

    return {'runs': len(rows),
            'secured': sum(r['result'] == 'secured' for r in rows),
            'wing_strikes': sum(bool(r['wing_strike']) for r in rows),
            'residual_rate_deg_s_max': max(r['residual_rate_deg_s'] for r in rows),
            'residual_rate_deg_s_median': med('residual_rate_deg_s'),
            'residual_rate_deg_s_p90': float(np.percentile([r['residual_rate_deg_s']
                                                            for r in rows], 90)),
            'rate_50_60_deg_s_max': max((r['rate_50_60_deg_s'] or 0.0) for r in rows),
            'detumbled_s_median': med('detumbled_s'),
            'detumbled_runs': sum(r['detumbled_s'] is not None for r in rows),
            'closest_approach_m_min': min(r['closest_approach_m'] for r in rows),
            'tether_peak_tension_n_max': max(r['tether_peak_tension_n'] for r in rows),
            'momentum_along_line_at_closing_median': med('momentum_along_line_at_closing'),
            'momentum_along_bridle_axis_at_closing_median':
                med('momentum_along_bridle_axis_at_closing')}


def _fmt(x, digits=2) -> str:
    return '-' if x is None else f'{x:.{digits}f}'


def _values(rows: list[dict], key: str) -> list[float]:
    return [r[key] for r in rows if r.get(key) is not None]


def _median(vals: list[float]):
    return statistics.median(vals) if vals else None


def _stats(rows: list[dict], case: str, overrides: list[str]) -> list[str]:
    """One Markdown row's cells: a case on one rig, its seeds' runs."""
    cfg = load_config(MISSION, [*CASES[case], *overrides])
    done = cfg.detumble.done_rate_deg_s or 0.1 * cfg.target.spin_rate_deg_s
    res = [r['residual_rate_deg_s'] for r in rows]
    p90 = float(np.percentile(res, 90))
    times, axial, line, axis = (_values(rows, k) for k in (
        'detumbled_s', 'axial_rate_deg_s', 'momentum_along_line_at_closing',
        'momentum_along_bridle_axis_at_closing'))
    return [f"{sum(r['result'] == 'secured' for r in rows)}/{len(rows)}",
            str(sum(bool(r['wing_strike']) for r in rows)),
            f'{_fmt(statistics.median(res))} / {_fmt(p90)} / {_fmt(max(res))}',
            f'{_fmt(done)}; {"yes" if p90 <= done else "no"}',
            f'{sum(x <= 1.5 for x in res)}/{len(rows)}',
            f'{len(times)}; {_fmt(_median(times), 1)}' if times else '0; -',
            f'{_fmt(_median(axial))} / {_fmt(max(axial) if axial else None)}',
            f'{_fmt(_median(line))} / {_fmt(_median(axis))}',
            _fmt(min(r['closest_approach_m'] for r in rows), 1),
            _fmt(max(r['tether_peak_tension_n'] for r in rows), 1)]


def _rig(overrides: list[str]) -> str:
    """A name for the files' overrides: the attachments, then those the mission does not hold."""
    mission = load_config(MISSION)
    cfg = load_config(MISSION, overrides)
    others = [o for o in overrides if not o.startswith('tether.attachments=')
              and load_config(MISSION, [o]) != mission]
    return (('two attachments' if cfg.tether.attachments == 2 else 'one tether')
            + ''.join(f', {o}' for o in others))


def markdown(paths: list[Path]) -> str:
    """The table of the result files' runs; a seed run twice must agree to the bit."""
    groups: dict[tuple[str, str], dict[int, dict]] = {}
    rigs: dict[str, list[str]] = {}
    for path in paths:
        doc = json.loads(path.read_text())
        rig = _rig(doc['overrides'])
        rigs[rig] = doc['overrides']
        for r in doc['runs']:
            seen = groups.setdefault((r['case'], rig), {})
            old = seen.setdefault(r['seed'], r)
            if old['residual_rate_deg_s'] != r['residual_rate_deg_s']:
                raise SystemExit(f"{path}: {r['case']} seed {r['seed']} on {rig} differs "
                                 f"from an earlier file's ({r['residual_rate_deg_s']} vs "
                                 f"{old['residual_rate_deg_s']} deg/s)")
    head = ['case', 'rig', 'seeds', 'secured', 'wing strikes',
            'residual (deg/s): median / p90 / max', '10 % of initial (deg/s); p90 within',
            'residual <= 1.5', 'detumbled (runs; median s)', 'axial rate (deg/s): median / max',
            'H share at closing, line / bridle axis (medians)', 'closest (m)',
            'peak tension (N)']
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for case in CASES:
        for rig in rigs:
            seen = groups.get((case, rig))
            if seen:
                seeds = sorted(seen)
                span = (f'{seeds[0]}-{seeds[-1]}' if seeds == list(range(seeds[0], seeds[-1] + 1))
                        else ' '.join(map(str, seeds)))
                cells = _stats([seen[s] for s in seeds], case, rigs[rig])
                out.append('| ' + ' | '.join([case, rig, span, *cells]) + ' |')
    return '\n'.join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--table', action='store_true', help='every robustness case too')
    ap.add_argument('--cases', nargs='*', default=None, help=f'of: {", ".join(CASES)}')
    ap.add_argument('--seeds', nargs='*', type=int, default=list(range(8)))
    ap.add_argument('--duration', type=float, default=180.0)
    ap.add_argument('--law', choices=('damping', 'lever'), default=None,
                    help='detumble.law for every case (default: the mission\'s, damping)')
    ap.add_argument('--set', action='append', default=[], help='an extra override key=value')
    ap.add_argument('--attachments', type=int, choices=(1, 2), default=None,
                    help='tether.attachments for every case (default: the mission\'s)')
    ap.add_argument('--processes', type=int, default=2)
    ap.add_argument('--out', type=Path, default=RESULTS)
    ap.add_argument('--markdown', nargs='+', type=Path, default=None, metavar='JSON',
                    help='print the table of these result files and exit (no runs)')
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(args.markdown))
        return 0
    cases = args.cases or (TABLE if args.table else ['base'])
    if args.attachments is not None:
        args.set.append(f'tether.attachments={args.attachments}')
    if args.law:
        args.set = [f'detumble.law={args.law}', *args.set]
    jobs = [(c, [*CASES[c], *args.set], s, args.duration) for c in cases for s in args.seeds]
    start = time.perf_counter()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with get_context('spawn').Pool(min(2, args.processes)) as pool:
        rows = []
        for row in pool.imap(one, jobs):
            rows.append(row)
            print(f"{row['case']:>36s} seed {row['seed']}: {row['result']}, residual "
                  f"{row['residual_rate_deg_s']:.2f} deg/s, detumbled_s {row['detumbled_s']}, "
                  f"closest {row['closest_approach_m']:.1f} m, peak T "
                  f"{row['tether_peak_tension_n']:.1f} N", file=sys.stderr, flush=True)
            # written after every run, so an interrupted campaign keeps its finished runs
            doc = {'duration_s': args.duration, 'seeds': args.seeds, 'overrides': args.set,
                   'complete': len(rows) == len(jobs),
                   'load_average_1_min_at_end': os.getloadavg()[0],
                   'wall_s': time.perf_counter() - start,  # for scale only: see the load
                   'cases': {c: summary([r for r in rows if r['case'] == c])
                             for c in cases if any(r['case'] == c for r in rows)},
                   'runs': rows}
            args.out.write_text(json.dumps(doc, indent=1) + '\n')
    print(json.dumps(doc['cases'], indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
