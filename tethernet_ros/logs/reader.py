"""A run log (bag directory, one file or split, or .mcap file) decoded into arrays (no rclpy:
logs/decode.py): the input of replay and plots."""
from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from tethernet_ros import interface as ifc
from tethernet_ros.config import Config
from tethernet_ros.logs import decode
from tethernet_ros.logs.bag import LogError, bag_files
from tethernet_ros.logs.tools import logged_config, read_metadata
from tethernet_ros.logs.writer import METADATA_RESULT

MARKERS, BLOCK_STATE, BLOCK_POSES, METRICS, DIAGNOSTICS = (ifc.resolved(n) for n in (
    ifc.NET_MARKERS, ifc.BLOCK_STATE, ifc.BLOCK_POSES, ifc.METRICS, ifc.DIAGNOSTICS))
TARGET_ODOM, CHASER_ODOM, TETHER_STATE, CONTROL_STATE = (ifc.resolved(n) for n in (
    ifc.TARGET_ODOM, ifc.CHASER_ODOM, ifc.TETHER_STATE, ifc.CONTROL_STATE))
# the numbers kept of /diagnostics' first status (the solver's); of the others (the node's
# commands: received, rejected, clipped, timed out; not in `simulate --mcap` bags) every key
SOLVER_NUMBERS = ('energy_j', 'real_time_factor_achieved', 'step_time_ms')


@dataclass
class LogData:
    """Everything a replay draws, as arrays indexed by message, times in simulated s."""

    config: Config
    marker_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    segments: list[np.ndarray] = field(default_factory=list)       # (e, 2, 3) per frame
    segment_colors: list[np.ndarray] = field(default_factory=list)  # (e, 4) uint8
    nodes: list[np.ndarray] = field(default_factory=list)          # (n, 3)
    boxes: list[list[tuple]] = field(default_factory=list)         # [(centre, half, xyzw, ns)]
    closing_lines: list[np.ndarray | None] = field(default_factory=list)  # (m, 3) closed loop
    tethers: list[np.ndarray | None] = field(default_factory=list)  # (2, 3) spool to bridle
    chasers: list[np.ndarray | None] = field(default_factory=list)  # (3,) chaser centre
    block_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    block_xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 10, 3)))
    block_speed: np.ndarray = field(default_factory=lambda: np.zeros((0, 10)))
    block_tension: np.ndarray = field(default_factory=lambda: np.zeros((0, 10)))
    metric_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    diag_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    diag_state: list[str] = field(default_factory=list)            # the run's state
    # the bodies' odometry: pose (k, 7) position xyz, orientation xyzw (body to launcher);
    # twist (k, 6) linear, angular, in the body's own frame
    target_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    target_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    target_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    chaser_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    chaser_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    chaser_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    # the main tether (~/tether/state): paid-out length (m), its rate (m/s), tension (N)
    tether_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tether_paid_out_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tether_rate_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tether_tension_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # the control in force (~/control/state): interface.CONTROL_NAMES -> values
    control_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    control: dict[str, np.ndarray] = field(default_factory=dict)
    # the example GNC node's estimate of the target (log.extra_topics), as the odometry above,
    # and its error against the truth: (k, 12) in interface.ESTIMATE_ERROR_NAMES' order
    estimate_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimate_pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    estimate_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    estimate_error_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimate_error: np.ndarray = field(default_factory=lambda: np.zeros((0, 12)))
    outcome: dict | None = None  # the `tethernet_result` metadata record (None: not closed)


