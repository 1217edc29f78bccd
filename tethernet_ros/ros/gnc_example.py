"""`tethernet_gnc_example`: an example GNC node flying the towed capture through ROS alone.

It reads only the published state (the target's and the chaser's odometry, and `~/metrics`
for the closing line's `closed`) and sends only commands (the chaser's
wrench, the winch's tension setpoint): a template for a user's own controller
(docs/gnc.md, "The example GNC node").

The law (`RateDampingLaw`), once the closing line has closed: the chaser thrusts `thrust_n`
away from the target along the line of centres, and the winch's tension setpoint is
modulated against the target's rotation. The tether pulls the bridle, at r_b from the
target's centre, toward the chaser (unit vector u) with tension T: that puts the power
T (r_b x u).omega into the rotation. The bridle's direction in body axes is taken once, at
the closing, as the direction to the chaser then (the net's centre, where the bridle sits,
faces the chaser); from then on r_b = R e_b with the target's attitude R. The setpoint
T_mean - gain (r_b x u).omega, clipped to [tension_min_n, tension_max_n], pulls harder
while the pull's torque opposes the rotation and softer while it drives it: on average
the tether takes energy out of the rotation (a tension law after the dissipative tether
controls of Trushlyakov, Yudintsev and Pikalov 2018 and Pikalov and Aslanov 2020).
T_mean = thrust_n m_t / (m_t + m_c) is the tension that holds the separation under the
thrust.

It acts on every complete state: the three topics at one stamp. With `lockstep` true it
also drives capture_node's `~/step` (node.lockstep): it calls `~/launch` and steps, then on
each new state it commands and steps once, until the run's time reaches `stop_s` or a step
is refused (the run finished).
"""
from __future__ import annotations

import sys
import threading
from dataclasses import dataclass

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
from tethernet_ros.config import Config
from tethernet_ros.physics.target import rotation

GNC_NODE_NAME = 'tethernet_gnc_example'
_DEFAULT = Config()


@dataclass(frozen=True)
class Measured:
    """What the law reads, at one instant (launcher frame, SI)."""

    target_position_m: np.ndarray
    target_rotation: np.ndarray          # (3, 3) body to launcher
    target_rate_rad_s: np.ndarray        # angular velocity, launcher axes
    chaser_position_m: np.ndarray
    closed: bool


@dataclass
class RateDampingLaw:
    """Thrust along the line of centres; winch tension modulated by the rotation's power."""

    thrust_n: float = 10.0
    target_mass_kg: float = _DEFAULT.target.mass_kg
    chaser_mass_kg: float = _DEFAULT.chaser.mass_kg
    gain_n_s: float = 400.0
    tension_min_n: float = 2.0
    tension_max_n: float = 28.0
    _bridle_body: np.ndarray | None = None  # unit direction to the bridle, body axes

    @property
    def mean_tension_n(self) -> float:
        """The tension that holds the separation under `thrust_n` (N)."""
        m_t, m_c = self.target_mass_kg, self.chaser_mass_kg
        return self.thrust_n * m_t / (m_t + m_c)

    def command(self, s: Measured) -> tuple[np.ndarray, float | None]:
        """(force N on the chaser, launcher frame; winch setpoint N or None: not yet)."""
        if not s.closed:
            return np.zeros(3), None
        line = s.chaser_position_m - s.target_position_m
        u = line / np.linalg.norm(line)
        if self._bridle_body is None:  # at the closing the bridle faces the chaser
            self._bridle_body = s.target_rotation.T @ u
        bridle = s.target_rotation @ self._bridle_body
        power = float(np.cross(bridle, u) @ s.target_rate_rad_s)  # per N and per m of r_b
        setpoint = float(np.clip(self.mean_tension_n - self.gain_n_s * power,
                                 self.tension_min_n, self.tension_max_n))
        return self.thrust_n * u, setpoint


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _pose_and_rate(odom: Odometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A body's centre (m), rotation (body to launcher) and angular velocity (rad/s), in
    launcher axes (the odometry's twist is in body axes)."""
    p, q, w = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist.angular
    r = rotation(np.array([q.w, q.x, q.y, q.z]))
    return np.array([p.x, p.y, p.z]), r, r @ np.array([w.x, w.y, w.z])


class GncExample(Node):
    """Subscribes to capture_node's state, publishes its commands (and steps it in lockstep)."""

    TOPICS = (('target', Odometry, names.TARGET_ODOM), ('chaser', Odometry, names.CHASER_ODOM),
              ('metrics', JointState, names.METRICS))

    def __init__(self):
        super().__init__(GNC_NODE_NAME)
        law = RateDampingLaw()
        p = {name: self.declare_parameter(name, getattr(law, name)).value
             for name in ('thrust_n', 'target_mass_kg', 'chaser_mass_kg', 'gain_n_s',
                          'tension_min_n', 'tension_max_n')}
        self.law = RateDampingLaw(**p)
        self.lockstep = self.declare_parameter('lockstep', False).value
        self.stop_s = self.declare_parameter('stop_s', float('inf')).value
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_wrench = self.create_publisher(WrenchStamped, names.resolved(names.CHASER_WRENCH),
                                                reliable)
        self.pub_winch = self.create_publisher(Float64, names.resolved(names.WINCH_TENSION),
                                               reliable)
        self._latest: dict[str, object] = {}
        self._last_ns = -1
        for key, kind, topic in self.TOPICS:
            self.create_subscription(kind, names.resolved(topic),
                                     lambda msg, key=key: self._on_state(key, msg), 100)
        self._step = self.create_client(Trigger, names.resolved(names.STEP))
        self.done = threading.Event()  # lockstep: stop_s reached or the run refused a step
        self._launched = not self.lockstep
        if self.lockstep:
            self._launch = self.create_client(Trigger, names.resolved(names.LAUNCH))
            self._launch_timer = self.create_timer(0.05, self._try_launch)

    def _try_launch(self) -> None:
        """Lockstep: launch once the node's services and the state are there, then act."""
        if self._launch.service_is_ready() and self._step.service_is_ready() and all(
                self.count_publishers(names.resolved(t)) for _, _, t in self.TOPICS):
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

    def _on_state(self, key: str, msg) -> None:
        self._latest[key] = msg
        stamps = {_stamp_ns(m) for m in self._latest.values()}
        if not self._launched or len(self._latest) < len(self.TOPICS) or len(stamps) != 1:
            return  # not a complete state at one instant yet
        now = stamps.pop()
        if now <= self._last_ns:
            return
        self._last_ns = now
        self._act(now)

    def _act(self, now_ns: int) -> None:
        p_t, r_t, w_t = _pose_and_rate(self._latest['target'])
        p_c, _, _ = _pose_and_rate(self._latest['chaser'])
        metrics = self._latest['metrics']
        closed = dict(zip(metrics.name, metrics.position)).get('closed', 0.0) > 0.5
        force, winch = self.law.command(Measured(p_t, r_t, w_t, p_c, closed))
        if winch is not None:
            cmd = WrenchStamped()
            cmd.header.stamp = self._latest['target'].header.stamp
            cmd.header.frame_id = names.FRAME_ID
            cmd.wrench.force.x, cmd.wrench.force.y, cmd.wrench.force.z = map(float, force)
            self.pub_wrench.publish(cmd)
            self.pub_winch.publish(Float64(data=winch))
        if self.lockstep:
            if now_ns * 1e-9 >= self.stop_s - 1e-9:
                self.done.set()
                return
            self._step.call_async(Trigger.Request()).add_done_callback(self._stepped)

    def _stepped(self, future) -> None:
        answer = future.result()
        if not answer.success:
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
