"""`tethernet_gnc_example`: an example GNC node flying the towed capture through ROS alone.

It reads the capture node's parameters once (rcl_interfaces GetParameters on
`/tethernet_capture/get_parameters`: the masses, the inertia, the limits and the detumble
gains of the node it flies against), then the published state (the chaser's odometry, the
tether's state, `~/metrics` for the closing line's `closed`) and, with `sensors.enabled`,
the measurement `~/sensors/target_relative`, and sends only commands (the chaser's wrench,
the winch's tension setpoint): a template for a user's own controller (docs/gnc.md, "The
example GNC node").

With the sensor on it flies on its own estimate (published from the line's closing on):
capture/estimator.TargetFilter takes each measurement at its stamp, with the tether's torque
on the target and the relative acceleration as inputs, and is carried over the latency to
the state's instant. It publishes
that estimate on `~/estimate/target_odom` (its own namespace) and, from `~/target/odom` (the
truth, read for this only, never for control), its error on `~/estimate/error`; the capture
node records both in its bag (log.extra_topics; in lockstep at the state's time, so two runs
give the same bag). Without the sensor it flies on `~/target/odom` itself.

The law is the built-in detumble controller's, control/law.DetumbleLaw, on a Sense built
from the estimate: one law interface (control/law.Law: Sense -> Command). Its separation hold
(the thrust along the line matched to the mean tension, plus a PD on the separation) keeps
the centres at their distance when it starts (docs/gnc.md, "The example GNC node": why an
earlier law let them close).

It acts on every complete state: the state topics at one stamp (and, with the sensor on,
every measurement the node has published by then). With `lockstep` true it also drives
capture_node's `~/step` (node.lockstep): it calls `~/launch` and steps, then on each new state
it commands and steps once, until the run's time reaches `stop_s`, a step is refused or its
answer says the run has finished.
"""
from __future__ import annotations

import math
import sys
import threading

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from tethernet_ros import interface as names
from tethernet_ros.capture.bridle import BridleFit, closing_guess, stretched_length_m
from tethernet_ros.capture.estimator import (
    Estimate,
    TargetFilter,
    attitude_error_rad,
    quat_mul,
    quat_rotation,
)
from tethernet_ros.config import recorded_topics
from tethernet_ros.control.command import Command, control_limits, saturate
from tethernet_ros.control.law import DetumbleLaw
from tethernet_ros.control.sense import Sense
from tethernet_ros.physics.rigging import axial_stiffness_n
from tethernet_ros.physics.target import build_target
from tethernet_ros.ros.gnc_io import odometry_arrays, remote_config, stamp_ns

