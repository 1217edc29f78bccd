"""The two-point rig (tether.attachments 2; docs/model.md section 11, docs/gnc.md "Two
attachments"): built from the config, stepped with momentum and energy kept, and the torque
about the centre-to-bridle axis that one tether cannot exert."""
import numpy as np
import pytest

from tethernet_ros.config import Config, load_config
from tethernet_ros.control.command import Command, control_limits, saturate
from tethernet_ros.control.intake import Commands
from tethernet_ros.control.sense import Pair, Sense
from tethernet_ros.control.two_point import swings, twist_error_rad, two_point_command
from tethernet_ros.errors import ConfigError
from tethernet_ros.physics.contact import N_STATS
from tethernet_ros.physics.contact_list import N_BOUNDS, N_FRAME
from tethernet_ros.physics.model import build_model
from tethernet_ros.physics.rigging import Rigging
from tethernet_ros.physics.sleep import advance_asleep
from tethernet_ros.physics.state import ContactState, Rig, Target
from tethernet_ros.physics.target import (
    N_BOX,
    N_EVENTS,
    STATE_SIZE,
    T_IX,
    T_MASS,
    angular_velocity,
    inverse_inertia_world,
    rotation,
    target_state,
)
from tethernet_ros.physics.tether import (
    BRAKE,
    N_TETHER_PARAMS,
    N_TETHER_STATE,
    N_WRENCH,
    P_BRAKE,
    P_EA,
    P_LIMIT,
    S_MODE,
    S_PAID,
    S_PEAK,
    elastic_energy,
)

EA_N = 187.0   # the default 2 mm main tether
L_M = 20.0     # bridle midpoint to the spools' midpoint along x


def _cfg(*overrides: str) -> Config:
    return load_config(None, list(overrides))


def test_two_attachments_build_two_tethers_their_spacings_apart():
    one = _cfg()
    two = _cfg('tether.attachments=2')
    model = build_model(two, seed=0)
    single, pair = Rigging(one, model), Rigging(two, model)
    assert single.tether2 is None and pair.tether2 is not None  # the control: one tether
    centre = model.x_ref[model.centre_node]
    assert np.allclose(model.x_ref[single.bridle].mean(axis=0), centre)
    ends = [model.x_ref[b].mean(axis=0) for b in (pair.bridle, pair.bridle2)]
    # either side of the centre along the net's width (z) axis; the bridles' grid nodes put
    # their centroids within a mesh of the points asked
    assert np.allclose(ends[0] + ends[1], 2 * centre)
    assert abs((ends[0] - ends[1])[2] - two.tether.attachment_spacing_m) < two.net.mesh_m
    assert np.allclose((ends[0] - ends[1])[:2], 0.0)
    assert np.allclose(pair.attach_body - pair.attach_body2,
                       [0.0, 0.0, two.tether.spool_spacing_m])
    assert np.allclose(0.5 * (pair.attach_body + pair.attach_body2), single.attach_body)
    # the pair's brakes hold the net in flight as the one tether's does
    assert pair.tether_params[P_BRAKE] == pair.tether2_params[P_BRAKE] == 0.5 * (
        single.tether_params[P_BRAKE])
    with pytest.raises(ConfigError, match='tether.attachments'):
        _cfg('tether.attachments=3')


def _body(position, params, omega_body):
    state = np.zeros(STATE_SIZE)
    views = target_state(state)
    views.position[:] = position
    views.quaternion[0] = 1.0
    views.angular_momentum[:] = params[T_IX:T_IX + 3] * omega_body
    return state, Target(*views, params=params, boxes=np.zeros((0, N_BOX)),
                         events=np.zeros(N_EVENTS))


def _tether(paid_m):
    state, params = np.zeros(N_TETHER_STATE), np.zeros(N_TETHER_PARAMS)
    state[S_PAID], state[S_MODE] = paid_m, BRAKE  # a brake that never slips: a spring
    params[[P_EA, P_BRAKE, P_LIMIT]] = EA_N, 1e9, 1e9
    return state, params


