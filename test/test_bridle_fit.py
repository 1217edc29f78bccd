"""capture/bridle.BridleFit: a body-fixed bridle recovered from the tether's length."""
import numpy as np

from tethernet_ros.capture.bridle import BridleFit, closing_guess, stretched_length_m
from tethernet_ros.capture.estimator import quat_exp, quat_mul, quat_rotation

BRIDLE_M = np.array([-0.9, 0.4, 0.6])  # the truth, body axes (|r| 1.15 m: on the 2 x 2 x 3 body)
SPOOL_M = np.array([-40.0, 0.0, 0.0])  # the chaser's spool from the target's centre, launcher
REACH_M = 0.5 * np.sqrt(2.0 ** 2 + 2.0 ** 2 + 3.0 ** 2)
RATE_HZ, SPAN_S = 100.0, 60.0
AXIS = [np.cos(np.radians(60.0)), np.sin(np.radians(60.0)), 0.0]  # launcher axes
BOUND_M = 0.05  # the fit's error bound (measured 0.004 m); the closing guess is 0.5 m off


def _samples(axis, rate_rad_s: float, *, seed: int = 0):
    """Samples of a body turning at `rate_rad_s` about launcher `axis`, seen as the example
    sees them: its attitude estimate 0.01 rad off (white), the length with 0.03 m of noise."""
    rng = np.random.default_rng(seed)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    q0 = quat_exp(np.array([0.3, -0.2, 0.5]))
    for k in range(int(SPAN_S * RATE_HZ)):
        t = k / RATE_HZ
        q = quat_mul(quat_exp(axis * rate_rad_s * t), q0)
        length = float(np.linalg.norm(SPOOL_M - quat_rotation(q) @ BRIDLE_M))
        q_est = quat_mul(q, quat_exp(rng.normal(0.0, 0.01, 3)))
        yield t, quat_rotation(q_est).T @ SPOOL_M, length + rng.normal(0.0, 0.03)


def _fitted(samples, tension_n: float = 10.0):
    samples = list(samples)
    fit = BridleFit(closing_guess(samples[0][1], 1.0), reach_m=REACH_M)
    for t, d, length in samples:
        fit.add(t, d, length, tension_n)
    return fit, closing_guess(samples[0][1], 1.0)


def test_a_turning_body_s_bridle_is_recovered_and_the_closing_guess_is_not():
    # a turn per 20 s window about an axis 60 deg from the line: in body axes the line sweeps
    # a cone, so all three directions are seen (mean(u u^T)'s eigenvalues 0.25, 0.375, 0.375)
    fit, guess = _fitted(_samples(AXIS, np.radians(18.0)))
    error, guess_error = (float(np.linalg.norm(r - BRIDLE_M)) for r in (fit.bridle_m, guess))
    print(f'fit {fit.bridle_m.round(3)} error {error:.3f} m; closing guess error '
          f'{guess_error:.3f} m')
    assert fit.fitted_directions == 3
    assert error < BOUND_M
    assert guess_error > 5 * BOUND_M  # the control: what the example flew on before


def test_directions_the_line_has_not_swept_keep_the_guess_s_components():
    # a body at rest: only the component along the line is observable
    fit, guess = _fitted(_samples([0.0, 0.0, 1.0], 0.0))
    d = list(_samples([0.0, 0.0, 1.0], 0.0))[0][1]
    u = d / np.linalg.norm(d)
    assert fit.fitted_directions == 1
    lateral = (fit.bridle_m - guess) - ((fit.bridle_m - guess) @ u) * u
    assert np.linalg.norm(lateral) < 0.02  # the attitude noise's share only
    # along the line it is the truth's (the guess was 1 m toward the spool)
    assert abs((fit.bridle_m - BRIDLE_M) @ u) < 0.02 < abs((guess - BRIDLE_M) @ u)


def test_a_slack_line_is_not_taken():
    fit, guess = _fitted(_samples(AXIS, np.radians(18.0)), tension_n=0.5)
    assert np.array_equal(fit.bridle_m, guess) and fit.fitted_directions == 0


def test_the_stretched_length():
    assert stretched_length_m(40.0, 18.7, 187.0) == 44.0