LAUNCH_AXIS = np.array([1.0, 0.0, 0.0])  # the chaser's spool face normal, body axes
class GncExample(Node):
    """Subscribes to capture_node's state, publishes its commands (and steps it in lockstep)."""

    TOPICS = (('target', Odometry, names.TARGET_ODOM), ('chaser', Odometry, names.CHASER_ODOM),
              ('tether', JointState, names.TETHER_STATE), ('metrics', JointState, names.METRICS))

    def __init__(self):
        super().__init__(names.GNC_EXAMPLE_NAME)
        self.lockstep = self.declare_parameter('lockstep', False).value
        self.stop_s = self.declare_parameter('stop_s', float('inf')).value
        self.cfg = cfg = remote_config(self)
        self.limits = control_limits(cfg)
        inertia = build_target(cfg).params[1:4]
        self.inertia = np.array(inertia, dtype=float)
        self.chaser_inertia = cfg.chaser.mass_kg * cfg.chaser.size_m ** 2 / 6.0
        self.spool_body = 0.5 * cfg.chaser.size_m * LAUNCH_AXIS
        s = cfg.sensors
        self.filter = TargetFilter(inertia, attitude_noise_rad=s.attitude_noise_rad,
                                   rate_noise_rad_s=s.rate_noise_rad_s,
                                   position_noise_m=s.position_noise_m,
                                   velocity_noise_mps=s.velocity_noise_mps) if s.enabled else None
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pub = self.create_publisher
        self.pub_wrench = pub(WrenchStamped, names.resolved(names.CHASER_WRENCH), reliable)
        self.pub_winch = pub(Float64, names.resolved(names.WINCH_TENSION), reliable)
        self.pub_estimate = pub(Odometry, names.ESTIMATE_ODOM, reliable)
        self.pub_error = pub(JointState, names.ESTIMATE_ERROR, reliable)
        recorded = recorded_topics(cfg.log.extra_topics) if cfg.log.enabled else {}
        self._recorded_pubs = [p for p in (self.pub_estimate, self.pub_error)
                               if p.topic_name in recorded]  # in the capture node's bag
        self._latest: dict[str, object] = {}
        self._last_ns = -1
        self._waiting_ns: int | None = None  # a complete state whose measurement is not in
        self._measurements: list[Odometry] = []  # received, not yet taken by the filter
        self._sensed_ns: list[int] = []  # the first two stamps taken (the sensor's period)
        self._last_sensed_ns = -1  # the last stamp taken
        self._bridle_body: np.ndarray | None = None  # from the centre, body axes (fitted)
        self._bridle_fit: BridleFit | None = None  # from the closing on
        self._tether_ea_n = axial_stiffness_n(cfg.tether.modulus_pa, cfg.tether.diameter_m)
        self.law = DetumbleLaw(cfg)  # the built-in controller's law (control/law.py)
        self._force_n = np.zeros(3)  # the last command's force as the node saturates it
        for key, kind, topic in self.TOPICS:
            self.create_subscription(kind, names.resolved(topic),
                                     lambda msg, key=key: self._on_state(key, msg), 100)
        if self.filter is not None:
            self.create_subscription(Odometry, names.resolved(names.TARGET_RELATIVE),
                                     self._on_measurement, 100)
        self._step = self.create_client(Trigger, names.resolved(names.STEP))
        self.done = threading.Event()  # lockstep: stop_s reached or the run refused a step
        self._launched = not self.lockstep
        if self.lockstep:
            self._launch = self.create_client(Trigger, names.resolved(names.LAUNCH))
            self._launch_timer = self.create_timer(0.05, self._try_launch)

    def _try_launch(self) -> None:
        """Lockstep: launch once the node's services and the state are there and the node
        subscribes to the estimate topics it records (none of it is lost), then act."""
        if self._launch.service_is_ready() and self._step.service_is_ready() and all(
                self.count_publishers(names.resolved(t)) for _, _, t in self.TOPICS) and all(
                p.get_subscription_count() for p in self._recorded_pubs):
            self._launch_timer.cancel()
            self._launch.call_async(Trigger.Request()).add_done_callback(self._on_launched)

    def _on_launched(self, future) -> None:
        answer = future.result()
        if not answer.success:
            self.get_logger().error(f'launch refused: {answer.message}')
            self.done.set()
            return
        self._launched = True
        self._last_ns = 0  # the line is open at t = 0: nothing to command, the first step
        self._step.call_async(Trigger.Request()).add_done_callback(self._stepped)

    def _on_measurement(self, msg: Odometry) -> None:
        self._measurements.append(msg)
        if self._waiting_ns is not None and self._measured_by(self._waiting_ns):
            now, self._waiting_ns = self._waiting_ns, None
            self._act(now)

    def _measured_by(self, now_ns: int) -> bool:
        """Whether every measurement the node has published by `now_ns` is here: those
        stamped up to now - latency, on the sensor's period (learnt from its stamps)."""
        stamps = self._sensed_ns + [stamp_ns(m) for m in self._measurements]
        stamps = sorted(set(stamps + [self._last_sensed_ns]) - {-1})
        if len(stamps) < 2:
            return True  # its period not known yet (before the line closes: nothing is sent)
        period = stamps[1] - stamps[0]
        latency = int(round(self.cfg.sensors.latency_s * 1e9))
        due = (now_ns - latency + 1000) // period * period
        return max(stamps) >= due - 1000

    def _on_state(self, key: str, msg) -> None:
        self._latest[key] = msg
        stamps = {stamp_ns(m) for m in self._latest.values()}
        if not self._launched or len(self._latest) < len(self.TOPICS) or len(stamps) != 1:
            return  # not a complete state at one instant yet
        now = stamps.pop()
        if now <= self._last_ns:
            return
        self._last_ns = now
        if self.filter is not None and not self._measured_by(now):
            self._waiting_ns = now  # acts when the measurement comes
            return
        self._act(now)

    # -- estimation ---------------------------------------------------------------------------
    def _inputs(self, est: Estimate | None, chaser) -> tuple[np.ndarray, np.ndarray]:
        """The tether's torque on the target (body axes) and the relative acceleration
        (launcher) under the current tension, once the bridle is known (after closing)."""
        if est is None or self._bridle_body is None:
            return np.zeros(3), np.zeros(3)
        p_c, q_c = chaser[0], chaser[1]
        spool = p_c + quat_rotation(q_c) @ self.spool_body
        r_t = est.rotation
        bridle = p_c + est.position_m + r_t @ self._bridle_body
        u = (spool - bridle) / max(float(np.linalg.norm(spool - bridle)), 1e-12)
        tension = float(self._latest['tether'].effort[0])
        torque = np.cross(self._bridle_body, tension * (r_t.T @ u))
        accel = (tension * u / self.cfg.target.mass_kg
                 - (self._force_n - tension * u) / self.cfg.chaser.mass_kg)
        return torque, accel

    def _estimate(self, now_ns: int, chaser) -> Estimate | None:
        """The filter fed every measurement stamped up to now, carried to now."""
        r_c = quat_rotation(chaser[1])
        for msg in sorted(self._measurements, key=stamp_ns):
            p_rel, q_rel, v_rel, w = odometry_arrays(msg)
            torque, accel = self._inputs(self.filter.estimate, chaser)
            self.filter.update(stamp_ns(msg) * 1e-9, quat_mul(chaser[1], q_rel), w,
                               r_c @ p_rel, r_c @ v_rel, torque_nm=torque, accel_mps2=accel)
            self._sensed_ns = (self._sensed_ns + [stamp_ns(msg)])[:2]
            self._last_sensed_ns = stamp_ns(msg)
        self._measurements = []
        torque, accel = self._inputs(self.filter.estimate, chaser)
        return self.filter.predicted(now_ns * 1e-9, torque_nm=torque, accel_mps2=accel,
                                     covariance=False)  # the law uses the mean alone

    def _publish_estimate(self, est: Estimate, stamp, chaser, truth) -> None:
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, names.FRAME_ID
        odom.child_frame_id = names.TARGET_FRAME
        p = chaser[0] + est.position_m
        pose = odom.pose.pose
        pose.position.x, pose.position.y, pose.position.z = map(float, p)
        o = pose.orientation
        o.w, o.x, o.y, o.z = map(float, est.quaternion)
        v = est.rotation.T @ (est.velocity_mps + quat_rotation(chaser[1]) @ chaser[2])
        tw = odom.twist.twist
        tw.linear.x, tw.linear.y, tw.linear.z = map(float, v)
        tw.angular.x, tw.angular.y, tw.angular.z = map(float, est.omega_rad_s)
        self.pub_estimate.publish(odom)
        p_t, q_t, v_t, w_t = truth
        error = np.concatenate([
            attitude_error_rad(est.quaternion, q_t), est.omega_rad_s - w_t, p - p_t,
            est.velocity_mps + quat_rotation(chaser[1]) @ chaser[2] - quat_rotation(q_t) @ v_t])
        msg = JointState(name=list(names.ESTIMATE_ERROR_NAMES), position=[float(x) for x in error])
        msg.header.stamp, msg.header.frame_id = stamp, names.FRAME_ID
        self.pub_error.publish(msg)

    # -- the law ----------------------------------------------------------------------------
    def _sense(self, position, quaternion, velocity_mps, omega_body, chaser) -> Sense:
        """The built-in law's observation from the target's (estimated) state."""
        p_c, q_c, v_c, w_c = chaser
        r_c, r_t = quat_rotation(q_c), quat_rotation(quaternion)
        spool = p_c + r_c @ self.spool_body
        d_body, t = r_t.T @ (spool - position), self.cfg.target
        if self._bridle_fit is None:  # at the closing the bridle faces the chaser, then fitted
            reach_m = 0.5 * math.hypot(t.body_x_m, t.body_y_m, t.body_z_m)
            self._bridle_fit = BridleFit(closing_guess(d_body, 0.5 * t.body_x_m), reach_m=reach_m)
        tether = self._latest['tether']
        length = stretched_length_m(tether.position[0], tether.effort[0], self._tether_ea_n)
        self._bridle_body = self._bridle_fit.add(stamp_ns(tether) * 1e-9, d_body, length,
                                                 tether.effort[0])
        return Sense(position, velocity_mps, r_t @ omega_body, r_t @ (self.inertia * omega_body),
                     p_c, r_c @ v_c, r_c @ w_c, spool, r_c @ LAUNCH_AXIS,
                     position + r_t @ self._bridle_body, self.cfg.target.mass_kg,
                     self.cfg.chaser.mass_kg, self.chaser_inertia)

    def _act(self, now_ns: int) -> None:
        chaser = odometry_arrays(self._latest['chaser'])
        truth = odometry_arrays(self._latest['target'])
        stamp = self._latest['target'].header.stamp
        metrics = self._latest['metrics']
        closed = dict(zip(metrics.name, metrics.position)).get('closed', 0.0) > 0.5
        sense = None
        if self.filter is not None:
            est = self._estimate(now_ns, chaser)
            # published from the line's closing (the law's start): by then the sensor's period
            # is known, so each estimate takes the measurements published by its instant in
            # every run (the first ones, before it is, took a measurement or not by arrival)
            if est is not None and closed:
                self._publish_estimate(est, stamp, chaser, truth)
                v_t = est.velocity_mps + quat_rotation(chaser[1]) @ chaser[2]
                sense = self._sense(chaser[0] + est.position_m, est.quaternion, v_t,
                                    est.omega_rad_s, chaser)
        elif closed:
            p_t, q_t, v_t, w_t = truth
            sense = self._sense(p_t, q_t, quat_rotation(q_t) @ v_t, w_t, chaser)
        if sense is not None:
            command, _ = saturate(self.law.command(sense), self.limits)
            self._send(command, stamp)
        if self.lockstep:
            if now_ns * 1e-9 >= self.stop_s - 1e-9:
                self.done.set()
                return
            self._step.call_async(Trigger.Request()).add_done_callback(self._stepped)

    def _send(self, command: Command, stamp) -> None:
        self._force_n = command.force_n
        cmd = WrenchStamped()
        cmd.header.stamp, cmd.header.frame_id = stamp, names.FRAME_ID
        f, t = cmd.wrench.force, cmd.wrench.torque
        f.x, f.y, f.z = map(float, command.force_n)
        t.x, t.y, t.z = map(float, command.torque_nm)
        self.pub_wrench.publish(cmd)
        self.pub_winch.publish(Float64(data=float(command.winch_tension_n)))

    def _stepped(self, future) -> None:
        """A step's answer: stepping stops when refused or once the run has finished (the
        node's log is closed; the last state may wait for a measurement that never comes)."""
        answer = future.result()
        if not answer.success or 'run finished' in answer.message:
            self.get_logger().info(f'stepping stops: {answer.message}')
            self.done.set()


def main(args: list[str] | None = None) -> int:
    """Run the example GNC node until shutdown (in lockstep: until stop_s)."""
    rclpy.init(args=args)
    node = None
    try:
        node = GncExample()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not (node.lockstep and node.done.is_set()):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
