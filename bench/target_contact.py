"""Target-contact benchmark: the cost of `target_contact` per step in the dense phase.

Run: python bench/target_contact.py [subdivisions ...] (default 1 2 4; writes
bench/results/target_contact.json for the default). For each, the default
mission (config/default.yaml) is run through CaptureRun to `AT_S` (net wrapped on the spinning
body, closing line closed, towing); from that state, restored before every repeat,
`kernels.advance_contact` takes `CHUNK` steps with self-contact off and target contact on, then
off. Prints JSON: per subdivisions the median (of `REPEATS`) us per step of each and their
difference, the cost of target contact, in wall time and in the thread's CPU time (steadier on
a shared machine: time spent descheduled is left out).
"""
from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402

AT_S = 6.5
CHUNK = 200
REPEATS = 5


def _arrays(solver) -> list[np.ndarray]:
    """Every array the kernels write, of the solver and its rigging."""
    rig = solver.rig
    return [solver.x, solver.v, solver.tension, solver.folded, solver.tstate, solver.events,
            rig.chaser, rig.line_state, rig.tether_state, rig.wrench]


def row(subdivisions: int) -> dict:
    """Target contact on and off from the dense-phase state of one subdivisions."""
    cfg = load_config(ROOT / 'config/default.yaml', [f'net.subdivisions={subdivisions}'])
    run = CaptureRun(cfg)
    run.launch()
    while run.time_s < AT_S:
        run.advance(run.stride)
    s = run.solver
    saved = [a.copy() for a in _arrays(s)]
    us, cpu_us = {}, {}
    for target_on in (True, False):
        walls, cpus = [], []
        for _ in range(REPEATS):
            for a, b in zip(_arrays(s), saved):
                a[...] = b
            t0, c0 = time.perf_counter(), time.thread_time()
            kernels.advance_contact(s._net, s._state, s._contact, s._target, s.rig.container,
                                    s.dt_s, CHUNK, s.time_s, False, target_on)
            cpus.append((time.thread_time() - c0) / CHUNK * 1e6)
            walls.append((time.perf_counter() - t0) / CHUNK * 1e6)
        key = 'target_on' if target_on else 'target_off'
        us[key], cpu_us[key] = statistics.median(walls), statistics.median(cpus)
    for a, b in zip(_arrays(s), saved):
        a[...] = b
    return {'subdivisions': subdivisions, 'nodes': s.model.n_nodes,
            'elements': s.model.n_elements, 'dt_s': s.dt_s, 'at_s': s.time_s,
            'state': run.state, 'us_per_step': us, 'cpu_us_per_step': cpu_us,
            'target_contact_us_per_step': us['target_on'] - us['target_off'],
            'target_contact_cpu_us_per_step': cpu_us['target_on'] - cpu_us['target_off']}


def main() -> None:
    kernels.warm_up()
    subs = [int(a) for a in sys.argv[1:]] or [1, 2, 4]
    report = {'benchmark': 'target_contact', 'config': 'default.yaml', 'chunk_steps': CHUNK,
              'repeats': REPEATS, 'rows': [row(n) for n in subs]}
    text = json.dumps(report, indent=2)
    if not sys.argv[1:]:
        (ROOT / 'bench/results/target_contact.json').write_text(text + '\n')
    print(text)


if __name__ == '__main__':
    main()
