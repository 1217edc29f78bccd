"""`capture_node`: a CaptureRun stepped in real time against the rotating target, over ROS 2.

The node's life cycle and wiring: parameters, services, the command subscriptions, the run
built and rebuilt (`~/reset`), launched, paused and closed. The stepping (the timer's tick,
lockstep's `~/step`, parameters applied between ticks) is ros/stepping.py's, the topics, the run
log, the live view and the diagnostics are ros/publishing.py's (names in tethernet_ros.interface;
see docs/interface.md's generated tables). The run's rules and states are CaptureRun's
(capture/run.py), the pacing is Pacer's (ros/pacer.py), the user's commands are checked and
held by control/intake.py (docs/gnc.md).

One thread (a SingleThreadedExecutor), every callback in the node's default group: the tick,
the services and the command callbacks never overlap (ros/stepping.py: how long a service
waits). rclpy 7.1's MultiThreadedExecutor, used before, re-queues a callback waiting for a
worker on each pass of its loop (fixed upstream in rclpy PR 1547): its spinning thread held
the GIL from the solver's, and a 40 s lockstep run of the example GNC node took 19 min (35 s
now).
Commands are queued by their callbacks between ticks and taken from their subscriptions at each
control period within one (`_take_commands`).
"""
from __future__ import annotations

import sys
import threading
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from tethernet_ros import interface as names
from tethernet_ros.capture.run import DIVERGED, CaptureRun, RunStateError
from tethernet_ros.config import Config
from tethernet_ros.control.intake import Commands
from tethernet_ros.control.sensor import RelativeSensor
from tethernet_ros.errors import ConfigError, ModelError
from tethernet_ros.logs.writer import RunLog
from tethernet_ros.physics import kernels
from tethernet_ros.ros import bodies
from tethernet_ros.ros.pacer import Pacer, RateSchedule
from tethernet_ros.ros.params import current_config, declare_all
from tethernet_ros.ros.publishing import RELIABLE, TRANSITIONS, WALL_PARTS, Publishing
from tethernet_ros.ros.stepping import Stepping, take_delivered

__all__ = ['TRANSITIONS', 'WALL_PARTS', 'CaptureNode', 'main']


