"""The capture node, started from its console entry point, driven over DDS."""
import signal
import tempfile
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import ListParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from tethernet_ros.config import FIELDS
from tethernet_ros.interface import (
    BLOCK_STATE,
    CLOCK,
    DIAGNOSTICS,
    NET_MARKERS,
    PAUSE,
    RESET,
    resolved,
)

from conftest import CONFIG_DIR
from ros_harness import NODE, NODE_START_S, Client, NodeProcess, fresh_domain_id

MISSION = CONFIG_DIR / 'default.yaml'


def _t(clock_msg) -> float:
    return clock_msg.clock.sec + 1e-9 * clock_msg.clock.nanosec


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Session:
    def __init__(self, *overrides):
        domain = fresh_domain_id()
        logs = tempfile.mkdtemp(prefix='tethernet_test_logs_')
        self.process = NodeProcess(MISSION, f'log.directory:={logs}', *overrides,
                                   domain_id=domain)
        self.client = Client(domain)
        self.client.call(Trigger, resolved(RESET), timeout=NODE_START_S)  # waits for the node

    def trigger(self, name):
        return self.client.call(Trigger, f'{NODE}/{name}')

    def pause(self, value):
        return self.client.call(SetBool, resolved(PAUSE), SetBool.Request(data=value))

    def close(self, sig=signal.SIGINT):
        self.client.close()
        return self.process.stop(sig)


@pytest.fixture(scope='module')
def session():
    s = Session()
    yield s
    assert s.close() == 0, s.process.output()


def test_markers_have_the_expected_counts(session):
    markers = session.client.subscribe(MarkerArray, resolved(NET_MARKERS))
    msg = markers.latest(timeout=15.0)
    by_id = {(m.ns, m.id): m for m in msg.markers}
    lines, nodes, blocks = by_id[('tethernet', 0)], by_id[('tethernet', 1)], by_id[('tethernet', 2)]
    assert lines.type == Marker.LINE_LIST and len(lines.points) == 2 * 440
    assert len(lines.colors) == len(lines.points)
    assert nodes.type == Marker.POINTS and len(nodes.points) == 241
    assert blocks.type == Marker.SPHERE_LIST and len(blocks.points) == 10
    cubes = [m for m in msg.markers if m.ns == 'target']
    assert len(cubes) == 3 and all(m.type == Marker.CUBE for m in cubes)
    assert {m.header.frame_id for m in msg.markers} == {'launcher'}


def test_launch_clock_pause_resume_reset(session):
    c = session.client
    clock = c.subscribe(Clock, CLOCK)
    blocks = c.subscribe(JointState, resolved(BLOCK_STATE))
    assert session.trigger('reset').success
    assert not session.pause(True).success  # nothing to pause while idle
    assert session.trigger('launch').success
    again = session.trigger('launch')
    assert not again.success and 'call ~/reset first' in again.message
    # the blocks fly away at about the launch speed
    start = blocks.wait_for(lambda m: next((x for x in m if _stamp(x) > 0.0), None))
    later = blocks.wait_for(lambda m: next((x for x in m if _stamp(x) >= _stamp(start) + 0.05),
                                           None))
    speed = [(b - a) / (_stamp(later) - _stamp(start))
             for a, b in zip(start.position, later.position)]
    # launched at launch.speed_mps = 30, the blocks only lose speed to their tethers: the
    # slowest is at 21.9 m/s after 1 s, the fastest above 25.1 m/s (measured offline, this
    # mission); the distance's rate is at most the speed
    assert all(21.0 < v <= 30.0 + 1e-9 for v in speed), speed
    assert 25.0 < max(later.velocity) <= 30.0 + 1e-9
    # the clock advances monotonically, at about real time
    clock.wait_for(lambda m: _t(m[-1]) > 0.6)
    times = [_t(m) for m in clock.messages]
    assert all(b >= a for a, b in zip(times, times[1:]))
    # pause: the clock stops; resume: it moves again
    assert session.pause(True).success
    # the ticks go on, the time holds: once the messages sent before the pause are in (the
    # reply can overtake them), the clock repeats one time
    held = _t(clock.wait_for(lambda m: len(m) >= 2 and _t(m[-1]) == _t(m[-2]) and m[-1]))
    n = len(clock.messages)
    # the next five ticks (awaited, however slowly a loaded machine sends them) all hold it
    ticks = clock.wait_for(lambda m: m[n:n + 5] if len(m) >= n + 5 else None)
    assert all(_t(m) == held for m in ticks)
    assert session.pause(False).success
    clock.wait_for(lambda m: _t(m[-1]) > held + 0.1)
    # reset: back to idle at t = 0
    assert session.trigger('reset').success
    clock.wait_for(lambda m: _t(m[-1]) == 0.0)


