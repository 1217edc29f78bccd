"""The GNC command intake (control/intake.py) without ROS (issue 30, item 3): a real run takes
what `Commands` hands it, and capture_node's control period is `Commands.update` before each record
interval (ros/stepping.py `_control`, with node.command_timeout_s and node.command_fallback). What
the run flies is read from its rig: the chaser's force and torque and the winch's setpoint."""
import math

import numpy as np
import pytest

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.control.intake import BUILTIN, ZERO, Commands
from tethernet_ros.ros import bodies

MISSION = 'config/default.yaml'
TIMEOUT_S = 0.05  # five record intervals of 10.5 ms: the fallback comes at the fifth period
FORCE_N, TORQUE_NM, WINCH_N = np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, -0.3]), 25.0


@pytest.fixture()
def run():
    """Launched, one record interval in, before closing (the built-in wrench is zero)."""
    r = CaptureRun(load_config(MISSION, ['solver.duration_s=2', 'detumble.enabled=false']))
    r.launch()
    r.advance(r.stride)
    return r


def closed_run() -> CaptureRun:
    """A run whose line counts as closed at its first record instant (closing.min_length_m past
    the line's 111 m loop) and whose detumble controller flies from then (towing.delay_s = 0):
    the built-in command then differs from `zero` in every part."""
    r = CaptureRun(load_config(MISSION, ['solver.duration_s=2', 'closing.min_length_m=1000',
                                         'towing.delay_s=0']))
    r.launch()
    r.close()
    r.advance(r.stride)
    assert r.detumble_start_s is not None
    return r


def flown(run) -> tuple[np.ndarray, np.ndarray, float]:
    """What the run applies now: force (N) and torque (N m), launcher frame; setpoint (N)."""
    rig = run.solver.rig
    return rig.force_n, rig.torque_nm, rig.winch_setpoint_n


def turn_chaser(run, angle_rad: float) -> np.ndarray:
    """The chaser turned to `angle_rad` about launcher z; the rotation the node passes
    (ros/node.py `_chaser_rotation`: body to launcher)."""
    rig = run.solver.rig
    rig.chaser[6:10] = [math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)]  # w x y z
    return bodies.body_state(rig.chaser, rig.chaser_params).rotation


def periods_until_stale(run, commands, fallback, received_s, held) -> None:
    """Control periods, each followed by a record interval, while the command received at
    `received_s` is not older than TIMEOUT_S: nothing times out and `held` (force, torque,
    setpoint; None: not checked) is flown. Returns after the period that finds it stale."""
    timed_out = commands.counts['timed_out']
    while True:
        commands.update(run, TIMEOUT_S, fallback, np.eye(3))
        if run.time_s - received_s > TIMEOUT_S:
            return
        assert commands.counts['timed_out'] == timed_out
        for value, want in zip(flown(run), held, strict=True):
            assert want is None or np.array_equal(value, want)
        run.advance(run.stride)


@pytest.mark.parametrize('fallback', [BUILTIN, ZERO])
def test_each_command_falls_back_on_its_own_after_the_timeout(fallback):
    """The wrench, sent two periods before the winch setpoint, times out first: with `zero`
    no force and no torque, with `builtin` the detumble controller's; the winch keeps its
    setpoint until it times out too: with `zero` the mission's setpoint (held: the built-in
    controller does not take over), with `builtin` the controller's."""
    run = closed_run()
    setpoint_n = run.cfg.tether.tension_setpoint_n
    commands = Commands(setpoint_n)  # as capture_node builds it
    builtin = flown(run)
    assert builtin[0].any() and builtin[1].any() and builtin[2] not in (setpoint_n, WINCH_N)
    assert commands.wrench(run, 'launcher', FORCE_N, TORQUE_NM, np.eye(3)) == ''
    wrench_s = run.time_s
    for _ in range(2):
        commands.update(run, TIMEOUT_S, fallback, np.eye(3))
        assert np.array_equal(flown(run)[0], FORCE_N) and run.commanded
        run.advance(run.stride)
    assert commands.winch(run, WINCH_N) == ''
    winch_s = run.time_s
    periods_until_stale(run, commands, fallback, wrench_s, (FORCE_N, TORQUE_NM, WINCH_N))
    assert commands.counts['timed_out'] == 1
    force, torque, winch = flown(run)
    assert winch == WINCH_N and run.commanded  # the winch command is still fresh
    if fallback == ZERO:
        assert not force.any() and not torque.any()
    else:
        assert force.any() and not np.array_equal(force, FORCE_N)
        assert torque.any() and not np.array_equal(torque, TORQUE_NM)
        run.release_command()  # the built-in wrench with the winch command: unchanged
        run.command(winch_tension_n=WINCH_N)
        for value, want in zip(flown(run), (force, torque, winch), strict=True):
            assert np.array_equal(value, want)
    run.advance(run.stride)
    periods_until_stale(run, commands, fallback, winch_s,
                        flown(run) if fallback == ZERO else (None, None, WINCH_N))
    assert commands.counts['timed_out'] == 2
    force, torque, winch = flown(run)
    if fallback == ZERO:
        assert not force.any() and not torque.any() and winch == setpoint_n
        assert run.commanded  # a command of zero, held
        run.advance(run.stride)
        commands.update(run, TIMEOUT_S, fallback, np.eye(3))
        assert not flown(run)[0].any() and flown(run)[2] == setpoint_n
    else:
        assert not run.commanded and winch not in (setpoint_n, WINCH_N)
        run.release_command()  # what the run flies without commands, now: the same
        for value, want in zip(flown(run), (force, torque, winch), strict=True):
            assert np.array_equal(value, want)


