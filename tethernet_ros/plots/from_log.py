"""`tethernet plot`: the Fig. 15 panels, the Fig. 14 snapshots and (with a target) the
Fig. 1-style capture sequence of a run log, and (with a chaser) the post-capture figure, as
PNG."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tethernet_ros.capture.outcome import rotations
from tethernet_ros.logs.post_capture import post_capture
from tethernet_ros.logs.reader import LogData, load
from tethernet_ros.logs.tools import read_metadata
from tethernet_ros.logs.writer import METADATA_RESULT
from tethernet_ros.plots.figures import (
    Curve,
    Snapshot,
    box_edges,
    outcome_title,
    panels,
    sequence,
    sequence_times,
    snapshot_times,
    snapshots,
)
from tethernet_ros.plots.post_capture import post_capture_figure


def _rotation(xyzw) -> np.ndarray:
    x, y, z, w = xyzw
    return rotations(np.array([[w, x, y, z]]))[0]


def plot_log(path: Path, out: Path, data: LogData | None = None) -> list[Path]:
    """The panels and snapshots of the run log at `path`, written under `out`. `data`: the
    log already read (`load(path)`), not read again."""
    data = load(path) if data is None else data
    meta = read_metadata(path)
    result = json.loads(meta[METADATA_RESULT]['json']) if METADATA_RESULT in meta else {}
    outcome = result.get('outcome')
    written = [panels([Curve(path.stem, data.metric_t, data.metrics)], data.config,
                      out / 'fig15_deployment.png')]
    def frame(t: float) -> Snapshot:
        k = int(np.argmin(np.abs(data.marker_t - t)))
        b = int(np.argmin(np.abs(data.block_t - data.marker_t[k])))
        edges = []
        for centre, half, xyzw, _ in data.boxes[k]:
            edges += box_edges(centre, half, _rotation(xyzw))
        return Snapshot(float(data.marker_t[k]), data.segments[k], data.block_xyz[b], edges,
                        data.closing_lines[k], data.tethers[k])

    area = np.interp(data.marker_t, data.metric_t, data.metrics['area_m2'])
    title = outcome_title(outcome)
    written.append(snapshots([frame(t) for t in snapshot_times(data.marker_t, area, outcome)],
                             title, out / 'fig14_snapshots.png'))
    if outcome:
        times = sequence_times(float(data.marker_t[-1]), outcome, data.config)
        written.append(sequence([frame(t) for t, _ in times], [label for _, label in times],
                                title, out / 'fig1_sequence.png'))
    post = post_capture(data)
    if post.present:
        written.append(post_capture_figure(post, outcome, out / 'post_capture.png'))
    return written