def _rigid_rig(two: bool, twist: bool):
    """A 1000 kg body at the origin spinning at 10 deg/s about x, its bridles at x = 1 m
    (one at the axis, or two at z = +/-1 m); a 500 kg chaser on the axis L_M further, its
    spools on its face (one at the axis, or two 1.5 m apart along z, or along y: `twist`).
    The tethers pulled 10 % past their rest length (18.7 N)."""
    bp = np.array([1000.0, 800.0, 1000.0, 1200.0, 0.0, 2.0])
    cp = np.array([500.0, 187.5, 187.5, 187.5, 0.0, 1.3])
    body_state, body = _body(np.zeros(3), bp, np.array([np.radians(10.0), 0.0, 0.0]))
    chaser_state, chaser = _body(np.array([1.0 + L_M + 0.75, 0.0, 0.0]), cp, np.zeros(3))
    if two:
        side = np.array([0.0, 0.75, 0.0]) if twist else np.array([0.0, 0.0, 0.75])
        bridles = [np.array([1.0, 0.0, 1.0]), np.array([1.0, 0.0, -1.0])]
        spools = [np.array([-0.75, 0.0, 0.0]) + side, np.array([-0.75, 0.0, 0.0]) - side]
    else:
        bridles, spools = [np.array([1.0, 0.0, 0.0])], [np.array([-0.75, 0.0, 0.0])]
    ends = [(chaser_state[0:3] + s, b) for s, b in zip(spools, bridles)]
    tethers = [_tether(np.linalg.norm(s - b) / 1.1) for s, b in ends]
    first, second = tethers[0], tethers[-1]
    rig = Rig(False, np.zeros(1, np.int64), np.zeros(1, np.bool_), np.ones(7), np.zeros(6),
              np.zeros(1), np.zeros((1, 3)), np.ones(1), np.zeros(1), True,
              np.zeros(1, np.int64), chaser, spools[0], first[0], first[1], np.zeros(N_WRENCH),
              two, np.zeros(1, np.int64), spools[-1], second[0], second[1])
    contact = ContactState(pairs=np.zeros((0, 2), np.int64), gaps=np.zeros(0),
                           x_build=np.zeros((1, 3)), x_prev=np.zeros((1, 3)),
                           frame=np.zeros(N_FRAME), frame_elapsed_s=0.0, budget=np.zeros(1),
                           moved=np.zeros(1), step=np.zeros(1), bounds=np.zeros(N_BOUNDS),
                           friction=0.2, skin_m=0.01, horizon_s=0.01, stats=np.zeros(N_STATS))
    return (body_state, bp, body, chaser_state, cp, bridles, spools, tethers, rig, contact)


def _momenta(states):
    lin, ang = np.zeros(3), np.zeros(3)
    for s, p in states:
        lin += p[T_MASS] * s[3:6]
        ang += np.cross(s[0:3], p[T_MASS] * s[3:6]) + s[10:13]
    return lin, ang


def _energy(body_state, bp, chaser_state, cp, bridles, spools, tethers):
    total = 0.0
    for s, p in ((body_state, bp), (chaser_state, cp)):
        w = angular_velocity(inverse_inertia_world(rotation(s[6:10].copy()), p), s[10:13].copy())
        total += 0.5 * p[T_MASS] * s[3:6] @ s[3:6] + 0.5 * w @ s[10:13]
    for b, c, (st, _) in zip(bridles, spools, tethers):
        end = body_state[0:3] + rotation(body_state[6:10].copy()) @ b
        spool = chaser_state[0:3] + rotation(chaser_state[6:10].copy()) @ c
        total += elastic_energy(float(np.linalg.norm(end - spool)), st[S_PAID], EA_N)
    return total


def _advance(parts, seconds=2.0, dt=1e-3):
    body_state, bp, body, chaser_state, cp, bridles, spools, tethers, rig, contact = parts
    mid = np.mean(bridles, axis=0)
    advance_asleep(body, bridles[0], bridles[-1], rig, contact, dt, int(round(seconds / dt)))
    return mid


@pytest.mark.parametrize('two,twist', [(False, False), (True, False), (True, True)])
def test_the_rig_keeps_momentum_and_energy_stepping(two, twist):
    parts = _rigid_rig(two, twist)
    body_state, bp, _, chaser_state, cp, bridles, spools, tethers, *_ = parts
    lin0, ang0 = _momenta([(body_state, bp), (chaser_state, cp)])
    e0 = _energy(body_state, bp, chaser_state, cp, bridles, spools, tethers)
    _advance(parts)
    lin, ang = _momenta([(body_state, bp), (chaser_state, cp)])
    assert np.linalg.norm(lin - lin0) < 1e-9 * max(1.0, np.linalg.norm(lin0))
    assert np.linalg.norm(ang - ang0) < 1e-9 * np.linalg.norm(ang0)
    e = _energy(body_state, bp, chaser_state, cp, bridles, spools, tethers)
    assert abs(e - e0) < 1e-3 * e0  # springs without damping: symplectic, no drift
    assert np.linalg.norm(chaser_state[3:6]) > 1e-4  # the tethers did pull


