"""capture_node's outputs: the topics at their rates, the run log, the live view, diagnostics.

A mixin of CaptureNode (ros/node.py): it reads the node's `run`, `cfg`, `pacer`, `commands`,
`sensor`, `live`, `log` and its accounting (`_schedule`, `_wall`, `_transitions`, `_line_rate`,
`_sent_asleep`), makes the subscriptions of log.extra_topics (other nodes' topics recorded
in the run's log), and runs on the node's one thread. Topic names are in
tethernet_ros.interface (see docs/interface.md's generated tables); the messages are built in
ros/messages.py, ros/bodies.py and ros/cdr.py. While the net is asleep on the target
(towing.net_model rigid) the markers and the live scene slow to node.asleep_markers_rate_hz
and the blocks' topics to node.asleep_blocks_rate_hz, and go out at the instants it falls
asleep and wakes.
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from tethernet_ros import interface as names
from tethernet_ros.capture.run import DIVERGED
from tethernet_ros.config import Config, recorded_topics
from tethernet_ros.errors import ConfigError
from tethernet_ros.logs.writer import RunLog, log_path
from tethernet_ros.physics.model import N_BLOCKS
from tethernet_ros.physics.sleep import WAKE_CAUSES
from tethernet_ros.ros import bodies, sensing
from tethernet_ros.ros import messages as ros_messages

WALL_PARTS = ('solver', 'messages', 'publishing', 'logging')  # diagnostics: wall_<part>_s
# diagnostics: `transitions`, every state the run has been in since the last reset, with the
# simulated time it entered it: '0.0000 idle; 0.0000 deploying; 1.5400 contact; ...'. A phase
# shorter than the diagnostics period is still seen by a client (the next message lists it).
TRANSITIONS = 'transitions'
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
RECORDED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # log.extra_topics


def message_class(type_name: str):
    """The rclpy message class of 'package/msg/Type'; ConfigError if it is not installed."""
    package, _, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise ConfigError(f'log.extra_topics: message type {type_name} is not installed') \
            from None


class Publishing:
    """The node's publishers and what goes out on them (and into the run's log)."""

    def _create_publishers(self) -> None:
        pub = self.create_publisher
        self.pub_clock = pub(Clock, names.CLOCK, RELIABLE)
        self.pub_markers = pub(MarkerArray, names.NET_MARKERS, RELIABLE)
        self.pub_poses = pub(PoseArray, names.BLOCK_POSES, RELIABLE)
        self.pub_odom = [pub(Odometry, names.for_block(names.BLOCK_ODOM, k), RELIABLE)
                         for k in range(1, N_BLOCKS + 1)]
        self.pub_block_state = pub(JointState, names.BLOCK_STATE, RELIABLE)
        self.pub_metrics = pub(JointState, names.METRICS, RELIABLE)
        self.pub_diag = pub(DiagnosticArray, names.DIAGNOSTICS, RELIABLE)
        self.pub_target_odom = pub(Odometry, names.TARGET_ODOM, RELIABLE)
        self.pub_chaser_odom = pub(Odometry, names.CHASER_ODOM, RELIABLE)
        self.pub_tether = pub(JointState, names.TETHER_STATE, RELIABLE)
        self.pub_line = pub(JointState, names.CLOSING_LINE_STATE, RELIABLE)
        self.pub_control = pub(JointState, names.CONTROL_STATE, RELIABLE)
        self.pub_sensor = pub(Odometry, names.TARGET_RELATIVE, RELIABLE)

    def _start_live(self, cfg: Config):
        """The Foxglove live view (live.foxglove_port > 0; read when the node starts)."""
        if cfg.live.foxglove_port == 0:
            return None
        from tethernet_ros.live.streamer import FoxgloveStreamer
        live = FoxgloveStreamer(host=cfg.live.foxglove_host, port=cfg.live.foxglove_port)
        self.get_logger().info(f'Foxglove live view on ws://{cfg.live.foxglove_host}:'
                               f'{live.port}')
        return live

    # -- run log --------------------------------------------------------------------------
    def _open_log(self) -> None:
        log_cfg = self.run.cfg.log
        if log_cfg.enabled:
            self.log = RunLog(log_path(Path(log_cfg.directory)), self.run.cfg,
                              source='capture_node', chunk_bytes=log_cfg.chunk_kib * 1024,
                              flush_s=log_cfg.flush_s)
            self.get_logger().info(f'logging this run to {self.log.path}')

    def _record_topics(self, cfg: Config) -> None:
        """Subscribe to log.extra_topics: one subscription per topic and type, made at the
        first build that lists it and kept for the node's life (destroying a subscription
        while the executor waits on it can crash rclpy's wait set); a message is queued with
        the commands, and logged as it is taken, only while its topic and type are listed.
        ConfigError if a type is not installed."""
        recorded = recorded_topics(cfg.log.extra_topics) if cfg.log.enabled else {}
        kinds = {topic: message_class(kind) for topic, kind in recorded.items()
                 if (topic, kind) not in self._recorded_subs}
        for topic, kind in kinds.items():
            self._recorded_subs[topic, recorded[topic]] = self.create_subscription(
                kind, topic, lambda data, key=(topic, recorded[topic]): self._queue_recorded(
                    key, data), RECORDED, raw=True)
        self._recorded = recorded

    def _queue_recorded(self, key: tuple[str, str], data: bytes) -> None:
        """A message of a recorded topic: queued if its topic and type are listed now."""
        topic, kind = key
        if self._recorded.get(topic) == kind:
            self._queue(topic, data)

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

    def _log_command(self, topic: str, type_name: str, data: bytes) -> None:
        """Every command received goes to the run's log (at the simulated time it arrived)."""
        if self.log is not None and not self.log.closed:
            self.log.write(names.resolved(topic), type_name, data,
                           int(round(self.run.time_s * 1e9)))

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

    # -- topics ---------------------------------------------------------------------------
    def _due(self, name: str, rate_hz: float, now: float, force: bool) -> bool:
        if force:
            self._schedule.sent(name, rate_hz, now)
            return True
        if self.cfg.node.lockstep and name != 'diagnostics':  # on simulated time: periods
            return (self.run.solver.steps // self.run.stride) % self._periods(rate_hz) == 0
        return self._schedule.due(name, rate_hz, now, 1.0 / self.cfg.node.step_rate_hz)

    def _periods(self, rate_hz: float) -> int:
        """Control periods (record intervals of simulated time) between messages at rate_hz."""
        run = self.run
        return max(1, round(1.0 / (rate_hz * run.stride * run.solver.dt_s)))

    def _sleep_turned(self, name: str = 'markers') -> bool:
        """The net has fallen asleep or woken since `name`'s messages last went out."""
        return self.run.solver.asleep != self._sent_asleep[name]

    def _slowed_due(self, name: str, rate_hz: float, asleep_rate_hz: float, now: float,
                    force: bool) -> bool:
        """Whether `name`'s messages (the markers and live scene, the blocks' topics) are
        due: at rate_hz; while the net is asleep (its nodes only ride the body) at
        asleep_rate_hz (at most rate_hz; 0: never); always at the instant it falls asleep or
        wakes, so the net a viewer keeps until the next is never one it has left."""
        asleep = self.run.solver.asleep
        rate = min(asleep_rate_hz, rate_hz) if asleep else rate_hz
        if force or self._sleep_turned(name):
            self._sent_asleep[name] = asleep
            if rate > 0:
                self._schedule.sent(name, rate, now)
            return True
        return rate > 0 and self._due(name, rate, now, False)

    def _publish_due(self, now: float, *, clock: bool = True, turn_only: bool = False) -> None:
        """/clock and the messages whose rate says they are due (with `turn_only`, only the
        markers, if the net has just fallen asleep or woken), their build time accounted."""
        t0, sent = time.perf_counter(), self._wall['publishing'] + self._wall['logging']
        if turn_only:
            if self._sleep_turned():
                self._publish_markers(now, force=False)
        else:
            self._publish_all(force=False, now=now, clock=clock)
        self._wall['messages'] += time.perf_counter() - t0 - (
            self._wall['publishing'] + self._wall['logging'] - sent)

    def _publish_all(self, *, force: bool, now: float | None = None, clock: bool = True) -> None:
        """/clock (unless not `clock`) and every topic due at its rate (all if `force`)."""
        now = time.perf_counter() if now is None else now
        run, n = self.run, self.cfg.node
        s, t = run.solver, run.time_s
        if clock:
            self._emit_serialised(self.pub_clock, ros_messages.clock(t), ros_messages.CLOCK)
            if self.live is not None:
                self.live.set_time(t)
        self._publish_markers(now, force)
        if self._slowed_due('blocks', n.blocks_rate_hz, n.asleep_blocks_rate_hz, now, force):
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
            self._publish_sensor(t)
        if self._due('metrics', n.metrics_rate_hz, now, force):
            values = run.metrics()
            self._emit_serialised(self.pub_metrics, ros_messages.metrics(values, t),
                                  ros_messages.JOINT_STATE)
            if self.live is not None:
                self.live.publish_metrics(t, values)
        if self._due('diagnostics', n.diagnostics_rate_hz, now, force):
            self._emit(self.pub_diag, self._diagnostics(t))

    def _publish_markers(self, now: float, force: bool) -> None:
        """The net's, the target's and the lines' markers and the live scene, if due."""
        n = self.cfg.node
        if not self._slowed_due('markers', n.markers_rate_hz, n.asleep_markers_rate_hz, now,
                                force):
            return
        run = self.run
        s, t = run.solver, run.time_s
        targeted = s.target is not None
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
            tether, second = run.tether_state(), run.tether2_state()
            self._emit_serialised(self.pub_tether, bodies.tether_state(
                t, tether['paid_out_m'], tether['paid_out_rate_mps'], tether['tension_n'],
                None if second is None else (second['paid_out_m'], second['paid_out_rate_mps'],
                                             second['tension_n'])),
                ros_messages.JOINT_STATE)
        if (control := run.control_state()) is not None:
            self._emit_serialised(self.pub_control, ros_messages.metrics(
                control, t, names.CONTROL_NAMES), ros_messages.JOINT_STATE)
        if rig.line is not None:
            line = run.line_state()
            rate = self._line_rate.sample(t, line['rest_length_m'])
            self._emit_serialised(self.pub_line, bodies.closing_line_state(
                t, line['rest_length_m'], rate, line['tension_n']), ros_messages.JOINT_STATE)
        if self.live is not None and frames:
            self.live.publish_transforms(t, frames)

    def _sample_sensor(self) -> None:
        """A measurement at each control period where sensors.rate_hz falls due, on simulated
        time (every round(1 / (rate_hz x period)) periods from t = 0) whatever the pacing: a
        wall-clock schedule gave rate_hz / real_time_factor samples per simulated second."""
        run, s = self.run, self.run.solver
        if self.sensor is None or run.state == 'idle' or s.steps % run.stride:
            return
        if self.sensor.wants(s.steps // run.stride, self._periods(run.cfg.sensors.rate_hz)):
            self.sensor.sample(run.time_s, bodies.body_state(s.tstate, s.tparams),
                               bodies.body_state(s.rig.chaser, s.rig.chaser_params))

    def _publish_sensor(self, t: float) -> None:
        """The measurement due now (if not taken yet), and those whose latency has passed."""
        self._sample_sensor()
        for sample in self.sensor.due(t):
            self._emit_serialised(self.pub_sensor, sensing.measurement(sample, self.sensor),
                                  ros_messages.ODOMETRY)

    def _sleep_values(self) -> dict:
        """The towing model in /diagnostics: net_model, net_asleep, net_asleep_share (of the
        run's simulated time), net_sleeps and net_wakes_<cause> (physics/sleep.py's causes)."""
        run = self.run
        sleep, share = run.solver.net_sleep, run.sleep_outcome()
        wakes = sleep.wakes if sleep is not None else dict.fromkeys(WAKE_CAUSES, 0)
        return {'net_model': run.cfg.towing.net_model, 'net_asleep': run.solver.asleep,
                'net_asleep_share': f"{share['net_asleep_share']:.4f}",
                'net_sleeps': share['net_sleeps'],
                **{f'net_wakes_{cause}': count for cause, count in wakes.items()}}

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
                  'elements': s.model.n_elements, **self._sleep_values(),
                  TRANSITIONS: '; '.join(f'{at:.4f} {state}' for at, state in self._transitions),
                  **{f'wall_{part}_s': f'{spent:.6f}' for part, spent in self._wall.items()}}
        if run.error:
            values['error'] = run.error
        msg = ros_messages.diagnostics(level, run.state, values, t)
        msg.status.append(ros_messages.commands_status(
            self.commands.counts, self.commands.last_rejection,
            self.cfg.node.command_timeout_s, self.cfg.node.command_fallback))
        return msg
