"""The sensor model: a relative navigation sensor for estimators, the target's pose and rate
as the chaser would measure them, with seeded white noise, constant biases and a latency
(`sensors.*`). Arrays only; ros/sensing.py encodes a sample as the ROS message.

A measurement (nav_msgs/Odometry on `~/sensors/target_relative`: header frame `chaser`,
child frame `target`): pose (7,) = the target's centre in chaser body axes and its attitude
relative to the chaser (target to chaser, quaternion x y z w); twist (6,) = the target's
velocity relative to the chaser in chaser axes, then the target's body rate (target axes). Each
quantity gets a constant bias drawn once per run (normal, std `*_bias_*`, per axis) plus white
noise (std `*_noise_*` per axis, per sample); the attitude noise and bias are small rotations
(rotation vector, rad). A sample taken at t is published once t + latency_s has been reached,
stamped t (the time it is valid for): an estimator sees the latency as the stamp's lag.
Covariances: the white noise's variances on the diagonal. Seeded by run.seed and
sensors.seed, so lockstep runs stay reproducible.
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np


class Measurement(NamedTuple):
    """One sample: valid at time_s; pose (7,), twist (6,) as above."""

    time_s: float
    pose: np.ndarray
    twist: np.ndarray


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions x y z w."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def _small_rotation(vector: np.ndarray) -> np.ndarray:
    """The quaternion (x y z w) of rotation vector `vector` (rad)."""
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = vector / angle
    return np.array([*(axis * np.sin(angle / 2)), np.cos(angle / 2)])


class RelativeSensor:
    """Samples of the target relative to the chaser, noisy, biased and late."""

    def __init__(self, cfg, seed: int):
        s = cfg.sensors
        self._rng = np.random.default_rng([seed, s.seed])
        self.latency_s = s.latency_s
        self._noise = np.array([s.position_noise_m] * 3 + [s.attitude_noise_rad] * 3
                               + [s.velocity_noise_mps] * 3 + [s.rate_noise_rad_s] * 3)
        self._bias = self._rng.normal(0.0, 1.0, 12) * np.array(
            [s.position_bias_m] * 3 + [s.attitude_bias_rad] * 3
            + [s.velocity_bias_mps] * 3 + [s.rate_bias_rad_s] * 3)
        self._pending: deque[Measurement] = deque()
        self._last_period = -1  # the control period last sampled (wants)
        self.covariance = np.diag(self._noise[0:6] ** 2).ravel()  # (36,) pose, row-major
        self.twist_covariance = np.diag(self._noise[6:12] ** 2).ravel()  # (36,) twist

    def wants(self, period: int, periods_per_sample: int) -> bool:
        """Whether control period `period` (counted from t = 0: simulated time) is a sampling
        instant, every `periods_per_sample`-th, not sampled yet (it is then booked)."""
        if period % periods_per_sample or period <= self._last_period:
            return False
        self._last_period = period
        return True

    def sample(self, time_s: float, target, chaser) -> None:
        """Measure now: the true states at `time_s`, each with pose (7,: position, quaternion
        x y z w), twist (6,: body axes) and rotation (3, 3: body to launcher), as
        ros/bodies.BodyState; the sample waits for the latency."""
        r_c, r_t = chaser.rotation, target.rotation
        error = self._bias + self._rng.normal(0.0, 1.0, 12) * self._noise
        pose = np.empty(7)
        pose[0:3] = r_c.T @ (target.pose[0:3] - chaser.pose[0:3]) + error[0:3]
        q_c_inv = chaser.pose[3:7] * np.array([-1.0, -1.0, -1.0, 1.0])
        q_rel = _quat_mul(_small_rotation(error[3:6]), _quat_mul(q_c_inv, target.pose[3:7]))
        pose[3:7] = q_rel / np.linalg.norm(q_rel)
        twist = np.empty(6)
        twist[0:3] = r_c.T @ (r_t @ target.twist[0:3] - r_c @ chaser.twist[0:3]) + error[6:9]
        twist[3:6] = target.twist[3:6] + error[9:12]
        self._pending.append(Measurement(time_s, pose, twist))

    def due(self, time_s: float) -> list[Measurement]:
        """The measurements whose latency has passed by `time_s`, oldest first."""
        out = []
        while self._pending and self._pending[0].time_s + self.latency_s <= time_s + 1e-12:
            out.append(self._pending.popleft())
        return out
