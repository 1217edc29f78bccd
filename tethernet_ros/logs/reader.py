"""A run log (bag directory or .mcap file) decoded into arrays (no rclpy: logs/decode.py): the
input of replay and plots."""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from tethernet_ros import interface as ifc
from tethernet_ros.config import Config
from tethernet_ros.logs import decode
from tethernet_ros.logs.bag import LogError, resolve
from tethernet_ros.logs.tools import logged_config

MARKERS, BLOCK_STATE, BLOCK_POSES, METRICS, DIAGNOSTICS = (ifc.resolved(n) for n in (
    ifc.NET_MARKERS, ifc.BLOCK_STATE, ifc.BLOCK_POSES, ifc.METRICS, ifc.DIAGNOSTICS))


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


def load(path: Path) -> LogData:
    """Decode the run log at `path` (bag directory or .mcap) into arrays."""
    path = resolve(path)
    cfg = logged_config(path)
    decoders = {MARKERS: decode.marker_array, BLOCK_POSES: decode.pose_array,
                BLOCK_STATE: decode.joint_state, METRICS: decode.joint_state,
                DIAGNOSTICS: decode.diagnostic_values}
    raw = defaultdict(list)
    try:
        with open(path, 'rb') as fh:
            for _, channel, message in make_reader(fh).iter_messages(topics=list(decoders)):
                raw[channel.topic].append(decoders[channel.topic](message.data))
    except (McapError, OSError, ValueError, EOFError) as exc:
        raise LogError(f'{path}: cannot read ({exc}); try `tethernet log recover`') from None
    data = LogData(config=cfg)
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
    if metrics := raw[METRICS]:
        data.metric_t = np.array([m.time_s for m in metrics])
        values = np.array([m.position for m in metrics])
        data.metrics = {n: values[:, k] for k, n in enumerate(metrics[0].name)}
    if diags := raw[DIAGNOSTICS]:
        data.diag_t = np.array([t for t, _ in diags])
        for key in ('energy_j', 'real_time_factor_achieved', 'step_time_ms'):
            data.diagnostics[key] = np.array([_number(values.get(key)) for _, values in diags])
    return data


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float('nan')
