"""The towing model's cost and accuracy: the settled net asleep on the target (towing.net_model
rigid) against every node integrated (full, the reference); docs/benchmarks.md.

    nice -n 5 .venv/bin/python bench/towing.py speed      # medians of 3, subdivisions 1 and 4
    nice -n 5 .venv/bin/python bench/towing.py accuracy   # seeds 0-15 + robustness, both models
    .venv/bin/python bench/towing.py accuracy --seeds 0 1 --duration 60 --cases base

`speed` (bench/results/towing.json): per model and subdivisions, the default mission's wall time
per simulated second by phase (until the line closed, towing awake, towing asleep), the real-time
factor, the share of the run asleep over time (every 10 s), the wakes by cause; then the same
mission through `simulate_run`, as `tethernet simulate` runs it (each record instant's frame
recorded: `simulate_real_time_factor`, the issue's figure); beside them the truss-only step of
the same process (ns per element-step, the paper's deployment).
`accuracy` (bench/results/towing_accuracy.json): per case and seed both models' result, residual
rate, detumbled time, peak tether tension, closest approach; the target's rate over the 10 s
after the net first fell asleep against the full model's (both runs are the same run until
then: nothing differs before the first sleep), as RMS; and the acceptance checks per case.
With `--floor-spin-deg-s` (15.000001: the detumble's chaos floor) the base case's seeds are
flown by both models at that initial spin too, and `chaos_floor` says how far a model's
16-run median moves for that change, and compares the models on the pooled runs (bootstrap
90 % intervals of the medians and of their ratio; `median_rate_every_10_s`: both models'
median target rate over them every 10 s, where in the tow they part); with `--follow-floor`
the follow check is also made of the full model against itself (`follow_floor`: its
velocities scaled by 1 + 1e-9 at the first sleep), which says how deterministic those 10 s
are.
Two processes at most (the machine has two cores).
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))
from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.capture.simulation import simulate_run  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
RESULTS = ROOT / 'bench' / 'results'
CASES = {
    'base': [],
    'spin 30 deg/s': ['target.spin_rate_deg_s=30'],
    'mass 750 kg': ['target.mass_kg=750'],
    'axis tilted 45 deg': ['target.spin_axis_x=0.7071067811865476',
                           'target.spin_axis_z=0.7071067811865476'],
}
MODELS = ('full', 'rigid')
PHASES = ('until closed', 'towing awake', 'towing asleep')
FOLLOW_S = 10.0  # the window after the first sleep compared state by state
RESAMPLES = 20000  # bootstrap resamples of the chaos floor's intervals (seeded)
# the bars (distributions: the detumble is chaotic)
MEDIAN_FRACTION, PEAK_TENSION_N, CLOSEST_M, FOLLOW_RMS_DEG_S = 0.15, 1.0, 1.0, 0.1
RATE_EVERY_S = 10.0  # the pooled median rates' grid (s)


def mission_config(overrides: list[str], model: str, duration_s: float, subdivisions: int):
    """The default mission with `overrides`, the net model, duration (s) and subdivisions."""
    return load_config(MISSION, [*overrides, f'towing.net_model={model}',
                                 f'solver.duration_s={duration_s}',
                                 f'net.subdivisions={subdivisions}'])


def fly(job: tuple[int, list[str], str, float, int]) -> dict:
    """One mission: seed, overrides, net model, duration (s), subdivisions."""
    seed, overrides, model, duration_s, subdivisions = job
    run = CaptureRun(mission_config(overrides, model, duration_s, subdivisions), seed=seed)
    run.launch()
    s = run.solver
    wall = dict.fromkeys(PHASES, 0.0)
    sim = dict.fromkeys(PHASES, 0.0)
    asleep_at, first_sleep_s = [], None
    start = time.perf_counter()
    while not run.finished and run.state != 'diverged':
        phase = ('until closed' if run.closed_s is None
                 else 'towing asleep' if s.asleep else 'towing awake')
        t0, sim0 = time.perf_counter(), s.time_s
        run.advance(run.stride)
        wall[phase] += time.perf_counter() - t0
        sim[phase] += s.time_s - sim0
        if s.asleep and first_sleep_s is None:
            first_sleep_s = s.time_s
        if abs(s.time_s / 10.0 - round(s.time_s / 10.0)) * 10.0 < 0.5 * run.stride * s.dt_s:
            asleep_at.append([round(s.time_s, 2), s.asleep])
    total = time.perf_counter() - start
    o = run.outcome()
    sleep = s.net_sleep
    return {
        'seed': seed, 'model': model, 'overrides': overrides, 'subdivisions': subdivisions,
        'duration_s': duration_s,
        'state': run.state, 'result': o['result'],
        'residual_rate_deg_s': o['residual_rate_deg_s'], 'detumbled_s': o['detumbled_s'],
        'axial_rate_deg_s': o.get('axial_rate_deg_s'),
        'momentum_along_bridle_axis_at_end': (o.get('momentum_shares') or {}).get(
            'along_bridle_axis', [None])[-1],
        'tether_peak_tension_n': o.get('tether_peak_tension_n'),
        'closest_approach_m': o['closest_approach_m'],
        'net_asleep_share': o['net_asleep_share'], 'first_sleep_s': first_sleep_s,
        'wakes': dict(sleep.wakes) if sleep else {}, 'sleeps': sleep.sleeps if sleep else 0,
        'wall_s': total, 'real_time_factor': s.time_s / total,
        'wall_per_sim_s': {p: wall[p] / sim[p] if sim[p] else None for p in PHASES},
        'sim_s': sim, 'asleep_every_10_s': asleep_at,
        'rate_series': [v.tolist() for v in run.rate_series()],
    }


def fly_branch(job: tuple[int, list[str], float, float]) -> list[float]:
    """The full model's target rate (deg/s) at the record instants of [at_s, at_s + FOLLOW_S]
    of one mission (seed, overrides), every net node's velocity scaled by 1 + scale at at_s."""
    seed, overrides, at_s, scale = job
    cfg = load_config(MISSION, [*overrides, 'towing.net_model=full',
                                f'solver.duration_s={at_s + FOLLOW_S + 0.5}'])
    run = CaptureRun(cfg, seed=seed)
    run.launch()
    while run.solver.time_s < at_s - 1e-9:
        run.advance(run.stride)
    run.solver.v[:] *= 1.0 + scale
    while not run.finished:
        run.advance(run.stride)
    t, rate = run.rate_series()
    return rate[(t >= at_s) & (t <= at_s + FOLLOW_S)].tolist()


