"""ROS messages from solver arrays: markers, block states, metrics, diagnostics. No I/O.

The bulky ones (markers, block states) come serialised (ros/cdr.py), with their type names."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

from tethernet_ros.capture.outcome import rotations
from tethernet_ros.colours import (
    BLOCK_RGBA,
    BODY_RGBA,
    CHASER_RGBA,
    NODE_RGBA,
    WING_RGBA,
    tension_rgba,
)
from tethernet_ros.interface import (
    FRAME_ID,
    MARKER_BLOCKS,
    MARKER_CHASER,
    MARKER_CLOSING_LINE,
    MARKER_MAIN_TETHER,
    MARKER_NODES,
    MARKER_NS_CLOSING,
    MARKER_NS_NET,
    MARKER_NS_TARGET,
    MARKER_NS_TETHER,
    MARKER_TARGET_BOXES,
    MARKER_TETHERS,
    METRIC_NAMES,
    NODE_NAME,
)
from tethernet_ros.physics.model import N_BLOCKS, NetModel
from tethernet_ros.physics.target import WING
from tethernet_ros.ros import cdr
from tethernet_ros.ros.cdr import MarkerData

MARKER_ARRAY, POSE_ARRAY, ODOMETRY, JOINT_STATE, CLOCK = (
    'visualization_msgs/msg/MarkerArray', 'geometry_msgs/msg/PoseArray', 'nav_msgs/msg/Odometry',
    'sensor_msgs/msg/JointState', 'rosgraph_msgs/msg/Clock')
BLOCK_FRAMES = [f'block_{k + 1}' for k in range(N_BLOCKS)]  # child frames and joint names


def type_name(msg) -> str:
    """'pkg/msg/Type' of a message instance (as rosbag2 names schemas)."""
    kind = type(msg)
    return f'{kind.__module__.split(".")[0]}/msg/{kind.__name__}'


def stamp(time_s: float) -> Time:
    """A ROS time from seconds, rounded to the nearest nanosecond (carrying into sec)."""
    sec, nanosec = _stamp(time_s)
    return Time(sec=sec, nanosec=nanosec)


def clock(time_s: float) -> bytes:
    """The /clock message (serialised, type CLOCK) at simulated time `time_s`."""
    return cdr.clock(_stamp(time_s))


def _stamp(time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of `time_s`, rounded to the nearest nanosecond."""
    return cdr.stamp(time_s)


def _tension_colours(tension: np.ndarray, scale_n: float) -> np.ndarray:
    """(2e, 4) per-vertex colours of the tether lines (two vertices per element)."""
    return np.repeat(tension_rgba(np.asarray(tension, float), scale_n), 2, axis=0)


def _box_pose(centre: np.ndarray, q_wxyz: np.ndarray) -> tuple:
    return (*map(float, centre), float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]),
            float(q_wxyz[0]))


def net_markers(model: NetModel, x: np.ndarray, tension: np.ndarray, boxes: np.ndarray | None,
                tstate: np.ndarray | None, tension_scale_n: float) -> list[MarkerData]:
    """Tethers (LINE_LIST coloured by tension), nodes (POINTS), blocks (SPHERE_LIST), and
    the target's body and wings (CUBEs with the target's attitude)."""
    ends = np.empty((2 * model.n_elements, 3))
    ends[0::2], ends[1::2] = x[model.elem_i], x[model.elem_j]
    markers = [
        MarkerData(MARKER_NS_NET, MARKER_TETHERS, Marker.LINE_LIST, (0.03, 0.0, 0.0),
                   points=ends, colors=_tension_colours(tension, tension_scale_n)),
        MarkerData(MARKER_NS_NET, MARKER_NODES, Marker.POINTS, (0.06, 0.06, 0.0),
                   NODE_RGBA, points=x),
        MarkerData(MARKER_NS_NET, MARKER_BLOCKS, Marker.SPHERE_LIST, (0.25, 0.25, 0.25),
                   BLOCK_RGBA, points=x[model.block_nodes])]
    if boxes is not None and tstate is not None:
        q = tstate[6:10]
        rot = rotations(q[None])[0]
        for k, box in enumerate(boxes):
            markers.append(MarkerData(
                MARKER_NS_TARGET, MARKER_TARGET_BOXES + k, Marker.CUBE,
                (float(2 * box[3]), float(2 * box[4]), float(2 * box[5])),
                WING_RGBA if box[6] == WING else BODY_RGBA,
                _box_pose(tstate[0:3] + rot @ box[0:3], q)))
    return markers