def load(path: Path) -> LogData:
    """Decode the run log at `path` (bag directory or .mcap) into arrays."""
    cfg = logged_config(path)
    decoders = {MARKERS: decode.marker_array, BLOCK_POSES: decode.pose_array,
                BLOCK_STATE: decode.joint_state, METRICS: decode.joint_state,
                DIAGNOSTICS: decode.diagnostic_statuses, TARGET_ODOM: decode.odometry,
                CHASER_ODOM: decode.odometry, TETHER_STATE: decode.joint_state,
                CONTROL_STATE: decode.joint_state, ifc.ESTIMATE_ODOM: decode.odometry,
                ifc.ESTIMATE_ERROR: decode.joint_state}
    raw = defaultdict(list)
    for file in bag_files(path):  # a split bag's files follow each other in time
        try:
            with open(file, 'rb') as fh:
                for _, channel, message in make_reader(fh).iter_messages(
                        topics=list(decoders)):
                    raw[channel.topic].append(decoders[channel.topic](message.data))
        except (McapError, OSError, ValueError, EOFError) as exc:
            raise LogError(f'{file}: cannot read ({exc}); try `tethernet log recover`') \
                from None
    data = LogData(config=cfg)
    meta = read_metadata(path)
    if METADATA_RESULT in meta:
        data.outcome = json.loads(meta[METADATA_RESULT]['json']).get('outcome')
    data.marker_t = np.array([markers[0].time_s for markers in raw[MARKERS]])
    for markers in raw[MARKERS]:
        by = {(m.ns, m.id): m for m in markers}
        lines = by[(ifc.MARKER_NS_NET, ifc.MARKER_TETHERS)]
        data.segments.append(lines.points.reshape(-1, 2, 3))
        colours = np.clip(lines.colors[0::2].astype(float), 0, 1)
        data.segment_colors.append((colours * 255).astype(np.uint8))
        data.nodes.append(by[(ifc.MARKER_NS_NET, ifc.MARKER_NODES)].points)
        data.boxes.append([(tuple(m.pose[:3]), tuple(m.scale / 2), tuple(m.pose[3:]),
                            bool(m.color[2] > m.color[0]))
                           for m in markers if m.ns == ifc.MARKER_NS_TARGET])
        line = by.get((ifc.MARKER_NS_CLOSING, ifc.MARKER_CLOSING_LINE))
        tether = by.get((ifc.MARKER_NS_TETHER, ifc.MARKER_MAIN_TETHER))
        chaser = by.get((ifc.MARKER_NS_TETHER, ifc.MARKER_CHASER))
        data.closing_lines.append(line.points if line else None)
        data.tethers.append(tether.points if tether else None)
        data.chasers.append(chaser.pose[:3].copy() if chaser else None)
    if poses := raw[BLOCK_POSES]:
        data.block_t = np.array([t for t, _ in poses])
        data.block_xyz = np.array([p[:, :3] for _, p in poses])
    if states := raw[BLOCK_STATE]:
        data.block_speed = np.array([m.velocity for m in states])
        data.block_tension = np.array([m.effort for m in states])
    for topic, times, values in ((METRICS, 'metric_t', 'metrics'),
                                 (CONTROL_STATE, 'control_t', 'control')):
        if labelled := raw[topic]:  # name[k] labels position[k]
            setattr(data, times, np.array([m.time_s for m in labelled]))
            table = np.array([m.position for m in labelled])
            setattr(data, values, {n: table[:, k] for k, n in enumerate(labelled[0].name)})
    if diags := raw[DIAGNOSTICS]:
        data.diag_t = np.array([t for t, _ in diags])
        # every status's values (the node's solver status, then its commands' counts)
        merged = [{k: v for _, _, values in statuses for k, v in values.items()}
                  for _, statuses in diags]
        others = {k for _, statuses in diags for _, _, v in statuses[1:] for k in v}
        for key in (*SOLVER_NUMBERS, *sorted(others)):
            data.diagnostics[key] = np.array([_number(values.get(key)) for values in merged])
        data.diag_state = [statuses[0][1] if statuses else '' for _, statuses in diags]
    for topic, prefix in ((TARGET_ODOM, 'target'), (CHASER_ODOM, 'chaser'),
                          (ifc.ESTIMATE_ODOM, 'estimate')):
        if odom := raw[topic]:
            setattr(data, f'{prefix}_t', np.array([t for t, _, _ in odom]))
            setattr(data, f'{prefix}_pose', np.array([p for _, p, _ in odom]))
            setattr(data, f'{prefix}_twist', np.array([w for _, _, w in odom]))
    if tether := raw[TETHER_STATE]:
        data.tether_t = np.array([m.time_s for m in tether])
        data.tether_paid_out_m, data.tether_rate_mps, data.tether_tension_n = (
            np.array([getattr(m, f)[0] for m in tether])
            for f in ('position', 'velocity', 'effort'))
    if errors := raw[ifc.ESTIMATE_ERROR]:
        data.estimate_error_t = np.array([m.time_s for m in errors])
        data.estimate_error = np.array([m.position for m in errors])
    return data


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float('nan')