def test_a_body_frame_wrench_turns_with_the_chaser(run):
    """Worked by hand: turned 90 deg about z, the chaser's body x is launcher y and its body y
    launcher -x; turned 180 deg, body x is -x and body y is -y. A held body-frame wrench is
    turned again at every control period; a launcher-frame one is not."""
    rig, commands = run.solver.rig, Commands(run.cfg.tether.tension_setpoint_n)
    atol = 1e-12  # cos and sin of 45 deg rounded (1e-16) times the 3 N force
    assert commands.wrench(run, 'chaser', [3.0, 0.0, 0.0], [0.0, 2.0, 0.0],
                           turn_chaser(run, math.pi / 2)) == ''
    assert np.allclose(rig.force_n, [0.0, 3.0, 0.0], rtol=0, atol=atol)
    assert np.allclose(rig.torque_nm, [-2.0, 0.0, 0.0], rtol=0, atol=atol)
    commands.update(run, TIMEOUT_S, BUILTIN, turn_chaser(run, math.pi))
    assert np.allclose(rig.force_n, [-3.0, 0.0, 0.0], rtol=0, atol=atol)
    assert np.allclose(rig.torque_nm, [0.0, -2.0, 0.0], rtol=0, atol=atol)
    assert commands.wrench(run, 'launcher', [3.0, 0.0, 0.0], [0.0, 2.0, 0.0],
                           turn_chaser(run, math.pi / 2)) == ''
    commands.update(run, TIMEOUT_S, BUILTIN, turn_chaser(run, math.pi))
    assert np.array_equal(rig.force_n, [3.0, 0.0, 0.0])
    assert np.array_equal(rig.torque_nm, [0.0, 2.0, 0.0])


def test_clipping_is_counted_per_command_received_and_held_through_resends(run):
    """Every command received past a limit counts once: the first, the same one sent again,
    one sent after a fallback. The node's own re-sends of a held command (a body-frame wrench
    turned at each period, a fresh part sent again by the `builtin` fallback) stay saturated
    and add nothing: it is still that one command (a turn keeps a vector's length, and the
    limits are the run's, fixed), so 60 periods of one clipped wrench count 1
    (test_gnc_ros::test_commands_are_checked_counted_and_time_out)."""
    lim, commands = run.control_limits, Commands(run.cfg.tether.tension_setpoint_n)
    counts = commands.counts
    force_body, torque_body = [0.0, 100.0, 0.0], [0.0, 0.0, 25.0]  # past 40 N and 10 N m

    def clipped() -> tuple[int, int, int]:
        return counts['force_clipped'], counts['torque_clipped'], counts['winch_clipped']

    def saturated(rotation) -> bool:
        """The held wrench flown at its limits, along the turned body y and z."""
        return (np.allclose(run.solver.rig.force_n, lim['max_force_n'] * rotation[:, 1])
                and np.allclose(run.solver.rig.torque_nm, lim['max_torque_nm'] * rotation[:, 2]))

    assert commands.winch(run, 1e3) == ''
    winch_s = run.time_s
    assert flown(run)[2] == lim['winch_setpoint_max_n'] and clipped() == (0, 0, 1)
    rotation = turn_chaser(run, math.pi / 2)
    assert commands.wrench(run, 'chaser', force_body, torque_body, rotation) == ''
    assert clipped() == (1, 1, 1) and saturated(rotation)
    for k in range(1, 4):  # held and turned: still saturated, still one command
        rotation = turn_chaser(run, math.pi / 2 + 0.3 * k)
        commands.update(run, TIMEOUT_S, BUILTIN, rotation)
        assert clipped() == (1, 1, 1) and saturated(rotation)
        run.advance(run.stride)
    assert commands.wrench(run, 'chaser', force_body, torque_body, rotation) == ''
    assert clipped() == (2, 2, 1)  # sent again: counted again
    while counts['timed_out'] == 0:  # the winch times out, the wrench is fresh: sent again
        commands.update(run, TIMEOUT_S, BUILTIN, rotation)
        assert clipped() == (2, 2, 1) and saturated(rotation)
        run.advance(run.stride)
    assert run.time_s - winch_s > TIMEOUT_S
    assert flown(run)[2] == run.cfg.tether.tension_setpoint_n  # the winch back to built-in
    assert commands.winch(run, 1e3) == ''  # after its fallback
    assert clipped() == (2, 2, 2) and flown(run)[2] == lim['winch_setpoint_max_n']
