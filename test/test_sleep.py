"""The settled net asleep on the target (towing.net_model rigid; docs/model.md section 13):
momenta kept by falling asleep and waking, no energy gained, the wake on a load change."""
from __future__ import annotations

import numpy as np
import pytest

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.physics.sleep import NetSleep, merge, quaternion_of, split
from tethernet_ros.physics.target import (
    STATE_SIZE,
    T_MASS,
    body_omega,
    rotation,
    target_state,
)

MISSION = 'config/default.yaml'


def _momenta(x, v, mass, tstate, tparams):
    """Linear and angular (about the origin) momentum and kinetic energy of nodes + target."""
    t = target_state(tstate)
    omega = body_omega(np.ascontiguousarray(t.quaternion), np.ascontiguousarray(
        t.angular_momentum), tparams)
    m_t = tparams[T_MASS]
    p = mass @ v + m_t * t.velocity
    h = (np.cross(x, mass[:, None] * v).sum(axis=0) + np.cross(t.position, m_t * t.velocity)
         + t.angular_momentum)
    energy = 0.5 * (mass @ (v * v).sum(axis=1) + m_t * t.velocity @ t.velocity
                    + omega @ t.angular_momentum)
    return p, h, energy


def _random_pair(seed=3):
    """A target (1500 kg box inertia) spinning off-axis and a net of 241 nodes around it,
    moving with random speeds of up to 1 m/s relative to the body."""
    rng = np.random.default_rng(seed)
    tstate = np.zeros(STATE_SIZE)
    t = target_state(tstate)
    t.position[:] = (40.0, 1.0, -2.0)
    t.velocity[:] = (-0.3, 0.1, 0.05)
    q = rng.normal(size=4)
    t.quaternion[:] = q / np.linalg.norm(q)
    t.angular_momentum[:] = (300.0, -120.0, 800.0)
    tparams = np.array([1500.0, 1100.0, 1300.0, 900.0, 0.3, 3.0])
    n = 241
    x = t.position + rng.uniform(-2.0, 2.0, size=(n, 3))
    v = t.velocity + rng.uniform(-1.0, 1.0, size=(n, 3))
    mass = rng.uniform(0.002, 0.2, size=n)
    return x, v, mass, tstate, tparams


def test_quaternion_of_is_the_inverse_of_rotation():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q) * np.sign(q[0])
        assert np.allclose(quaternion_of(rotation(q)), q, atol=1e-12)