def test_bad_parameter_is_refused_with_its_range(session):
    result = session.client.set_parameter('launch.speed_mps', 900.0)
    assert not result.successful
    assert '500' in result.reason  # the allowed range reaches the client
    result = session.client.set_parameter('net.mesh_m', 0.7)
    assert not result.successful and 'whole multiple' in result.reason


def test_valid_parameter_takes_effect_after_reset(session):
    blocks = session.client.subscribe(JointState, resolved(BLOCK_STATE))
    assert session.client.set_parameter('launch.speed_mps', 20.0).successful
    assert session.trigger('reset').success
    assert session.trigger('launch').success
    moving = blocks.wait_for(lambda m: next((x for x in m if _stamp(x) > 0.0), None))
    # the parameter took effect: no block can outrun its 20 m/s launch, while at the 30 m/s
    # of before the fastest keeps above 25.1 m/s (measured offline, this mission)
    assert 0.0 < max(moving.velocity) <= 20.0 + 1e-9
    assert session.client.set_parameter('launch.speed_mps', 30.0).successful
    assert session.trigger('reset').success


def test_survives_200_rapid_service_calls(session):
    clock = session.client.subscribe(Clock, CLOCK)
    assert session.trigger('reset').success  # idle, whatever the tests before left
    answers = []
    for k in range(200):  # launch, launch again (refused), pause, resume, reset, ...
        step = k % 5
        if step in (0, 1):
            answers.append(session.trigger('launch').success)
        elif step == 4:
            answers.append(session.trigger('reset').success)
        else:
            answers.append(session.pause(step == 2).success)
    assert answers == [True, False, True, True, True] * 40
    assert session.process.proc.poll() is None
    n = len(clock.messages)
    clock.wait_for(lambda m: len(m) > n + 5)


def test_divergence_stops_the_run_and_reset_recovers():
    s = Session('target.enabled:=false', 'contact.self_enabled:=false',
                'solver.cfl_fraction:=1.0', 'solver.damping_ratio:=0.0',
                'launch.unfold_resistance_n:=0.0', 'solver.duration_s:=20.0',
                'node.real_time_factor:=0.0')
    try:
        diag = s.client.subscribe(DiagnosticArray, DIAGNOSTICS)
        assert s.trigger('launch').success
        error = diag.wait_for(lambda m: next(
            (d for d in m if d.status[0].level == DiagnosticStatus.ERROR), None), timeout=60.0)
        assert error.status[0].message == 'diverged'
        values = {kv.key: kv.value for kv in error.status[0].values}
        assert 'diverged' in values['error']
        spent = {k: float(v) for k, v in values.items() if k.startswith('wall_')}
        assert set(spent) == {'wall_solver_s', 'wall_messages_s', 'wall_publishing_s',
                              'wall_logging_s'}
        assert spent['wall_solver_s'] > 0 and spent['wall_messages_s'] > 0
        assert s.trigger('reset').success
        diag.wait_for(lambda m: m[-1].status[0].message == 'idle'
                      and m[-1].status[0].level == DiagnosticStatus.OK, timeout=15.0)
    finally:
        assert s.close(signal.SIGTERM) == 0


def test_bad_params_file_value_exits_2(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(MISSION.read_text().replace('speed_mps: 30.0', 'speed_mps: 900.0'))
    proc = NodeProcess(bad, domain_id=fresh_domain_id())
    assert proc.proc.wait(60) == 2
    out = proc.output()
    assert 'launch.speed_mps' in out and 'Traceback' not in out


def test_docs_list_every_topic_and_service():
    from tethernet_ros.interface import interface_markdown
    page = (CONFIG_DIR.parent / 'docs' / 'interface.md').read_text()
    block = page.split('<!-- ros-interface:start -->\n')[1].split('<!-- ros-interface:end -->')[0]
    assert block == interface_markdown()


def test_node_advertises_what_the_docs_say(session):
    from tethernet_ros.interface import SERVICES, TOPICS
    node = session.client.node
    deadline = time.monotonic() + 15.0
    want = {resolved(n, block=3) for n, *_ in TOPICS}
    while time.monotonic() < deadline:
        topics = {name for name, _ in node.get_topic_names_and_types()}
        if want <= topics:
            break
        time.sleep(0.1)  # graph discovery has no event to await
    assert want <= topics
    services = {name for name, _ in node.get_service_names_and_types()}
    assert {resolved(n) for n, *_ in SERVICES} <= services
    params = session.client.call(ListParameters, f'{NODE}/list_parameters').result.names
    assert set(FIELDS) <= set(params)
