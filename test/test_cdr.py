"""The node's hand-written CDR (tethernet_ros/ros/cdr.py) decodes, with rclpy's own
deserializer, into the messages rclpy would have built from the same values."""
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, Twist, Vector3
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from tethernet_ros.config import load_config
from tethernet_ros.physics.model import build_model
from tethernet_ros.ros import cdr
from tethernet_ros.ros.messages import towing_tension

HEADER = Header(stamp=Time(sec=12, nanosec=345), frame_id='launcher')
RNG = np.random.default_rng(0)


def _round_trip(msg):
    """What a subscriber receives of an rclpy-built message (float32 fields rounded)."""
    return deserialize_message(serialize_message(msg), type(msg))


def _pose(p) -> Pose:
    return Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                orientation=Quaternion(x=p[3], y=p[4], z=p[5], w=p[6]))


@pytest.mark.parametrize('n_points', [0, 1, 7])
def test_marker_array_decodes_to_the_same_markers(n_points):
    pts = RNG.normal(size=(n_points, 3))
    cols = RNG.random((n_points, 4)).astype(np.float32)
    pose = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 0.9)
    ours = cdr.marker_array([
        cdr.MarkerData('net', 0, Marker.LINE_LIST, (0.03, 0.0, 0.0), points=pts, colors=cols),
        cdr.MarkerData('target', 10, Marker.CUBE, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3, 0.4), pose),
        cdr.MarkerData('', 3, Marker.POINTS, (0.06, 0.06, 0.0), points=pts),
    ], (12, 345), 'launcher')
    rclpy_built = MarkerArray(markers=[
        Marker(header=HEADER, ns='net', id=0, type=Marker.LINE_LIST,
               pose=Pose(orientation=Quaternion(w=1.0)), scale=Vector3(x=0.03),
               points=[Point(x=a, y=b, z=c) for a, b, c in pts.tolist()],
               colors=[ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in cols.tolist()]),
        Marker(header=HEADER, ns='target', id=10, type=Marker.CUBE, pose=_pose(pose),
               scale=Vector3(x=1.0, y=2.0, z=3.0), color=ColorRGBA(r=0.1, g=0.2, b=0.3, a=0.4)),
        Marker(header=HEADER, ns='', id=3, type=Marker.POINTS,
               pose=Pose(orientation=Quaternion(w=1.0)), scale=Vector3(x=0.06, y=0.06),
               points=[Point(x=a, y=b, z=c) for a, b, c in pts.tolist()]),
    ])
    assert deserialize_message(ours, MarkerArray) == _round_trip(rclpy_built)
    assert len(ours) == len(serialize_message(rclpy_built))


def test_block_messages_decode_to_the_same_messages():
    poses = RNG.normal(size=(3, 7))
    assert deserialize_message(cdr.pose_array((12, 345), 'launcher', poses), PoseArray) == \
        _round_trip(PoseArray(header=HEADER, poses=[_pose(p) for p in poses.tolist()]))
    odom = Odometry(header=HEADER, child_frame_id='block_1')
    odom.pose.pose = _pose([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0])
    odom.twist.twist = Twist(linear=Vector3(x=4.0, y=5.0, z=6.0))
    ours = cdr.odometry((12, 345), 'launcher', 'block_1', np.array([1, 2, 3, 0, 0, 0, 1.0]),
                        np.array([4, 5, 6, 0, 0, 0.0]))
    assert deserialize_message(ours, Odometry) == _round_trip(odom)
    for vel, eff in (([3.0, 4.0], [5.0, 6.0]), ([], [])):
        state = JointState(header=HEADER, name=['a', 'bb'], position=[1.0, 2.0], velocity=vel,
                           effort=eff)
        ours = cdr.joint_state((12, 345), 'launcher', ['a', 'bb'], [1.0, 2.0], vel, eff)
        assert deserialize_message(ours, JointState) == _round_trip(state)


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'abcd', 'launcher', 'launcher_x'])
def test_fixed_layouts_follow_the_frame_ids_lengths(frame_id):
    """Odometry and JointState are filled into layouts built once per frame id and names
    (their padding depends on the strings' lengths): rclpy reads back what it would build."""
    cov = RNG.normal(size=36)
    for child in ('', 'b', 'block_10', 'chaser'):
        odom = Odometry(header=Header(stamp=Time(sec=12, nanosec=345), frame_id=frame_id),
                        child_frame_id=child)
        odom.pose.pose = _pose([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0])
        odom.pose.covariance = cov.tolist()
        odom.twist.twist = Twist(linear=Vector3(x=4.0, y=5.0, z=6.0))
        ours = cdr.odometry((12, 345), frame_id, child, np.array([1, 2, 3, 0, 0, 0, 1.0]),
                            np.array([4, 5, 6, 0, 0, 0.0]), pose_covariance=cov)
        assert deserialize_message(ours, Odometry) == _round_trip(odom)
        assert len(ours) == len(serialize_message(odom))
    for names in ((), ('a',), ('abc', 'de'), ('tether',)):
        values = [float(k) for k in range(len(names))]
        state = JointState(header=Header(stamp=Time(sec=7, nanosec=8), frame_id=frame_id),
                           name=list(names), position=values, velocity=values, effort=values)
        ours = cdr.joint_state((7, 8), frame_id, names, values, values, values)
        assert deserialize_message(ours, JointState) == _round_trip(state)
        if names:  # (Fast CDR pads empty float64[] its own way: docs/logs.md)
            assert len(ours) == len(serialize_message(state))
    assert deserialize_message(cdr.clock((3, 4)), Clock) == Clock(clock=Time(sec=3, nanosec=4))


def test_towing_tension_is_each_blocks_largest():
    """The blocks' towing tension (their JointState's effort): the largest tension of the
    elements ending at each block, 0 for a slack one."""
    model = build_model(load_config(None), 0)
    tension = RNG.uniform(0.0, 50.0, model.n_elements)
    tension[model.elem_j == model.block_nodes[3]] = 0.0
    expected = [tension[model.elem_j == b].max(initial=0.0) for b in model.block_nodes]
    assert towing_tension(model, tension).tolist() == expected
    assert expected[3] == 0.0 and min(expected[:3]) > 0.0
