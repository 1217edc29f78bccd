"""The example GNC node flying on measurements (docs/gnc.md, "The example GNC node"), and the
sensor's rate on simulated time. The real nodes from their console entry points, over DDS;
bags read back with mcap-ros2-support's decoder (test_gnc_ros.Node)."""
import threading

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from test_gnc_ros import MISSION, Node

from tethernet_ros.config import load_config
from tethernet_ros.interface import DIAGNOSTICS, LAUNCH, TARGET_RELATIVE, resolved

from ros_harness import diagnostic_values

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
