"""The example GNC node flying on measurements (docs/gnc.md, "The example GNC node"), and the
sensor's rate on simulated time. The real nodes from their console entry points, over DDS;
bags read back with mcap-ros2-support's decoder (test_gnc_ros.Node)."""
import threading

import numpy as np
import pytest
import test_gnc_ros
from diagnostic_msgs.msg import DiagnosticArray
from test_gnc_ros import MISSION, Node, _bits

from tethernet_ros.config import load_config
from tethernet_ros.interface import (
    CHASER_ODOM,
    CHASER_WRENCH,
    CLOCK,
    DIAGNOSTICS,
    ESTIMATE_ERROR,
    ESTIMATE_ODOM,
    LAUNCH,
    TARGET_ODOM,
    TARGET_RELATIVE,
    WINCH_TENSION,
    resolved,
)
from tethernet_ros.logs.post_capture import post_capture
from tethernet_ros.logs.reader import load

from ros_harness import GncExampleProcess, diagnostic_values

# -- the sensor's rate follows simulated time ----------------------------------------------------

SENSED_S = 4.0  # simulated span of each run: about 40 samples at the mission's 10 Hz


def _sensor_stamps_s(factor: float, results: dict) -> None:
    """A run of SENSED_S paced at `factor` (0: as fast as possible), not in lockstep: the
    stamps (s) of its bag's measurements."""
    node = Node('sensors.enabled:=true', f'solver.duration_s:={SENSED_S}',
                f'node.real_time_factor:={factor}', 'node.markers_rate_hz:=1.0')
    try:
        diag = node.client.subscribe(DiagnosticArray, DIAGNOSTICS)
        assert node.trigger(LAUNCH).success
        diag.wait_for(lambda m: m and diagnostic_values(m[-1])['finished'] == 'True',
                      timeout=300.0)
    finally:
        node.close()
    results[factor] = np.array([sec + 1e-9 * nanosec for _, m in
                                node.bag()[resolved(TARGET_RELATIVE)] for sec, nanosec in
                                [m[0][0]]])


def test_the_sensor_samples_per_simulated_second_follow_its_rate_at_any_real_time_factor():
    results: dict = {}
    runs = [threading.Thread(target=_sensor_stamps_s, args=(f, results)) for f in (2.0, 0.0)]
    for r in runs:
        r.start()
    for r in runs:
        r.join(timeout=900)
    rate_hz = load_config(MISSION).sensors.rate_hz
    for factor, stamps in results.items():
        # a sample every round(1 / (rate_hz x period)) control periods, on simulated time: 10
        # periods of 0.01043 s (0.1043 s, 9.59 per simulated second: within one of rate_hz)
        gaps = np.diff(stamps)
        assert gaps == pytest.approx(np.full_like(gaps, gaps[0]), abs=2e-9), (factor, gaps)
        per_s = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        print(f'real_time_factor {factor:g}: {len(stamps)} samples, {per_s:.3f} per '
              f'simulated second')
        assert abs(per_s - rate_hz) < 1.0, (factor, per_s)
        # from t = 0 to the last one out before the end (latency_s = 0.1 s)
        assert stamps[0] == 0.0 and stamps[-1] > SENSED_S - 0.1 - 2 * gaps[0], stamps[-1]
    # the same instants at both factors: the pacing no longer enters the schedule
    assert np.array_equal(results[2.0], results[0.0])


# -- the example node on measurements --------------------------------------------------------------

SPAN_S = test_gnc_ros.SPAN_S  # 40 s of the towed mission (test_gnc_ros.TOWED)
SHORT_S = 10.0  # the run compared with SPAN_S's for identical bags: the line closes at 5.3 s
BUILT_IN = tuple(o for o in test_gnc_ros.TOWED if not o.startswith('detumble.'))
SAFE_M = 20.0  # chaser.safe_distance_m of the mission: centres never closer


def _separations_m(bag: dict) -> np.ndarray:
    target = [m[2][0][0] for _, m in bag[resolved(TARGET_ODOM)]]
    chaser = [m[2][0][0] for _, m in bag[resolved(CHASER_ODOM)]]
    return np.linalg.norm(np.array(target) - np.array(chaser), axis=1)


def _built_in(results: dict) -> None:
    test_gnc_ros.stepped_alone(results, 'built_in', *BUILT_IN)


def _uncontrolled(results: dict) -> None:
    test_gnc_ros.stepped_alone(results, 'none', *test_gnc_ros.TOWED)


def _on_measurements(results: dict, key: str, span_s: float) -> None:
    """The example node on the sensor, in lockstep, over span_s: the capture node's bag."""
    node = Node(*test_gnc_ros.TOWED, 'sensors.enabled:=true', f'solver.duration_s:={span_s}')
    try:
        gnc = GncExampleProcess('lockstep:=true', domain_id=node.domain)
        assert gnc.wait(timeout=1800) == 0, gnc.proc.stdout.read()
    finally:
        node.close()
    results[key] = node.bag()
    (bag_dir,) = node.logs.glob('*/')
    results[f'{key}_log'] = load(bag_dir)  # the package's own reader (replay, plots)


def _stamp_s(msg) -> float:
    (sec, nanosec), _ = msg[0]
    return sec + 1e-9 * nanosec


