"""Where a dense contact step's time goes, stage by stage: prints one JSON object.

Run: python bench/contact_stages.py [--scheme reference|fast] [--subdivisions N ...] (writes
bench/results/contact_stages.json, with --scheme fast contact_stages_fast.json). For
subdivisions 1, 2 and 4 (or those given) the default mission (config/default.yaml) is run to
START_S (the net wrapped on the body, its closing line closed, the towing about to start),
then STEPS steps are taken with the stages of `kernels.advance_contact` called one by one
from Python, in its order, each timed less the cost of calling a kernel that does nothing:
`truss` (tether forces, closing line, velocity update, main tether, position update, the
bodies), `update_list` (the candidate list's check and rebuilds), `self_contact` (the narrow
phase and the relaxation of contact.scheme), `target_contact`. The same steps through
`advance_contact` give the same state to the bit (checked, and reported as
`same_state_as_kernel`), so the stages are
the kernel's. Also per step: the candidate pairs, the contacts that pushed, the rebuilds;
and the speeds of the nodes relative to the body's rigid motion (how hard the net sloshes in
its wrap: what sets the contact work).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
from numba import njit

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.physics import kernels
from tethernet_ros.physics.contact import S_ACTIVE, S_CANDIDATES, S_REBUILDS, S_STEPS, self_contact
from tethernet_ros.physics.contact_fast import fast_contact
from tethernet_ros.physics.contact_list import N_FRAME, update_list
from tethernet_ros.physics.rigging import L_ACTIVE
from tethernet_ros.physics.target import integrate_target, rigid_motion, target_contact
from tethernet_ros.physics.tether import tether_step, wrench_step

MISSION = Path(__file__).resolve().parent.parent / 'config' / 'default.yaml'
RESULTS = Path(__file__).resolve().parent / 'results' / 'contact_stages.json'
START_S = 7.0
STEPS = 1000
REPEATS = 3
SUBDIVISIONS = (1, 2, 4)


@njit(cache=True)
def _forces(net, state, rig, dt):
    kernels.truss_forces(net, state)
    if rig.line_on and rig.line_state[L_ACTIVE] > 0.0:
        kernels.closing_line_forces(state, rig)
    kernels.update_velocity(net, state, dt)
    if rig.tether_on:
        tether_step(state.x, state.v, net.inv_mass, rig.bridle, rig.chaser, rig.attach_body,
                    rig.tether_state, rig.tether_params, dt)
        wrench_step(rig.chaser, rig.wrench, dt)


@njit(cache=True)
def _list(net, state, contact, target, rig, body, dt):
    rigid_motion(target, body)
    update_list(net, state, contact, body, True, dt)


@njit(cache=True)
def _positions(state, contact, target, rig, dt):
    kernels.update_position(state, dt)
    contact.frame_elapsed_s += dt
    integrate_target(target, dt)
    if rig.tether_on:
        integrate_target(rig.chaser, dt)
    if rig.line_on and rig.line_state[L_ACTIVE] > 0.0:
        kernels.reel_closing_line(rig, dt)


@njit(cache=True)
def _nothing(net, state, contact, target, rig, dt):
    pass


def _config(subdivisions: int, scheme: str):
    return load_config(MISSION, [f'net.subdivisions={subdivisions}', f'contact.scheme={scheme}'])


def run_to_start(subdivisions: int, scheme: str, start_s: float = START_S) -> CaptureRun:
    """The default mission run to start_s (the dense phase at START_S)."""
    cfg = _config(subdivisions, scheme)
    run = CaptureRun(cfg)
    run.launch()
    while run.time_s < start_s:
        run.advance(run.stride)
    return run


def _relative_speeds(run: CaptureRun) -> dict:
    s, body = run.solver, np.zeros(N_FRAME)
    rigid_motion(s._target, body)
    u = body[0:3] + np.cross(body[3:6], s.x - body[6:9])
    rel = np.linalg.norm(s.v - u, axis=1)
    return {'median_mps': float(np.median(rel)), 'p90_mps': float(np.percentile(rel, 90)),
            'max_mps': float(rel.max())}


def _stages(run: CaptureRun, scheme: str) -> list:
    """(name, call) of each stage of one step of `run`, in advance_contact's order."""
    s = run.solver
    net, state, contact, target = s._net, s._state, s._contact, s._target
    rig, dt, body = s.rig.container, s.dt_s, np.zeros(N_FRAME)
    narrow = fast_contact if scheme == 'fast' else self_contact
    return [('truss', lambda: _forces(net, state, rig, dt)),
            ('update_list', lambda: _list(net, state, contact, target, rig, body, dt)),
            ('self_contact', lambda: narrow(net, state, contact, dt)),
            ('target_contact', lambda: target_contact(net, state, target, dt, s.time_s + dt)),
            ('truss', lambda: _positions(state, contact, target, rig, dt))]


