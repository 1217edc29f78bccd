"""The built-in detumble controller (issue 19, item 4): its law's parts, its refusal without
closing, and the outcome keys' rules. The detumbling itself: test_hold.py."""
import numpy as np
import pytest

from tethernet_ros.capture.detumble import (
    ENVELOPE_S,
    Sense,
    detumble_command,
    line_and_swing,
    momentum_shares,
    rate_envelope,
)
from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.errors import ConfigError, ConfigWarning

MISSION = 'config/default.yaml'


def sense(omega=(0.0, 0.0, 0.2), chaser=(-40.0, 0.0, 0.0), bridle=(-1.0, 0.0, 0.0),
          momentum=None, chaser_v=(0.0, 0.0, 0.0)):
    omega = np.array(omega, float)
    chaser = np.array(chaser, float)
    return Sense(np.zeros(3), np.zeros(3), omega,
                 1000.0 * omega if momentum is None else np.array(momentum, float),
                 chaser, np.array(chaser_v, float), np.zeros(3), chaser + [0.75, 0, 0],
                 np.array([1.0, 0, 0]), np.array(bridle, float), 1500.0, 500.0, 187.5)


def test_the_swing_is_the_bridle_speed_toward_the_chaser():
    # spin about z, bridle at -x: omega x r = (0, -0.2, 0); the line along -x: no swing
    u, swing = line_and_swing(sense())
    assert np.allclose(u, [-1, 0, 0]) and swing == pytest.approx(0.0, abs=1e-15)
    # bridle off the line at +y: the rotation moves it along -x, toward the chaser
    _, swing = line_and_swing(sense(bridle=(0.0, 1.0, 0.0)))
    assert swing > 0.0


def test_the_winch_pulls_hard_while_the_bridle_swings_away_and_eases_as_it_comes_back():
    cfg = load_config(MISSION)
    d = cfg.detumble
    toward = detumble_command(cfg, sense(bridle=(0.0, 1.0, 0.0)), 40.0)
    away = detumble_command(cfg, sense(omega=(0, 0, -0.2), bridle=(0.0, 1.0, 0.0)), 40.0)
    assert toward.winch_tension_n == d.mean_tension_n - d.tension_swing_n
    assert away.winch_tension_n == d.mean_tension_n + d.tension_swing_n
    # the power on the body's rotation T s is negative on both halves' balance
    assert toward.winch_tension_n * 1.0 + away.winch_tension_n * -1.0 < 0.0


def test_the_thrust_matches_the_mean_tension_and_holds_the_separation():
    cfg = load_config(MISSION)
    held = detumble_command(cfg, sense(omega=(0, 0, 0)), 40.0)
    expected = (1 + 500.0 / 1500.0) * cfg.detumble.mean_tension_n
    assert np.allclose(held.force_n, [-expected, 0, 0])
    closer = detumble_command(cfg, sense(omega=(0, 0, 0), chaser=(-35.0, 0, 0)), 40.0)
    assert -closer.force_n[0] > expected  # too close: thrust harder away


def test_the_thrust_moves_the_line_across_the_angular_momentum():
    """H along +y, the chaser 5 m off the plane through the target normal to H: pushed back
    toward it (along -y), nothing along z."""
    cfg = load_config(MISSION)
    cmd = detumble_command(cfg, sense(omega=(0, 0.1, 0), chaser=(-40.0, 5.0, 0)), 40.0)
    assert cmd.force_n[1] < 0.0 and cmd.force_n[2] == pytest.approx(0.0, abs=1e-12)


def test_momentum_shares_along_the_line_and_the_bridle_axis():
    s = sense(momentum=(3.0, 0.0, 4.0))  # line and bridle axis both along -x
    shares = momentum_shares(s)
    assert shares == {'along_line': pytest.approx(0.6), 'along_bridle_axis': pytest.approx(0.6)}


def test_the_rate_envelope_and_the_detumbled_instant():
    t = np.arange(0.0, 60.0, 0.5)
    rate = np.where(t < 20.0, 15.0, 1.0)
    rate[t == 30.0] = 2.0  # one last instant at the done rate
    out = rate_envelope(t, rate, 1.5)
    assert out == {'residual_rate_deg_s': 1.0, 'detumbled_s': 30.0 + ENVELOPE_S}
    assert rate_envelope(t[t < 35.0], rate[t < 35.0], 1.5) == {
        'residual_rate_deg_s': 2.0, 'detumbled_s': None}


def test_without_closing_the_controller_refuses_to_start_and_says_why():
    with pytest.warns(ConfigWarning, match='closing.enabled = false: the detumble controller '
                      'will not start'):
        cfg = load_config(MISSION, ['closing.enabled=false', 'solver.duration_s=3'])
    run = CaptureRun(cfg)
    assert 'closing line has closed' in run.detumble_refusal
    run.launch()
    while not run.finished:
        run.advance(100 * run.stride)
    assert run.detumble_start_s is None and not run.solver.rig.wrench[:6].any()


def test_a_tension_swing_past_the_winch_range_is_refused():
    with pytest.raises(ConfigError, match=r'detumble.mean_tension_n -/\+ detumble'):
        load_config(MISSION, ['detumble.tension_swing_n=20'])


def test_campaigns_summarise_the_towed_phase():
    from tethernet_ros.rehearsal.campaign import summarise

    def row(i, residual, detumbled, closest):
        return {'index': i, 'overrides': {}, 'blocks': {}, 'stowed_seed': i,
                'indices': dict.fromkeys(('max_long_side_m', 'max_short_side_m',
                                          'max_area_m2', 'deployment_distance_m'), 1.0),
                'outcome': {'result': 'secured', 'residual_rate_deg_s': residual,
                            'detumbled_s': detumbled, 'closest_approach_m': closest,
                            'closest_approach_unsafe': closest < 20.0}}
    report = summarise([row(0, 1.0, 120.0, 40.0), row(1, 3.0, None, 15.0)])
    d = report['detumble']
    assert d['residual_rate_deg_s']['mean'] == 2.0 and d['residual_rate_deg_s']['max'] == 3.0
    assert d['detumbled_s']['count'] == 1 and d['detumbled_runs'] == 1
    assert d['closest_approach_m']['min'] == 15.0 and d['unsafe_approach_runs'] == 1
