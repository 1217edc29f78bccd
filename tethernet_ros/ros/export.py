"""`tethernet simulate --mcap`: a finished run written as the node would have logged it.

The same topics, types and rates as capture_node (node.* rates, on simulated time), through
the same RunLog and message builders, and the same `~/metrics` values (outcome.metric_values
on each recorded frame), so a replay treats both alike.
"""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message

from tethernet_ros import interface as names
from tethernet_ros.capture.outcome import metric_values
from tethernet_ros.capture.simulation import RunResult
from tethernet_ros.logs.writer import RunLog
from tethernet_ros.physics.target import build_target
from tethernet_ros.ros import messages as ros_messages


def write_run(result: RunResult, path: Path) -> RunLog:
    """Write `result` as the node would have logged it, to the bag `path`."""
    cfg, m = result.config, result.model
    n = cfg.node
    every = {name: max(1, int(round(1.0 / (rate * cfg.solver.record_interval_s))))
             for name, rate in (('markers', n.markers_rate_hz), ('blocks', n.blocks_rate_hz),
                                ('metrics', n.metrics_rate_hz),
                                ('diagnostics', n.diagnostics_rate_hz))}
    odom_topics = [names.resolved(names.BLOCK_ODOM, k) for k in range(1, 11)]
    metrics = _frame_metrics(result)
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
            if k % every['markers'] == 0:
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
