"""The dense contact step in-kernel, beside the truss-and-rig step of the same state: prints
one JSON object and writes bench/results/dense_step.json (or --out).

Run: python bench/dense_step.py [--scheme reference|fast] [--subdivisions 1 4] [--start-s 7]

For each subdivision the default mission (config/default.yaml) is run through CaptureRun to
--start-s (bench/contact_stages.py's `run_to_start`; the net wrapped on the body, its line
closed: the dense phase), then STEPS steps of
`kernels.advance_contact` are timed on that state (wall and thread CPU, the best of REPEATS
runs, each from a fresh run to the same state), once with the tether-tether and target
contact off (`truss_and_rig_us`: forces, tethers, integration) and once on (`dense_us`).
Nothing from Python is in the loop, so a change of a few per cent in a contact kernel shows
(bench/solver.py's phases through CaptureRun move 10 % from run to run in a noisy hour).
`state_md5` is the hash of x and v after the contact steps: a change that keeps the physics
to the bit keeps it. Also the candidates, the contacts that pushed and the rebuilds a step.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))
from contact_stages import run_to_start  # noqa: E402

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402
from tethernet_ros.physics.contact import S_ACTIVE, S_CANDIDATES, S_REBUILDS  # noqa: E402

RESULTS = ROOT / 'bench' / 'results' / 'dense_step.json'
STEPS = 1000
REPEATS = 2


def timed(run: CaptureRun, contact_on: bool) -> dict:
    """STEPS steps of advance_contact from the run's state: wall and CPU us a step."""
    s = run.solver
    before = s.contact_stats.copy()
    t0, c0 = time.perf_counter(), time.thread_time()
    finite = kernels.advance_contact(s._net, s._state, s._contact, s._target, s.rig.container,
                                     s.dt_s, STEPS, s.time_s, contact_on, contact_on)
    wall, cpu = (time.perf_counter() - t0) / STEPS * 1e6, (time.thread_time() - c0) / STEPS * 1e6
    if not finite:
        raise RuntimeError('the state diverged')
    stats = s.contact_stats - before
    return {'wall_us': wall, 'cpu_us': cpu,
            'state_md5': hashlib.md5(s.x.tobytes() + s.v.tobytes()).hexdigest(),
            'candidates_per_step': float(stats[S_CANDIDATES]) / STEPS,
            'pushing_per_step': float(stats[S_ACTIVE]) / STEPS,
            'rebuilds': int(stats[S_REBUILDS])}


def row(subdivisions: int, scheme: str, start_s: float) -> dict:
    best: dict[bool, dict] = {}
    for contact_on in (False, True):
        for _ in range(REPEATS):
            one = timed(run_to_start(subdivisions, scheme, start_s), contact_on)
            if contact_on in best and best[contact_on]['state_md5'] != one['state_md5']:
                raise RuntimeError('two runs to the same state differ')
            if contact_on not in best or one['wall_us'] < best[contact_on]['wall_us']:
                best[contact_on] = one
    truss, dense = best[False], best[True]
    return {'subdivisions': subdivisions, 'scheme': scheme, 'start_s': start_s, 'steps': STEPS,
            'truss_and_rig_us': truss['wall_us'], 'truss_and_rig_cpu_us': truss['cpu_us'],
            'dense_us': dense['wall_us'], 'dense_cpu_us': dense['cpu_us'],
            'dense_vs_truss_and_rig': dense['wall_us'] / truss['wall_us'],
            **{k: dense[k] for k in ('state_md5', 'candidates_per_step', 'pushing_per_step',
                                     'rebuilds')}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scheme', choices=('reference', 'fast'), default='reference')
    ap.add_argument('--subdivisions', nargs='+', type=int, default=[1, 4])
    ap.add_argument('--start-s', type=float, default=7.0)
    ap.add_argument('--out', type=Path, default=RESULTS)
    args = ap.parse_args()
    kernels.warm_up()  # compiled before any timing
    doc = {'benchmark': 'dense_step', 'python': platform.python_version(),
           'rows': [row(n, args.scheme, args.start_s) for n in args.subdivisions]}
    text = json.dumps(doc, indent=1)
    print(text)
    args.out.write_text(text + '\n')


if __name__ == '__main__':
    main()
