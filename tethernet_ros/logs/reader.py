"""A run log (bag directory or .mcap file) decoded into arrays (no rclpy): the input of
replay and plots."""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tethernet_ros import interface as ifc
from tethernet_ros.config import Config
from tethernet_ros.logs.bag import LogError, resolve
from tethernet_ros.logs.tools import logged_config

MARKERS, BLOCK_STATE, BLOCK_POSES, METRICS, DIAGNOSTICS = (ifc.resolved(n) for n in (
    ifc.NET_MARKERS, ifc.BLOCK_STATE, ifc.BLOCK_POSES, ifc.METRICS, ifc.DIAGNOSTICS))


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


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
    raw = defaultdict(list)
    try:
        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _, channel, _, msg in reader.iter_decoded_messages(
                    topics=[MARKERS, BLOCK_STATE, BLOCK_POSES, METRICS, DIAGNOSTICS]):
                raw[channel.topic].append(msg)
    except (McapError, OSError, ValueError, EOFError) as exc:
        raise LogError(f'{path}: cannot read ({exc}); try `tethernet log recover`') from None
    data = LogData(config=cfg)
    for msg in raw[MARKERS]:
        data.marker_t = np.append(data.marker_t, _t(msg.markers[0].header.stamp))
        by = {(m.ns, m.id): m for m in msg.markers}
        lines = by[(ifc.MARKER_NS_NET, ifc.MARKER_TETHERS)]
        pts = np.array([(p.x, p.y, p.z) for p in lines.points]).reshape(-1, 2, 3)
        cols = np.array([(c.r, c.g, c.b, c.a) for c in lines.colors[0::2]])
        data.segments.append(pts)
        data.segment_colors.append((np.clip(cols, 0, 1) * 255).astype(np.uint8))
        nodes = by[(ifc.MARKER_NS_NET, ifc.MARKER_NODES)]
        data.nodes.append(np.array([(p.x, p.y, p.z) for p in nodes.points]))
        data.boxes.append([((m.pose.position.x, m.pose.position.y, m.pose.position.z),
                            (m.scale.x / 2, m.scale.y / 2, m.scale.z / 2),
                            (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                             m.pose.orientation.w), m.color.b > m.color.r)
                           for m in msg.markers if m.ns == ifc.MARKER_NS_TARGET])
        line = by.get((ifc.MARKER_NS_CLOSING, ifc.MARKER_CLOSING_LINE))
        tether = by.get((ifc.MARKER_NS_TETHER, ifc.MARKER_MAIN_TETHER))
        chaser = by.get((ifc.MARKER_NS_TETHER, ifc.MARKER_CHASER))
        data.closing_lines.append(_xyz(line.points) if line else None)
        data.tethers.append(_xyz(tether.points) if tether else None)
        data.chasers.append(np.array([chaser.pose.position.x, chaser.pose.position.y,
                                      chaser.pose.position.z]) if chaser else None)
    poses = raw[BLOCK_POSES]
    states = raw[BLOCK_STATE]
    if poses:
        data.block_t = np.array([_t(m.header.stamp) for m in poses])
        data.block_xyz = np.array([[(p.position.x, p.position.y, p.position.z)
                                    for p in m.poses] for m in poses])
    if states:
        data.block_speed = np.array([list(m.velocity) for m in states])
        data.block_tension = np.array([list(m.effort) for m in states])
    metrics = raw[METRICS]
    if metrics:
        data.metric_t = np.array([_t(m.header.stamp) for m in metrics])
        names = list(metrics[0].name)
        values = np.array([list(m.position) for m in metrics])
        data.metrics = {n: values[:, k] for k, n in enumerate(names)}
    diags = raw[DIAGNOSTICS]
    if diags:
        data.diag_t = np.array([_t(m.header.stamp) for m in diags])
        for key in ('energy_j', 'real_time_factor_achieved', 'step_time_ms'):
            data.diagnostics[key] = np.array(
                [_number({kv.key: kv.value for kv in m.status[0].values}.get(key))
                 for m in diags])
    return data


def _xyz(points) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in points]).reshape(-1, 3)


def _number(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float('nan')
