"""An estimator of the target's motion from the relative navigation sensor (docs/gnc.md, "The
example GNC node"): a multiplicative extended Kalman filter (Markley and Crassidis 2014,
ch. 6; Lefferts, Markley and Shuster 1982) on the target's attitude error and body rate, with
a linear one on its position and velocity relative to the chaser. Arrays in, arrays out; no
ROS (the example GNC node feeds it, tethernet_ros/ros/gnc_example.py).

State: the attitude q (w, x, y z; target body to launcher), the body rate omega (rad/s, body
axes), the relative position r = target - chaser and velocity v (m, m/s, launcher frame). The
covariance P (12 x 12) is over the error state (dtheta, domega, dr, dv), dtheta the small
rotation in body axes with q_true = q (x) exp(dtheta / 2).

- Prediction: Euler's equations I domega/dt = tau - omega x I omega with a known torque tau
  (the tether's, from its tension and the estimated bridle) and the relative acceleration a
  (from the tension and the chaser's force) as inputs; unknown torques and forces as white
  process noise (`angular_accel_psd`, `accel_psd`: spectral densities, rad^2/s^3, m^2/s^3).
- Update: the sensor measures all four directly (attitude, rate, position, velocity with
  white noise of the given stds), so H is the identity on the error state.
- The sensor's constant biases are not observable from its own samples: they stay in the
  estimate (their std is the error floor, see test/test_estimator.py).

A measurement is processed at its stamp (the instant it is valid for); `predicted` carries
the estimate forward over the latency to the current time without changing the filter.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tethernet_ros.control.sense import cross3


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of rotation vector `rotvec` (rad)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * rotvec)]) / np.sqrt(1.0 + 0.25 * angle * angle)
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * rotvec / angle)])


def quat_log(q: np.ndarray) -> np.ndarray:
    """The rotation vector (rad, angle in [0, pi]) of unit quaternion q (w, x, y, z)."""
    q = q if q[0] >= 0.0 else -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


def quat_rotation(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of unit quaternion q (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


_ZERO = (0.0, 0.0, 0.0)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class Estimate:
    """The estimate at `time_s`: attitude (w, x, y, z), body rate (rad/s, body axes), relative
    position and velocity (target - chaser, launcher frame), and the error covariance."""

    time_s: float
    quaternion: np.ndarray
    omega_rad_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    covariance: np.ndarray | None  # (12, 12): dtheta, domega, dr, dv (None: not carried)

    @property
    def rotation(self) -> np.ndarray:
        """The attitude as a rotation matrix (body to launcher)."""
        return quat_rotation(self.quaternion)


class TargetFilter:
    """The filter above; `update` with each measurement in stamp order, `predicted` for now."""

    SUBSTEP_S = 0.01  # the prediction integrates Euler's equations in steps of at most this

    def __init__(self, inertia_kg_m2, *, attitude_noise_rad: float, rate_noise_rad_s: float,
                 position_noise_m: float, velocity_noise_mps: float,
                 angular_accel_psd: float = 2e-6, accel_psd: float = 1e-3):
        self.inertia = np.asarray(inertia_kg_m2, dtype=float)
        self._r = np.diag(np.repeat([attitude_noise_rad, rate_noise_rad_s, position_noise_m,
                                     velocity_noise_mps], 3) ** 2)
        self._qc = np.repeat([0.0, angular_accel_psd, 0.0, accel_psd], 3)
        self.estimate: Estimate | None = None

    def _propagate(self, e: Estimate, time_s: float, torque_nm: np.ndarray,
                   accel_mps2: np.ndarray, covariance: bool = True) -> Estimate:
        """`e` carried to `time_s` (torque in body axes, acceleration in launcher axes); the
        covariance too unless `covariance` is false (the mean does not depend on it)."""
        q, w, r, v, p = e.quaternion, e.omega_rad_s, e.position_m, e.velocity_mps, e.covariance
        inertia, span = self.inertia, time_s - e.time_s
        n = max(1, int(np.ceil(span / self.SUBSTEP_S - 1e-9))) if span > 0 else 0
        for _ in range(n):
            dt = span / n
            if covariance:
                f = np.zeros((12, 12))  # the error state's Jacobian
                f[0:3, 0:3], f[0:3, 3:6] = -_skew(w), np.eye(3)
                f[3:6, 3:6] = ((_skew(inertia * w) - _skew(w) @ np.diag(inertia))
                               / inertia[:, None])
                f[6:9, 9:12] = np.eye(3)
                phi = np.eye(12) + f * dt + 0.5 * (f @ f) * dt * dt
                p = phi @ p @ phi.T + np.diag(self._qc * dt)

            def wdot(w_):
                return (torque_nm - cross3(w_, inertia * w_)) / inertia
            k1 = wdot(w)
            k2 = wdot(w + 0.5 * dt * k1)
            k3 = wdot(w + 0.5 * dt * k2)
            k4 = wdot(w + dt * k3)
            w_next = w + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = quat_mul(q, quat_exp(0.5 * dt * (w + w_next)))
            q = q / np.linalg.norm(q)
            r = r + v * dt + 0.5 * accel_mps2 * dt * dt
            v = v + accel_mps2 * dt
            w = w_next
        return Estimate(time_s, q, w, r, v, 0.5 * (p + p.T) if covariance else None)

    def update(self, time_s: float, quaternion, omega_rad_s, position_m, velocity_mps, *,
               torque_nm=_ZERO, accel_mps2=_ZERO) -> Estimate:
        """Take one measurement valid at `time_s` (the four measured quantities, as in the
        state), after predicting to it under `torque_nm` (body) and `accel_mps2` (launcher)."""
        z_q = np.asarray(quaternion, dtype=float)
        z = [np.asarray(x, dtype=float) for x in (omega_rad_s, position_m, velocity_mps)]
        if self.estimate is None:  # the first measurement, with its noise as the uncertainty
            self.estimate = Estimate(time_s, z_q / np.linalg.norm(z_q), *z, self._r.copy())
            return self.estimate
        e = self._propagate(self.estimate, time_s, np.asarray(torque_nm, float),
                            np.asarray(accel_mps2, float))
        innovation = np.concatenate([quat_log(quat_mul(e.quaternion * [1, -1, -1, -1], z_q)),
                                     z[0] - e.omega_rad_s, z[1] - e.position_m,
                                     z[2] - e.velocity_mps])
        gain = e.covariance @ np.linalg.inv(e.covariance + self._r)
        dx = gain @ innovation
        ikh = np.eye(12) - gain
        p = ikh @ e.covariance @ ikh.T + gain @ self._r @ gain.T  # Joseph form
        self.estimate = Estimate(time_s, quat_mul(e.quaternion, quat_exp(dx[0:3])),
                                 e.omega_rad_s + dx[3:6], e.position_m + dx[6:9],
                                 e.velocity_mps + dx[9:12], 0.5 * (p + p.T))
        return self.estimate

    def predicted(self, time_s: float, *, torque_nm=_ZERO, accel_mps2=_ZERO,
                  covariance: bool = True) -> Estimate | None:
        """The estimate carried to `time_s` (past the last measurement's stamp: its latency);
        None before the first measurement. The filter itself is not changed. With
        `covariance` false only the mean is carried (the same bits, at about half the cost)
        and the covariance is None."""
        if self.estimate is None:
            return None
        return self._propagate(self.estimate, time_s, np.asarray(torque_nm, float),
                               np.asarray(accel_mps2, float), covariance)


def attitude_error_rad(q_estimate: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """The estimate's attitude error as a rotation vector in body axes (rad):
    q_true = q_estimate (x) exp(error / 2)."""
    return quat_log(quat_mul(np.asarray(q_estimate) * [1, -1, -1, -1], np.asarray(q_true)))
