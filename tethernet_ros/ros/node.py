"""`capture_node`: a CaptureRun stepped in real time against the rotating target, over ROS 2.

ROS wiring only: publishers, services and parameters (names in tethernet_ros.interface; see
docs/interface.md's generated tables), the run log's lifecycle and the publishing rates. The run's
rules and states are CaptureRun's (capture/run.py), the pacing is Pacer's (ros/pacer.py),
the messages are built in ros/messages.py and ros/bodies.py, the user's commands are
checked and held by ros/commands.py (docs/gnc.md). The stepping timer and the services run in
separate callback groups on a MultiThreadedExecutor; one lock guards the run, so a service
never waits for more than one tick. The command subscriptions share the services' group, so
a lockstep `~/step` first takes every command already delivered (in the order sent).
"""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from tethernet_ros import interface as names
from tethernet_ros.capture.run import DIVERGED, CaptureRun, RunStateError
from tethernet_ros.config import Config
from tethernet_ros.errors import ConfigError, ModelError
from tethernet_ros.logs.writer import RunLog, log_path
from tethernet_ros.physics import kernels
from tethernet_ros.physics.model import N_BLOCKS
from tethernet_ros.ros import bodies
from tethernet_ros.ros import messages as ros_messages
from tethernet_ros.ros.commands import Commands
from tethernet_ros.ros.pacer import FAST_TICK_S, Pacer, RateSchedule
from tethernet_ros.ros.params import current_config, declare_all
from tethernet_ros.ros.sensing import RelativeSensor

WALL_PARTS = ('solver', 'messages', 'publishing', 'logging')  # diagnostics: wall_<part>_s
# diagnostics: `transitions`, every state the run has been in since the last reset, with the
# simulated time it entered it: '0.0000 idle; 0.0000 deploying; 1.5400 contact; ...'. A phase
# shorter than the diagnostics period is still seen by a client (the next message lists it).
TRANSITIONS = 'transitions'