def rig_markers(tension_scale_n: float, *, line: np.ndarray | None = None,
                line_tension_n: float = 0.0, tether: np.ndarray | None = None,
                tether_tension_n: float = 0.0, chaser: np.ndarray | None = None,
                chaser_size_m: float = 1.0) -> list[MarkerData]:
    """The closing line (LINE_STRIP through its path, closed), the main tether (LINE_LIST
    from the chaser's spool to the bridle) and the chaser (CUBE), coloured by tension like
    the net's tethers; each in its own namespace."""
    out = []
    if line is not None:
        colour = tuple(tension_rgba(np.array([line_tension_n]), tension_scale_n)[0])
        out.append(MarkerData(MARKER_NS_CLOSING, MARKER_CLOSING_LINE, Marker.LINE_STRIP,
                              (0.05, 0.0, 0.0), colour, points=np.vstack([line, line[:1]])))
    if tether is not None and chaser is not None:
        colour = tuple(tension_rgba(np.array([tether_tension_n]), tension_scale_n)[0])
        out.append(MarkerData(MARKER_NS_TETHER, MARKER_MAIN_TETHER, Marker.LINE_LIST,
                              (0.04, 0.0, 0.0), colour, points=tether))
        out.append(MarkerData(MARKER_NS_TETHER, MARKER_CHASER, Marker.CUBE,
                              (chaser_size_m,) * 3, CHASER_RGBA,
                              _box_pose(chaser[0:3], chaser[6:10])))
    return out


def markers_message(markers: list[MarkerData], time_s: float) -> bytes:
    """The serialised MarkerArray (type MARKER_ARRAY) of `markers` at `time_s`."""
    return cdr.marker_array(markers, _stamp(time_s), FRAME_ID)


@dataclass
class BlockMessages:
    """The blocks' messages of one instant, serialised, and the values they carry."""

    poses: bytes            # geometry_msgs/PoseArray
    odometry: list[bytes]   # nav_msgs/Odometry, block 1..10
    state: bytes            # sensor_msgs/JointState
    speed_mps: np.ndarray   # (10,)
    towing_n: np.ndarray    # (10,)


def block_messages(model: NetModel, x: np.ndarray, v: np.ndarray, tension: np.ndarray,
                   time_s: float) -> BlockMessages:
    """Blocks 1..10: poses (PoseArray), full state (Odometry each) and a JointState whose
    position is the distance from the launcher (m), velocity the speed (m/s) and effort
    the towing-tether tension (N)."""
    when = _stamp(time_s)
    bx, bv = x[model.block_nodes], v[model.block_nodes]
    poses = np.zeros((len(bx), 7))
    poses[:, 0:3], poses[:, 6] = bx, 1.0
    twists = np.zeros((len(bx), 6))
    twists[:, 0:3] = bv
    speed, towing = np.linalg.norm(bv, axis=1), towing_tension(model, tension)
    names = BLOCK_FRAMES[:len(bx)]
    return BlockMessages(
        cdr.pose_array(when, FRAME_ID, poses),
        [cdr.odometry(when, FRAME_ID, name, poses[k], twists[k]) for k, name in enumerate(names)],
        cdr.joint_state(when, FRAME_ID, names, np.linalg.norm(bx, axis=1), speed, towing),
        speed, towing)


def towing_tension(model: NetModel, tension: np.ndarray) -> np.ndarray:
    """(10,) N: tension of the towing element attached to each block."""
    block_of = np.full(model.n_nodes, -1)
    block_of[model.block_nodes] = np.arange(len(model.block_nodes))
    k = block_of[model.elem_j]
    towing = k >= 0
    out = np.zeros(len(model.block_nodes))
    np.maximum.at(out, k[towing], tension[towing])
    return out


def metrics(values: dict, time_s: float, labels=METRIC_NAMES) -> bytes:
    """The `~/metrics` values (outcome.metric_values), or another labelled set (`labels`:
    interface.CONTROL_NAMES for `~/control/state`), as a stamped JointState (serialised):
    `name[k]` labels `position[k]` (a value not given is -1); `velocity` and `effort` hold
    one NaN per value ("not measured", as sensor_msgs/BatteryState marks an unmeasured
    value). Not left empty: rosbags' CDR reader aligns an empty float64[] to 8 bytes where
    Fast CDR writes no padding, and rejects the message (docs/logs.md)."""
    unmeasured = np.full(len(labels), math.nan)
    return cdr.joint_state(_stamp(time_s), FRAME_ID, labels,
                           [float(values.get(n, -1.0)) for n in labels], unmeasured, unmeasured)


def diagnostics(level: bytes, state: str, values: dict, time_s: float) -> DiagnosticArray:
    """The node's DiagnosticArray: one status with the run's state and values."""
    status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: solver',
                              message=state, hardware_id='tethernet_ros',
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    return DiagnosticArray(header=Header(stamp=stamp(time_s)), status=[status])


def commands_status(counts: dict[str, int], last_rejection: str, timeout_s: float,
                    fallback: str) -> DiagnosticStatus:
    """The commands' DiagnosticStatus: how many were received, refused (by reason), clipped
    and timed out in this run (control/intake.py); WARN once one was refused."""
    refused = sum(v for k, v in counts.items() if k.startswith('rejected_'))
    values = {**counts, 'rejected': refused, 'timeout_s': timeout_s, 'fallback': fallback}
    if last_rejection:
        values['last_rejection'] = last_rejection
    return DiagnosticStatus(level=DiagnosticStatus.WARN if refused else DiagnosticStatus.OK,
                            name=f'{NODE_NAME}: commands', hardware_id='tethernet_ros',
                            message=f'{refused} refused' if refused else 'ok',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
