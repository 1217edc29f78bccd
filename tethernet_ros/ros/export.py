"""`tethernet simulate --mcap`: a finished run written as the node would have logged it.

The same topics, types and rates as capture_node (node.* rates, on simulated time; the
markers slowed while the net is asleep and at each of its turns), through the same RunLog and
message builders, and the same `~/metrics` values (outcome.metric_values on each recorded
frame), so a replay treats both alike. The lines' rates in the state topics are taken between
recorded frames.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message

from tethernet_ros import interface as names
from tethernet_ros.capture.outcome import metric_values
from tethernet_ros.capture.simulation import RunResult
from tethernet_ros.logs.writer import RunLog
from tethernet_ros.physics.rigging import Rigging
from tethernet_ros.physics.target import build_target
from tethernet_ros.ros import bodies
from tethernet_ros.ros import messages as ros_messages


def write_run(result: RunResult, path: Path) -> RunLog:
    """Write `result` as the node would have logged it, to the bag `path`."""
    cfg, m = result.config, result.model
    n = cfg.node
    every = {name: max(1, int(round(1.0 / (rate * cfg.solver.record_interval_s))))
             for name, rate in (('markers', n.markers_rate_hz), ('blocks', n.blocks_rate_hz),
                                ('metrics', n.metrics_rate_hz), ('state', n.state_rate_hz),
                                ('diagnostics', n.diagnostics_rate_hz))}
    odom_topics = [names.resolved(names.BLOCK_ODOM, k) for k in range(1, 11)]
    markers_due = _markers_due(result, every['markers'])
    metrics = _frame_metrics(result)
    state = _frame_state(result)
    rig_markers = _frame_rig_markers(result)
    with RunLog(path, cfg, source='tethernet simulate', chunk_bytes=cfg.log.chunk_kib * 1024,
                flush_s=cfg.log.flush_s) as log:
        def emit(topic: str, msg, t: float, type_name: str | None = None) -> None:
            """Log a message, or its serialised bytes of type `type_name`."""
            data = msg if type_name is not None else serialize_message(msg)
            log.write(names.resolved(topic), type_name or ros_messages.type_name(msg), data,
                      int(round(t * 1e9)))

        boxes = result.target_boxes
        for k, t in enumerate(result.time_s):
            x, v, tension = result.positions[k], result.velocities[k], result.tension[k]
            tstate = result.target_states[k] if result.target_states is not None else None
            emit(names.CLOCK, ros_messages.clock(t), t)
            if markers_due(k):
                markers = ros_messages.net_markers(m, x, tension, boxes, tstate,
                                                   n.tension_scale_n) + rig_markers(k)
                emit(names.NET_MARKERS, ros_messages.markers_message(markers, t), t,
                     ros_messages.MARKER_ARRAY)
            if k % every['blocks'] == 0:
                blocks = ros_messages.block_messages(m, x, v, tension, t)
                emit(names.BLOCK_POSES, blocks.poses, t, ros_messages.POSE_ARRAY)
                for topic, odom in zip(odom_topics, blocks.odometry):
                    emit(topic, odom, t, ros_messages.ODOMETRY)
                emit(names.BLOCK_STATE, blocks.state, t, ros_messages.JOINT_STATE)
            if k % every['state'] == 0:
                for topic, type_name, data in state(k):
                    emit(topic, data, t, type_name)
            if k % every['metrics'] == 0:
                emit(names.METRICS, ros_messages.metrics(metrics(k), t), t)
            if k % every['diagnostics'] == 0:
                emit(names.DIAGNOSTICS, ros_messages.diagnostics(
                    b'\x00', 'replayed from tethernet simulate',
                    {'energy_j': f"{result.energy['total_j'][k]:.6g}",
                     'dt_s': f'{result.dt_s:.6g}', 'stable_dt_s': f'{result.stable_dt_s:.6g}'},
                    t), t)
        log.close(result.summary())
    return log


def _markers_due(result: RunResult, every: int):
    """K -> whether recorded frame k has markers: every `every` frames, every
    node.asleep_markers_rate_hz's while the net is asleep (never at 0), and at each frame it
    fell asleep or woke at (the net's state from the frames' `~/metrics` net_asleep)."""
    n = result.config.node
    rate = min(n.asleep_markers_rate_hz, n.markers_rate_hz)
    asleep_every = (max(1, int(round(1.0 / (rate * result.config.solver.record_interval_s))))
                    if rate > 0 else 0)
    asleep = [r.get('net_asleep') == 1.0 for r in result.rig_history or ()]

    def due(k: int) -> bool:
        if not asleep:
            return k % every == 0
        if k > 0 and asleep[k] != asleep[k - 1]:
            return True
        if asleep[k]:
            return asleep_every > 0 and k % asleep_every == 0
        return k % every == 0
    return due


def _frame_metrics(result: RunResult):
    """K -> the `~/metrics` values of recorded frame k, as CaptureRun gave them then."""
    target = build_target(result.config) if result.outcome is not None else None
    wrap = (result.outcome or {}).get('wrap_time_s')
    last = len(result.time_s) - 1

    def at(k: int) -> dict:
        targeted = target is not None
        return metric_values(result.model, target, result.positions[k],
                             result.target_states[k] if targeted else None,
                             result.events_history[k] if targeted else None,
                             time_s=float(result.time_s[k]), wrap_time_s=wrap,
                             finished=k == last,
                             rig=result.rig_history[k] if result.rig_history else None)
    return at


def _frame_rig_markers(result: RunResult):
    """Frame index k -> the closing line and tether markers of recorded frame k (none without)."""
    cfg = result.config

    def at(k: int) -> list:
        if result.rig_history is None:
            return []
        rig = result.rig_history[k]
        line, tether = result.rig_geometry(k)
        return ros_messages.rig_markers(
            cfg.node.tension_scale_n, line=line,
            line_tension_n=rig.get('closing_tension_n', 0.0), tether=tether,
            tether_tension_n=rig.get('tether_tension_n', 0.0),
            chaser=result.chaser_states[k] if tether is not None else None,
            chaser_size_m=cfg.chaser.size_m)
    return at


def _frame_state(result: RunResult):
    """K -> the state topics of recorded frame k: [(topic, type name, serialised)]."""
    target = build_target(result.config) if result.target_states is not None else None
    chaser_params = Rigging(result.config, result.model).chaser_params
    rig = result.rig_history or []
    paid, rest, paid2 = (np.array([r.get(key, np.nan) for r in rig]) for key in (
        'tether_paid_out_m', 'closing_rest_length_m', 'tether2_paid_out_m'))
    paid_rate, rest_rate, paid2_rate = (
        np.gradient(v, result.time_s) if len(v) > 1 else np.zeros_like(v)
        for v in (paid, rest, paid2))

    def at(k: int) -> list[tuple[str, str, bytes]]:
        t, out = float(result.time_s[k]), []
        if target is not None:
            body = bodies.body_state(result.target_states[k], target.params)
            out.append((names.TARGET_ODOM, ros_messages.ODOMETRY,
                        bodies.odometry(body, t, names.TARGET_FRAME)))
        if result.chaser_states is not None:
            body = bodies.body_state(result.chaser_states[k], chaser_params)
            out.append((names.CHASER_ODOM, ros_messages.ODOMETRY,
                        bodies.odometry(body, t, names.CHASER_FRAME)))
        if rig and 'tether_paid_out_m' in rig[k]:
            second = ((paid2[k], paid2_rate[k], rig[k]['tether2_tension_n'])
                      if 'tether2_paid_out_m' in rig[k] else None)
            out.append((names.TETHER_STATE, ros_messages.JOINT_STATE, bodies.tether_state(
                t, paid[k], paid_rate[k], rig[k]['tether_tension_n'], second)))
        if result.control_history and result.control_history[k] is not None:
            out.append((names.CONTROL_STATE, ros_messages.JOINT_STATE, serialize_message(
                ros_messages.metrics(result.control_history[k], t, names.CONTROL_NAMES))))
        if rig and 'closing_rest_length_m' in rig[k]:
            out.append((names.CLOSING_LINE_STATE, ros_messages.JOINT_STATE,
                        bodies.closing_line_state(t, rest[k], rest_rate[k],
                                                  rig[k]['closing_tension_n'])))
        return out
    return at
