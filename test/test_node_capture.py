"""capture_node through the held capture: closing, secured, towing; ~/close; rig markers;
the Foxglove live view."""
import base64
import json
import socket

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_node import MISSION, Session
from visualization_msgs.msg import Marker, MarkerArray

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.interface import (
    CLOSE,
    DIAGNOSTICS,
    LAUNCH,
    MARKER_NS_CLOSING,
    MARKER_NS_TETHER,
    METRIC_NAMES,
    METRICS,
    NET_MARKERS,
    RESET,
    resolved,
)
from tethernet_ros.live.streamer import METRICS_TOPIC, SCENE_TOPIC

from ros_harness import states_seen, transitions


def _metrics(msg: JointState) -> dict:
    return dict(zip(msg.name, msg.position))


@pytest.fixture(scope='module')
def mission():
    """The default mission as fast as the node can run it, for 10 s of simulated time. At
    factor 0 a phase of 2 s can pass between two /diagnostics messages: the tests read the
    states the run went through from the transition history each message carries."""
    s = Session('node.real_time_factor:=0.0', 'solver.duration_s:=10.0',
                'node.diagnostics_rate_hz:=20.0')
    yield s
    assert s.close() == 0, s.process.output()


def test_close_is_refused_before_launch_and_once_closing(mission):
    c = mission.client
    diag = c.subscribe(DiagnosticArray, DIAGNOSTICS)
    metrics = c.subscribe(JointState, resolved(METRICS))
    markers = c.subscribe(MarkerArray, resolved(NET_MARKERS))
    refused = c.call(Trigger, resolved(CLOSE))
    assert not refused.success and 'idle' in refused.message
    assert c.call(Trigger, resolved(LAUNCH)).success
    diag.wait_for(lambda m: m and 'closing' in states_seen(m[-1]), timeout=60.0)
    again = c.call(Trigger, resolved(CLOSE))
    assert not again.success and 'already closing' in again.message
    # every phase, in order, to towing (the first message that lists it lists them all).
    # closing.trigger 'blocks' (8 behind the body's far face) starts closing before the
    # wrap's 0.5 s of contact, so the run is never in state 'captured'
    final = diag.wait_for(lambda m: m and 'towing' in states_seen(m[-1]) and m[-1],
                          timeout=90.0)
    assert states_seen(final)[:6] == ['idle', 'deploying', 'contact', 'closing', 'secured',
                                      'towing']
    assert states_seen(final)[6:] in ([], ['secured'])  # finished: its result, secured
    times = [t for t, _ in transitions(final)]
    assert times == sorted(times)
    last = metrics.wait_for(lambda m: next((x for x in m if _metrics(x)['closed'] == 1.0),
                                           None), timeout=30.0)
    assert tuple(last.name) == METRIC_NAMES
    # the values are the run's at that instant: the same mission stepped here, without ROS
    # (at factor 0 the node advances one record interval at a time, as this loop does)
    run = CaptureRun(load_config(MISSION, ['solver.duration_s=10']))
    run.launch()
    stamp = last.header.stamp.sec + 1e-9 * last.header.stamp.nanosec
    while run.time_s < stamp - 0.5 * run.solver.dt_s:
        run.advance(run.stride)
    assert run.time_s == pytest.approx(stamp, abs=1e-9)
    assert _metrics(last) == pytest.approx(run.metrics(), rel=1e-12, abs=1e-12)
    values = _metrics(last)
    # closed: the line's winches stall against the net (tension near closing.stall_tension_n)
    # and the main tether's spool brake (tether.brake_force_n, 0.5 N) holds it
    assert values['closing_tension_n'] > 0.0 and values['tether_tension_n'] > 0.0
    msg = markers.latest()
    by_ns = {(m.ns, m.id): m for m in msg.markers}
    line = by_ns[(MARKER_NS_CLOSING, 0)]
    assert line.type == Marker.LINE_STRIP and line.points[0] == line.points[-1]
    assert len(line.points) > 20  # ring nodes and the out-and-back runs to the winches
    tether, chaser = by_ns[(MARKER_NS_TETHER, 0)], by_ns[(MARKER_NS_TETHER, 1)]
    assert tether.type == Marker.LINE_LIST and len(tether.points) == 2
    assert chaser.type == Marker.CUBE


def test_close_on_command():
    s = Session('closing.trigger:=command', 'solver.duration_s:=6.0')
    try:
        c = s.client
        diag = c.subscribe(DiagnosticArray, DIAGNOSTICS)
        metrics = c.subscribe(JointState, resolved(METRICS))
        assert c.call(Trigger, resolved(LAUNCH)).success
        metrics.wait_for(lambda m: m and _metrics(m[-1])['first_contact_s'] >= 0.0,
                         timeout=60.0)
        done = c.call(Trigger, resolved(CLOSE))
        assert done.success and done.message.startswith('closing from t = ')
        command_s = float(done.message.removeprefix('closing from t = ').removesuffix(' s'))
        seen = diag.wait_for(lambda m: m and 'closing' in states_seen(m[-1]) and m[-1],
                             timeout=30.0)
        # nothing else triggers it: closing begins at the command's instant (the reply prints
        # it to 1 ms, the transitions to 0.1 ms: 1.72054 s is 1.721 and 1.7205, so up to
        # 0.55 ms apart; the next record instant would be 10 ms later)
        (closing_s,) = [t for t, state in transitions(seen) if state == 'closing']
        assert closing_s == pytest.approx(command_s, abs=6e-4)
        assert command_s >= _metrics(metrics.messages[-1])['first_contact_s'] > 0.0
        assert c.call(Trigger, resolved(RESET)).success
    finally:
        assert s.close() == 0, s.process.output()


def test_the_node_streams_the_live_view_to_a_foxglove_client():
    """live.foxglove_port on: a WebSocket client (foxglove.sdk.v1) gets the node's scene,
    with the net's tethers by kind, the blocks, the target, closing line and tether."""
    import asyncio

    from test_live import _message_class, _receive

    with socket.socket() as probe:  # a free port on loopback
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    s = Session(f'live.foxglove_port:={port}', 'solver.duration_s:=4.0')
    try:
        assert s.client.call(Trigger, resolved(LAUNCH)).success
        info, channels, got, times = asyncio.run(asyncio.wait_for(_receive(port), 30.0))
    finally:
        assert s.close() == 0, s.process.output()
    scene_class = _message_class(base64.b64decode(channels[SCENE_TOPIC]['schema']),
                                 'foxglove.SceneUpdate')
    scene = scene_class.FromString(got[SCENE_TOPIC][1])
    by_id = {e.id: e for e in scene.entities}
    assert by_id['tethers'].frame_id == 'launcher'
    assert sum(len(line.points) for line in by_id['tethers'].lines) == 2 * 440
    assert len(by_id['blocks'].spheres) == 10 and len(by_id['target'].cubes) == 3
    assert {'closing_line', 'lines'} <= set(by_id)  # the closing line and the main tether
    assert times and max(times) <= 4.0e9  # the server's clock is simulated time
    assert json.loads(got[METRICS_TOPIC][1])['area_m2'] > 0.0