def _axial_change(two: bool, twist: bool) -> float:
    """The change of the body's angular momentum about the centre-to-bridle axis (x) over
    2 s, relative to its start."""
    parts = _rigid_rig(two, twist)
    body_state = parts[0]
    h0 = body_state[10]
    _advance(parts)
    return (body_state[10] - h0) / h0


def test_twisted_tethers_exert_the_axial_torque_one_tether_cannot():
    # control: one tether leaves the spin about the axis through its bridle as it was (it
    # spins about a principal axis: no inertia coupling either)
    assert abs(_axial_change(False, False)) < 1e-9
    # twisted 90 deg about the axis, the spools behind the bridles in the spin's sense, the
    # pair takes it out at about (T1 + T2) |b| |c| / L (bifilar): 2 x 18.7 N x 1 m x 0.75 m
    # / 20 m = 1.4 N m, 2.8 N m s over 2 s of the 140 N m s
    change = _axial_change(True, True)
    assert change == pytest.approx(-2.8 / (800.0 * np.radians(10.0)), rel=0.25)
    # untwisted, only the twist the spin itself winds up (20 deg in 2 s) acts: far less
    assert abs(_axial_change(True, False)) < 0.25 * abs(change)


def _sense(omega, bridle_mid, spool_mid):
    return Sense(np.zeros(3), np.zeros(3), np.asarray(omega, float), np.asarray(omega, float),
                 np.asarray(spool_mid, float) + [0.75, 0.0, 0.0], np.zeros(3), np.zeros(3),
                 np.asarray(spool_mid, float), np.array([-1.0, 0.0, 0.0]),
                 np.asarray(bridle_mid, float), 1500.0, 500.0, 187.5)


def test_the_law_twists_the_pair_against_the_spin_and_pulls_on_both():
    cfg = _cfg('tether.attachments=2')
    spin = np.radians([10.0, 0.0, 0.0])  # about the line (x, toward the chaser)
    bridle = np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -1.0]])
    untwisted = Pair(np.array([[21.0, 0.0, 0.75], [21.0, 0.0, -0.75]]), bridle)
    s = _sense(spin, bridle.mean(axis=0), untwisted.spool_m.mean(axis=0))
    u = np.array([1.0, 0.0, 0.0])
    # spinning +x, the pair wants the spools turned -90 deg about the line from the bridles
    assert twist_error_rad(s, untwisted, u) == pytest.approx(-np.pi / 2)
    wanted = Pair(np.array([[21.0, 0.75, 0.0], [21.0, -0.75, 0.0]]), bridle)
    assert twist_error_rad(s, wanted, u) == pytest.approx(0.0, abs=1e-12)
    # there both bridles move away from their spools (s_i < 0): both winches pull high
    assert (swings(s, wanted) < 0).all()
    cmd = two_point_command(cfg, s, wanted, 20.0)
    d = cfg.detumble
    assert cmd.winch_tension_n > 0.5 * d.mean_tension_n + 1.0
    assert cmd.winch2_tension_n == pytest.approx(cmd.winch_tension_n)
    # untwisted the spin moves neither bridle along its line: both at half the mean
    flat = two_point_command(cfg, s, untwisted, 20.0)
    assert flat.winch_tension_n == pytest.approx(0.5 * d.mean_tension_n)
    # and the chaser is turned about the line toward the twist (torque along -x)
    assert flat.torque_nm[0] < cmd.torque_nm[0]


def test_the_pair_swings_full_on_a_small_plane_libration():
    # the body tilted 0.1 rad about the bridle pair's axis (z) and turning back at 0.01 rad/s:
    # each bridle moves toward its spool at about 1 mm/s, second order in the libration
    tilt, rate = 0.1, 0.01
    bridle = np.array([[np.cos(tilt), np.sin(tilt), 1.0], [np.cos(tilt), np.sin(tilt), -1.0]])
    pair = Pair(np.array([[21.0, 0.0, 0.75], [21.0, 0.0, -0.75]]), bridle)
    s = _sense([0.0, 0.0, -rate], bridle.mean(axis=0), pair.spool_m.mean(axis=0))
    speed = swings(s, pair)
    assert speed == pytest.approx([1e-3, 1e-3], rel=0.1)
    cfg = _cfg('tether.attachments=2')
    d = cfg.detumble
    cmd = two_point_command(cfg, s, pair, 20.0)
    # toward their spools: both winches at the low end of their full swing
    assert cmd.winch_tension_n == pytest.approx(0.5 * (d.mean_tension_n - d.tension_swing_n))
    assert cmd.winch2_tension_n == pytest.approx(cmd.winch_tension_n)
    # the control: at the single law's swing speed the same libration gets a twentieth of it
    slow = two_point_command(_cfg('tether.attachments=2', 'detumble.pair_swing_speed_mps=0.02'),
                             s, pair, 20.0)
    assert slow.winch_tension_n > 0.5 * d.mean_tension_n - 0.1 * d.tension_swing_n


