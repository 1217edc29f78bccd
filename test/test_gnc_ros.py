"""The GNC interface of capture_node over DDS: state topics, commands, lockstep, the live
view's frames (docs/gnc.md; the example GNC node: test_gnc_example.py). The real node from
its console entry point; bags read back with mcap-ros2-support's decoder."""
import asyncio
import base64
import json
import math
import re
import signal
import struct
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from tethernet_ros.interface import (
    CHASER_ODOM,
    CHASER_WRENCH,
    CLOCK,
    CLOSING_LINE_STATE,
    DIAGNOSTICS,
    LAUNCH,
    RESET,
    STEP,
    TARGET_ODOM,
    TARGET_RELATIVE,
    TETHER_STATE,
    WINCH_TENSION,
    resolved,
)
from tethernet_ros.live.streamer import TRANSFORMS_TOPIC

from conftest import CONFIG_DIR
from ros_harness import Client, NodeProcess, diagnostic_values, fresh_domain_id

MISSION = CONFIG_DIR / 'default.yaml'
STATE_TOPICS = [resolved(t) for t in (TARGET_ODOM, CHASER_ODOM, TETHER_STATE,
                                      CLOSING_LINE_STATE)]


def _t(msg) -> float:
    stamp = msg.header.stamp if hasattr(msg, 'header') else msg.clock
    return stamp.sec + 1e-9 * stamp.nanosec


def _commands(diag: DiagnosticArray) -> dict:
    status = next(s for s in diag.status if s.name.endswith('commands'))
    return {kv.key: kv.value for kv in status.values}


class Node:
    """A capture_node in its own domain with its own log directory, and a client."""

    def __init__(self, *overrides):
        self.domain = fresh_domain_id()
        self.logs = Path(tempfile.mkdtemp(prefix='tethernet_test_gnc_'))
        self.process = NodeProcess(MISSION, f'log.directory:={self.logs}', *overrides,
                                   domain_id=self.domain)
        self.client = Client(self.domain)
        try:
            self.client.call(Trigger, resolved(RESET), timeout=60.0)  # waits for the node
            self.wrench = self.client.node.create_publisher(
                WrenchStamped, resolved(CHASER_WRENCH), 10)
            self.winch = self.client.node.create_publisher(Float64, resolved(WINCH_TENSION), 10)
            self._wait_matched()
        except BaseException:  # a node that never came up is not left running
            self.client.close()
            self.process.stop(signal.SIGKILL)
            raise

    def _wait_matched(self, timeout=15.0):
        deadline = time.monotonic() + timeout
        while not (self.wrench.get_subscription_count() and self.winch.get_subscription_count()):
            assert time.monotonic() < deadline, 'the node never subscribed to its commands'
            time.sleep(0.01)  # polling the graph: no event exists for a match

    def trigger(self, name):
        return self.client.call(Trigger, resolved(name))

    def send_wrench(self, frame, force, torque=(0.0, 0.0, 0.0)):
        msg = WrenchStamped()
        msg.header.frame_id = frame
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, force)
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = map(float, torque)
        self.wrench.publish(msg)

    def send_winch(self, tension_n):
        self.winch.publish(Float64(data=float(tension_n)))

    def close(self):
        self.client.close()
        code = self.process.stop()
        assert code == 0, self.process.output()

    def bag(self) -> dict:
        """Topic -> [(log time ns, plain decoded message)] of the node's one run log."""
        (path,) = self.logs.glob('*/*.mcap')
        out: dict = {}
        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
                out.setdefault(channel.topic, []).append((message.log_time, _plain(msg)))
        return out


def _plain(value):
    """A decoded message as nested tuples of its field values (exact comparison)."""
    slots = getattr(type(value), '__slots__', None)
    if slots:
        return tuple(_plain(getattr(value, s)) for s in slots)
    if isinstance(value, (list, tuple)):
        return tuple(_plain(v) for v in value)
    return value


def _bits(value):
    """`value` (a _plain message, or lists of them) with every float as its IEEE 754 bits:
    "bit-identical" taken literally, and a NaN (`~/metrics` carries them for 'not measured')
    equal to itself."""
    if isinstance(value, (list, tuple)):
        return tuple(_bits(v) for v in value)
    if isinstance(value, float):
        return struct.pack('<d', value)
    return value


