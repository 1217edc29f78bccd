"""`tethernet simulate --mcap`: a run logged as the node would have logged it, as it runs.

The same topics, types and rates as capture_node (node.* rates, on simulated time; the
markers and the blocks' topics slowed while the net is asleep and at each of its turns),
through the same RunLog and message builders, and the same `~/metrics` values
(outcome.metric_values at each record instant), so a replay treats both alike. Each record
instant is written one instant later (the lines' rates in the state topics are taken between
the record instants either side of it), so the bag grows, and splits, as the run goes;
nothing is kept per instant.
"""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message

from tethernet_ros import interface as names
from tethernet_ros.capture.outcome import metric_values
from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.capture.simulation import (
    Frame,
    Progress,
    RunResult,
    rig_geometry,
    simulate_run,
)
from tethernet_ros.logs.writer import RunLog
from tethernet_ros.physics.rigging import Rigging
from tethernet_ros.physics.target import build_target
from tethernet_ros.ros import bodies
from tethernet_ros.ros import messages as ros_messages

RATE_KEYS = ('tether_paid_out_m', 'closing_rest_length_m',  # the lines' rates are of these
             'tether2_paid_out_m')


def simulate_logged(run: CaptureRun, bag: Path, *, progress: Progress | None = None,
                    keep: int | None = None, on_block=()) -> tuple[RunResult, RunLog]:
    """`simulate_run(run)` logged to the new bag directory `bag` as it runs. On a divergence
    (or any other exception) the bag is closed with what was logged and the run's state as
    its result, as the node closes its log, and the exception raised."""
    export = RunExport(bag, run)
    try:
        result = simulate_run(run, progress=progress, keep=keep, on_frame=[export],
                              on_block=on_block)
    except BaseException:
        export.close({'state': run.state, 'sim_time_s': run.time_s, 'error': run.error,
                      'outcome': run.outcome()})
        raise
    export.close(result.summary())
    return result, export.log


