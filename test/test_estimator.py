"""capture/estimator.py against a simulated truth: a torque-free tumbling body measured with
the mission's sensor noise (config sensors.*), as the example GNC node feeds it."""
import math

import numpy as np

from tethernet_ros.capture.estimator import (
    TargetFilter,
    attitude_error_rad,
    quat_exp,
    quat_mul,
)
from tethernet_ros.config import Config
from tethernet_ros.control.sense import cross3

SENSORS = Config().sensors
INERTIA = np.array([1625.0, 1625.0, 1000.0])  # the default target: 1500 kg, 2 x 2 x 3 m box
PERIOD_S = 10 * 0.01043  # the sensor's sampling: 10 control periods of the default mission
SPAN_S = 40.0


def _truth(dt_s=PERIOD_S / 20):
    """(times, quaternions, body rates, relative positions, velocities) at PERIOD_S of a
    tumbling body (15 deg/s about an axis 30 deg off its symmetry axis: it nutates), its
    centre 40 m away drifting at 0.05 m/s; Euler's equations by RK4 at 5 ms."""
    w = math.radians(15.0) * np.array([math.sin(math.radians(30)), 0.0,
                                       math.cos(math.radians(30))])
    q, r = np.array([1.0, 0.0, 0.0, 0.0]), np.array([40.0, 0.0, 0.0])
    v = np.array([0.05, 0.02, 0.0])

    def wdot(w_):
        return -np.cross(w_, INERTIA * w_) / INERTIA
    out, t, every = [], 0.0, round(PERIOD_S / dt_s)
    for k in range(int(SPAN_S / dt_s) + 1):
        if k % every == 0:
            out.append((t, q.copy(), w.copy(), r + v * t, v.copy()))
        k1 = wdot(w)
        k2 = wdot(w + 0.5 * dt_s * k1)
        k3 = wdot(w + 0.5 * dt_s * k2)
        k4 = wdot(w + dt_s * k3)
        w_next = w + dt_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q = quat_mul(q, quat_exp(0.5 * dt_s * (w + w_next)))
        q /= np.linalg.norm(q)
        w, t = w_next, t + dt_s
    return out


def _run(bias_scale: float = 0.0, seed: int = 0):
    """The filter over the truth's samples, each with the sensor's white noise (and, if
    `bias_scale`, its constant biases drawn at that many stds); the errors after 10 s."""
    rng = np.random.default_rng(seed)
    s = SENSORS
    noise = np.repeat([s.attitude_noise_rad, s.rate_noise_rad_s, s.position_noise_m,
                       s.velocity_noise_mps], 3)
    bias = bias_scale * np.repeat([s.attitude_bias_rad, s.rate_bias_rad_s, s.position_bias_m,
                                   s.velocity_bias_mps], 3) * rng.choice([-1.0, 1.0], 12)
    f = TargetFilter(INERTIA, attitude_noise_rad=s.attitude_noise_rad,
                     rate_noise_rad_s=s.rate_noise_rad_s, position_noise_m=s.position_noise_m,
                     velocity_noise_mps=s.velocity_noise_mps)
    truth = _truth()
    errors, late = [], []
    for k, (t, q, w, r, v) in enumerate(truth):
        e = bias + rng.normal(0.0, 1.0, 12) * noise
        # the sensor's attitude error is a small rotation in the chaser's (here launcher) axes
        q_m = quat_mul(quat_exp(e[0:3]), q)
        est = f.update(t, q_m, w + e[3:6], r + e[6:9], v + e[9:12])
        if t >= 10.0:
            errors.append(np.concatenate([attitude_error_rad(est.quaternion, q),
                                          est.omega_rad_s - w]))
            if k + 1 < len(truth):  # one sample period later, from this estimate
                t1, q1, w1, _, _ = truth[k + 1]
                ahead = f.predicted(t1)
                late.append(np.concatenate([attitude_error_rad(ahead.quaternion, q1),
                                            ahead.omega_rad_s - w1]))
        assert np.isfinite(est.covariance).all()
    return np.array(errors), np.array(late), f


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(a * a, axis=1))))


