"""capture_node through the held capture: closing, secured, towing; ~/close; rig markers;
the Foxglove live view."""
import base64
import json
import socket

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_node import Session
from visualization_msgs.msg import Marker, MarkerArray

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


def _state(diag: DiagnosticArray) -> str:
    return diag.status[0].message


def _metrics(msg: JointState) -> dict:
    return dict(zip(msg.name, msg.position))


@pytest.fixture(scope='module')
def mission():
    """The default mission as fast as the node can run it, for 10 s of simulated time, its
    state in /diagnostics at 20 Hz (at factor 0 a phase of 2 s can pass in half a second)."""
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
    diag.wait_for(lambda m: any(_state(d) == 'closing' for d in m), timeout=60.0)
    again = c.call(Trigger, resolved(CLOSE))
    assert not again.success and 'already closing' in again.message
    # the phases in order, to the end of the run
    diag.wait_for(lambda m: any(_state(d) == 'towing' for d in m), timeout=90.0)
    states = [_state(d) for d in diag.messages]
    assert states.index('closing') < states.index('secured') < states.index('towing')
    last = metrics.wait_for(lambda m: next((x for x in m if _metrics(x)['closed'] == 1.0),
                                           None), timeout=30.0)
    values = _metrics(last)
    assert tuple(last.name) == METRIC_NAMES
    assert values['closing_tension_n'] > 0.0 and values['tether_tension_n'] > 0.0
    assert values['tether_paid_out_m'] > 30.0 and values['chaser_distance_m'] > 35.0
    assert 0.0 < values['target_spin_deg_s'] < 20.0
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
        assert not any(_state(d) == 'closing' for d in diag.messages)  # nothing triggers it
        done = c.call(Trigger, resolved(CLOSE))
        assert done.success and done.message.startswith('closing from')
        diag.wait_for(lambda m: any(_state(d) == 'closing' for d in m), timeout=30.0)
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
