"""logs/decode.py: the messages a replay reads, decoded from CDR into arrays, against rclpy's
serialiser (every field set, odd lengths that move the alignment) and against
mcap-ros2-support's decoder on every message of a simulated run's bag."""
import json
import subprocess
import sys

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray, MeshFile, UVCoordinate

from tethernet_ros import interface as names
from tethernet_ros.logs import decode

MARKERS, POSES, BLOCK_STATE, METRICS, DIAGNOSTICS = (names.resolved(n) for n in (
    names.NET_MARKERS, names.BLOCK_POSES, names.BLOCK_STATE, names.METRICS, names.DIAGNOSTICS))


def _header(sec=12, nanosec=345_678, frame='launcher'):
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame)


def _full_marker(k: int) -> Marker:
    """A marker with every field set, strings and byte arrays of odd lengths."""
    m = Marker(header=_header(frame='chaser' * k), ns='net' + 'x' * k, id=7 + k, type=5,
               action=0)
    m.scale.x, m.scale.y, m.scale.z = 0.1, 0.2, 0.3 + k
    m.pose.position.x, m.pose.position.y, m.pose.position.z = 1.5, -2.0, 3.25 * k
    m.pose.orientation.x, m.pose.orientation.w = 0.6, 0.8
    m.color = ColorRGBA(r=0.25, g=0.5, b=0.75, a=1.0)
    m.lifetime = Duration(sec=3, nanosec=5)
    m.frame_locked = True
    m.points = [Point(x=float(i), y=-float(i), z=0.5 * i) for i in range(3 + k)]
    m.colors = [ColorRGBA(r=0.1 * i, g=0.2, b=0.3, a=0.4) for i in range(3 + k)]
    m.texture_resource = 'embedded://t' + 'e' * k
    m.texture.header = _header(1, 2, 'tex')
    m.texture.format = 'png'
    m.texture.data = bytes(range(5 + k))
    m.uv_coordinates = [UVCoordinate(u=0.5, v=0.25 * i) for i in range(3)]
    m.text = 'abc' * k
    m.mesh_resource = 'package://m'
    m.mesh_file = MeshFile(filename='f.stl', data=bytes(range(3 + k)))
    m.mesh_use_embedded_materials = True
    return m


def _f32(values) -> list:
    """As float32 (the wire type; rclpy's message keeps the Python float it was given)."""
    return np.asarray(values, np.float32).tolist()


