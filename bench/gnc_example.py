"""The example GNC node on measurements over DDS against the built-in controller (issue 28).

For each seed: the default mission (config/default.yaml) in lockstep with the sensor on
(its default noise, bias and latency) and the built-in controller off, flown by
`tethernet_gnc_example` stepping capture_node as fast as the two can; then the same mission
with the built-in controller on (in-process CaptureRun: on truth, as the node runs it). Per
seed: the closest approach of the centres, residual_rate_deg_s of both and their ratio, the
example's estimation error (attitude, rate) as RMS over the tow (from the line's closing;
read from the capture node's bag, where the example node's `~/estimate/error` is recorded).
One run after another (the machine is shared); run it under `nice`. Writes
bench/results/gnc_example.json (or --out) and prints it.

    nice -n 10 .venv/bin/python bench/gnc_example.py                 # seeds 0-3, 180 s
    .venv/bin/python bench/gnc_example.py --seeds 0 --duration 20 --out /tmp/g.json
    # the built-in runs of seeds already in a results file, the example's of a bag
    nice -n 10 .venv/bin/python bench/gnc_example.py --seeds 0 1 --built-in-from OLD.json \
        --reuse 0:BAG0 --reuse 1:BAG1
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
from std_srvs.srv import Trigger  # noqa: E402

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.interface import RESET, resolved  # noqa: E402
from tethernet_ros.logs.reader import load  # noqa: E402

from ros_harness import Client, GncExampleProcess, NodeProcess, fresh_domain_id  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
RESULTS = ROOT / 'bench' / 'results' / 'gnc_example.json'
# the mission as the bench flies it; the markers' and blocks' rates only thin the bag
COMMON = ('sensors.enabled=true', 'node.markers_rate_hz=1.0', 'node.blocks_rate_hz=1.0')


def example(seed: int, duration_s: float, bag: Path | None = None) -> dict:
    """The example node flying one lockstep run (or the bag of one already flown with these
    settings); its outcome and estimation error."""
    if bag is not None:
        return analysed(bag, None)
    domain = fresh_domain_id()
    logs = Path(tempfile.mkdtemp(prefix='tethernet_bench_gnc_'))
    overrides = [o.replace('=', ':=', 1) for o in COMMON] + [
        f'log.directory:={logs}', 'node.lockstep:=true', 'detumble.enabled:=false',
        f'solver.duration_s:={duration_s}', f'run.seed:={seed}']
    node = NodeProcess(MISSION, *overrides, domain_id=domain)
    client = Client(domain)
    start = time.perf_counter()
    try:
        client.call(Trigger, resolved(RESET), timeout=300.0)  # waits for the node
        gnc = GncExampleProcess('lockstep:=true', domain_id=domain)
        code = gnc.wait(timeout=6 * 3600)
        assert code == 0, gnc.proc.stdout.read()
    finally:
        client.close()
        node.stop()
    (bag,) = logs.glob('*/')
    return analysed(bag, time.perf_counter() - start)


def analysed(bag: Path, wall_s: float | None) -> dict:
    """The figures of one example run's bag."""
    data = load(bag)
    out = data.outcome
    e_t, e = data.estimate_error_t, data.estimate_error
    tow = e_t >= out['closed_s']
    rms = {part: float(np.sqrt(np.mean(np.sum(e[tow][:, cols] ** 2, axis=1))))
           for part, cols in (('attitude_rad', slice(0, 3)), ('rate_rad_s', slice(3, 6)))}
    return {'result': out['result'], 'closest_approach_m': out['closest_approach_m'],
            'residual_rate_deg_s': out['residual_rate_deg_s'],
            'detumbled_s': out['detumbled_s'], 'closed_s': out['closed_s'],
            'tether_peak_tension_n': out.get('tether_peak_tension_n'),
            'error_rms_over_tow': rms, 'error_samples': int(tow.sum()),
            'estimate_messages': len(data.estimate_t), 'bag': str(bag), 'wall_s': wall_s}


def built_in(seed: int, duration_s: float) -> dict:
    """The built-in controller on the same mission and seed (in-process, on truth)."""
    cfg = load_config(MISSION, [*COMMON, f'solver.duration_s={duration_s}',
                                f'run.seed={seed}'])
    run = CaptureRun(cfg)
    run.launch()
    start = time.perf_counter()
    while not run.finished and run.state != 'diverged':
        run.advance(100 * run.stride)
    out = run.outcome()
    return {'result': out['result'], 'closest_approach_m': out['closest_approach_m'],
            'residual_rate_deg_s': out['residual_rate_deg_s'],
            'detumbled_s': out['detumbled_s'], 'wall_s': time.perf_counter() - start}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', nargs='*', type=int, default=[0, 1, 2, 3])
    ap.add_argument('--duration', type=float, default=180.0)
    ap.add_argument('--out', type=Path, default=RESULTS)
    ap.add_argument('--reuse', action='append', default=[], metavar='SEED:BAG',
                    help='the example\'s run of SEED from this bag (flown with these settings)')
    ap.add_argument('--built-in-from', type=Path, action='append', default=[], metavar='JSON',
                    help='the built-in runs of the seeds it has from this results file (the '
                         'same mission, duration and built-in controller)')
    args = ap.parse_args(argv)
    reused = {int(k): Path(v) for k, v in (r.split(':', 1) for r in args.reuse)}
    built_in_rows = {}
    for path in args.built_in_from:
        old = json.loads(path.read_text())
        if (old['duration_s'], old['overrides']) != (args.duration, list(COMMON)):
            ap.error(f'--built-in-from {path}: flown over {old["duration_s"]} s with '
                     f'{old["overrides"]}, not {args.duration} s with {list(COMMON)}')
        built_in_rows.update({r['seed']: r['built_in'] for r in old['runs']})
    rows = []
    for seed in args.seeds:
        gnc = example(seed, args.duration, reused.get(seed))
        ref = built_in_rows.get(seed) or built_in(seed, args.duration)
        row = {'seed': seed, 'example': gnc, 'built_in': ref,
               'residual_ratio': gnc['residual_rate_deg_s'] / ref['residual_rate_deg_s'],
               'load_average_1_min': os.getloadavg()[0]}
        rows.append(row)
        print(f"seed {seed}: closest {gnc['closest_approach_m']:.1f} m, residual "
              f"{gnc['residual_rate_deg_s']:.2f} deg/s against {ref['residual_rate_deg_s']:.2f}"
              f" ({row['residual_ratio']:.2f}x), error RMS attitude "
              f"{gnc['error_rms_over_tow']['attitude_rad']:.4f} rad, rate "
              f"{gnc['error_rms_over_tow']['rate_rad_s']:.5f} rad/s; wall {gnc['wall_s']} s "
              f"(built-in in-process {ref['wall_s']:.0f} s)", file=sys.stderr, flush=True)
        write(args, rows)
    print(args.out.read_text())
    return 0


def write(args, rows: list[dict]) -> None:
    """The document of the seeds flown so far (after each: a long bench keeps its part)."""
    doc = {'mission': 'config/default.yaml', 'duration_s': args.duration,
           'overrides': list(COMMON), 'example_overrides': ['node.lockstep=true',
                                                             'detumble.enabled=false'],
           'seeds': args.seeds,
           'closest_approach_m_min': min(r['example']['closest_approach_m'] for r in rows),
           'residual_ratio_max': max(r['residual_ratio'] for r in rows),
           'runs': rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + '\n')


if __name__ == '__main__':
    sys.exit(main())
