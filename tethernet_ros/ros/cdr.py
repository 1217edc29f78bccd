"""ROS 2 wire format (CDR, little-endian) of the node's bulky messages, written from numpy
arrays: the net's markers and the blocks' states.

Building a MarkerArray of rclpy objects costs one Python object per vertex and colour, and
serialising it walks them again: at the default rates that cost as much as the solver. Here
the same messages come from whole arrays (`test/test_cdr.py`: rclpy's deserializer reads them
back as the messages rclpy would have built; only the padding bytes, which rclpy leaves
uninitialised, differ). Publishers take the bytes as they are, and the run log stores them.
"""
from __future__ import annotations

import functools
import struct
from dataclasses import dataclass

import numpy as np

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little-endian
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # position xyz, orientation xyzw
ZERO_COVARIANCE = np.zeros(36)


def stamp(time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of simulated time `time_s`, rounded to the nearest nanosecond."""
    return divmod(int(round(time_s * 1e9)), 1_000_000_000)


class Writer:
    """A CDR stream: primitives aligned to their size from the start of the payload."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)

    def _align(self, size: int) -> None:
        self.buf += b'\x00' * (-(len(self.buf) - len(ENCAPSULATION)) % size)

    def u32(self, value: int) -> None:
        """A uint32."""
        self._align(4)
        self.buf += struct.pack('<I', value)

    def i32(self, value: int) -> None:
        """An int32."""
        self._align(4)
        self.buf += struct.pack('<i', value)

    def boolean(self, value: bool) -> None:
        """A bool (one byte)."""
        self.buf.append(1 if value else 0)

    def string(self, text: str) -> None:
        """A string: its length with the NUL, the bytes, the NUL."""
        raw = text.encode()
        self.u32(len(raw) + 1)
        self.buf += raw + b'\x00'

    def f64(self, values) -> None:
        """float64 fields or a fixed array, in order."""
        self._align(8)
        self.buf += np.ascontiguousarray(values, '<f8').tobytes()

    def f32(self, values) -> None:
        """float32 fields or a fixed array, in order."""
        self._align(4)
        self.buf += np.ascontiguousarray(values, '<f4').tobytes()

    def f64_sequence(self, values: np.ndarray) -> None:
        """A sequence of float64 or of structs of float64 (Point: (k, 3), Pose: (k, 7))."""
        values = np.asarray(values)
        self.u32(len(values))
        if len(values):
            self.f64(values)

    def f32_sequence(self, values: np.ndarray) -> None:
        """A sequence of float32 structs (ColorRGBA: (k, 4))."""
        self.u32(len(values))
        if len(values):
            self.f32(values)

    def header(self, stamp: tuple[int, int], frame_id: str) -> None:
        """A std_msgs/Header: stamp (sec, nanosec) and frame id."""
        self.i32(stamp[0])
        self.u32(stamp[1])
        self.string(frame_id)

    def bytes(self) -> bytes:
        """The serialised message."""
        return bytes(self.buf)


@dataclass
class MarkerData:
    """The fields of a visualization_msgs/Marker the node sets (the rest stay empty)."""

    ns: str
    id: int
    type: int
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    pose: tuple = IDENTITY_POSE                # position xyz, orientation xyzw
    points: np.ndarray | None = None           # (k, 3) m
    colors: np.ndarray | None = None           # (k, 4) RGBA in [0, 1], one per point
    action: int = 0                            # ADD


def marker_array(markers: list[MarkerData], stamp: tuple[int, int], frame_id: str) -> bytes:
    """A visualization_msgs/MarkerArray, every marker with the same header."""
    w = Writer()
    w.u32(len(markers))
    empty = np.zeros((0, 3))
    for m in markers:
        w.header(stamp, frame_id)
        w.string(m.ns)
        w.i32(m.id)
        w.i32(m.type)
        w.i32(m.action)
        w.f64(m.pose)
        w.f64(m.scale)
        w.f32(m.color)
        w.i32(0)         # lifetime: forever
        w.u32(0)
        w.boolean(False)  # frame_locked
        w.f64_sequence(m.points if m.points is not None else empty)
        w.f32_sequence(m.colors if m.colors is not None else empty)
        w.string('')     # texture_resource
        w.header((0, 0), '')  # texture: sensor_msgs/CompressedImage
        w.string('')
        w.u32(0)
        w.u32(0)         # uv_coordinates
        w.string('')     # text
        w.string('')     # mesh_resource
        w.string('')     # mesh_file: filename, data
        w.u32(0)
        w.boolean(False)  # mesh_use_embedded_materials
    return w.bytes()


def pose_array(stamp: tuple[int, int], frame_id: str, poses: np.ndarray) -> bytes:
    """geometry_msgs/PoseArray of (k, 7) poses (position xyz, orientation xyzw)."""
    w = Writer()
    w.header(stamp, frame_id)
    w.f64_sequence(poses)
    return w.bytes()


def odometry(stamp: tuple[int, int], frame_id: str, child_frame_id: str, pose: np.ndarray,
             twist: np.ndarray, pose_covariance: np.ndarray = ZERO_COVARIANCE,
             twist_covariance: np.ndarray = ZERO_COVARIANCE) -> bytes:
    """nav_msgs/Odometry: pose (7,), twist (6,: linear, angular), covariances (36,)."""
    return b''.join((ENCAPSULATION, _STAMP.pack(*stamp), _after_stamp(frame_id, child_frame_id),
                     _f64_bytes(pose), _f64_bytes(pose_covariance), _f64_bytes(twist),
                     _f64_bytes(twist_covariance)))


def joint_state(stamp: tuple[int, int], frame_id: str, names, position, velocity,
                effort) -> bytes:
    """sensor_msgs/JointState."""
    sequences = [np.asarray(values, float) for values in (position, velocity, effort)]
    template, offsets = _joint_state_layout(frame_id, tuple(names),
                                            tuple(len(v) for v in sequences))
    buf = bytearray(template)
    buf[4:12] = _STAMP.pack(*stamp)
    for offset, values in zip(offsets, sequences):
        buf[offset:offset + 8 * len(values)] = _f64_bytes(values)
    return bytes(buf)


def clock(stamp: tuple[int, int]) -> bytes:
    """rosgraph_msgs/Clock."""
    return ENCAPSULATION + _STAMP.pack(*stamp)


# The messages of every record instant (odometry, joint states) have fixed frame ids and
# names: their bytes around the numbers are built once (by Writer, so the same layout) and
# the stamp and numbers filled in.
_STAMP = struct.Struct('<iI')
_ZERO_COVARIANCE_BYTES = ZERO_COVARIANCE.tobytes()


def _f64_bytes(values) -> bytes:
    if values is ZERO_COVARIANCE:
        return _ZERO_COVARIANCE_BYTES
    return np.ascontiguousarray(values, '<f8').tobytes()


@functools.lru_cache(maxsize=256)
def _after_stamp(*texts: str) -> bytes:
    """The bytes after a header's stamp up to the float64 fields that follow the strings
    `texts` (the header's frame id first): their lengths, bytes and padding."""
    w = Writer()
    w.header((0, 0), texts[0])
    for text in texts[1:]:
        w.string(text)
    w._align(8)
    return bytes(w.buf[len(ENCAPSULATION) + _STAMP.size:])


@functools.lru_cache(maxsize=256)
def _joint_state_layout(frame_id: str, names: tuple[str, ...], counts: tuple[int, ...]
                        ) -> tuple[bytes, tuple[int, ...]]:
    """A JointState's bytes with zero stamp and values, and the offset of each sequence's
    values (position, velocity, effort of `counts` values each)."""
    w = Writer()
    w.header((0, 0), frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    offsets = []
    for count in counts:
        w.f64_sequence(np.zeros(count))
        offsets.append(len(w.buf) - 8 * count)
    return bytes(w.buf), tuple(offsets)
