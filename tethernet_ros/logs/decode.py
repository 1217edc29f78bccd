"""The messages a replay reads (MarkerArray, PoseArray, JointState, Odometry, DiagnosticArray),
decoded from their CDR bytes into numpy arrays.

A generic decoder builds one Python object per vertex and colour: for the net's markers that
was most of the time a replay or a plot took to read a bag. Here each sequence of floats is one
`np.frombuffer`. Every field of each message is read, so any of them in little-endian CDR
decodes, whoever wrote it (`test/test_log_decode.py` compares the results with
mcap-ros2-support's decoder on a node's bag and on messages rclpy serialised).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

CDR_LE = b'\x00\x01'  # the encapsulation's representation id: plain CDR, little-endian
_U32, _I32 = struct.Struct('<I'), struct.Struct('<i')


@dataclass(frozen=True)
class Marker:
    """The fields of a Marker that a replay draws; arrays are read-only views of the bytes."""

    stamp: tuple[int, int]  # header stamp (sec, nanosec)
    frame_id: str
    ns: str
    id: int
    type: int
    action: int
    pose: np.ndarray        # (7,) position xyz, orientation xyzw
    scale: np.ndarray       # (3,)
    color: np.ndarray       # (4,) RGBA
    points: np.ndarray      # (k, 3)
    colors: np.ndarray      # (k, 4) RGBA, float32
    text: str

    @property
    def time_s(self) -> float:
        """The header stamp in seconds."""
        return self.stamp[0] + 1e-9 * self.stamp[1]


class _Cursor:
    """Reads CDR primitives in order, each aligned to its size from the payload's start."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or bytes(data[:2]) != CDR_LE:
            raise ValueError(f'not little-endian plain CDR (encapsulation {bytes(data[:4])!r})')
        self.data, self.pos = memoryview(data), 4

    def _align(self, size: int) -> None:
        self.pos += -(self.pos - 4) % size

    def u32(self) -> int:
        self._align(4)
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def i32(self) -> int:
        self._align(4)
        (value,) = _I32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def boolean(self) -> bool:
        self.pos += 1
        return self.data[self.pos - 1] != 0

    def string(self) -> str:
        n = self.u32()  # with the terminating NUL
        text = bytes(self.data[self.pos:self.pos + max(n - 1, 0)]).decode()
        self.pos += n
        return text

    def octets(self) -> None:
        """A uint8[] (skipped)."""
        n = self.u32()  # apart: `self.pos += self.u32()` would add to the position before it
        self.pos += n

    def floats(self, dtype: str, count: int) -> np.ndarray:
        size = np.dtype(dtype).itemsize
        if count:
            self._align(size)
        values = np.frombuffer(self.data, dtype, count, self.pos)
        self.pos += size * count
        return values

    def sequence(self, dtype: str, width: int) -> np.ndarray:
        """A sequence of structs of `width` floats: (k, width)."""
        k = self.u32()
        return self.floats(dtype, k * width).reshape(k, width)

    def header(self) -> tuple[tuple[int, int], str]:
        sec = self.i32()
        return (sec, self.u32()), self.string()


def _marker(c: _Cursor) -> Marker:
    stamp, frame_id = c.header()
    ns, id_, type_, action = c.string(), c.i32(), c.i32(), c.i32()
    pose, scale, color = c.floats('<f8', 7), c.floats('<f8', 3), c.floats('<f4', 4)
    c.i32(), c.u32()                # lifetime
    c.boolean()                     # frame_locked
    points, colors = c.sequence('<f8', 3), c.sequence('<f4', 4)
    c.string()                      # texture_resource
    c.header(), c.string(), c.octets()  # texture: sensor_msgs/CompressedImage
    c.sequence('<f4', 2)            # uv_coordinates
    text = c.string()
    c.string()                      # mesh_resource
    c.string(), c.octets()          # mesh_file: filename, data
    c.boolean()                     # mesh_use_embedded_materials
    return Marker(stamp, frame_id, ns, id_, type_, action, pose, scale, color, points, colors,
                  text)


def _decode(data: bytes, read, type_name: str):
    c = _Cursor(data)
    try:
        value = read(c)
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f'not a {type_name}, or truncated ({exc})') from None
    if c.pos > len(c.data):
        raise ValueError(f'{type_name} truncated: {c.pos} bytes read of {len(c.data)}')
    return value


def marker_array(data: bytes) -> list[Marker]:
    """The markers of a serialised visualization_msgs/MarkerArray, in order."""
    return _decode(data, lambda c: [_marker(c) for _ in range(c.u32())], 'MarkerArray')


def pose_array(data: bytes) -> tuple[float, np.ndarray]:
    """geometry_msgs/PoseArray: (stamp in s, (k, 7) poses: position xyz, orientation xyzw)."""
    def read(c: _Cursor):
        (sec, nanosec), _ = c.header()
        return sec + 1e-9 * nanosec, c.sequence('<f8', 7)
    return _decode(data, read, 'PoseArray')


@dataclass(frozen=True)
class Joints:
    """A sensor_msgs/JointState."""

    time_s: float
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def joint_state(data: bytes) -> Joints:
    """sensor_msgs/JointState."""
    def read(c: _Cursor):
        (sec, nanosec), _ = c.header()
        names = [c.string() for _ in range(c.u32())]
        position, velocity, effort = (c.floats('<f8', c.u32()) for _ in range(3))
        return Joints(sec + 1e-9 * nanosec, names, position, velocity, effort)
    return _decode(data, read, 'JointState')


def odometry(data: bytes) -> tuple[float, np.ndarray, np.ndarray]:
    """nav_msgs/Odometry: (stamp in s, (7,) pose: position xyz, orientation xyzw, (6,) twist:
    linear, angular; covariances skipped)."""
    def read(c: _Cursor):
        (sec, nanosec), _ = c.header()
        c.string()                          # child_frame_id
        pose = c.floats('<f8', 7)
        c.floats('<f8', 36)                 # pose covariance
        twist = c.floats('<f8', 6)
        c.floats('<f8', 36)                 # twist covariance
        return sec + 1e-9 * nanosec, pose, twist
    return _decode(data, read, 'Odometry')


def diagnostic_statuses(data: bytes) -> tuple[float, list[tuple[str, str, dict[str, str]]]]:
    """diagnostic_msgs/DiagnosticArray: (stamp in s, [(name, message, key-values)] of every
    status, in order)."""
    def read(c: _Cursor):
        (sec, nanosec), _ = c.header()
        statuses = []
        for _ in range(c.u32()):
            c.pos += 1  # level (a byte)
            name, message, _ = c.string(), c.string(), c.string()  # hardware_id last
            statuses.append((name, message, {c.string(): c.string() for _ in range(c.u32())}))
        return sec + 1e-9 * nanosec, statuses
    return _decode(data, read, 'DiagnosticArray')


def diagnostic_values(data: bytes) -> tuple[float, dict[str, str]]:
    """diagnostic_msgs/DiagnosticArray: (stamp in s, the key-values of its first status)."""
    t, statuses = diagnostic_statuses(data)
    return t, statuses[0][2] if statuses else {}