def stage_row(subdivisions: int, scheme: str) -> dict:
    """The stages' wall time per step (median over REPEATS runs from START_S)."""
    warm = CaptureRun(_config(subdivisions, scheme))
    warm.launch()
    for _, call in _stages(warm, scheme):  # compile (or load) the stage kernels
        call()
    per_stage: dict[str, list[float]] = {}
    for _ in range(REPEATS):
        run = run_to_start(subdivisions, scheme)
        s = run.solver
        calls = _stages(run, scheme)
        empty = []
        for _ in range(200):
            t0 = time.perf_counter()
            _nothing(s._net, s._state, s._contact, s._target, s.rig.container, s.dt_s)
            empty.append(time.perf_counter() - t0)
        call_s = statistics.median(empty)
        spent = dict.fromkeys(('truss', 'update_list', 'self_contact', 'target_contact'), 0.0)
        stats0, start = s.contact_stats.copy(), _relative_speeds(run)
        for _ in range(STEPS):
            for name, call in calls:
                t0 = time.perf_counter()
                call()
                spent[name] += time.perf_counter() - t0 - call_s
            s.contact_stats[S_STEPS] += 1  # as advance_contact counts
            s.steps += 1
        for name, wall_s in spent.items():
            per_stage.setdefault(name, []).append(wall_s / STEPS * 1e6)
        stats = s.contact_stats - stats0
        staged = run
    reference = run_to_start(subdivisions, scheme)
    r = reference.solver
    kernels.advance_contact(r._net, r._state, r._contact, r._target, r.rig.container, r.dt_s,
                            STEPS, r.time_s, True, True)
    same = bool(np.array_equal(r.x, staged.solver.x) and np.array_equal(r.v, staged.solver.v))
    stages = {name: statistics.median(v) for name, v in per_stage.items()}
    total = sum(stages.values())
    return {'subdivisions': subdivisions, 'scheme': scheme, 'nodes': s.model.n_nodes,
            'elements': s.model.n_elements, 'start_s': round(START_S, 3), 'steps': STEPS,
            'state': run.state, 'us_per_step': stages, 'total_us_per_step': total,
            'share': {name: us / total for name, us in stages.items()},
            'per_step': {'candidate_pairs': float(stats[S_CANDIDATES] / STEPS),
                         'contacts_pushing': float(stats[S_ACTIVE] / STEPS),
                         'rebuilds': float(stats[S_REBUILDS] / STEPS)},
            'node_speed_relative_to_body': {'at_start': start,
                                            'at_end': _relative_speeds(staged)},
            'same_state_as_kernel': same}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scheme', choices=('reference', 'fast'), default='reference')
    ap.add_argument('--subdivisions', type=int, nargs='+', default=SUBDIVISIONS)
    args = ap.parse_args()
    kernels.warm_up()
    rows = [stage_row(n, args.scheme) for n in args.subdivisions]
    text = json.dumps({'benchmark': 'contact_stages', 'case': MISSION.name, 'repeats': REPEATS,
                       'scheme': args.scheme, 'load_average': os.getloadavg(),
                       'note': 'wall us per step of each stage, less the call overhead',
                       'rows': rows}, indent=2)
    out = RESULTS if args.scheme == 'reference' else RESULTS.with_name('contact_stages_fast.json')
    out.write_text(text + '\n')
    print(text)


if __name__ == '__main__':
    main()
