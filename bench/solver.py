"""Solver benchmark: prints one JSON object (see `rows`) and writes bench/results/solver.json.

Run: python bench/solver.py (`--truss-only`: the truss rows and the numpy reference alone,
written to bench/results/solver_truss.json; `--schemes`, the contact schemes of the contact
rows, both by default; `--subdivisions`, those of every row, 1 2 4 by default;
`--contact-repeats`, 5 by default; `--cases`, the contact rows' cases, both by default;
`--skip-compile`: no cold-compile timing). Rows without contact: the paper's deployment
(truss only) at subdivisions 1, 2, 4. Rows with `contact: true`, at subdivisions 1, 2, 4:
`mission`, the default mission (config/default.yaml) run for 10 s through CaptureRun
(deployment, wrap, closing line, towing), and `deployment_self_contact`, the paper's deployment with
tether-tether contact. `phase_us_per_step`: wall time per step in the deployment (before
the first touch of the target) and in the dense contact (from the wrap on), each a median
over the repeats; `step_cost_vs_truss_only`: the mean step against the truss-only step of
the same subdivisions; `contact_solves_per_sim_s`: how often per simulated second
tether-tether contact is detected and solved (at every step: the steps per second while
awake); `scheme`: contact.scheme; `threads`: the threads the solver steps on (one).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy_reference  # noqa: E402

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics.model import build_model  # noqa: E402
from tethernet_ros.physics.solver import Solver, steps_per_interval  # noqa: E402
from tethernet_ros.physics.target import E_FIRST_CONTACT  # noqa: E402

REPEATS = 5
CONTACT_REPEATS = 5  # contact rows: median of 5, as for the truss rows
CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'paper_deployment.yaml'
MISSION = Path(__file__).resolve().parent.parent / 'config' / 'default.yaml'
RESULTS = Path(__file__).resolve().parent / 'results' / 'solver.json'
TRUSS_RESULTS = RESULTS.with_name('solver_truss.json')
MISSION_S = 10.0
SUBDIVISIONS = (1, 2, 4)


def _solver(subdivisions: int, config: Path = CONFIG) -> Solver:
    cfg = load_config(config, [f'net.subdivisions={subdivisions}'])
    return Solver(build_model(cfg, 0), cfg)


def kernel_row(subdivisions: int) -> dict:
    """A whole run of the paper's deployment (solver.duration_s), truss only, stepped as
    `simulate` does, without recording."""
    times, cpu = [], []
    for _ in range(REPEATS):
        s = _solver(subdivisions)
        cfg = load_config(CONFIG)
        stride = steps_per_interval(s.dt_s, cfg.solver.record_interval_s)
        chunks = int(round(cfg.solver.duration_s / (stride * s.dt_s)))
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(chunks):
            s.advance(stride)
        times.append((time.perf_counter() - t0) / (chunks * stride * s.dt_s))
        cpu.append((time.process_time() - c0) / (chunks * stride * s.dt_s))
    wall = statistics.median(times)
    return {'subdivisions': subdivisions, 'contact': False, 'case': CONFIG.name,
            'elements': s.model.n_elements, 'nodes': s.model.n_nodes, 'dt_s': s.dt_s,
            'wall_s_per_sim_s': wall, 'real_time_factor': 1.0 / wall,
            'cpu_s_per_sim_s': statistics.median(cpu),
            'ns_per_element_step': wall / (1.0 / s.dt_s) / s.model.n_elements * 1e9}


def _phase(run: CaptureRun) -> str:
    if run.wrap_time_s is not None:
        return 'dense_contact'
    if run.target is None or run.solver.events[E_FIRST_CONTACT] < 0:
        return 'deployment'
    return 'first_contact'


def contact_row(case: str, subdivisions: int, truss_step_s: float, scheme: str = 'reference',
                repeats: int = CONTACT_REPEATS, truss_cpu_step_s: float | None = None) -> dict:
    """A run through CaptureRun, advanced a record interval at a time, timed per phase (wall
    and, beside it, process CPU time: on a loaded machine the less disturbed of the two)."""
    if case == 'mission':
        sets = [f'solver.duration_s={MISSION_S}']
        config = MISSION
    else:
        sets = ['contact.self_enabled=true']
        config = CONFIG
    cfg = load_config(config, [f'net.subdivisions={subdivisions}', f'contact.scheme={scheme}',
                               *sets])
    walls, phases, cpu_phases, outcome = [], {}, {}, None
    for _ in range(repeats):
        run = CaptureRun(cfg)
        run.launch()
        spent: dict[str, list[float]] = {}
        t_run = time.perf_counter()
        while not run.finished:
            phase = _phase(run)
            t0, c0 = time.perf_counter(), time.process_time()
            steps = run.advance(run.stride)
            cost = spent.setdefault(phase, [0.0, 0, 0.0])
            cost[0] += time.perf_counter() - t0
            cost[1] += steps
            cost[2] += time.process_time() - c0
        walls.append((time.perf_counter() - t_run) / run.time_s)
        for phase, (wall_s, steps, cpu_s) in spent.items():
            phases.setdefault(phase, []).append(wall_s / steps * 1e6)
            cpu_phases.setdefault(phase, []).append(cpu_s / steps * 1e6)
        outcome = run.outcome()
    s = run.solver
    wall = statistics.median(walls)
    phase_us = {'deployment': None, 'dense_contact': None}
    phase_us.update({k: statistics.median(v) for k, v in phases.items()})
    row = {'subdivisions': subdivisions, 'contact': True, 'case': case, 'scheme': scheme,
           'threads': 1, 'repeats': repeats, 'config': config.name, 'duration_s': run.time_s,
           'elements': s.model.n_elements, 'nodes': s.model.n_nodes, 'dt_s': s.dt_s,
           'wall_s_per_sim_s': wall, 'real_time_factor': 1.0 / wall,
           'ns_per_element_step': wall * s.dt_s / s.model.n_elements * 1e9,
           'step_cost_vs_truss_only': wall * s.dt_s / truss_step_s,
           'phase_us_per_step': phase_us,
           'phase_vs_truss_only': {k: (None if v is None else v * 1e-6 / truss_step_s)
                                   for k, v in phase_us.items()},
           'result': outcome['result'] if outcome else None}
    if truss_cpu_step_s:
        cpu_us = {k: statistics.median(v) for k, v in cpu_phases.items()}
        row['phase_cpu_us_per_step'] = cpu_us
        row['phase_cpu_vs_truss_only_cpu'] = {k: v * 1e-6 / truss_cpu_step_s
                                              for k, v in cpu_us.items()}
    summary = s.contact_summary() or {}
    row['contact_solves_per_sim_s'] = summary.get('steps', 0) / run.time_s
    row.update(summary)
    return row


def numpy_row(subdivisions: int, kernel: dict) -> dict:
    s = _solver(subdivisions)
    m = s.model
    steps = 200
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(steps):
            numpy_reference.step(m, s.x, s.v, s.folded, s.unfold_force, s.unfold_dt_s,
                                 s.dt_s)
        times.append((time.perf_counter() - t0) / steps)
    per_step = statistics.median(times)
    kernel_step = kernel['wall_s_per_sim_s'] * s.dt_s
    return {'subdivisions': subdivisions, 'numpy_s_per_step': per_step,
            'kernel_s_per_step': kernel_step, 'speedup_kernel_over_numpy': per_step / kernel_step}


def compile_times() -> dict:
    """Cold (empty cache) and warm (cached) kernel load in fresh processes."""
    code = ('import time; t=time.perf_counter(); from tethernet_ros.physics import kernels; '
            'kernels.warm_up(); print(time.perf_counter()-t)')
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, 'NUMBA_CACHE_DIR': cache}
        for label in ('cold_s', 'warm_s'):
            res = subprocess.run([sys.executable, '-c', code], env=env, check=True,
                                 capture_output=True, text=True)
            out[label] = float(res.stdout.strip().splitlines()[-1])
    return out


def main() -> None:
    from tethernet_ros.physics import kernels
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--truss-only', action='store_true')
    ap.add_argument('--schemes', nargs='+', choices=('reference', 'fast'),
                    default=['reference', 'fast'])
    ap.add_argument('--subdivisions', nargs='+', type=int, default=list(SUBDIVISIONS))
    ap.add_argument('--contact-repeats', type=int, default=CONTACT_REPEATS)
    ap.add_argument('--cases', nargs='+', choices=('mission', 'deployment_self_contact'),
                    default=['mission', 'deployment_self_contact'])
    ap.add_argument('--skip-compile', action='store_true')
    ap.add_argument('--out', type=Path, help='the JSON file (default: by --truss-only)')
    args = ap.parse_args()
    truss_only = args.truss_only
    kernels.warm_up()
    rows = [kernel_row(n) for n in args.subdivisions]
    ref = [numpy_row(r['subdivisions'], r) for r in rows]
    truss_step = {r['subdivisions']: r['wall_s_per_sim_s'] * r['dt_s'] for r in rows}
    truss_cpu = {r['subdivisions']: r['cpu_s_per_sim_s'] * r['dt_s'] for r in rows}
    if not truss_only:
        for case in args.cases:
            for n in args.subdivisions:  # each scheme's row beside the other's
                rows += [contact_row(case, n, truss_step[n], scheme, args.contact_repeats,
                                     truss_cpu[n]) for scheme in args.schemes]
    report = {'benchmark': 'solver', 'repeats': REPEATS, 'contact_repeats': args.contact_repeats,
              'config': CONFIG.name, 'threads': 1, 'python': platform.python_version(),
              'machine': platform.machine(), 'cpus': os.cpu_count(),
              'load_average': os.getloadavg(), 'rows': rows, 'numpy_reference': ref}
    if not truss_only and not args.skip_compile:
        report['numba_compile'] = compile_times()
    text = json.dumps(report, indent=2)
    (args.out or (TRUSS_RESULTS if truss_only else RESULTS)).write_text(text + '\n')
    print(text)


if __name__ == '__main__':
    main()