def _follow_floor(rigid: list[dict], workers: int) -> list[dict]:
    """Per run with a first sleep: the full model against itself over the FOLLOW_S after
    that instant, one branch's node velocities scaled by 1 + 1e-9 there: what the follow
    check gives for no model error at all."""
    slept = [r for r in rigid if r['first_sleep_s'] is not None]
    jobs = [(r['seed'], r['overrides'], r['first_sleep_s'], scale)
            for r in slept for scale in (0.0, 1e-9)]
    with get_context('spawn').Pool(workers) as pool:
        rates = pool.map(fly_branch, jobs)
    out = []
    for k, r in enumerate(slept):
        a, b = (np.asarray(v) for v in rates[2 * k:2 * k + 2])
        n = min(a.size, b.size)
        out.append({'seed': r['seed'], 'first_sleep_s': r['first_sleep_s'],
                    'full_against_full_rms_deg_s': float(np.sqrt(np.mean((a[:n] - b[:n]) ** 2)))})
    return out


def truss_only_ns() -> float:
    """The truss-only ns per element-step of the paper's deployment (bench/solver.py's row)."""
    import solver as solver_bench
    kernels.warm_up()  # compiled before the timing (a changed source drops the cached ones)
    solver_bench.REPEATS = 1
    return solver_bench.kernel_row(1)['ns_per_element_step']


def _pool_map(jobs: list, workers: int, cache: Path, cached: list[dict]) -> list[dict]:
    """The jobs' rows; each full-model row is added to the cache file as it comes."""
    with get_context('spawn').Pool(workers) as pool:
        out = []
        for row in pool.imap_unordered(fly, jobs):
            if row['model'] == 'full':
                cached.append(row)
                cache.write_text(json.dumps(cached, default=lambda v: None))
            print(f"  {row['model']:5s} seed {row['seed']:2d} {row['overrides']}: "
                  f"{row['result']}, residual {row['residual_rate_deg_s']:.3f} deg/s, "
                  f"asleep {row['net_asleep_share']:.2f}, {row['wall_s']:.1f} s", flush=True)
            out.append(row)
        return out


