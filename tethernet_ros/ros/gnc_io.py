"""The example GNC node's ROS-side helpers (ros/gnc_example.py): the capture node's
configuration read over its parameter service, and stamps and arrays from its messages."""
from __future__ import annotations

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from tethernet_ros import interface as names
from tethernet_ros.config import FIELDS, Config

PARAMS_S = 120.0  # failure deadline for the capture node's parameter service (its start)


def stamp_ns(msg) -> int:
    """A stamped message's header stamp (ns)."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def odometry_arrays(odom: Odometry):
    """(position, quaternion w x y z, body-axes velocity, body rate) of an Odometry."""
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    v, w = odom.twist.twist.linear, odom.twist.twist.angular
    return (np.array([p.x, p.y, p.z]), np.array([q.w, q.x, q.y, q.z]),
            np.array([v.x, v.y, v.z]), np.array([w.x, w.y, w.z]))


def remote_config(node: Node, timeout_s: float = PARAMS_S) -> Config:
    """The configuration of the capture node `node` flies against, from its parameters
    (GetParameters on `/tethernet_capture/get_parameters`)."""
    client = node.create_client(GetParameters, f'{names.NODE_NAMESPACE}/get_parameters')
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise RuntimeError(f'{names.NODE_NAMESPACE}/get_parameters not offered')
    keys = list(FIELDS)
    future = client.call_async(GetParameters.Request(names=keys))
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if future.result() is None:
        raise RuntimeError('the capture node did not answer get_parameters')
    values = {k: parameter_value_to_python(v) for k, v in zip(keys, future.result().values)}
    node.destroy_client(client)
    return Config().replace(**values)