def test_every_field_of_a_marker_array_rclpy_serialised():
    markers = [_full_marker(k) for k in range(3)]
    decoded = decode.marker_array(serialize_message(MarkerArray(markers=markers)))
    assert len(decoded) == 3
    for m, d in zip(markers, decoded, strict=True):
        assert d.stamp == (12, 345_678) and d.frame_id == m.header.frame_id
        assert (d.ns, d.id, d.type, d.action, d.text) == (m.ns, m.id, m.type, m.action, m.text)
        p, q = m.pose.position, m.pose.orientation
        assert d.pose.tolist() == [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        assert d.scale.tolist() == [m.scale.x, m.scale.y, m.scale.z]
        assert d.color.tolist() == _f32([m.color.r, m.color.g, m.color.b, m.color.a])
        assert d.points.tolist() == [[v.x, v.y, v.z] for v in m.points]
        assert d.colors.tolist() == _f32([[c.r, c.g, c.b, c.a] for c in m.colors])


def test_pose_array_joint_state_and_diagnostics_rclpy_serialised():
    poses = PoseArray(header=_header(), poses=[Pose() for _ in range(3)])
    poses.poses[1].position.y, poses.poses[2].orientation.z = 4.5, -0.5
    t, values = decode.pose_array(serialize_message(poses))
    assert t == pytest.approx(12.000345678, abs=1e-12)
    assert values.tolist() == [[0, 0, 0, 0, 0, 0, 1], [0, 4.5, 0, 0, 0, 0, 1],
                               [0, 0, 0, 0, 0, -0.5, 1]]
    joints = JointState(header=_header(frame='odd'), name=['a', 'bcd', 'ef'],
                        position=[1.0, 2.0, 3.0], velocity=[], effort=[-1.0])
    j = decode.joint_state(serialize_message(joints))
    assert (j.time_s, j.name) == (t, ['a', 'bcd', 'ef'])
    assert (j.position.tolist(), j.velocity.tolist(), j.effort.tolist()) == (
        [1.0, 2.0, 3.0], [], [-1.0])
    diag = DiagnosticArray(header=_header(), status=[
        DiagnosticStatus(level=b'\x01', name='solver', message='ok!', hardware_id='x',
                         values=[KeyValue(key='energy_j', value='1.5'),
                                 KeyValue(key='k', value='')]),
        DiagnosticStatus(level=b'\x02', name='commands', values=[KeyValue(key='q', value='v')])])
    assert decode.diagnostic_values(serialize_message(diag)) == (
        t, {'energy_j': '1.5', 'k': ''})


def test_truncated_or_big_endian_bytes_are_refused_naming_the_type():
    data = serialize_message(MarkerArray(markers=[_full_marker(1)]))
    with pytest.raises(ValueError, match='MarkerArray'):
        decode.marker_array(data[:len(data) // 2])
    with pytest.raises(ValueError, match='JointState'):
        decode.joint_state(serialize_message(JointState(name=['a']))[:9])
    with pytest.raises(ValueError, match='little-endian'):
        decode.pose_array(b'\x00\x00\x00\x00' + data[4:])  # CDR_BE


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """A simulated run's log: 2.5 s of the default mission (net, target, closing line,
    tether, chaser: every marker the node draws)."""
    out = tmp_path_factory.mktemp('decode') / 'run'
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--mcap',
                           str(out), '--json', '--set', 'solver.duration_s=2.5'],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)['mcap']['path']


def _ns(stamp) -> int:
    """A ROS time (builtin_interfaces/Time) in nanoseconds."""
    return stamp.sec * 10**9 + stamp.nanosec


def test_a_bag_decodes_as_mcap_ros2_decodes_it(bag):
    """Message by message: every field a replay reads, and the stamps: the header's (the
    replay's time axis) as mcap-ros2 reads it, and the log time the writer gave the message
    (the same simulated time, logs/writer.py), to the nanosecond."""
    generic = DecoderFactory()
    counts = dict.fromkeys((MARKERS, POSES, BLOCK_STATE, METRICS, DIAGNOSTICS), 0)
    with open(bag, 'rb') as fh:
        for schema, channel, message in make_reader(fh).iter_messages(topics=list(counts)):
            counts[channel.topic] += 1
            ref = generic.decoder_for(channel.message_encoding, schema)(message.data)
            where = (channel.topic, message.log_time)
            if channel.topic == MARKERS:
                ours = decode.marker_array(message.data)
                assert len(ours) == len(ref.markers)
                for d, m in zip(ours, ref.markers, strict=True):
                    assert d.stamp == (m.header.stamp.sec, m.header.stamp.nanosec), where
                    assert _ns(m.header.stamp) == message.log_time, where
                    assert (d.ns, d.id, d.type, d.action, d.frame_id, d.text) == (
                        m.ns, m.id, m.type, m.action, m.header.frame_id, m.text)
                    assert d.points.tolist() == [[p.x, p.y, p.z] for p in m.points]
                    assert d.colors.tolist() == [[c.r, c.g, c.b, c.a] for c in m.colors]
                    assert d.color.tolist() == [m.color.r, m.color.g, m.color.b, m.color.a]
                    assert d.pose.tolist() == [m.pose.position.x, m.pose.position.y,
                                               m.pose.position.z, m.pose.orientation.x,
                                               m.pose.orientation.y, m.pose.orientation.z,
                                               m.pose.orientation.w]
                    assert d.scale.tolist() == [m.scale.x, m.scale.y, m.scale.z]
                continue
            if channel.topic == POSES:
                t, ours = decode.pose_array(message.data)
                assert ours.tolist() == [[p.position.x, p.position.y, p.position.z,
                                          p.orientation.x, p.orientation.y,
                                          p.orientation.z, p.orientation.w]
                                         for p in ref.poses]
            elif channel.topic == DIAGNOSTICS:
                t, ours = decode.diagnostic_values(message.data)
                assert ours == {kv.key: kv.value for kv in ref.status[0].values}
            else:
                ours = decode.joint_state(message.data)
                t = ours.time_s
                assert ours.name == list(ref.name)
                for field in ('position', 'velocity', 'effort'):
                    np.testing.assert_array_equal(getattr(ours, field), getattr(ref, field))
            # the decoder's seconds are sec + 1e-9 nanosec: back to the nanosecond exactly
            # (2.5 s in a double carries ~1e-15 s, far below the 0.5 ns rounding)
            assert round(t * 1e9) == _ns(ref.header.stamp) == message.log_time, (where, t)
    assert min(counts.values()) > 0, counts  # every decoder compared
