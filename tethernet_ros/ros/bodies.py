"""The state topics from state arrays: the target's and the chaser's odometry, the two lines'
joint states, and the frame transforms of both bodies. No I/O.

A rigid body's state is the solver's 13-vector (physics/target.py: centre, velocity,
attitude w x y z body-to-launcher, angular momentum in the launcher frame). Its odometry
follows nav_msgs/Odometry's convention: the pose in the header's frame (`launcher`), the
twist in the child frame, the body's own axes: the velocity of its centre and its body
angular rate, both resolved in body axes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tethernet_ros.interface import CLOSING_LINE_JOINT, FRAME_ID, TETHER2_JOINT, TETHER_JOINT
from tethernet_ros.physics.target import T_IX, T_IY, T_IZ, rotation
from tethernet_ros.ros import cdr


@dataclass(frozen=True)
class BodyState:
    """A rigid body's pose and body-frame twist, as Odometry carries them."""

    pose: np.ndarray   # (7,) position m (launcher), quaternion x y z w (body to launcher)
    twist: np.ndarray  # (6,) velocity m/s, angular rate rad/s, both in body axes

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) body to launcher."""
        x, y, z, w = self.pose[3:7]
        return rotation(np.array([w, x, y, z]))


def body_state(state: np.ndarray, params: np.ndarray) -> BodyState:
    """The pose and body-frame twist of a body state (13,) with inertia params (tparams)."""
    q = np.ascontiguousarray(state[6:10])
    r = rotation(q)
    pose = np.empty(7)
    pose[0:3], pose[3:6], pose[6] = state[0:3], q[1:4], q[0]
    twist = np.empty(6)
    twist[0:3] = r.T @ state[3:6]
    twist[3:6] = (r.T @ state[10:13]) / params[[T_IX, T_IY, T_IZ]]  # I^-1 R^T L
    return BodyState(pose, twist)


def odometry(body: BodyState, time_s: float, child_frame_id: str) -> bytes:
    """nav_msgs/Odometry (serialised) of `body` at simulated time `time_s`."""
    return cdr.odometry(cdr.stamp(time_s), FRAME_ID, child_frame_id, body.pose, body.twist)


def tether_state(time_s: float, paid_out_m: float, paid_out_rate_mps: float,
                 tension_n: float, second: tuple[float, float, float] | None = None) -> bytes:
    """The main tether as a prismatic joint (sensor_msgs/JointState, serialised); with
    `second` (paid out m, its rate m/s, tension N; tether.attachments 2) the second main
    tether as a second joint, TETHER2_JOINT."""
    if second is None:
        return cdr.joint_state(cdr.stamp(time_s), FRAME_ID, [TETHER_JOINT], [paid_out_m],
                               [paid_out_rate_mps], [tension_n])
    return cdr.joint_state(cdr.stamp(time_s), FRAME_ID, [TETHER_JOINT, TETHER2_JOINT],
                           [paid_out_m, second[0]], [paid_out_rate_mps, second[1]],
                           [tension_n, second[2]])


def closing_line_state(time_s: float, rest_length_m: float, rest_rate_mps: float,
                       tension_n: float) -> bytes:
    """The closing line as a prismatic joint (sensor_msgs/JointState, serialised)."""
    return cdr.joint_state(cdr.stamp(time_s), FRAME_ID, [CLOSING_LINE_JOINT],
                           [rest_length_m], [rest_rate_mps], [tension_n])


class RateOf:
    """The rate of a sampled value between successive samples (0 for the first, or when the
    time has not moved)."""

    def __init__(self) -> None:
        self._last: tuple[float, float] | None = None
        self.rate = 0.0

    def sample(self, time_s: float, value: float) -> float:
        """Record `value` at `time_s`; return its rate since the previous sample."""
        if self._last is not None and time_s > self._last[0]:
            self.rate = (value - self._last[1]) / (time_s - self._last[0])
        elif self._last is None:
            self.rate = 0.0
        self._last = (time_s, value)
        return self.rate