def fly_simulate(model: str, duration_s: float, subdivisions: int) -> float:
    """Wall time (s) of seed 0's mission through `simulate_run`, what `tethernet simulate`
    runs (every record instant's frame recorded and summarised, the last one kept)."""
    cfg = mission_config([], model, duration_s, subdivisions)
    return simulate_run(CaptureRun(cfg, seed=0), keep=0).wall_s


def speed(args) -> dict:
    """Medians of `repeats` runs of seed 0 per model and subdivisions, by phase (`fly`) and
    as `tethernet simulate` runs them (`fly_simulate`)."""
    rows = []
    for sub in args.subdivisions:
        for model in args.models:
            runs, simulated = [], []
            for _ in range(args.repeats):  # alternating: a drifting machine biases neither
                runs.append(fly((0, [], model, args.duration, sub)))
                simulated.append(fly_simulate(model, args.duration, sub))
            runs.sort(key=lambda r: r['wall_s'])
            simulated.sort()
            median = runs[len(runs) // 2]
            median.pop('rate_series')
            median['wall_s_all'] = [r['wall_s'] for r in runs]
            median['simulate_wall_s_all'] = simulated
            median['simulate_real_time_factor'] = args.duration / simulated[len(simulated) // 2]
            rows.append(median)
            print(f"{model} sub {sub}: {median['real_time_factor']:.2f}x real time "
                  f"({median['simulate_real_time_factor']:.2f}x through simulate), asleep "
                  f"{median['net_asleep_share']:.2f}", flush=True)
    return {'truss_only_ns_per_element_step': truss_only_ns(), 'duration_s': args.duration,
            'rows': rows, 'machine': platform.processor() or platform.machine()}


def _follow_rms(full: dict, rigid: dict) -> float | None:
    """RMS (deg/s) of the rigid run's target rate minus the full run's over FOLLOW_S after
    the first sleep (the same record instants)."""
    if rigid['first_sleep_s'] is None:
        return None
    t, a = (np.asarray(v) for v in full['rate_series'])
    b = np.asarray(rigid['rate_series'][1])
    window = (t >= rigid['first_sleep_s']) & (t <= rigid['first_sleep_s'] + FOLLOW_S)
    return float(np.sqrt(np.mean((a[window] - b[window]) ** 2)))


def _checks(pairs: list[tuple[dict, dict]]) -> dict:
    def med(rows, key):
        values = [r[key] for r in rows if r[key] is not None]
        return statistics.median(values) if values else None

    full, rigid = [p[0] for p in pairs], [p[1] for p in pairs]
    out = {}
    for key in ('residual_rate_deg_s', 'detumbled_s'):
        a, b = med(full, key), med(rigid, key)
        fa = [r[key] for r in full if r[key] is not None]
        fb = [r[key] for r in rigid if r[key] is not None]
        out[key] = {'median_full': a, 'median_rigid': b,
                    'range_full': [min(fa), max(fa)] if fa else None,
                    'range_rigid': [min(fb), max(fb)] if fb else None,
                    'detumbled_count': [len(fa), len(fb)],
                    'median_within': (a is not None and b is not None
                                      and abs(b - a) <= MEDIAN_FRACTION * a),
                    'ranges_overlap': bool(fa and fb and min(fb) <= max(fa)
                                           and min(fa) <= max(fb))}
    follow = [_follow_rms(f, r) for f, r in pairs]
    out['same_result'] = all(f['result'] == r['result'] for f, r in pairs)
    out['peak_tension_diff_n'] = max(abs(f['tether_peak_tension_n'] - r['tether_peak_tension_n'])
                                     for f, r in pairs)
    out['closest_approach_diff_m'] = max(abs(f['closest_approach_m'] - r['closest_approach_m'])
                                         for f, r in pairs)
    out['follow_rms_deg_s'] = follow
    out['pass'] = bool(out['same_result'] and out['peak_tension_diff_n'] <= PEAK_TENSION_N
                       and out['closest_approach_diff_m'] <= CLOSEST_M
                       and all(v is None or v <= FOLLOW_RMS_DEG_S for v in follow)
                       and all(out[k]['median_within'] and out[k]['ranges_overlap']
                               for k in ('residual_rate_deg_s', 'detumbled_s')))
    out['asleep_share_median'] = statistics.median(r['net_asleep_share'] for r in rigid)
    out['wall_s_median'] = {'full': statistics.median(r['wall_s'] for r in full),
                            'rigid': statistics.median(r['wall_s'] for r in rigid)}
    return out


def _interval(values: np.ndarray) -> list[float]:
    """The 5th and 95th percentiles."""
    return [float(v) for v in np.percentile(values, [5, 95])]


def _chaos_floor(runs: dict[tuple[str, bool], list[dict]]) -> dict:
    """The residual rate's medians per model at the two initial spins (runs[(model, floor)]),
    how far each model's median moves between them, and the models compared on the pooled
    runs: bootstrap 90 % intervals of each pooled median and of rigid / full - 1, the 90 %
    range of that ratio between two draws of n runs from one model's pool (what the same
    model gives against itself), and P(rigid < full) over all pairs of runs."""
    rng = np.random.default_rng(0)
    key = 'residual_rate_deg_s'
    rate = {k: np.array([r[key] for r in rows]) for k, rows in runs.items()}
    n = len(rate[('full', False)])
    out = {}
    pooled, boots = {}, {}
    for model in MODELS:
        at, floor = np.median(rate[(model, False)]), np.median(rate[(model, True)])
        pooled[model] = np.concatenate([rate[(model, False)], rate[(model, True)]])
        boots[model] = np.median(rng.choice(pooled[model], (RESAMPLES, pooled[model].size)),
                                 axis=1)
        same = (np.median(rng.choice(pooled[model], (RESAMPLES, n)), axis=1)
                / np.median(rng.choice(pooled[model], (RESAMPLES, n)), axis=1) - 1.0)
        out[model] = {'median': float(at), 'median_at_floor_spin': float(floor),
                      'median_shift': float(floor / at - 1.0),
                      'detumbled': [sum(r['detumbled_s'] is not None for r in runs[(model, f)])
                                    for f in (False, True)],
                      'pooled_median': float(np.median(pooled[model])),
                      'pooled_median_interval': _interval(boots[model]),
                      'same_model_ratio_range': _interval(same)}
    out['pooled_ratio'] = float(np.median(pooled['rigid']) / np.median(pooled['full']) - 1.0)
    out['pooled_ratio_interval'] = _interval(boots['rigid'] / boots['full'] - 1.0)
    below = (pooled['rigid'][:, None] < pooled['full'][None, :]).mean()
    ties = (pooled['rigid'][:, None] == pooled['full'][None, :]).mean()
    out['p_rigid_below_full'] = float(below + 0.5 * ties)
    return out


def _median_rates(runs: dict[tuple[str, bool], list[dict]], duration_s: float) -> dict:
    """Each model's median target rate (deg/s) over its pooled runs (both spins) every
    RATE_EVERY_S, and rigid / full - 1 there: when in the tow the models part."""
    grid = np.arange(RATE_EVERY_S, duration_s + 1e-9, RATE_EVERY_S)
    out = {'time_s': grid.tolist()}
    for model in MODELS:
        rates = [np.interp(grid, *map(np.asarray, r['rate_series']))
                 for floor in (False, True) for r in runs[(model, floor)]]
        out[model] = np.median(rates, axis=0).tolist()
    out['ratio'] = (np.asarray(out['rigid']) / np.asarray(out['full']) - 1.0).tolist()
    return out


def accuracy(args) -> dict:
    """Both models over the seeds of every case."""
    floor = [f'target.spin_rate_deg_s={args.floor_spin_deg_s}'] if args.floor_spin_deg_s else []

    def overrides(case_overrides: list[str], model: str) -> list[str]:
        """A run's overrides: the case's, and --set for the rigid model."""
        return case_overrides + (args.set if model == 'rigid' else [])

    def variants(case: str) -> list[list[str]]:
        """The case's overrides, and the floor spin's for the base case."""
        return [CASES[case]] + ([floor] if case == 'base' and floor else [])

    def seeds_of(case: str) -> list[int]:
        return args.seeds if case == 'base' else args.seeds[:args.robust_seeds]

    jobs = [(seed, overrides(variant, model), model, args.duration, 1)
            for case in args.cases for variant in variants(case)
            for seed in seeds_of(case) for model in MODELS]
    cache = json.loads(args.full_cache.read_text()) if args.full_cache.exists() else []
    known = {(r['seed'], tuple(r['overrides']), r['duration_s']): r for r in cache}
    reused = [known[(j[0], tuple(j[1]), j[3])] for j in jobs
              if j[2] == 'full' and (j[0], tuple(j[1]), j[3]) in known]
    jobs = [j for j in jobs if j[2] == 'rigid' or (j[0], tuple(j[1]), j[3]) not in known]
    rows = _pool_map(jobs, args.workers, args.full_cache, cache) + reused
    by = {(r['seed'], tuple(r['overrides']), r['model']): r for r in rows}

    def runs(case: str, variant: list[str], model: str) -> list[dict]:
        return [by[(s, tuple(overrides(variant, model)), model)] for s in seeds_of(case)]

    cases = {}
    for case in args.cases:
        pairs = list(zip(*(runs(case, CASES[case], m) for m in MODELS)))
        cases[case] = {'checks': _checks(pairs),
                       'runs': [{k: v for k, v in r.items() if k != 'rate_series'}
                                for p in pairs for r in p]}
        if case == 'base' and floor:
            at = {(m, at_floor): runs(case, floor if at_floor else CASES[case], m)
                  for m in MODELS for at_floor in (False, True)}
            cases[case]['chaos_floor'] = _chaos_floor(at)
            cases[case]['median_rate_every_10_s'] = _median_rates(at, args.duration)
            cases[case]['runs_at_floor_spin'] = [
                {k: v for k, v in r.items() if k != 'rate_series'}
                for m in MODELS for r in at[(m, True)]]
            print('chaos floor', json.dumps(cases[case]['chaos_floor']), flush=True)
        if case == 'base' and args.follow_floor:
            cases[case]['follow_floor'] = _follow_floor([p[1] for p in pairs], args.workers)
            print('follow floor', json.dumps(cases[case]['follow_floor']), flush=True)
        print(case, json.dumps(cases[case]['checks'], default=str), flush=True)
    return {'duration_s': args.duration, 'cases': cases, 'rigid_overrides': args.set,
            'settings': {k: load_config(MISSION, args.set).towing.__dict__[k] for k in (
                'sleep_speed_mps', 'sleep_hold_s', 'sleep_tension_margin',
                'wake_tension_fraction', 'wake_tension_n',
                'wake_angle_deg', 'bridle_wander_m', 'bridle_wander_period_s',
                'bridle_wander_damping', 'bridle_give_m_per_n', 'bridle_give_lag_s',
                'bridle_give_below_deg_s', 'bridle_give_limit_m')}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('mode', choices=('speed', 'accuracy'))
    p.add_argument('--duration', type=float, default=180.0)
    p.add_argument('--subdivisions', type=int, nargs='+', default=[1, 4])
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--models', nargs='+', default=list(MODELS), choices=MODELS,
                   help='speed: the models timed (full at subdivisions 4 runs some 25 min)')
    p.add_argument('--seeds', type=int, nargs='+', default=list(range(16)))
    p.add_argument('--robust-seeds', type=int, default=4)
    p.add_argument('--cases', nargs='+', default=list(CASES), choices=list(CASES))
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='a config override of the rigid runs (the towing.sleep_* and wake_* '
                   'settings measured)')
    p.add_argument('--floor-spin-deg-s', type=float, default=None,
                   help='accuracy: also fly the base case at this initial spin (15.000001: the '
                   'chaos floor) and compare the models on the pooled runs')
    p.add_argument('--follow-floor', action='store_true',
                   help='accuracy: the follow check of the full model against itself (its '
                   'velocities scaled by 1 + 1e-9 at the first sleep), per base seed')
    p.add_argument('--out', type=Path)
    p.add_argument('--full-cache', type=Path, default=Path('/tmp/tethernet_towing_full.json'),
                   help='the full model\'s runs, kept and reused (they do not depend on the '
                   'towing.sleep_* and wake_* settings)')
    args = p.parse_args()
    doc = speed(args) if args.mode == 'speed' else accuracy(args)
    out = args.out or RESULTS / ('towing.json' if args.mode == 'speed'
                                 else 'towing_accuracy.json')
    out.write_text(json.dumps(doc, indent=1, default=lambda v: None if v is math.inf else v))
    print('wrote', out)


if __name__ == '__main__':
    main()