class RunExport:
    """The bag of `run` at `bag`, fed every frame at its instant (`simulate_run`'s
    on_frame), then `close(result)`."""

    def __init__(self, bag: Path, run: CaptureRun):
        self.run = run
        cfg, self.model = run.cfg, run.model
        n = cfg.node
        self.every = {name: max(1, int(round(1.0 / (rate * cfg.solver.record_interval_s))))
                      for name, rate in (('markers', n.markers_rate_hz),
                                         ('blocks', n.blocks_rate_hz),
                                         ('metrics', n.metrics_rate_hz),
                                         ('state', n.state_rate_hz),
                                         ('diagnostics', n.diagnostics_rate_hz))}
        self._asleep_every = {  # record instants between them while the net is asleep (0: never)
            name: (max(1, int(round(1.0 / (rate * cfg.solver.record_interval_s))))
                   if rate > 0 else 0)
            for name, rate in (('markers', min(n.asleep_markers_rate_hz, n.markers_rate_hz)),
                               ('blocks', min(n.asleep_blocks_rate_hz, n.blocks_rate_hz)))}
        self._was_asleep = False  # the net at the instant before
        self._odom_topics = [names.resolved(names.BLOCK_ODOM, k) for k in range(1, 11)]
        self._target = build_target(cfg) if run.target is not None else None
        self._parts = Rigging(cfg, run.model)
        self._boxes = run.solver.boxes if run.target is not None else None
        self._previous: tuple[float, list[float]] | None = None  # time, RATE_KEYS values
        self._pending: tuple[Frame, list, list[float]] | None = None  # messages, values
        self.log = RunLog(bag, cfg, source='tethernet simulate',
                          chunk_bytes=cfg.log.chunk_kib * 1024, flush_s=cfg.log.flush_s)

    def __call__(self, frame: Frame) -> None:
        """Record instant `frame`, at its instant; the one before it goes to the bag."""
        values = [frame.rig.get(key, float('nan')) if frame.rig is not None else float('nan')
                  for key in RATE_KEYS]
        if self._pending is not None:
            self._emit(frame.time_s, values)
        self._pending = (frame, self._messages(frame), values)

    def close(self, result: dict | None = None) -> None:
        """The last record instant to the bag, then `result` and the bag closed."""
        if self._pending is not None:
            self._emit(None, None)
        self.log.close(result)

    def _emit(self, next_s: float | None, next_values: list[float] | None) -> None:
        """Write the pending instant, its lines' rates from its neighbours (`next_s` and
        `next_values`: the instant after it, None at the end)."""
        frame, messages, values = self._pending
        t, previous = frame.time_s, self._previous
        rates = [_rate(None if previous is None else (previous[0], previous[1][i]),
                       (t, values[i]), None if next_s is None else (next_s, next_values[i]))
                 for i in range(len(RATE_KEYS))]
        for topic, type_name, data in messages:
            if callable(data):
                data = data(rates)
            self.log.write(names.resolved(topic), type_name, data, int(round(t * 1e9)))
        self._previous, self._pending = (t, values), None

    def _messages(self, f: Frame) -> list[tuple[str, str, bytes]]:
        """The topics of record instant f, in the node's order; [(topic, type name, serialised
        or a function of the lines' rates)]."""
        k, t, n, every = f.k, f.time_s, self.run.cfg.node, self.every
        out = [(names.CLOCK, ros_messages.CLOCK, ros_messages.clock(t))]
        due = self._slowed_due(f)
        if due('markers'):
            markers = ros_messages.net_markers(self.model, f.x, f.tension, self._boxes, f.tstate,
                                               n.tension_scale_n) + self._rig_markers(f)
            out.append((names.NET_MARKERS, ros_messages.MARKER_ARRAY,
                        ros_messages.markers_message(markers, t)))
        if due('blocks'):
            blocks = ros_messages.block_messages(self.model, f.x, f.v, f.tension, t)
            out.append((names.BLOCK_POSES, ros_messages.POSE_ARRAY, blocks.poses))
            out += [(topic, ros_messages.ODOMETRY, odom)
                    for topic, odom in zip(self._odom_topics, blocks.odometry)]
            out.append((names.BLOCK_STATE, ros_messages.JOINT_STATE, blocks.state))
        if k % every['state'] == 0:
            out += self._state(f)
        if k % every['metrics'] == 0:
            out.append((names.METRICS, ros_messages.JOINT_STATE,
                        ros_messages.metrics(self._metrics(f), t)))
        if k % every['diagnostics'] == 0:
            s = self.run.solver
            out.append((names.DIAGNOSTICS, *_serialised(ros_messages.diagnostics(
                b'\x00', 'replayed from tethernet simulate',
                {'energy_j': f"{f.energy['total_j']:.6g}", 'dt_s': f'{s.dt_s:.6g}',
                 'stable_dt_s': f'{s.stable.dt_s:.6g}'}, t))))
        return out

    def _slowed_due(self, f: Frame):
        """Name ('markers', 'blocks') -> whether record instant f has its messages: at the
        node.*_rate_hz, at node.asleep_*_rate_hz while the net is asleep (never at 0), and at
        each instant it fell asleep or woke at (the net's state from the instant's
        `~/metrics` net_asleep), as the node publishes them."""
        k = f.k
        asleep = f.rig is not None and f.rig.get('net_asleep') == 1.0
        turned, self._was_asleep = k > 0 and asleep != self._was_asleep, asleep

        def due(name: str) -> bool:
            if turned:
                return True
            if asleep:
                return self._asleep_every[name] > 0 and k % self._asleep_every[name] == 0
            return k % self.every[name] == 0
        return due

    def _metrics(self, f: Frame) -> dict[str, float]:
        """The `~/metrics` values of record instant f, as CaptureRun gives them then."""
        run = self.run
        return metric_values(self.model, self._target, f.x, f.tstate, f.events, time_s=f.time_s,
                             wrap_time_s=run.wrap_time_s, finished=f.k == run.n_frames - 1,
                             rig=f.rig)

    def _rig_markers(self, f: Frame) -> list:
        """The closing line and tether markers of record instant f (none without)."""
        if f.rig is None:
            return []
        line, tether = rig_geometry(self._parts, f.x, f.chaser)
        return ros_messages.rig_markers(
            self.run.cfg.node.tension_scale_n, line=line,
            line_tension_n=f.rig.get('closing_tension_n', 0.0), tether=tether,
            tether_tension_n=f.rig.get('tether_tension_n', 0.0),
            chaser=f.chaser if tether is not None else None,
            chaser_size_m=self.run.cfg.chaser.size_m)

    def _state(self, f: Frame) -> list:
        """The state topics of record instant f; the lines' joint states as functions of
        the rates (paid-out, rest length)."""
        t, rig, out = f.time_s, f.rig, []
        if self._target is not None:
            body = bodies.body_state(f.tstate, self._target.params)
            out.append((names.TARGET_ODOM, ros_messages.ODOMETRY,
                        bodies.odometry(body, t, names.TARGET_FRAME)))
        if f.chaser is not None:
            body = bodies.body_state(f.chaser, self._parts.chaser_params)
            out.append((names.CHASER_ODOM, ros_messages.ODOMETRY,
                        bodies.odometry(body, t, names.CHASER_FRAME)))
        if rig is not None and 'tether_paid_out_m' in rig:
            out.append((names.TETHER_STATE, ros_messages.JOINT_STATE, lambda rates: (
                bodies.tether_state(t, rig['tether_paid_out_m'], rates[0],
                                    rig['tether_tension_n'],
                                    (rig['tether2_paid_out_m'], rates[2],
                                     rig['tether2_tension_n'])
                                    if 'tether2_paid_out_m' in rig else None))))
        if f.control is not None:
            out.append((names.CONTROL_STATE, ros_messages.JOINT_STATE,
                        ros_messages.metrics(f.control, t, names.CONTROL_NAMES)))
        if rig is not None and 'closing_rest_length_m' in rig:
            out.append((names.CLOSING_LINE_STATE, ros_messages.JOINT_STATE, lambda rates: (
                bodies.closing_line_state(t, rig['closing_rest_length_m'], rates[1],
                                          rig['closing_tension_n']))))
        return out


def _serialised(msg) -> tuple[str, bytes]:
    return ros_messages.type_name(msg), serialize_message(msg)


def _rate(before: tuple[float, float] | None, at: tuple[float, float],
          after: tuple[float, float] | None) -> float:
    """The rate of change at `at` (time, value) from its neighbours (time, value; None at an
    end) as np.gradient takes it along a run's record times (its formula for non-uniform
    spacing: k x interval in floating point is not uniform): second order inside, one-sided
    at the ends, 0 for a single instant."""
    t1, f1 = at
    if before is None and after is None:
        return 0.0
    if before is None:
        t2, f2 = after
        return (f2 - f1) / (t2 - t1)
    t0, f0 = before
    if after is None:
        return (f1 - f0) / (t1 - t0)
    t2, f2 = after
    dx1, dx2 = t1 - t0, t2 - t1
    a = -dx2 / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    return a * f0 + b * f1 + c * f2

