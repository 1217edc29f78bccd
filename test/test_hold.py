"""The held capture: closing line, main tether and towing in the default mission."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tethernet_ros.capture.detumble_outcome import out_of_reach
from tethernet_ros.capture.run import CLOSING, SECURED, TOWING, CaptureRun, RunStateError
from tethernet_ros.capture.simulation import simulate
from tethernet_ros.config import load_config
from tethernet_ros.physics.target import E_LAST_BODY, STREAK_GAP_S, T_IX, T_IY, T_IZ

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


def test_the_metrics_carry_what_a_single_tether_does_not_reach(mission_10s):
    """CaptureRun.metrics (the node's ~/metrics): once the line has closed, out_of_reach of
    the last record instant (here the run's end), the values the outcome's axial rate is the
    envelope of; before the closing (a run at t = 0) -1, a value the run does not have yet."""
    run = mission_10s[0]
    reach = out_of_reach(run._sense())
    assert set(reach) == {'momentum_along_line', 'momentum_along_bridle_axis',
                          'target_axial_rate_deg_s'}
    metrics = run.metrics()
    assert {k: metrics[k] for k in reach} == reach == run.out_of_reach()
    assert run.outcome()['axial_rate_deg_s'] >= reach['target_axial_rate_deg_s'] > 0.0
    fresh = CaptureRun(run.cfg)
    assert fresh.out_of_reach() == {} and all(fresh.metrics()[k] == -1.0 for k in reach)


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


def _fly_60s(*overrides):
    """The default mission for 60 s, stepped one record interval (the control period: the
    built-in command and closest_approach_m are both updated at record instants) at a time:
    the run, the record instants, the chaser-target centre distance there (from the
    bodies' read-outs) and the state at the line's closing (the instant
    momentum_shares_at_closing is taken)."""
    run = CaptureRun(load_config(MISSION, ['solver.duration_s=60', *overrides]))
    run.launch()
    time_s, distance, closing = [], [], None
    while not run.finished:
        run.advance(run.stride)
        chaser, target = run.chaser_state(), run.target_state()
        time_s.append(run.time_s)
        distance.append(float(np.linalg.norm(chaser['position_m'] - target['position_m'])))
        if closing is None and run.closed_s is not None:
            closing = {'chaser': chaser, 'target': target, 'x': run.solver.x.copy()}
    return run, np.array(time_s), np.array(distance), closing


@pytest.fixture(scope='module')
def mission_60s():
    return _fly_60s()


@pytest.fixture(scope='module')
def mission_60s_no_detumble():
    return _fly_60s('detumble.enabled=false')


def test_the_result_does_not_change_with_the_run_length(mission_10s, mission_60s):
    """60 s of the same mission: still secured, closed at the same instant."""
    run10, _, _, _ = mission_10s
    outcome = mission_60s[0].outcome()
    assert outcome['result'] == run10.outcome()['result'] == 'secured'
    assert outcome['closed_s'] == run10.outcome()['closed_s']


def test_the_detumble_controller_halves_the_spin_within_60_s(mission_60s):
    """The built-in controller (detumble.enabled in the default mission): the largest rate
    over 50-60 s (residual_rate_deg_s: a libration's rate passes through zero, so one
    instant says little) is at most half the initial one, the tension never passes the
    winch's limit and the chaser keeps its safe distance (docs/gnc.md; bench/detumble.py
    gives the 180 s, eight-seed figures)."""
    cfg = load_config(MISSION)
    run, _, distance, _ = mission_60s
    outcome = run.outcome()
    assert outcome['detumble_start_s'] is not None
    assert outcome['residual_rate_deg_s'] <= 0.5 * outcome['spin_before_deg_s']
    assert outcome['tether_peak_tension_n'] <= cfg.tether.tension_limit_n
    # the least centre distance sampled (closest_approach_m is checked against it below)
    assert distance.min() >= cfg.chaser.safe_distance_m


@pytest.mark.parametrize('flown', ['mission_60s', 'mission_60s_no_detumble'])
def test_the_closest_approach_is_the_least_distance_of_the_record_instants(flown, request):
    """closest_approach_m is the least chaser-target centre distance over the record
    instants after the launch, the instants the test sampled: the same positions, so equal
    but for rounding (1e-12 relative). Both runs: with the detumble it is the first instant
    (the separation is held above it), without it the last (the chaser drifts in), so a
    value never updated past the first instant fails too."""
    run, _, distance, _ = request.getfixturevalue(flown)
    outcome = run.outcome()
    assert np.isfinite(outcome['closest_approach_m'])
    assert outcome['closest_approach_m'] == pytest.approx(distance.min(), rel=1e-12, abs=0)
    assert outcome['closest_approach_unsafe'] == (
        distance.min() < run.cfg.chaser.safe_distance_m)


def test_the_detumble_changes_the_run_from_its_start_only(mission_60s, mission_60s_no_detumble):
    """The same mission with detumble.enabled=false over the same 60 s. Until the
    controller's first command (towing.delay_s after the closing, at the next record instant)
    both runs fly the same built-in command, so the distances are the same to the bit and
    the line closes at the same instant with the same momentum shares. From then on: the
    detumble holds the separation near its value at the start, d_ref, within the swing's
    reach: the winch's swing dT acts on the relative motion as dT (1/m_c + 1/m_t) against
    the hold's stiffness k (detumble.hold_gain_per_s2; damping ratio 0.15 / (2 sqrt(0.01))
    = 0.75 > 1/sqrt(2): no resonant gain), 14 (1/500 + 1/1500) / 0.01 = 3.7 m (measured
    2.7 m); the towing schedule holds no separation (measured: 5.1 m below d_ref by 60 s).
    The spin: at most half the initial with the controller, more than half without it
    (measured 12.8 of 15 deg/s: the tether tows at a constant setpoint)."""
    run, time_s, distance, _ = mission_60s
    off, time_off, distance_off, _ = mission_60s_no_detumble
    on_out, off_out = run.outcome(), off.outcome()
    cfg = run.cfg
    start = on_out['detumble_start_s']
    assert off_out['detumble_start_s'] is None
    assert on_out['closed_s'] == off_out['closed_s']
    interval_s = run.stride * run.solver.dt_s
    assert 0.0 <= start - (on_out['closed_s'] + cfg.towing.delay_s) < interval_s + 1e-9
    for key in ('momentum_along_line_at_closing', 'momentum_along_bridle_axis_at_closing'):
        assert on_out[key] == off_out[key]
    assert np.array_equal(time_s, time_off)
    before = time_s <= start + 1e-9
    assert np.array_equal(distance[before], distance_off[before])
    assert (distance[~before][:1] != distance_off[~before][:1]).all()  # the next instant
    d_ref = distance[np.argmin(np.abs(time_s - start))]
    d = cfg.detumble
    reach_m = d.tension_swing_n * (1 / cfg.chaser.mass_kg + 1 / cfg.target.mass_kg) / (
        d.hold_gain_per_s2)
    assert np.abs(distance[~before] - d_ref).max() <= reach_m
    assert distance_off[~before].min() < d_ref - reach_m
    assert on_out['residual_rate_deg_s'] <= 0.5 * on_out['spin_before_deg_s']
    assert off_out['residual_rate_deg_s'] > 0.5 * off_out['spin_before_deg_s']


def test_the_momentum_shares_at_closing_match_the_state_there(mission_60s):
    """momentum_along_*_at_closing against the state at the closing instant worked here:
    H = R diag(I) R^T omega from the target's read-outs, the pull's line from the bridle
    centroid (the grid nodes within tether.bridle_radius_m of the net's centre, flat layout)
    to the spool point (half the chaser's size along the launch axis, chaser frame), the
    bridle axis from the target's centre to that centroid. Another route to the same state:
    equal but for rounding (1e-9, against shares 0.02 and 0.11 apart by 0.09)."""
    run, _, _, closing = mission_60s
    outcome, cfg, model = run.outcome(), run.cfg, run.model
    target, chaser = closing['target'], closing['chaser']
    rot = Rotation.from_quat(target['quaternion_xyzw']).as_matrix()
    inertia = np.diag(run.target.params[[T_IX, T_IY, T_IZ]])
    h = rot @ inertia @ rot.T @ target['angular_velocity_rad_s']
    nu, nv = model.grid_shape
    grid = np.arange(nu * nv)
    near = np.linalg.norm(model.x_ref[grid] - model.x_ref[model.centre_node], axis=1)
    bridle = closing['x'][grid[near <= cfg.tether.bridle_radius_m + 1e-9]].mean(axis=0)
    spool = chaser['position_m'] + Rotation.from_quat(chaser['quaternion_xyzw']).as_matrix() @ (
        0.5 * cfg.chaser.size_m * model.launch_axis)
    line = (spool - bridle) / np.linalg.norm(spool - bridle)
    axis = (bridle - target['position_m']) / np.linalg.norm(bridle - target['position_m'])
    along_line = abs(h @ line) / np.linalg.norm(h)
    along_axis = abs(h @ axis) / np.linalg.norm(h)
    assert abs(along_line - along_axis) > 0.05  # the two keys tell apart
    assert outcome['momentum_along_line_at_closing'] == pytest.approx(along_line, abs=1e-9)
    assert outcome['momentum_along_bridle_axis_at_closing'] == pytest.approx(along_axis,
                                                                            abs=1e-9)