def test_the_example_gnc_node_flies_on_its_estimate_holding_the_separation():
    results: dict = {}
    runs = [threading.Thread(target=f, args=(results, *a)) for f, a in (
        (_built_in, ()), (_uncontrolled, ()), (_on_measurements, ('gnc', SPAN_S)),
        (_on_measurements, ('short', SHORT_S)))]
    for r in runs:
        r.start()
    for r in runs:
        r.join(timeout=2400)
    gnc = results['gnc']
    rates = {k: test_gnc_ros._rates_deg_s(results[k]) for k in ('gnc', 'built_in', 'none')}
    window = SPAN_S - 10.0
    residual = {k: r[r[:, 0] >= window, 1].max() for k, r in rates.items()}
    closest = _separations_m(gnc).min()
    # the estimate and its error in the capture node's bag (log.extra_topics), each logged
    # at the instant of the state it answers (one on every state from the line's closing)
    estimates, errors = gnc[ESTIMATE_ODOM], gnc[ESTIMATE_ERROR]
    states = [m for _, m in gnc[resolved(TARGET_ODOM)] if _stamp_s(m) >= _stamp_s(
        estimates[0][1])]
    assert [log_ns for log_ns, _ in estimates] == [log_ns for log_ns, _ in errors]
    assert 5.0 < _stamp_s(estimates[0][1]) < 6.0 and len(estimates) >= len(states) - 2
    assert all(abs(round(_stamp_s(m) * 1e9) - log_ns) <= 1 for log_ns, m in estimates + errors)
    # RMS from 10 s (the line closes at 5.3 s: the tow, the filter settled on the sensor)
    e = np.array([m[2] for _, m in errors if _stamp_s(m) >= 10.0])
    # the package's reader and the post-capture figure's series read the same estimate
    data = results['gnc_log']
    assert np.array_equal(data.estimate_error[data.estimate_error_t >= 10.0], e)
    post = post_capture(data)
    rates_estimated = np.degrees([np.linalg.norm(m[3][0][1]) for _, m in estimates])
    assert np.allclose(post.estimate_rate_deg_s, rates_estimated, rtol=1e-12, atol=0.0)
    att_rms = float(np.sqrt(np.mean(np.sum(e[:, 0:3] ** 2, axis=1))))
    rate_rms = float(np.sqrt(np.mean(np.sum(e[:, 3:6] ** 2, axis=1))))
    print(f'residual rate over {window:g}-{SPAN_S:g} s: example on measurements '
          f'{residual["gnc"]:.2f} deg/s, built-in {residual["built_in"]:.2f} deg/s; closest '
          f'centres {closest:.1f} m; estimation error RMS from 10 s: attitude {att_rms:.4f} rad, '
          f'rate {rate_rms:.5f} rad/s ({len(e)} samples)')
    # measured: 2.80 against 8.49 deg/s (the built-in starts 2 s after closing, and at
    # 0.01 / s^2 its hold is slow), closest 40.3 m, 0.0079 rad and 0.0019 rad/s
    assert rates['gnc'][-1, 0] == pytest.approx(SPAN_S, abs=0.02)
    assert rates['none'][-1, 0] == rates['gnc'][-1, 0]
    assert closest > SAFE_M
    # faster than no control: 15.5 deg/s over the window without commands (a lockstep run
    # without commands, the same on every run); 0.6 of it fails a node that does not control
    # (1.0) or whose law has not started by 20 s. The 2x bound below alone would not: the
    # built-in law leaves 8.49 deg/s here (it starts 2 s after closing), 2x is above 15.5
    assert residual['none'] == pytest.approx(15.5, abs=0.05)
    assert residual['gnc'] < 0.6 * residual['none']
    # issue 28's acceptance: within 2x of the built-in controller's on the same seed
    assert residual['gnc'] < 2.0 * residual['built_in']
    # the error is the sensor's bias plus the filter's share: test_estimator, 3-sigma biases
    # (0.026 rad, 0.0052 rad/s) plus half a raw sample's noise (0.0087 rad, 0.0017 rad/s)
    assert att_rms < 0.035 and rate_rms < 0.007
    # it flew through the interface: its commands are in the bag, every one taken (the bag's
    # last diagnostics, at the run's end: as many received as the bag holds, none refused)
    counts = test_gnc_ros._commands_in_bag(gnc[DIAGNOSTICS][-1][1])
    assert counts['rejected'] == '0', counts['last_rejection']
    assert len(gnc[resolved(CHASER_WRENCH)]) > 1000
    assert int(counts['wrench_received']) == len(gnc[resolved(CHASER_WRENCH)])
    assert int(counts['winch_received']) == len(gnc[resolved(WINCH_TENSION)])
    assert resolved(CHASER_WRENCH) not in results['none']
    _check_identical_over(results['short'], gnc, SHORT_S)


def _check_identical_over(short: dict, long: dict, span_s: float) -> None:
    """Two lockstep runs of the example node, one of span_s and one longer, give bags
    bit-identical message by message (stamp, log time, every value), the estimate and its
    error included, up to the shorter run's last period (its end publishes everything once
    more, and its `~/metrics` and diagnostics carry its own duration's outcome)."""
    end_ns = round((span_s - 0.02) * 1e9)
    compared = [resolved(t) for t in (TARGET_ODOM, CHASER_ODOM, '~/tether/state',
                                      '~/closing_line/state', CHASER_WRENCH, WINCH_TENSION,
                                      TARGET_RELATIVE)] + [ESTIMATE_ODOM, ESTIMATE_ERROR, CLOCK]
    for topic in compared:
        a = [m for m in short[topic] if m[0] <= end_ns]
        b = [m for m in long[topic] if m[0] <= end_ns]
        assert len(a) > 0, topic
        assert _bits(a) == _bits(b), topic
    # after the line's closing (5.3 s) the example has estimated and commanded for over 4 s
    assert len([m for m in short[ESTIMATE_ODOM] if m[0] <= end_ns]) > 400