def test_merge_and_split_keep_the_momenta_and_gain_no_energy():
    x, v, mass, tstate, tparams = _random_pair()
    p0, h0, e0 = _momenta(x, v, mass, tstate, tparams)
    c = merge(x, v, mass, tstate, tparams, np.arange(4))
    body = target_state(c.state)
    omega = body_omega(np.ascontiguousarray(body.quaternion),
                       np.ascontiguousarray(body.angular_momentum), c.params)
    assert c.params[T_MASS] == pytest.approx(tparams[T_MASS] + mass.sum(), rel=1e-15)
    # the composite's momenta: M V and H about its centre plus c x M V
    p1 = c.params[T_MASS] * body.velocity
    h1 = body.angular_momentum + np.cross(body.position, p1)
    e1 = 0.5 * (p1 @ body.velocity + omega @ body.angular_momentum)
    assert np.allclose(p1, p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    assert np.allclose(h1, h0, rtol=0, atol=1e-12 * np.abs(h0).max())
    assert e1 < e0  # the nodes' motion relative to the body is dissipated
    x2, v2, t2 = x.copy(), v.copy(), tstate.copy()
    split(c, x2, v2, t2, tparams)
    p2, h2, e2 = _momenta(x2, v2, mass, t2, tparams)
    assert np.allclose(p2, p0, rtol=0, atol=1e-12 * np.abs(p0).max())
    assert np.allclose(h2, h0, rtol=0, atol=1e-11 * np.abs(h0).max())
    assert e2 == pytest.approx(e1, rel=1e-12)
    # the nodes and the target keep their places: the split is the merge's inverse in position
    assert np.abs(x2 - x).max() < 1e-12
    assert np.abs(t2[0:3] - tstate[0:3]).max() < 1e-12
    assert np.allclose(rotation(t2[6:10]), rotation(tstate[6:10]), atol=1e-12)
    # the split velocities are the composite's rigid field: no node moves relative to another
    rel = v2 - t2[3:6] - np.cross(omega, x2 - t2[0:3])
    assert np.abs(rel).max() < 1e-12


def test_split_of_a_rigid_state_changes_nothing():
    """Nodes already riding the body rigidly: merge then split gives them back (the
    dissipation above is the relative motion's, nothing else)."""
    x, v, mass, tstate, tparams = _random_pair(5)
    t = target_state(tstate)
    omega = body_omega(np.ascontiguousarray(t.quaternion),
                       np.ascontiguousarray(t.angular_momentum), tparams)
    v = t.velocity + np.cross(omega, x - t.position)
    _, _, e0 = _momenta(x, v, mass, tstate, tparams)
    x2, v2, t2 = x.copy(), v.copy(), tstate.copy()
    split(merge(x, v, mass, tstate, tparams, np.arange(4)), x2, v2, t2, tparams)
    assert np.abs(v2 - v).max() < 1e-12
    assert np.abs(t2[10:13] - tstate[10:13]).max() < 1e-9 * np.abs(tstate[10:13]).max()
    assert _momenta(x2, v2, mass, t2, tparams)[2] == pytest.approx(e0, rel=1e-12)


def _momentum_scale(s) -> float:
    """Sum |m v| over nodes, target and chaser (kg m/s): the size of the parts' momenta, the
    total being near zero (the launcher frame moves with the whole)."""
    rig = s.rig
    return float(s.model.mass @ np.linalg.norm(s.v, axis=1)
                 + s.tparams[T_MASS] * np.linalg.norm(s.tstate[3:6])
                 + rig.chaser_params[T_MASS] * np.linalg.norm(rig.chaser[3:6]))


@pytest.fixture(scope='module')
def towed_asleep():
    """The default mission with the towing schedule (detumble off, no thrust: the tether's
    pull is internal), the hold too long to fall asleep by itself, run for 20 s (the net
    settled); then judged over one record interval with a zero hold, so that it falls asleep
    at once. The momenta and energy just before."""
    cfg = load_config(MISSION, ['towing.net_model=rigid', 'detumble.enabled=false',
                                'towing.force_n=0', 'solver.duration_s=60',
                                'towing.sleep_hold_s=600'])
    run = CaptureRun(cfg, seed=0)
    run.launch()
    s = run.solver
    run.advance(int(20.0 / s.dt_s))
    assert not s.asleep
    s.net_sleep.hold_s = 0.0
    s.observe_sleep()  # judged now; then one record interval of the solver alone (no judging)
    s.advance(run.stride)
    before = (s.momentum(), s.angular_momentum(), s.energy()['total_j'])
    s.observe_sleep()  # the displacement over that interval is far below 0.05 m/s x 0.01 s
    s.net_sleep.hold_s = 600.0
    assert s.asleep, 'the net is not quiet at 20 s'
    return run, before


def test_falling_asleep_keeps_the_momenta_and_gains_no_energy(towed_asleep):
    run, (p0, h0, e0) = towed_asleep
    s = run.solver
    assert np.abs(s.momentum() - p0).max() < 1e-12 * _momentum_scale(s)
    assert np.abs(s.angular_momentum() - h0).max() < 1e-12 * np.abs(h0).max()
    assert s.energy()['total_j'] < e0  # the nodes' relative motion is gone


def test_asleep_and_woken_the_momenta_hold(towed_asleep):
    run, _ = towed_asleep
    s = run.solver
    p0, h0, e0, w0 = s.momentum(), s.angular_momentum(), s.energy()['total_j'], s.rig.work_in()
    run.advance(int(2.0 / s.dt_s))  # 2 s asleep (the run keeps it asleep without a load change)
    assert s.asleep
    p1, h1, e1 = s.momentum(), s.angular_momentum(), s.energy()['total_j']
    scale = _momentum_scale(s)
    assert np.abs(p1 - p0).max() < 1e-12 * scale
    assert np.abs(h1 - h0).max() < 1e-12 * np.abs(h0).max()
    # the winch reels in (its work is the only input: no thrust); the rest dissipates or stays
    assert 0.0 < s.rig.work_in() - w0
    assert e1 - e0 <= s.rig.work_in() - w0
    assert run.wake_net() and not s.asleep and s.net_sleep.wakes['command'] == 1
    assert np.abs(s.momentum() - p1).max() < 1e-12 * scale
    assert np.abs(s.angular_momentum() - h1).max() < 1e-12 * np.abs(h1).max()
    assert s.energy()['total_j'] == pytest.approx(e1, rel=1e-12)
    assert not run.wake_net()  # awake: nothing to wake


def _bridle_in_body(s) -> np.ndarray:
    """The bridle's centroid in the target's frame (m)."""
    r = rotation(np.ascontiguousarray(s.tstate[6:10]))
    return r.T @ (s.x[s.rig.bridle].mean(axis=0) - s.tstate[0:3])


def _winch_step(model: str) -> dict:
    """The towing schedule (10 N thrust; the direction's wake off, so only the load's size
    can wake the net), asleep by 25 s; then the winch commanded to 30 N (the tension rises
    from 9 N to 27 N over 6 s). The bridle's slide on the body and the tension after it."""
    cfg = load_config(MISSION, [f'towing.net_model={model}', 'detumble.enabled=false',
                                'towing.wake_angle_deg=180', 'solver.duration_s=40'])
    run = CaptureRun(cfg, seed=0)
    run.launch()
    s = run.solver
    slept = None  # the nodes in the body's frame at the instant the net fell asleep
    while s.time_s < 25.0 - 1e-9:
        run.advance(run.stride)
        if slept is None and s.asleep:
            slept = _in_body(s, s.x)
    asleep_at_step, start, b0 = s.asleep, s.time_s, _bridle_in_body(s)
    run.command(winch_tension_n=30.0)
    woke_s, woken_shift_m, deepest_m = None, None, 0.0
    while s.time_s < start + 5.75:
        run.advance(run.stride)
        if woke_s is None and asleep_at_step and not s.asleep:
            woke_s = s.time_s  # woken at this record instant: no step since
            woken_shift_m = float(np.abs(_in_body(s, s.x) - slept).max())
        deepest_m = max(deepest_m, _deepest_in_body(run))
    return {'asleep_at_step': asleep_at_step, 'step_s': start, 'woke_s': woke_s,
            'slide_m': float(np.linalg.norm(_bridle_in_body(s) - b0)),
            'tension_n': s.rig.tether_tension_n, 'woken_shift_m': woken_shift_m,
            'deepest_in_body_m': deepest_m,
            'wakes': dict(s.net_sleep.wakes) if s.net_sleep else None}


def _in_body(s, points: np.ndarray) -> np.ndarray:
    """Points (n, 3) in the target's frame (m)."""
    return (points - s.tstate[0:3]) @ rotation(np.ascontiguousarray(s.tstate[6:10]))


def _deepest_in_body(run) -> float:
    """How deep the deepest node centre lies inside the main body's box (m; 0 if none)."""
    box = run.target.boxes[0]
    depth = (box[3:6] - np.abs(_in_body(run.solver, run.solver.x) - box[0:3])).min(axis=1)
    return float(max(depth.max(), 0.0))


def test_a_tension_step_wakes_the_net_and_it_slides_as_the_full_one():
    """Asleep, the net cannot slide; woken by the load, it does, as far as the full model's
    (measured: 0.70 m against 0.67 m; never woken it stays at 0)."""
    full, rigid = _winch_step('full'), _winch_step('rigid')
    assert rigid['asleep_at_step'] and not full['asleep_at_step']
    # woken by the tension passing the largest carried since closing (10.8 N) x 1.25 + 2 N,
    # which it does some 1 s after the step
    assert rigid['wakes']['tension'] >= 1 and rigid['wakes']['direction'] == 0
    assert rigid['woke_s'] is not None and rigid['woke_s'] - rigid['step_s'] < 2.0
    assert full['slide_m'] > 0.3  # the load moves the full model's net on the body
    # the woken net slides as the full one: within a third of its slide
    assert abs(rigid['slide_m'] - full['slide_m']) < full['slide_m'] / 3
    assert abs(rigid['tension_n'] - full['tension_n']) < 1.0  # the peak tension bar
    # woken, every node is where it fell asleep on the body (round-off of the frames' products
    # over some 1e4 steps), and no node enters the body after
    assert rigid['woken_shift_m'] < 1e-9
    assert rigid['deepest_in_body_m'] == 0.0 and full['deepest_in_body_m'] == 0.0


@pytest.mark.parametrize('margin', [0.0, 0.1])
def test_the_net_falls_asleep_only_below_its_proven_tension_by_the_margin(margin):
    """A quiet net touching the body, judged every hold: with sleep_tension_margin 0 it may
    fall asleep at the largest tension it has carried; with 0.1 only once the tension has
    fallen 10 % below that."""
    towing = load_config(MISSION, [f'towing.sleep_tension_margin={margin}']).towing
    sleep = NetSleep(towing, 0)
    nodes = np.zeros((5, 3))
    verdicts = []
    for k, tension_n in enumerate((10.0, 20.0, 29.0, 29.0, 27.0, 26.0, 26.0)):
        verdicts.append(sleep.quiet(k * towing.sleep_hold_s, nodes, True, tension_n))
    # the first instant only starts the judging; then rising, holding, falling
    expected = ([False] + [True] * 6 if margin == 0.0
                else [False, False, False, False, False, True, True])
    assert verdicts == expected


def _asleep_run(overrides, chunk=None, until_s=32.0):
    """The default mission, rigid, seed 0, stepped to `until_s` by record intervals (or by
    `chunk` steps); the bridle point the tether pulls at (composite frame) at the first sleep
    and at the end, the pull there, and the run."""
    cfg = load_config(MISSION, ['towing.net_model=rigid', f'solver.duration_s={until_s}',
                                *overrides])
    run = CaptureRun(cfg, seed=0)
    run.launch()
    s, first = run.solver, None
    while not run.finished:
        run.advance(chunk or run.stride)
        if first is None and s.asleep:
            first = (s.time_s, s.net_sleep.composite.bridle_body.copy(), s.net_sleep.sleeps)
    sleep = s.net_sleep
    pull = sleep.pull_direction(s.rig.tether_end_points(s.x)[0])
    return run, first, sleep.composite.bridle_body.copy(), pull


@pytest.mark.parametrize('on, least_m, most_m', [
    (['towing.bridle_wander_m=0.107'], 0.01, 0.5),
    (['towing.bridle_give_m_per_n=0.032', 'towing.bridle_give_below_deg_s=1000'], 1e-4, 0.1)])
def test_the_asleep_bridle_moves_across_the_pull_the_same_whatever_the_chunks(
        on, least_m, most_m):
    """Asleep, the point the tether pulls at wanders on the body (towing.bridle_wander_m at
    its fitted 0.107 m, seeded by the run: centimetres over some 10 s) or gives under the
    tangential pull (towing.bridle_give_m_per_n at its fitted 32 mm/N, not held at any rate:
    the pull's change of a few newtons), not along the pull; both are stepped at record
    instants, so the run is the same, bit for bit, stepped by record intervals or by 7 steps
    at a time; with both off (the default) the point stays where the bridle fell asleep."""
    run, (slept_s, at_sleep, sleeps), now, pull = _asleep_run(on)
    s = run.solver
    assert s.asleep and s.net_sleep.sleeps == sleeps, 'seed 0 does not stay asleep'
    assert s.time_s - slept_s > 8.0
    moved = now - at_sleep
    assert least_m < np.linalg.norm(moved) < most_m
    assert abs(moved @ pull) < 0.1 * np.linalg.norm(moved)  # across the pull (it turns)
    chunked = _asleep_run(on, chunk=7)[0].solver
    assert np.array_equal(chunked.x, s.x) and np.array_equal(chunked.tstate, s.tstate)
    fixed, (_, at_sleep0, _), now0, _ = _asleep_run([])  # the default: no wander
    assert fixed.solver.asleep and np.array_equal(now0, at_sleep0)