def test_the_filter_tracks_a_tumbling_body_better_than_its_raw_measurements():
    errors, late, f = _run()
    s = SENSORS
    att, rate = _rms(errors[:, 0:3]), _rms(errors[:, 3:6])
    att_ahead, rate_ahead = _rms(late[:, 0:3]), _rms(late[:, 3:6])
    raw_att, raw_rate = math.sqrt(3) * s.attitude_noise_rad, math.sqrt(3) * s.rate_noise_rad_s
    print(f'RMS error after 10 s: attitude {att:.5f} rad (raw {raw_att:.5f}), rate {rate:.6f} '
          f'rad/s (raw {raw_rate:.6f}); one period ahead {att_ahead:.5f}, {rate_ahead:.6f}')
    # the filter must beat a raw sample by a factor 2 at least (the rate integrated into the
    # attitude over many samples: a steady-state Kalman gain well below 1 averages about
    # 1 / gain samples; measured 0.0029 rad against 0.0173 and 1.2e-3 rad/s against 3.5e-3)
    assert att < 0.5 * raw_att and rate < 0.5 * raw_rate
    # carried one sample period (0.104 s, about the sensor's 0.1 s latency) ahead by Euler's
    # equations it is still as good (the motion is torque-free: the model is exact)
    assert att_ahead < 0.5 * raw_att and rate_ahead < 0.5 * raw_rate
    # its covariance is consistent: the attitude's 1-sigma bound (trace of its block) within
    # a factor 2 of the RMS error it made
    sigma_att = math.sqrt(np.trace(f.estimate.covariance[0:3, 0:3]))
    assert 0.5 < att / sigma_att < 2.0, (att, sigma_att)


def test_the_sensors_biases_stay_in_the_estimate():
    """A constant bias is not observable from the sensor's own samples: the error is the bias
    (3 stds of the mission's, per axis) within the white noise's share found above."""
    errors, _, _ = _run(bias_scale=3.0, seed=1)
    s = SENSORS
    bias_att = 3.0 * math.sqrt(3) * s.attitude_bias_rad
    bias_rate = 3.0 * math.sqrt(3) * s.rate_bias_rad_s
    att, rate = _rms(errors[:, 0:3]), _rms(errors[:, 3:6])
    print(f'with 3-sigma biases: attitude {att:.5f} rad (bias {bias_att:.5f}), rate {rate:.6f}'
          f' rad/s (bias {bias_rate:.6f})')
    # the bias plus at most the unbiased filter's error (0.5 raw, the test above)
    assert att < bias_att + 0.5 * math.sqrt(3) * s.attitude_noise_rad
    assert rate < bias_rate + 0.5 * math.sqrt(3) * s.rate_noise_rad_s
    assert att > 0.5 * bias_att  # and not filtered away: it is there


def test_the_mean_alone_is_carried_to_the_same_bits():
    # the example GNC node predicts without the covariance (its law reads the mean only)
    _, _, f = _run()
    t = f.estimate.time_s + 0.2
    kw = {'torque_nm': np.array([0.3, -0.2, 0.1]), 'accel_mps2': np.array([0.01, 0.0, -0.02])}
    full, mean = f.predicted(t, **kw), f.predicted(t, covariance=False, **kw)
    assert mean.covariance is None and full.covariance.shape == (12, 12)
    for name in ('quaternion', 'omega_rad_s', 'position_m', 'velocity_mps'):
        assert np.array_equal(getattr(full, name), getattr(mean, name)), name


def test_cross3_is_np_cross_to_the_bit():
    rng = np.random.default_rng(0)
    for a, b in zip(rng.normal(0.0, 10.0, (2000, 3)), rng.normal(0.0, 1e-3, (2000, 3))):
        assert np.array_equal(cross3(a, b), np.cross(a, b))