class CaptureNode(Node):
    """ROS wiring around one CaptureRun: publishers, services, parameters, the log."""

    def __init__(self):
        super().__init__(names.NODE_NAME)
        kernels.warm_up()  # before any service exists: a first start may compile for a while
        declare_all(self, Config())
        self.cfg = current_config(self)  # raises ConfigError on a bad params file
        self._lock = threading.Lock()
        self._steps_group = MutuallyExclusiveCallbackGroup()
        self._service_group = MutuallyExclusiveCallbackGroup()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_clock = self.create_publisher(Clock, names.CLOCK, reliable)
        self.pub_markers = self.create_publisher(MarkerArray, names.NET_MARKERS, reliable)
        self.pub_poses = self.create_publisher(PoseArray, names.BLOCK_POSES, reliable)
        self.pub_odom = [self.create_publisher(Odometry, names.for_block(names.BLOCK_ODOM, k),
                                               reliable) for k in range(1, N_BLOCKS + 1)]
        self.pub_block_state = self.create_publisher(JointState, names.BLOCK_STATE, reliable)
        self.pub_metrics = self.create_publisher(JointState, names.METRICS, reliable)
        self.pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, reliable)
        self.pub_target_odom = self.create_publisher(Odometry, names.TARGET_ODOM, reliable)
        self.pub_chaser_odom = self.create_publisher(Odometry, names.CHASER_ODOM, reliable)
        self.pub_tether = self.create_publisher(JointState, names.TETHER_STATE, reliable)
        self.pub_line = self.create_publisher(JointState, names.CLOSING_LINE_STATE, reliable)
        self.pub_control = self.create_publisher(JointState, names.CONTROL_STATE, reliable)
        self.pub_sensor = self.create_publisher(Odometry, names.TARGET_RELATIVE, reliable)
        for kind, name, callback in ((Trigger, names.LAUNCH, self._on_launch),
                                     (Trigger, names.RESET, self._on_reset),
                                     (SetBool, names.PAUSE, self._on_pause),
                                     (Trigger, names.CLOSE, self._on_close),
                                     (Trigger, names.STEP, self._on_step)):
            self.create_service(kind, name, callback, callback_group=self._service_group)
        self._command_subs = [
            self.create_subscription(kind, name, callback, reliable, raw=True,
                                     callback_group=self._service_group)
            for kind, name, callback in ((WrenchStamped, names.CHASER_WRENCH, self._on_wrench),
                                         (Float64, names.WINCH_TENSION, self._on_winch))]
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.log: RunLog | None = None
        self.live = self._start_live(self.cfg)
        self._build(self.cfg)
        self._timer = self.create_timer(1.0 / self.cfg.node.step_rate_hz, self._tick,
                                        callback_group=self._steps_group)
        s = self.run.solver
        self.get_logger().info(
            f'ready: {s.model.n_elements} elements, dt {s.dt_s * 1e3:.4g} ms (stable '
            f'{s.stable.dt_s * 1e3:.4g} ms), state {self.run.state}')

    def _start_live(self, cfg: Config):
        """The Foxglove live view (live.foxglove_port > 0; read when the node starts)."""
        if cfg.live.foxglove_port == 0:
            return None
        from tethernet_ros.live.streamer import FoxgloveStreamer
        live = FoxgloveStreamer(host=cfg.live.foxglove_host, port=cfg.live.foxglove_port)
        self.get_logger().info(f'Foxglove live view on ws://{cfg.live.foxglove_host}:'
                               f'{live.port}')
        return live

    def _build(self, cfg: Config) -> None:
        run = CaptureRun(cfg)  # may refuse: nothing changed yet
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
        self._publish_all(force=True)

    def _note_state(self) -> None:
        """Add the run's state to the transition history if it changed."""
        if self.run.state != self._transitions[-1][1]:
            self._transitions.append((self.run.time_s, self.run.state))

    # -- run log --------------------------------------------------------------------------
    def _open_log(self) -> None:
        log_cfg = self.run.cfg.log
        if log_cfg.enabled:
            self.log = RunLog(log_path(Path(log_cfg.directory)), self.run.cfg,
                              source='capture_node', chunk_bytes=log_cfg.chunk_kib * 1024,
                              flush_s=log_cfg.flush_s)
            self.get_logger().info(f'logging this run to {self.log.path}')

    def close_log(self) -> None:
        """Finalise the run log (summary and index), with the run's state as its result."""
        log = self.log
        if log is not None and not log.closed:
            run = self.run
            log.close({'state': run.state, 'sim_time_s': run.time_s, 'error': run.error,
                       'metrics': run.metrics(), 'outcome': run.outcome(),
                       'published': dict(log.counts)})
            self.get_logger().info(f'closed run log {log.path}: {sum(log.counts.values())} '
                                   'messages')

    def _emit(self, publisher, msg) -> None:
        """Publish, and log while a run is recorded: serialised once for both."""
        if self.log is None or self.log.closed:
            publisher.publish(msg)
            return
        self._emit_serialised(publisher, serialize_message(msg), ros_messages.type_name(msg))

    def _emit_serialised(self, publisher, data: bytes, type_name: str) -> None:
        """Publish a serialised message, and log it while a run is recorded."""
        t0 = time.perf_counter()
        publisher.publish(data)
        t1 = time.perf_counter()
        self._wall['publishing'] += t1 - t0
        if self.log is not None and not self.log.closed:
            self.log.write(publisher.topic_name, type_name, data,
                           int(round(self.run.time_s * 1e9)))
            self._wall['logging'] += time.perf_counter() - t1

    # -- services ---------------------------------------------------------------------------
    def _on_launch(self, request, response):
        with self._lock:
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
        with self._lock:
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

    def _on_reset(self, request, response):
        with self._lock:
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
        with self._lock:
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

    def _on_step(self, request, response):
        """Lockstep: advance node.step_periods control periods, publish, then answer."""
        self._take_commands()  # each takes the lock itself
        with self._lock:
            run, periods = self.run, self.cfg.node.step_periods
            why = ('node.lockstep is false: the node steps on its own' if not self.cfg.node.lockstep
                   else '' if run.running
                   else f'nothing to step in state "{run.state}"' + (
                       ' (paused)' if run.paused else ' (run finished)' if run.finished
                       else f'; call {names.LAUNCH} first' if run.state == 'idle' else ''))
            if why:
                response.success, response.message = False, f'step refused: {why}'
                return response
            taken = 0
            for _ in range(periods):
                if not run.running:
                    break
                t0 = time.perf_counter()
                self._control()
                taken += run.advance(run.stride)
                self._wall['solver'] += time.perf_counter() - t0
                self._note_state()
                self._publish_due(time.perf_counter())
            self._end_if_over()
            response.success = run.state != DIVERGED
            response.message = (f'{run.error}' if not response.success else
                                f't = {run.time_s:.6f} s after {taken} steps'
                                + (f', run finished ({run.state})' if run.finished else ''))
        return response

    # -- commands -------------------------------------------------------------------------
    def _take_commands(self) -> None:
        """Run the callbacks of every command already delivered (lockstep: a step applies
        every command sent before it, in order)."""
        for sub in self._command_subs:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                    sub.callback(taken[0])

    def _chaser_rotation(self):
        return bodies.body_state(self.run.solver.rig.chaser, self.run.solver.rig.chaser_params
                                 ).rotation

    def _on_wrench(self, data: bytes) -> None:
        msg = deserialize_message(data, WrenchStamped)
        f, tq = msg.wrench.force, msg.wrench.torque
        with self._lock:
            self._log_command(names.CHASER_WRENCH, 'geometry_msgs/msg/WrenchStamped', data)
            self._refused(self.commands.wrench(self.run, msg.header.frame_id, (f.x, f.y, f.z),
                                               (tq.x, tq.y, tq.z), self._chaser_rotation()))

    def _on_winch(self, data: bytes) -> None:
        msg = deserialize_message(data, Float64)
        with self._lock:
            self._log_command(names.WINCH_TENSION, 'std_msgs/msg/Float64', data)
            self._refused(self.commands.winch(self.run, msg.data))

    def _log_command(self, topic: str, type_name: str, data: bytes) -> None:
        """Every command received goes to the run's log (at the simulated time it arrived)."""
        if self.log is not None and not self.log.closed:
            self.log.write(names.resolved(topic), type_name, data,
                           int(round(self.run.time_s * 1e9)))

    def _refused(self, why: str) -> None:
        if why:
            self.get_logger().warn(f'{why} ({self.commands.rejected} refused so far)',
                                   throttle_duration_sec=2.0)

    def _control(self) -> None:
        """At a control period: commands timed out, a body-frame wrench re-resolved."""
        if self.run.running:
            n = self.cfg.node
            self.commands.update(self.run, n.command_timeout_s, n.command_fallback,
                                 self._chaser_rotation())

    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            changed = self.cfg.replace(**{p.name: p.value for p in params})
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.cfg = changed
        if any(p.name == 'node.step_rate_hz' for p in params):
            self._timer.timer_period_ns = int(1e9 / changed.node.step_rate_hz)
        if any(p.name == 'node.lockstep' for p in params):
            self.pacer.restart()  # leaving lockstep: no wall time is owed for the steps
        return SetParametersResult(successful=True)

    # -- stepping -------------------------------------------------------------------------
    def _tick(self) -> None:
        if not rclpy.ok(context=self.context):
            return  # shutting down
        with self._lock:
            now = time.perf_counter()
            if self.cfg.node.lockstep:  # only ~/step moves the run, and publishes its topics
                if self._due('diagnostics', self.cfg.node.diagnostics_rate_hz, now, False):
                    self._emit(self.pub_diag, self._diagnostics(self.run.time_s))
                return
            if self.run.running:
                self._advance(now)
            self._publish_due(now)

    def _publish_due(self, now: float, *, clock: bool = True) -> None:
        """/clock and the messages whose rate says they are due, their build time accounted."""
        t0, sent = time.perf_counter(), self._wall['publishing'] + self._wall['logging']
        self._publish_all(force=False, now=now, clock=clock)
        self._wall['messages'] += time.perf_counter() - t0 - (
            self._wall['publishing'] + self._wall['logging'] - sent)

    def _advance(self, now: float) -> None:
        run, node_cfg = self.run, self.cfg.node
        factor, period = node_cfg.real_time_factor, 1.0 / node_cfg.step_rate_hz
        t0 = time.perf_counter()
        if factor > 0:
            n_steps = self.pacer.steps(now, factor, period, run.solver.dt_s)
            if n_steps == 0:
                return
            self._control()
            taken = run.advance(n_steps)
            stepping = time.perf_counter() - t0
            self._note_state()
        else:  # as fast as it can: record intervals for FAST_TICK_S, messages due between them
            taken, stepping, deadline = 0, 0.0, now + FAST_TICK_S
            while run.running and time.perf_counter() < deadline:
                start = time.perf_counter()
                self._control()
                taken += run.advance(run.stride)
                stepping += time.perf_counter() - start
                self._note_state()
                self._publish_due(time.perf_counter(), clock=False)  # /clock once a tick
        self._wall['solver'] += stepping
        if run.state != DIVERGED:
            self.pacer.took(now, taken, stepping, run.time_s, factor, period, run.solver.dt_s)
        self._end_if_over()

    def _end_if_over(self) -> None:
        """Once the run is over (finished or diverged): everything once more, the log closed."""
        run = self.run
        if run.state == DIVERGED or run.finished:
            if run.state == DIVERGED:
                self.get_logger().error(f'run stopped: {run.error}; call {names.RESET}')
            self._publish_all(force=True)
            self.close_log()

    # -- publishing -----------------------------------------------------------------------
    def _due(self, name: str, rate_hz: float, now: float, force: bool) -> bool:
        if force:
            self._schedule.sent(name, rate_hz, now)
            return True
        run = self.run
        if self.cfg.node.lockstep and name != 'diagnostics':  # on simulated time: periods
            period_s = run.stride * run.solver.dt_s
            return (run.solver.steps // run.stride) % max(1, round(1.0 / (rate_hz * period_s))) == 0
        return self._schedule.due(name, rate_hz, now, 1.0 / self.cfg.node.step_rate_hz)

    def _publish_all(self, *, force: bool, now: float | None = None, clock: bool = True) -> None:
        """/clock (unless not `clock`) and every topic due at its rate (all if `force`)."""
        now = time.perf_counter() if now is None else now
        run, n = self.run, self.cfg.node
        s, t = run.solver, run.time_s
        targeted = s.target is not None
        if clock:
            self._emit(self.pub_clock, ros_messages.clock(t))
        if self._due('markers', n.markers_rate_hz, now, force):
            markers = ros_messages.net_markers(
                s.model, s.x, s.tension, s.boxes if targeted else None,
                s.tstate if targeted else None, n.tension_scale_n)
            line, tether = s.rig.line_points(s.x), s.rig.tether_ends(s.x)
            markers += ros_messages.rig_markers(
                n.tension_scale_n, line=line, line_tension_n=s.rig.line_tension_n,
                tether=tether, tether_tension_n=s.rig.tether_tension_n,
                chaser=s.rig.chaser if s.rig.tether is not None else None,
                chaser_size_m=run.cfg.chaser.size_m)
            self._emit_serialised(self.pub_markers, ros_messages.markers_message(markers, t),
                                  ros_messages.MARKER_ARRAY)
            if self.live is not None:
                self.live.publish(t, s.x, s.tension, s.tstate if targeted else None,
                                  closing_line=line, lines=() if tether is None else (tether,))
        if self._due('blocks', n.blocks_rate_hz, now, force):
            blocks = ros_messages.block_messages(s.model, s.x, s.v, s.tension, t)
            self._emit_serialised(self.pub_poses, blocks.poses, ros_messages.POSE_ARRAY)
            for pub, odom in zip(self.pub_odom, blocks.odometry):
                self._emit_serialised(pub, odom, ros_messages.ODOMETRY)
            self._emit_serialised(self.pub_block_state, blocks.state, ros_messages.JOINT_STATE)
            if self.live is not None:
                self.live.publish_blocks(t, s.x[s.model.block_nodes], blocks.speed_mps,
                                         blocks.towing_n)
        if self._due('state', n.state_rate_hz, now, force):
            self._publish_state(t)
        if self.sensor is not None:
            self._publish_sensor(t, now)
        if self._due('metrics', n.metrics_rate_hz, now, force):
            values = run.metrics()
            self._emit(self.pub_metrics, ros_messages.metrics(values, t))
            if self.live is not None:
                self.live.publish_metrics(t, values)
        if self._due('diagnostics', n.diagnostics_rate_hz, now, force):
            self._emit(self.pub_diag, self._diagnostics(t))

    def _publish_odometry(self, publisher, state, params, t: float, frame: str):
        """One rigid body's odometry; its (frame, pose) for the live view's transforms."""
        body = bodies.body_state(state, params)
        self._emit_serialised(publisher, bodies.odometry(body, t, frame), ros_messages.ODOMETRY)
        return frame, body.pose

    def _publish_state(self, t: float) -> None:
        """The target's and the chaser's odometry, the lines' states, the live transforms."""
        run, s = self.run, self.run.solver
        frames = []
        if s.target is not None:
            frames.append(self._publish_odometry(self.pub_target_odom, s.tstate, s.tparams, t,
                                                 names.TARGET_FRAME))
        rig = s.rig
        if rig.tether is not None:
            frames.append(self._publish_odometry(self.pub_chaser_odom, rig.chaser,
                                                 rig.chaser_params, t, names.CHASER_FRAME))
            tether = run.tether_state()
            self._emit_serialised(self.pub_tether, bodies.tether_state(
                t, tether['paid_out_m'], tether['paid_out_rate_mps'], tether['tension_n']),
                ros_messages.JOINT_STATE)
        if (control := run.control_state()) is not None:
            self._emit(self.pub_control, ros_messages.metrics(control, t, names.CONTROL_NAMES))
        if rig.line is not None:
            line = run.line_state()
            rate = self._line_rate.sample(t, line['rest_length_m'])
            self._emit_serialised(self.pub_line, bodies.closing_line_state(
                t, line['rest_length_m'], rate, line['tension_n']), ros_messages.JOINT_STATE)
        if self.live is not None and frames:
            self.live.publish_transforms(t, frames)

    def _publish_sensor(self, t: float, now: float) -> None:
        """A measurement when one is due at sensors.rate_hz; those whose latency passed."""
        if self.run.state != 'idle' and self._due('sensors', self.run.cfg.sensors.rate_hz,
                                                 now, False):
            s = self.run.solver
            self.sensor.sample(t, bodies.body_state(s.tstate, s.tparams),
                               bodies.body_state(s.rig.chaser, s.rig.chaser_params))
        for data in self.sensor.due(t):
            self._emit_serialised(self.pub_sensor, data, ros_messages.ODOMETRY)

    def _diagnostics(self, t: float) -> DiagnosticArray:
        run, pacer = self.run, self.pacer
        s = run.solver
        level = (DiagnosticStatus.ERROR if run.state == DIVERGED
                 else DiagnosticStatus.WARN if pacer.overruns and run.running
                 else DiagnosticStatus.OK)
        energy = s.energy()['total_j'] if run.state != DIVERGED else float('nan')
        values = {'state': run.state, 'paused': run.paused, 'finished': run.finished,
                  'sim_time_s': f'{t:.4f}',
                  'real_time_factor_target': self.cfg.node.real_time_factor,
                  'real_time_factor_achieved': f'{pacer.achieved():.4f}',
                  'step_time_ms': f'{pacer.step_wall_s * 1e3:.4f}',
                  'tick_budget_ms': f'{1e3 / self.cfg.node.step_rate_hz:.3f}',
                  'overruns': pacer.overruns, 'energy_j': f'{energy:.6g}',
                  'dt_s': f'{s.dt_s:.6g}', 'stable_dt_s': f'{s.stable.dt_s:.6g}',
                  'elements': s.model.n_elements,
                  TRANSITIONS: '; '.join(f'{at:.4f} {state}' for at, state in self._transitions),
                  **{f'wall_{part}_s': f'{spent:.6f}' for part, spent in self._wall.items()}}
        if run.error:
            values['error'] = run.error
        msg = ros_messages.diagnostics(level, run.state, values, t)
        msg.status.append(ros_messages.commands_status(
            self.commands.counts, self.commands.last_rejection,
            self.cfg.node.command_timeout_s, self.cfg.node.command_fallback))
        return msg


def main(args: list[str] | None = None) -> int:
    """Run capture_node until shutdown; 2 on a bad configuration."""
    rclpy.init(args=args)
    node = None
    try:
        node = CaptureNode()
        executor = MultiThreadedExecutor(num_threads=3)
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
            with node._lock:  # a tick in flight finishes first
                node.close_log()
                if node.live is not None:
                    node.live.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