class CaptureNode(Stepping, Publishing, Node):
    """ROS wiring around one CaptureRun: parameters, services, command intake, the run."""

    def __init__(self, *, context=None):
        super().__init__(names.NODE_NAME, context=context)
        kernels.warm_up()  # before any service exists: a first start may compile for a while
        declare_all(self, Config())
        self.cfg = current_config(self)  # raises ConfigError on a bad params file
        self._params_lock = threading.Lock()  # node.set_parameters may come from any thread
        self._pending = None  # parameter changes checked, not yet applied: (cfg, rate, lockstep)
        self._queued: list[tuple[str, bytes]] = []  # commands received, not yet taken
        self._recorded: dict[str, str] = {}  # log.extra_topics as listed now: topic -> type
        self._recorded_subs: dict = {}  # (topic, type) -> subscription, kept once made
        self._create_publishers()
        for kind, name, callback in (
                (Trigger, names.LAUNCH, self._on_launch),
                (Trigger, names.RESET, self._on_reset),
                (SetBool, names.PAUSE, self._on_pause),
                (Trigger, names.CLOSE, self._on_close),
                (Trigger, names.WAKE_NET, self._on_wake_net),
                (Trigger, names.STEP, self._on_step)):
            self.create_service(kind, name, callback)
        self._command_subs = [
            self.create_subscription(kind, name, callback, RELIABLE, raw=True)
            for kind, name, callback in ((WrenchStamped, names.CHASER_WRENCH, self._on_wrench),
                                         (Float64, names.WINCH_TENSION, self._on_winch),
                                         (Float64, names.WINCH2_TENSION, self._on_winch2))]
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.log: RunLog | None = None
        self.live = self._start_live(self.cfg)
        self._build(self.cfg)
        self._timer = self.create_timer(1.0 / self.cfg.node.step_rate_hz, self._tick)
        s = self.run.solver
        self.get_logger().info(
            f'ready: {s.model.n_elements} elements, dt {s.dt_s * 1e3:.4g} ms (stable '
            f'{s.stable.dt_s * 1e3:.4g} ms), state {self.run.state}')

    def _build(self, cfg: Config) -> None:
        run = CaptureRun(cfg)  # may refuse: nothing changed yet
        self._record_topics(cfg)  # may refuse (a type not installed): nothing changed yet
        self.close_log()
        self.log = None
        self.run = run
        if self.live is not None:
            m = run.model
            self.live.set_net(m.elem_i, m.elem_j, m.elem_type, m.block_nodes,
                              run.solver.boxes if run.target is not None else None,
                              tension_scale_n=cfg.node.tension_scale_n)
        self.pacer = Pacer()
        self._schedule = RateSchedule()
        self.commands = Commands(cfg.tether.tension_setpoint_n)
        self.sensor = (RelativeSensor(cfg, run.seed) if cfg.sensors.enabled and
                       run.target is not None and run.solver.rig.tether is not None else None)
        self._line_rate = bodies.RateOf()
        self._wall = dict.fromkeys(WALL_PARTS, 0.0)  # where the ticks' wall time goes (s)
        self._transitions = [(run.time_s, run.state)]
        self._sent_asleep = {'markers': False, 'blocks': False}  # the net when they went out
        self._publish_all(force=True)

    def _note_state(self) -> None:
        """Add the run's state to the transition history if it changed."""
        if self.run.state != self._transitions[-1][1]:
            self._transitions.append((self.run.time_s, self.run.state))

    # -- services ---------------------------------------------------------------------------
    def _on_launch(self, request, response):
        self._apply_parameters()
        try:
            self.run.launch()
        except RunStateError as exc:
            response.success = False
            response.message = f'{exc}; call {names.RESET} first'
            return response
        self._note_state()
        self.pacer.restart()
        self._open_log()
        if self.cfg.node.lockstep:  # the state at t = 0, in the log and to the controller
            self._publish_all(force=True)
        response.success = True
        response.message = f'launched at {self.run.cfg.launch.speed_mps:g} m/s'
        return response

    def _on_close(self, request, response):
        self._apply_parameters()
        try:
            self.run.close()
        except RunStateError as exc:
            response.success = False
            response.message = f'close refused: {exc}'
            return response
        self._note_state()
        response.success = True
        response.message = f'closing from t = {self.run.time_s:.3f} s'
        return response

    def _on_wake_net(self, request, response):
        self._apply_parameters()
        why = self._wake_refusal()
        if why:
            response.success = False
            response.message = f'wake_net refused, nothing changed: {why}'
            return response
        self.run.wake_net()
        self._publish_due(time.perf_counter(), turn_only=True)  # the woken net's markers
        response.success = True
        response.message = f'net woken at t = {self.run.time_s:.3f} s'
        return response

    def _wake_refusal(self) -> str:
        """Why `~/wake_net` cannot wake the net now ('' if it can)."""
        run = self.run
        if run.cfg.towing.net_model != 'rigid':
            return (f'towing.net_model is {run.cfg.towing.net_model}: the net never sleeps '
                    f'(set it to rigid, then call {names.RESET})')
        if run.solver.net_sleep is None:
            return ('the net cannot sleep in this run (towing.net_model rigid needs a target, '
                    'the main tether and no gravity)')
        if run.finished or run.state == DIVERGED:
            return f'the run is over (state "{run.state}")'
        if not run.solver.asleep:
            return (f'the net is awake (state "{run.state}"; it falls asleep once settled on '
                    'the target after the closing line has closed)')
        return ''

    def _on_reset(self, request, response):
        self._apply_parameters()
        try:
            self._build(current_config(self))
        except (ConfigError, ModelError) as exc:
            response.success = False
            response.message = f'reset refused, nothing changed: {exc}'
            return response
        s = self.run.solver
        response.success = True
        response.message = (f'reset: {s.model.n_elements} elements, dt '
                            f'{s.dt_s * 1e3:.4g} ms, state idle')
        return response

    def _on_pause(self, request, response):
        self._apply_parameters()
        try:
            self.run.pause(request.data)
        except RunStateError as exc:
            response.success = False
            response.message = str(exc)
            return response
        self.pacer.restart()
        response.success = True
        response.message = 'paused' if self.run.paused else 'resumed'
        return response

    # -- commands -------------------------------------------------------------------------
    def _chaser_rotation(self):
        return bodies.body_state(self.run.solver.rig.chaser, self.run.solver.rig.chaser_params
                                 ).rotation

    def _on_wrench(self, data: bytes) -> None:
        self._queue(names.CHASER_WRENCH, data)

    def _on_winch(self, data: bytes) -> None:
        self._queue(names.WINCH_TENSION, data)

    def _on_winch2(self, data: bytes) -> None:
        self._queue(names.WINCH2_TENSION, data)

    def _queue(self, topic: str, data: bytes) -> None:
        """A command received between ticks: queued, taken at the next control period."""
        self._queued.append((topic, data))

    def _take_commands(self) -> None:
        """Every command delivered (queued by the callbacks, then those the subscriptions hold
        now), checked, applied and logged in the order received, and every message of
        log.extra_topics logged."""
        for sub in [*self._command_subs, *self._recorded_subs.values()]:
            for data in take_delivered(sub):
                sub.callback(data)
        queued, self._queued = self._queued, []
        for topic, data in queued:
            if topic in self._recorded:  # another node's topic, only into the log
                self._log_command(topic, self._recorded[topic], data)
            elif topic == names.CHASER_WRENCH:
                msg = deserialize_message(data, WrenchStamped)
                f, tq = msg.wrench.force, msg.wrench.torque
                self._log_command(topic, 'geometry_msgs/msg/WrenchStamped', data)
                self._refused(self.commands.wrench(
                    self.run, msg.header.frame_id, (f.x, f.y, f.z), (tq.x, tq.y, tq.z),
                    self._chaser_rotation()))
            else:
                self._log_command(topic, 'std_msgs/msg/Float64', data)
                self._refused(self.commands.winch(self.run,
                                                  deserialize_message(data, Float64).data,
                                                  second=topic == names.WINCH2_TENSION))

    def _refused(self, why: str) -> None:
        if why:
            self.get_logger().warn(f'{why} ({self.commands.rejected} refused so far)',
                                   throttle_duration_sec=2.0)


def main(args: list[str] | None = None) -> int:
    """Run capture_node until shutdown; 2 on a bad configuration."""
    rclpy.init(args=args)
    node = None
    try:
        node = CaptureNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            executor.spin()
        except Exception:
            if rclpy.ok():
                raise  # a real failure; during shutdown, callbacks in flight may raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ModelError, InvalidParameterValueException, ParameterException) as exc:
        print(f'capture_node: error: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close_log()
            if node.live is not None:
                node.live.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
