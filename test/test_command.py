"""The capture layer's command API (issue 19): refusals, saturation, the wrench's impulse and
the read-outs the state topics publish."""
import numpy as np
import pytest

from tethernet_ros.capture.run import CaptureRun, RunStateError
from tethernet_ros.config import load_config
from tethernet_ros.errors import InputError
from tethernet_ros.interface import CONTROL_MODES, CONTROL_NAMES
from tethernet_ros.physics.model import N_BLOCKS

MISSION = 'config/default.yaml'


@pytest.fixture()
def run():
    r = CaptureRun(load_config(MISSION, ['solver.duration_s=2', 'detumble.enabled=false']))
    r.launch()
    r.advance(r.stride)
    return r


def test_commands_are_refused_before_launch_and_after_the_end():
    r = CaptureRun(load_config(MISSION, ['solver.duration_s=0.05']))
    with pytest.raises(RunStateError, match='launch first'):
        r.command(force_n=[1, 0, 0])
    r.launch()
    r.advance(10**6)
    assert r.finished
    with pytest.raises(RunStateError, match='finished'):
        r.command(winch_tension_n=5.0)
    with pytest.raises(RunStateError, match='finished'):
        r.release_command()


def test_commands_need_a_chaser():
    r = CaptureRun(load_config(MISSION, ['tether.enabled=false', 'closing.enabled=false',
                                         'detumble.enabled=false', 'solver.duration_s=0.1']))
    r.launch()
    with pytest.raises(RunStateError, match='tether.enabled'):
        r.command(force_n=[0, 0, 0])


@pytest.mark.parametrize('kwargs, field', [
    ({'force_n': [np.nan, 0, 0]}, 'force_n'),
    ({'torque_nm': [0, np.inf, 0]}, 'torque_nm'),
    ({'force_n': [1, 2]}, 'force_n'),
    ({'torque_nm': 'spin'}, 'torque_nm'),
    ({'winch_tension_n': float('nan')}, 'winch_tension_n'),
    ({'winch_tension_n': [1.0]}, 'winch_tension_n'),
])
def test_bad_values_name_the_field_and_change_nothing(run, kwargs, field):
    before = run.solver.rig.wrench.copy(), run.tether_state()['setpoint_n']
    good = {'winch_tension_n': 3.0} if field != 'winch_tension_n' else {'force_n': [1, 0, 0]}
    with pytest.raises(InputError, match=field):
        run.command(**good, **kwargs)
    assert np.array_equal(run.solver.rig.wrench, before[0])
    assert run.tether_state()['setpoint_n'] == before[1]
    assert not run.commanded


def test_values_past_the_limits_are_saturated_and_reported(run):
    lim = run.control_limits
    assert set(lim) == {'max_force_n', 'max_torque_nm', 'winch_setpoint_min_n',
                        'winch_setpoint_max_n', 'max_winch_speed_mps', 'tension_limit_n'}
    out = run.command(force_n=[0, 3 * lim['max_force_n'], 4 * lim['max_force_n']],
                      torque_nm=[0.5, 0, 0], winch_tension_n=1e4)
    assert out == {'force_clipped': True, 'torque_clipped': False, 'winch_clipped': True}
    rig = run.solver.rig
    assert np.allclose(rig.force_n, [0, 0.6 * lim['max_force_n'], 0.8 * lim['max_force_n']])
    assert np.array_equal(rig.torque_nm, [0.5, 0, 0])
    assert run.tether_state()['setpoint_n'] == lim['winch_setpoint_max_n'] == lim[
        'tension_limit_n']
    assert run.command(winch_tension_n=0.0)['winch_clipped']
    assert run.tether_state()['setpoint_n'] == lim['winch_setpoint_min_n']
    assert np.allclose(rig.force_n[1:], [0.6 * lim['max_force_n'], 0.8 * lim['max_force_n']])


