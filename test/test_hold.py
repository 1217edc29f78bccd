"""The held capture: closing line, main tether and towing in the default mission."""
import numpy as np
import pytest

from tethernet_ros.capture.run import CLOSING, SECURED, TOWING, CaptureRun, RunStateError
from tethernet_ros.capture.simulation import simulate
from tethernet_ros.config import load_config
from tethernet_ros.physics.target import E_LAST_BODY, STREAK_GAP_S

MISSION = 'config/default.yaml'


@pytest.fixture(scope='module')
def mission_10s():
    """The default mission for 10 s, stepped through CaptureRun, with what the test checks."""
    cfg = load_config(MISSION, ['solver.duration_s=10'])
    run = CaptureRun(cfg)
    run.launch()
    states, gaps, distance = [], [], []
    while not run.finished:
        run.advance(run.stride)
        states.append(run.state)
        s = run.solver
        if run.closing_start_s is not None:
            gaps.append(s.time_s - s.events[E_LAST_BODY])
        distance.append(s.rig.chaser_target_distance(s.tstate))
    return run, states, np.array(gaps), np.array(distance)


def test_default_mission_is_secured_without_touching_a_wing(mission_10s):
    run, states, _, _ = mission_10s
    outcome = run.outcome()
    assert outcome['result'] == 'secured' and outcome['secured']
    assert not outcome['wing_strike'] and outcome['released_s'] is None
    assert outcome['closing_start_s'] < outcome['closed_s'] < 10.0
    assert 0.0 < outcome['closing_peak_tension_n'] and 0.0 < outcome['tether_peak_tension_n']
    # the share of the body's 27 sample points inside the net's hull: a net draped on one face
    # holds none, one closed round the body most; past half, the body's centre and more than
    # its near half are inside (measured: 0.81, 22 of 27, at 10 s)
    assert outcome['capture_quality'] >= 0.5
    for state in (CLOSING, SECURED, TOWING):  # the phases come in order
        assert state in states
    assert states.index(CLOSING) < states.index(SECURED) < states.index(TOWING)


def test_the_net_stays_on_the_body_from_closing_to_the_end(mission_10s):
    _, _, gaps, _ = mission_10s
    assert gaps.size and gaps.max() <= STREAK_GAP_S + 1e-9


def test_chaser_and_target_never_collide(mission_10s):
    run, _, _, distance = mission_10s
    target = run.target
    reach = float(target.params[5]) + np.sqrt(3) * run.cfg.chaser.size_m / 2
    assert distance.min() > reach


def test_simulate_reports_the_same_outcome_as_the_run(mission_10s):
    run, _, _, _ = mission_10s
    cfg = load_config(MISSION, ['solver.duration_s=10'])
    assert simulate(cfg).outcome == run.outcome()


def test_close_command_refusals_and_start():
    cfg = load_config(MISSION, ['solver.duration_s=2', 'closing.trigger=command'])
    run = CaptureRun(cfg)
    with pytest.raises(RunStateError, match='idle'):
        run.close()
    run.launch()
    run.advance(run.stride)
    run.close()
    assert run.state == CLOSING and run.closing_start_s == pytest.approx(run.time_s)
    with pytest.raises(RunStateError, match='already closing'):
        run.close()
    off = CaptureRun(load_config(MISSION, ['closing.enabled=false']))
    off.launch()
    with pytest.raises(RunStateError, match='closing.enabled'):
        off.close()


def test_without_closing_the_wrapped_net_holds_a_captured_body():
    """The paper's design, no closing line and no tether, 6 s. The constructed case: the
    launch is centred on the body (target offsets 0; test/wing_then_wrap.yaml shows a 1 m
    offset along z is what brings the net's edge onto a wing), the net wraps at about 2 s,
    and then nothing pulls it off the body (no tether, no towing: net and body drift
    together). So the result is stated here, not read from the outcome: `captured`, never
    `secured` (nothing closed), not `released`, not `wing strike`."""
    cfg = load_config(MISSION, ['closing.enabled=false', 'tether.enabled=false',
                                'solver.duration_s=6'])
    outcome = simulate(cfg).outcome
    assert outcome['result'] == 'captured'
    assert outcome['wrapped'] and not outcome['secured'] and not outcome['wing_strike']
    assert outcome['released_s'] is None and 'closed_s' not in outcome


def test_momentum_of_chaser_net_and_target_is_conserved_without_thrust():
    cfg = load_config(MISSION, ['solver.duration_s=3', 'towing.force_n=0'])
    run = CaptureRun(cfg)
    run.launch()
    s = run.solver
    p0, h0 = s.momentum(), s.angular_momentum()
    scale_p = run.model.mass @ np.linalg.norm(run.model.v0, axis=1)
    scale_h = np.linalg.norm(h0) + 1e-12
    while not run.finished:
        run.advance(run.stride)
    assert run.closing_start_s is not None  # the line worked, the tether pulled
    assert np.linalg.norm(s.momentum() - p0) <= 1e-6 * scale_p
    assert np.linalg.norm(s.angular_momentum() - h0) <= 1e-6 * max(scale_h, scale_p * 40)


@pytest.fixture(scope='module')
def mission_60s():
    cfg = load_config(MISSION, ['solver.duration_s=60'])
    run = CaptureRun(cfg)
    run.launch()
    while not run.finished:
        run.advance(50 * run.stride)
    return run.outcome()


def test_the_result_does_not_change_with_the_run_length(mission_10s, mission_60s):
    """60 s of the same mission: still secured, closed at the same instant."""
    run10, _, _, _ = mission_10s
    assert mission_60s['result'] == run10.outcome()['result'] == 'secured'
    assert mission_60s['closed_s'] == run10.outcome()['closed_s']


def test_the_detumble_controller_halves_the_spin_within_60_s(mission_60s):
    """The built-in controller (detumble.enabled in the default mission): the largest rate
    over 50-60 s (residual_rate_deg_s: a libration's rate passes through zero, so one
    instant says little) is at most half the initial one, the tension never passes the
    winch's limit and the chaser keeps its safe distance (docs/gnc.md; bench/detumble.py
    gives the 180 s, eight-seed figures)."""
    cfg = load_config(MISSION)
    assert mission_60s['detumble_start_s'] is not None
    assert mission_60s['residual_rate_deg_s'] <= 0.5 * mission_60s['spin_before_deg_s']
    assert mission_60s['tether_peak_tension_n'] <= cfg.tether.tension_limit_n
    assert not mission_60s['closest_approach_unsafe']
    assert mission_60s['closest_approach_m'] >= cfg.chaser.safe_distance_m