# -- the state topics in a simulated run's bag ------------------------------------------------

def test_a_simulated_bag_carries_the_state_topics_as_the_node_publishes_them(tmp_path):
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.config import load_config
    from tethernet_ros.ros.export import simulate_logged
    result, _ = simulate_logged(CaptureRun(load_config(MISSION, ['solver.duration_s=6.5'])),
                                tmp_path / 'run')
    with open(tmp_path / 'run' / 'run_0.mcap', 'rb') as fh:  # mcap-ros2-support, no rclpy
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        state = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            if channel.topic in STATE_TOPICS:
                state.setdefault(channel.topic, []).append(msg)
    assert {t: len(m) for t, m in state.items()} == dict.fromkeys(STATE_TOPICS,
                                                                  len(result.time_s))
    k = -1
    target, chaser = (state[resolved(n)][k] for n in (TARGET_ODOM, CHASER_ODOM))
    assert (target.child_frame_id, chaser.child_frame_id) == ('target', 'chaser')
    p, q = target.pose.pose.position, target.pose.pose.orientation
    assert [p.x, p.y, p.z] == pytest.approx(result.target_states[k][0:3].tolist(), abs=1e-12)
    assert [q.w, q.x, q.y, q.z] == pytest.approx(result.target_states[k][6:10].tolist(),
                                                 abs=1e-12)
    tether, line = (state[resolved(n)][k] for n in (TETHER_STATE, CLOSING_LINE_STATE))
    rig = result.rig_history[k]
    assert tether.name == ['main_tether'] and tether.position[0] == rig['tether_paid_out_m']
    assert tether.effort[0] == rig['tether_tension_n']
    assert line.name == ['closing_line'] and line.effort[0] == rig['closing_tension_n']
    assert line.position[0] == rig['closing_rest_length_m'] < 20.0  # the line has closed


# -- log.extra_topics changed between runs --------------------------------------------------------

PROBE_A, PROBE_B = '/tethernet_test/probe_a', '/tethernet_test/probe_b'


