"""The relative-navigation sensor's encoding: a control/sensor.py Measurement as the
nav_msgs/Odometry of `~/sensors/target_relative` (header frame `chaser`, child frame
`target`, stamped at the instant it is valid for; covariances: the white noise's variances).
"""
from __future__ import annotations

from tethernet_ros.control.sensor import Measurement, RelativeSensor
from tethernet_ros.interface import CHASER_FRAME, TARGET_FRAME
from tethernet_ros.ros import cdr


def measurement(sample: Measurement, sensor: RelativeSensor) -> bytes:
    """The serialised Odometry of one sample of `sensor`."""
    return cdr.odometry(cdr.stamp(sample.time_s), CHASER_FRAME, TARGET_FRAME, sample.pose,
                        sample.twist, sensor.covariance, sensor.twist_covariance)