def test_the_second_setpoint_is_saturated_and_routed_to_its_own_winch():
    limits = control_limits(Config())
    cmd, clipped = saturate(Command(np.zeros(3), np.zeros(3), 5.0, 1e6), limits)
    assert cmd.winch2_tension_n == limits['winch_setpoint_max_n'] and clipped['winch_clipped']
    one, _ = saturate(Command(np.zeros(3), np.zeros(3), 5.0), limits)
    assert one.winch2_tension_n is None

    class Run:
        time_s = 0.0
        sent: list = []

        def command(self, **kw):
            self.sent.append(kw)
            return {}

    run, commands = Run(), Commands(10.0)
    assert commands.winch(run, 7.0, second=True) == ''
    assert commands.winch(run, 6.0) == ''
    assert run.sent == [{'winch2_tension_n': 7.0}, {'winch_tension_n': 6.0}]


def test_the_second_winch_is_commanded_and_read_through_the_run():
    from tethernet_ros.capture.run import CaptureRun, RunStateError
    one = CaptureRun(_cfg('solver.duration_s=1'))
    one.launch()
    with pytest.raises(RunStateError, match='tether.attachments'):  # the control
        one.command(winch2_tension_n=5.0)
    assert one.tether2_state() is None
    run = CaptureRun(_cfg('solver.duration_s=1', 'tether.attachments=2'))
    run.launch()
    clipped = run.command(winch_tension_n=6.0, winch2_tension_n=1e6)
    assert clipped['winch_clipped']
    assert run.tether_state()['setpoint_n'] == 6.0
    assert run.tether2_state()['setpoint_n'] == run.control_limits['winch_setpoint_max_n']


def test_the_tether_state_message_carries_both_tethers():
    from tethernet_ros.interface import TETHER2_JOINT, TETHER_JOINT
    from tethernet_ros.logs.decode import joint_state
    from tethernet_ros.ros.bodies import tether_state
    both = joint_state(tether_state(1.5, 30.0, -0.1, 12.0, (31.0, 0.2, 9.0)))
    assert both.name == [TETHER_JOINT, TETHER2_JOINT]
    assert both.position.tolist() == [30.0, 31.0] and both.effort.tolist() == [12.0, 9.0]
    assert both.velocity.tolist() == [-0.1, 0.2]
    assert joint_state(tether_state(1.5, 30.0, -0.1, 12.0)).name == [TETHER_JOINT]


def _drift_3s(attachments: int) -> tuple[float, float, float]:
    """The net's flight on the tethers' brakes (3 s; no target, no contact, no closing, no
    thrust): the drift of the linear and angular momentum of chaser and net, and the
    smallest peak tension of the tethers."""
    from tethernet_ros.capture.run import CaptureRun
    run = CaptureRun(_cfg('solver.duration_s=3', 'towing.force_n=0', 'target.enabled=false',
                          'contact.self_enabled=false', 'closing.enabled=false',
                          'detumble.enabled=false', f'tether.attachments={attachments}'))
    run.launch()
    s = run.solver
    p0, h0 = s.momentum(), s.angular_momentum()
    while not run.finished:
        run.advance(run.stride)
    second = s.rig.tether2_state_now()
    peak = min(s.rig.tether_state[S_PEAK], second['peak_n'] if second else np.inf)
    return (float(np.linalg.norm(s.momentum() - p0)),
            float(np.linalg.norm(s.angular_momentum() - h0)), float(peak))


def test_two_tethers_keep_the_momentum_of_chaser_and_net_awake():
    """The awake solver with both tethers pulling (the brakes paying out): the momenta kept
    to round-off, as with one tether (with contact on, the contact's own round-off, about
    1e-3 kg m^2/s of 262 with one tether or two, hides it)."""
    p1, h1, _ = _drift_3s(1)
    p2, h2, peak = _drift_3s(2)
    assert peak > 0.0  # both tethers pulled
    scale_p = 0.17 * 10 * 30.0  # the blocks' launch momentum (kg m/s)
    assert p1 < 1e-12 * scale_p * 1e3 and p2 < 1e-12 * scale_p * 1e3
    assert h1 < 1e-10 * scale_p * 40 and h2 < 1e-10 * scale_p * 40
