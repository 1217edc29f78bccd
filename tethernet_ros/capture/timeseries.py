"""Time series of a run as CSV: indices, energies, momentum and block speeds per frame,
written as the run goes (every record instant, nothing kept)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from tethernet_ros.capture.metrics import block_speeds
from tethernet_ros.capture.simulation import Block
from tethernet_ros.physics.model import NetModel


class TimeseriesCsv:
    """The CSV time series of one run at `path`, a row per frame: give it to
    `simulate_run(on_block=[...])`, then `close()`. A context manager."""

    def __init__(self, path: Path, model: NetModel):
        self.path, self.model = path, model
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = path.open('w', newline='')
        self._writer = csv.writer(self._fh)
        self._header = False

    def __call__(self, block: Block) -> None:
        """Write the rows of `block`."""
        cols = columns(self.model, block)
        if not self._header:
            self._writer.writerow(cols)
            self._header = True
        for row in zip(*cols.values()):
            self._writer.writerow(f'{v:.6g}' for v in row)

    def close(self) -> None:
        """Close the file (every row written so far is in it)."""
        self._fh.close()

    def __enter__(self) -> TimeseriesCsv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def columns(model: NetModel, block: Block) -> dict[str, np.ndarray]:
    """The CSV columns of a block of frames, by name: time, indices, energies, momentum,
    block speeds."""
    frames = block.frames
    cols: dict[str, np.ndarray] = {'time_s': np.array([f.time_s for f in frames]),
                                   **block.series}
    for key in frames[0].energy:
        cols[key] = np.array([f.energy[key] for f in frames])
    momentum = np.stack([f.momentum for f in frames])
    for axis, name in enumerate('xyz'):
        cols[f'momentum_{name}_kg_mps'] = momentum[:, axis]
    speeds = block_speeds(model, np.stack([f.v for f in frames]))
    for b in range(speeds.shape[1]):
        cols[f'block{b + 1}_speed_mps'] = speeds[:, b]
    return cols