def test_a_held_wrench_gives_its_impulse_and_release_returns_to_the_schedule(run):
    """Before closing the built-in thrust is zero: the system's momentum changes by F t and
    the chaser's angular momentum by tau t (the tether's pull is internal, but its torque on
    the chaser is not: measured against the run without torque)."""
    s = run.solver
    force, torque = np.array([0.0, 4.0, -3.0]), np.array([0.0, 0.0, 2.0])
    run.command(force_n=force, torque_nm=torque)
    assert run.commanded
    p0, t0 = s.momentum(), run.time_s
    h0 = s.angular_momentum()
    run.advance(50 * run.stride)
    elapsed = run.time_s - t0
    assert np.allclose(s.momentum() - p0, force * elapsed, rtol=1e-9, atol=1e-9)
    # total angular momentum: the force's moment about the origin plus the torque
    arm = 0.5 * (run.chaser_state()['position_m'] + (run.chaser_state()['position_m']
                                                    - run.chaser_state()['velocity_mps']
                                                    * elapsed))
    dh = s.angular_momentum() - h0
    assert np.allclose(dh, torque * elapsed + np.cross(arm, force) * elapsed, rtol=1e-2,
                       atol=1e-2)
    run.release_command()
    assert not run.commanded
    assert not run.solver.rig.wrench[:6].any()


def test_read_outs(run):
    chaser, target = run.chaser_state(), run.target_state()
    for body in (chaser, target):
        assert set(body) == {'position_m', 'quaternion_xyzw', 'velocity_mps',
                             'angular_velocity_rad_s'}
        assert all(v.shape == (4,) if k.startswith('quat') else v.shape == (3,)
                   for k, v in body.items())
        assert np.linalg.norm(body['quaternion_xyzw']) == pytest.approx(1.0)
    assert np.degrees(np.linalg.norm(target['angular_velocity_rad_s'])) == pytest.approx(
        run.cfg.target.spin_rate_deg_s, rel=1e-9)
    tether = run.tether_state()
    assert tether['mode'] == 'brake' and tether['paid_out_m'] > 0
    assert tether['setpoint_n'] == run.cfg.tether.tension_setpoint_n
    assert tether['paid_out_rate_mps'] >= 0.0  # the brake only pays out
    # before closing the line keeps its initial rest length, the flat deployed loop: the
    # net's edge, 2 (16 + 8) m, and out to each winch block and back (10 blocks, 63.2 m);
    # rel: a sum of 56 chords rounded
    m = run.model
    to_blocks_m = np.linalg.norm(m.x_ref[m.block_nodes] - m.x_ref[m.block_attach_nodes], axis=1)
    assert len(to_blocks_m) == N_BLOCKS and run.cfg.closing.winch_blocks == 'all'
    loop_m = 2 * (run.cfg.net.length_m + run.cfg.net.width_m) + 2 * to_blocks_m.sum()
    assert run.line_state() == {'tension_n': 0.0, 'closed': False,
                                'rest_length_m': pytest.approx(loop_m, rel=1e-12)}


def test_the_control_state_shows_what_was_asked_and_what_is_applied(run):
    """`~/control/state`'s values: before closing the tether pays out against its brake (mode
    brake) with no built-in thrust; a force past the limit is shown as asked and as flown
    (scaled to max_force_n along its direction), the setpoint likewise, in mode external;
    released, the built-in behaviour is back."""
    lim = run.control_limits
    state = run.control_state()
    assert set(state) == set(CONTROL_NAMES)
    assert CONTROL_MODES[int(state['mode'])] == 'brake'
    assert [state[f'force_{a}_n'] for a in 'xyz'] == [0.0, 0.0, 0.0]
    assert state['winch_setpoint_n'] == run.cfg.tether.tension_setpoint_n
    asked = [0.0, 3 * lim['max_force_n'], 4 * lim['max_force_n']]  # |F| = 5 limits
    run.command(force_n=asked, winch_tension_n=1e4)
    state = run.control_state()
    assert CONTROL_MODES[int(state['mode'])] == 'external'
    assert [state[f'force_cmd_{a}_n'] for a in 'xyz'] == asked
    assert np.allclose([state[f'force_{a}_n'] for a in 'xyz'],
                       [0.0, 0.6 * lim['max_force_n'], 0.8 * lim['max_force_n']], rtol=1e-15)
    assert np.array_equal([state[f'force_{a}_n'] for a in 'xyz'], run.solver.rig.force_n)
    assert (state['winch_setpoint_cmd_n'], state['winch_setpoint_n']) == (1e4, lim[
        'tension_limit_n'])
    assert (state['tension_limit_n'], state['max_force_n']) == (
        lim['tension_limit_n'], lim['max_force_n'])
    run.release_command()
    assert CONTROL_MODES[int(run.control_state()['mode'])] == 'brake'


def test_without_a_tether_there_is_no_control_state():
    r = CaptureRun(load_config(MISSION, ['tether.enabled=false', 'closing.enabled=false',
                                         'detumble.enabled=false', 'solver.duration_s=0.1']))
    r.launch()
    r.advance(r.stride)
    assert r.control_state() is None
