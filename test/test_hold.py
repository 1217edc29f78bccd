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


def test_without_closing_the_result_is_what_happens():
    """The paper's design, no closing line and no tether: the net wraps but nothing closes it,
    so the run is never `secured`; its result is what its own events say (a wing strike,
    the body lost, or still wrapped at the end: `captured`)."""
    cfg = load_config(MISSION, ['closing.enabled=false', 'tether.enabled=false',
                                'solver.duration_s=6'])
    outcome = simulate(cfg).outcome
    assert outcome['wrapped'] and not outcome['secured']
    assert 'closed_s' not in outcome
    expected = ('wing strike' if outcome['wing_strike'] else
                'released' if outcome['released_s'] is not None else 'captured')
    assert outcome['result'] == expected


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


@pytest.mark.xfail(strict=True, reason='issue 11, open: the spin at 60 s is 12.0 deg/s (seeds 1-3: '
                   '8.9, 10.8, 11.0), the towing and the winch turn it into a libration but do not '
                   'take it out; docs/model.md section 12')
def test_the_spin_is_taken_out_within_60_s(mission_60s):
    assert mission_60s['spin_after_deg_s'] <= 0.5 * mission_60s['spin_before_deg_s']