def _bag_of(path: Path) -> dict:
    """Topic -> [decoded message] of one run log directory."""
    (mcap,) = path.glob('*.mcap')
    out: dict = {}
    with open(mcap, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(msg)
    return out


def _stepped_to_end(node: Node, publish) -> None:
    """Launch, publish, and step the lockstep run until it has finished."""
    assert node.trigger(LAUNCH).success
    publish()
    while 'finished' not in (answer := node.trigger(STEP)).message:
        assert answer.success, answer.message


def test_a_recorded_topic_changed_at_reset_is_logged_from_the_next_run_and_the_old_one_not():
    """log.extra_topics changed between runs: the new run's bag has the newly listed topic
    and not the one dropped, whose subscription stays (destroying it while the executor
    waited on it crashed rclpy's wait set) but whose messages are no longer taken; without
    that check they would reach the winch as commands."""
    node = Node('node.lockstep:=true', 'solver.duration_s:=0.5', 'node.step_periods:=5',
                f'log.extra_topics:={PROBE_A}:std_msgs/msg/Float64')
    try:
        pubs = {t: node.client.node.create_publisher(Float64, t, 10) for t in (PROBE_A, PROBE_B)}

        def wait_matched(topic):
            deadline = time.monotonic() + 15.0
            while not pubs[topic].get_subscription_count():
                assert time.monotonic() < deadline, f'the node never subscribed to {topic}'
                time.sleep(0.01)  # polling the graph: no event exists for a match

        wait_matched(PROBE_A)
        _stepped_to_end(node, lambda: pubs[PROBE_A].publish(Float64(data=1.0)))
        result = node.client.set_parameter('log.extra_topics', f'{PROBE_B}:std_msgs/msg/Float64')
        assert result.successful, result.reason
        assert node.trigger(RESET).success
        wait_matched(PROBE_B)
        _stepped_to_end(node, lambda: (pubs[PROBE_A].publish(Float64(data=2.0)),
                                       pubs[PROBE_B].publish(Float64(data=3.0))))
    finally:
        node.close()
    first, second = (_bag_of(p) for p in sorted(d for d in node.logs.iterdir() if d.is_dir()))
    assert [m.data for m in first[PROBE_A]] == [1.0] and PROBE_B not in first
    assert [m.data for m in second[PROBE_B]] == [3.0] and PROBE_A not in second
    assert resolved(WINCH_TENSION) not in second  # no command taken from it


# -- state topics, step, commands -------------------------------------------------------------

@pytest.fixture(scope='module')
def lockstep():
    node = Node('node.lockstep:=true', 'node.diagnostics_rate_hz:=20.0')
    yield node
    node.close()


def test_lockstep_publishes_state_when_stepped_and_answers_when_done(lockstep):
    c = lockstep.client
    odom = {name: c.subscribe(Odometry, resolved(name)) for name in (TARGET_ODOM, CHASER_ODOM)}
    lines = {name: c.subscribe(JointState, resolved(name))
             for name in (TETHER_STATE, CLOSING_LINE_STATE)}
    clock = c.subscribe(Clock, CLOCK)
    diag = c.subscribe(DiagnosticArray, DIAGNOSTICS)
    refused = lockstep.trigger(STEP)
    assert not refused.success and 'launch' in refused.message
    assert lockstep.trigger(LAUNCH).success
    start = odom[TARGET_ODOM].wait_for(lambda m: next((x for x in m if _t(x) == 0.0), None))
    assert start.header.frame_id == 'launcher' and start.child_frame_id == 'target'
    w = start.twist.twist.angular
    assert math.degrees(math.sqrt(w.x ** 2 + w.y ** 2 + w.z ** 2)) == pytest.approx(15.0,
                                                                                     rel=1e-6)
    n = len(clock.messages)
    answer = lockstep.trigger(STEP)
    assert answer.success
    t1 = float(answer.message.split()[2])  # to the microsecond
    assert t1 > 0.0
    # no step, no time: after the answer, the last clock says t1 (the period's state is out)
    last = clock.wait_for(lambda m: next((x for x in m[n:] if abs(_t(x) - t1) < 1e-6), None))
    assert _t(last) == pytest.approx(0.01, abs=0.001)
    for collector in (*odom.values(), *lines.values()):
        msg = collector.wait_for(lambda m: next((x for x in m if abs(_t(x) - t1) < 1e-6), None))
        assert msg.header.frame_id == 'launcher'
        if isinstance(msg, JointState):  # every array filled (rosbags reads it)
            assert len(msg.name) == len(msg.position) == len(msg.velocity) == len(msg.effort) == 1
    chaser = odom[CHASER_ODOM].messages[-1]
    assert chaser.child_frame_id == 'chaser'
    assert chaser.twist.twist.linear.x < 0.0  # the launch recoil, in body axes
    tether = lines[TETHER_STATE].messages[-1]
    assert tether.name == ['main_tether'] and tether.position[0] > 0.0
    # no step, no time: over two diagnostics periods without a step (three more diagnostics:
    # the first may have left before the answer), nothing is stamped later than t1 and the
    # node's own diagnostics say t1
    n_diag = len(diag.messages)
    quiet = diag.wait_for(lambda m: len(m) >= n_diag + 3 and m[-1])
    for collector in (clock, *odom.values(), *lines.values()):
        assert max(_t(x) for x in collector.messages) <= t1 + 1e-6  # t1 to the microsecond
    assert _sim_time_s(quiet) == pytest.approx(t1, abs=1e-4)  # printed to 0.1 ms


def test_commands_are_checked_counted_and_time_out(lockstep):
    c = lockstep.client
    diag = c.subscribe(DiagnosticArray, DIAGNOSTICS)
    # a run of its own (the counters start at zero), whatever ran on the node before
    assert lockstep.trigger(RESET).success and lockstep.trigger(LAUNCH).success
    assert lockstep.client.set_parameter('node.step_periods', 60).successful  # 0.6 s > 0.5
    lockstep.send_wrench('launcher', (1.0, math.nan, 0.0))
    lockstep.send_wrench('world', (1.0, 0.0, 0.0))
    lockstep.send_winch(math.inf)
    lockstep.send_wrench('chaser', (1e6, 0.0, 0.0), (0.0, 0.0, 1e6))  # saturated
    lockstep.send_winch(-5.0)  # below the setpoint range: clipped
    assert lockstep.trigger(STEP).success  # takes every command sent before it
    counts = _commands(diag.wait_for(lambda m: next(
        (d for d in reversed(m) if int(_commands(d)['timed_out']) >= 2), None)))
    assert counts['rejected_not_finite'] == '2' and counts['rejected_frame'] == '1'
    assert counts['force_clipped'] == '1' and counts['torque_clipped'] == '1'
    assert counts['winch_clipped'] == '1' and counts['timed_out'] == '2'
    assert lockstep.client.set_parameter('node.step_periods', 1).successful


# -- bit-identical lockstep runs ---------------------------------------------------------------

STEPS, STEP_PERIODS = 70, 10
# the sensor's biases raised to ten times its white noise (std per axis; config/default.yaml has
# 0.05 m, 0.01 rad, 0.01 m/s, 0.002 rad/s of noise), so that each is seen beyond the noise of
# a 70-sample mean (_check_the_sensor); the noise stays the mission's
SENSOR_BIAS = {'position_bias_m': 0.5, 'attitude_bias_rad': 0.1, 'velocity_bias_mps': 0.1,
               'rate_bias_rad_s': 0.02}
SCRIPTED = ('node.lockstep:=true', f'node.step_periods:={STEP_PERIODS}',
            'solver.duration_s:=20.0', 'sensors.enabled:=true', 'node.diagnostics_rate_hz:=20.0',
            *(f'sensors.{k}:={v}' for k, v in SENSOR_BIAS.items()))


def _script(k: int) -> tuple[tuple | None, float]:
    """Step k's commands: a wrench (frame, force, torque) or None, and a winch setpoint (N)."""
    wrench = (('launcher', (0.0, 4.0 * math.sin(0.1 * k), 2.0), (0.0, 0.0, 0.5)) if k % 3 == 0
              else ('chaser', (0.0, 0.0, 3.0), (0.2, 0.0, 0.0)) if k % 3 == 1 else None)
    return wrench, 8.0 + 4.0 * math.cos(0.2 * k)


def _scripted_run(results: dict, key: str, commanded: bool = True) -> None:
    """A lockstep run of STEPS steps of STEP_PERIODS periods (7.3 s: deployment, closing, and
    the winch in tension control at the end), driven by _script (or by nothing). A topic and
    a service are separate channels: before each step the node's diagnostics show every
    command sent received, so the step takes them all."""
    node = Node(*SCRIPTED)
    diag = node.client.subscribe(DiagnosticArray, DIAGNOSTICS)
    sent = {'wrench_received': 0, 'winch_received': 0}

    def received(m):
        return m and all(int(_commands(m[-1])[c]) >= n for c, n in sent.items())
    try:
        assert node.trigger(LAUNCH).success
        for k in range(STEPS):
            if commanded:
                wrench, winch_n = _script(k)
                if wrench is not None:
                    node.send_wrench(*wrench)
                    sent['wrench_received'] += 1
                node.send_winch(winch_n)
                sent['winch_received'] += 1
                diag.wait_for(received)
            assert node.trigger(STEP).success
    finally:
        node.close()
    results[key] = node.bag()


def _y_m(bag: dict) -> float:
    """The chaser's last position y (m, launcher frame)."""
    return bag[resolved(CHASER_ODOM)][-1][1][2][0][0][1]


def test_two_lockstep_runs_with_the_same_commands_give_bit_identical_bags():
    results: dict = {}
    runs = [threading.Thread(target=_scripted_run, args=(results, k, k != 'none'))
            for k in ('a', 'b', 'none')]
    for r in runs:
        r.start()
    for r in runs:
        r.join(timeout=600)
    a, b = results['a'], results['b']
    compared = STATE_TOPICS + [resolved(t) for t in ('~/blocks/state', '~/metrics',
                                                     CHASER_WRENCH, WINCH_TENSION,
                                                     TARGET_RELATIVE)] + [CLOCK]
    for topic in compared:
        assert len(a[topic]) > 0, topic
        assert _bits(a[topic]) == _bits(b[topic]), topic  # every stamp and value, exactly
    assert len(a[resolved(WINCH_TENSION)]) == STEPS  # every command received is in the bag
    assert len(a[resolved(CHASER_WRENCH)]) == 47
    (sec, nanosec), _ = a[resolved(CHASER_ODOM)][-1][1][0]
    assert sec + 1e-9 * nanosec == pytest.approx(STEPS * STEP_PERIODS * 0.0104, rel=0.01)
    _check_the_winch_took_the_setpoints(a)
    # the wrenches acted: the launcher-frame force y (4 sin(0.1 k) N on the 500 kg chaser for
    # every third step of 0.1043 s) moves a free body 18.2 mm sideways by the end (summed by
    # hand from _script); against the run without commands (whose y is not 0: the net and the
    # tether pull sideways too). Within 10 %: the tether's lateral pull on the offset (about
    # T / L = 10 N / 40 m per m) changes it by (T / (L m)) t^2 / 2, under 3 %, and the
    # chaser-frame force tilts into y by the chaser's roll (under 0.02 rad: 0.06 N of 3 N)
    assert _y_m(a) - _y_m(results['none']) == pytest.approx(0.0182, rel=0.1)  # 17.6 mm measured
    _check_the_sensor(a)


def _check_the_winch_took_the_setpoints(bag: dict) -> None:
    """Once the line has closed, the main tether's paid-out rate is the winch's law about the
    setpoint the step was commanded (docs/gnc.md: winch_speed clip((T - T_set) / T_set, -1, 1),
    the rest length's rate that speed over 1 + T / EA), to rounding: not the mission's 10 N,
    not the built-in controller's."""
    from tethernet_ros.config import load_config
    cfg = load_config(MISSION).tether
    ea_n = cfg.modulus_pa * math.pi * cfg.diameter_m ** 2 / 4
    setpoints = bag[resolved(WINCH_TENSION)]  # (the time it arrived: the step's start, value)
    closed = [log_ns for log_ns, m in bag[resolved('~/metrics')]
              if dict(zip(m[1], m[2]))['closed'] == 1.0]
    checked = 0
    for log_ns, m in bag[resolved(TETHER_STATE)]:
        if log_ns <= closed[0]:  # the closing period itself ended on the brake
            continue
        set_n = [value for ns, (value,) in setpoints if ns < log_ns][-1]
        tension_n, rate_mps = m[4][0], m[3][0]
        assert tension_n < cfg.tension_limit_n  # not slipping
        law = cfg.winch_speed_mps * min(1.0, max(-1.0, (tension_n - set_n) / set_n))
        assert rate_mps == pytest.approx(law / (1.0 + tension_n / ea_n), abs=1e-9), log_ns
        checked += 1
    # the line closes at 5.28 s: 195 of the 700 periods are in tension control
    assert checked > 150


def _rotation(q) -> np.ndarray:
    """The rotation matrix of quaternion q (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _check_the_sensor(bag: dict) -> None:
    """sensors.*: every 10 periods (10 Hz), 0.1 s late, around the truth by the run's biases
    (SENSOR_BIAS, drawn once) plus the mission's white noise."""
    from scipy.spatial.transform import Rotation

    from tethernet_ros.config import load_config
    cfg = load_config(MISSION, [f'sensors.{k}={v}' for k, v in SENSOR_BIAS.items()])
    s = cfg.sensors
    measured = bag[resolved(TARGET_RELATIVE)]
    truth = {m[0][0]: (m[2][0], m[3][0]) for _, m in bag[resolved(TARGET_ODOM)]}
    chaser = {m[0][0]: (m[2][0], m[3][0]) for _, m in bag[resolved(CHASER_ODOM)]}
    clock_ns = [ns for ns, _ in bag[CLOCK]]
    period_s = (clock_ns[1] - clock_ns[0]) * 1e-9  # one control period (0.0104 s)
    # a sample every round(1 / (10 Hz * period)) = 10 periods from t = 0 (periods 0 to 690;
    # the one at 700 is not out by the end)
    assert len(measured) == STEPS * STEP_PERIODS // 10
    errors = []
    for log_ns, m in measured:
        (sec, nanosec), frame = m[0]
        assert (frame, m[1]) == ('chaser', 'target')
        # its latency: published at the first period end at least latency_s after its stamp
        assert s.latency_s <= (log_ns - (sec * 10**9 + nanosec)) * 1e-9 < s.latency_s + period_s
        ((p_t, q_t), (v_t, w_t)), ((p_c, q_c), (v_c, _)) = truth[(sec, nanosec)], \
            chaser[(sec, nanosec)]
        r_c, r_t = _rotation(q_c), _rotation(q_t)
        (p, q), (v, w) = m[2][0], m[3][0]
        attitude = (Rotation.from_quat(q) * (Rotation.from_quat(q_c).inv()
                                             * Rotation.from_quat(q_t)).inv()).as_rotvec()
        errors.append(np.concatenate([
            np.array(p) - r_c.T @ (np.array(p_t) - np.array(p_c)), attitude,
            np.array(v) - r_c.T @ (r_t @ np.array(v_t) - r_c @ np.array(v_c)),
            np.array(w) - np.array(w_t)]))
        assert m[2][1][0] == pytest.approx(s.position_noise_m ** 2)  # the white noise's variance
    errors = np.array(errors)
    noise = np.repeat([s.position_noise_m, s.attitude_noise_rad, s.velocity_noise_mps,
                       s.rate_noise_rad_s], 3)
    # the biases as the sensor draws them (control/sensor.RelativeSensor: seeded by run.seed and
    # sensors.seed, the first 12 normals, per axis: position, attitude, velocity, rate)
    bias = np.random.default_rng([cfg.run.seed, s.seed]).normal(0.0, 1.0, 12) * np.repeat(
        [s.position_bias_m, s.attitude_bias_rad, s.velocity_bias_mps, s.rate_bias_rad_s], 3)
    n = len(errors)
    # the mean error is the bias: the mean of n white samples has std sigma / sqrt(n), 4 of it
    # (6e-5 per axis to fail by chance); each bias is many times that (SENSOR_BIAS)
    assert np.all(np.abs(errors.mean(axis=0) - bias) < 4 * noise / math.sqrt(n)), \
        (errors.mean(axis=0), bias)
    # the spread is the white noise: a sample std of n = 70 has a relative std 1 / sqrt(2 n)
    # = 8.5 %, and +-40 % is over 4.5 of it
    spread = errors.std(axis=0)
    assert np.all((0.6 * noise < spread) & (spread < 1.4 * noise)), spread / noise


# -- robustness ---------------------------------------------------------------------------------

BURST = 40  # bad commands sent at once, five at a time: dozens within one 2 s warning throttle
# the node's warning for a refused command: its wall-clock stamp and the refusals so far
WARNED = re.compile(r'\[WARN\] \[(\d+\.\d+)\] \[tethernet_capture\]: .*\((\d+) refused so far\)')


def _sim_time_s(diag) -> float:
    return float(diagnostic_values(diag)['sim_time_s'])


def test_bad_commands_and_a_10_khz_flood_leave_the_node_alive_stepping_and_counting():
    node = Node('node.diagnostics_rate_hz:=20.0')
    try:
        c = node.client
        diag = c.subscribe(DiagnosticArray, DIAGNOSTICS)  # (only it: the client keeps up)
        node.send_wrench('launcher', (1.0, 0.0, 0.0))  # before launch: refused
        # a topic and a service are separate channels: the launch must wait until the node
        # has taken that wrench, or under load the launch can overtake it
        diag.wait_for(lambda m: next((d for d in reversed(m)
                                      if int(_commands(d)['wrench_received']) >= 1), None),
                      timeout=30.0)
        assert node.trigger(LAUNCH).success
        node.send_wrench('launcher', (math.nan, 0.0, 0.0))
        node.send_wrench('launcher', (0.0, 0.0, 0.0), (math.inf, 0.0, 0.0))
        node.send_wrench('base_link', (1.0, 0.0, 0.0))
        node.send_winch(math.nan)
        node.send_wrench('launcher', (500.0, 0.0, 0.0))  # beyond chaser.max_force_n
        node.send_winch(1e4)                            # beyond the setpoint range

        def counted(wrenches):
            return lambda m: next((_commands(d) for d in reversed(m)
                                   if int(_commands(d)['winch_received']) >= 2
                                   and int(_commands(d)['wrench_received']) >= wrenches), None)
        before = diag.wait_for(counted(5), timeout=30.0)
        assert before['rejected_state'] == '1' and before['rejected_not_finite'] == '3'
        assert before['rejected_frame'] == '1' and before['force_clipped'] == '1'
        assert before['winch_clipped'] == '1'
        # dozens of bad commands at once, five at a time: each five sent once the node has
        # taken the last (a node behind its real-time factor takes commands slowly, and the
        # subscription's depth of 10 would drop some); each is refused and counted
        start = time.perf_counter()
        for k in range(0, BURST, 5):
            for j in range(k, k + 5):
                node.send_wrench('base_link' if j % 2 else 'launcher', (math.nan, 0.0, 0.0))
            burst = diag.wait_for(counted(5 + k + 5), timeout=30.0)
        burst_s = time.perf_counter() - start  # the node refused them all within it
        assert int(burst['rejected']) == int(before['rejected']) + BURST
        # the flood: 20 000 valid wrenches at 10 kHz (paced on the clock, not slept), 2 s: some
        # 40 diagnostics periods, of which the client receives a few while it floods
        msg = WrenchStamped()
        msg.header.frame_id = 'launcher'
        msg.wrench.force.y = 1.0
        n_diag = len(diag.messages)
        start, sent = time.perf_counter(), 0
        while sent < 20_000:
            if time.perf_counter() >= start + sent * 1e-4:
                node.wrench.publish(msg)
                sent += 1
            else:  # the GIL to the client's executor between publishes: it receives meanwhile
                time.sleep(0)
        flood_s = time.perf_counter() - start
        # diagnostics received during the flood, published once the node had taken some of
        # its wrenches: the node's own view of the flood's window
        taken = int(burst['wrench_received'])
        window = [d for d in diag.messages[n_diag:]
                  if int(_commands(d)['wrench_received']) > taken]
        print(f'flood: {sent} sent in {flood_s:.3f} s; {len(window)} diagnostics in it, '
              f'simulated time {[_sim_time_s(d) for d in window[::max(1, len(window) // 5)]]}')
        # the flood's rate: the pacing holds 10 kHz while a publish costs under 100 us (about
        # 20 us measured); at half of it, it is still 50 commands per 100 Hz control period
        assert sent / flood_s > 5e3, flood_s
        # the node stepped through it: simulated time moved between two of its diagnostics
        assert len(window) >= 2, len(window)
        assert _sim_time_s(window[-1]) > _sim_time_s(window[0]), [_sim_time_s(d) for d in window]
        # alive and stepping after it
        t_flood = _sim_time_s(window[-1])
        after = _commands(diag.wait_for(lambda m: _sim_time_s(m[-1]) > t_flood + 0.5 and m[-1],
                                        timeout=30.0))
        assert node.process.proc.poll() is None
        assert after['rejected'] == burst['rejected']  # the flood's commands were all valid
        print(f'{int(after["wrench_received"]) - taken} of the flood taken (the rest dropped '
              'by the subscription\'s depth of 10)')
    finally:
        node.close()
    # the refusals' warnings are throttled (ros/node.py: at most one every 2 s): successive
    # ones at least 2 s apart on the node's own stamps, less 0.1 s for a loaded machine
    # preempting the node between the throttle's check and the stamp
    warned = [(float(at), int(n)) for at, n in WARNED.findall(node.process.output())]
    assert warned and np.all(np.diff([at for at, _ in warned]) > 2.0 - 0.1), warned
    # the burst's refusals (the 6th to the 45th) came within burst_s (under 2 s unloaded): as
    # many warnings as 2 s periods begun in it
    in_burst = [n for _, n in warned if n > int(before['rejected'])]
    assert len(in_burst) <= 1 + burst_s / (2.0 - 0.1), (warned, burst_s)


# -- the example GNC node ------------------------------------------------------------------------

SPAN_S = 40.0
TOWED = ('node.lockstep:=true', f'solver.duration_s:={SPAN_S}', 'detumble.enabled:=false',
         'tether.winch_speed_mps:=3.0', 'node.markers_rate_hz:=1.0', 'node.blocks_rate_hz:=1.0')


def _rates_deg_s(bag: dict) -> np.ndarray:
    """(k, 2): simulated time (s) and the target's rate (deg/s) from the bag's odometry."""
    out = []
    for _, msg in bag[resolved(TARGET_ODOM)]:
        (sec, nanosec), _ = msg[0]
        w = msg[3][0][1]  # twist.twist.angular
        out.append((sec + 1e-9 * nanosec, math.degrees(math.sqrt(sum(c * c for c in w)))))
    return np.array(out)


def stepped_alone(results: dict, key: str, *overrides: str) -> None:
    """A lockstep run stepped to its end with no GNC node; its bag as results[key]."""
    node = Node(*overrides, 'node.step_periods:=100')
    try:
        assert node.trigger(LAUNCH).success
        # 100 periods a call: under a loaded machine more than the client's default 15 s
        while 'finished' not in (answer := node.client.call(Trigger, resolved(STEP),
                                                            timeout=300.0)).message:
            assert answer.success, answer.message
    finally:
        node.close()
    results[key] = node.bag()


def _commands_in_bag(diag) -> dict:
    """The commands status of a _plain DiagnosticArray from a bag: its key-values."""
    _, statuses = diag
    (values,) = [s[4] for s in statuses if s[1].endswith('commands')]
    return dict(values)


# -- the live view's frame transforms ------------------------------------------------------------

async def _first_transforms(port: int):
    """The advertised channel and the first message of the transforms channel."""
    import websockets
    async with websockets.connect(f'ws://127.0.0.1:{port}',
                                  subprotocols=['foxglove.sdk.v1']) as ws:
        while True:
            frame = await ws.recv()
            if isinstance(frame, str):
                message = json.loads(frame)
                if message['op'] == 'advertise':
                    channel = next(c for c in message['channels']
                                   if c['topic'] == TRANSFORMS_TOPIC)
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': 0, 'channelId': channel['id']}]}))
            elif frame[0] == 1:  # message data: subscription id, log time, payload
                return channel, struct.unpack_from('<IQ', frame, 1)[1], frame[13:]


def test_the_live_view_carries_the_target_and_chaser_frames():
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    from tethernet_ros.live.streamer import FoxgloveStreamer
    target = np.array([40.0, 1.0, -2.0, 0.0, 0.0, math.sin(0.25), math.cos(0.25)])
    chaser = np.array([-0.75, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    stop = threading.Event()
    with FoxgloveStreamer(port=0) as live:
        def publish():
            while not stop.wait(0.005):  # a frame every 5 ms until the client has one
                live.publish_transforms(1.5, [('target', target), ('chaser', chaser)])
        threading.Thread(target=publish, daemon=True).start()
        try:
            channel, log_time, payload = asyncio.run(
                asyncio.wait_for(_first_transforms(live.port), 30.0))
        finally:
            stop.set()
    assert channel['schemaName'] == 'foxglove.FrameTransforms' and log_time == 1_500_000_000
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(
            base64.b64decode(channel['schema'])).file:
        pool.Add(f)
    msg = message_factory.GetMessageClass(pool.FindMessageTypeByName(
        'foxglove.FrameTransforms')).FromString(payload)
    by_child = {t.child_frame_id: t for t in msg.transforms}
    assert set(by_child) == {'target', 'chaser'}
    t = by_child['target']
    assert t.parent_frame_id == 'launcher' and t.timestamp.seconds == 1
    assert (t.translation.x, t.translation.y, t.translation.z) == (40.0, 1.0, -2.0)
    assert (t.rotation.z, t.rotation.w) == (math.sin(0.25), math.cos(0.25))
