"""`tethernet replay`: a run log converted into a rerun recording, whole columns at a time.

rerun's own MCAP loader shows MarkerArray only as generic fields, so the net, blocks, target,
closing line and main tether are converted to rerun archetypes here, on a `sim_time`
timeline, with a default blueprint: the 3-D scene beside the time series.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from tethernet_ros.colours import CLOSING_RGBA, TETHER_RGBA
from tethernet_ros.logs.reader import LogData, load

TRAIL_S = 0.5
APP_ID = 'tethernet_replay'
SERIES = {  # entity path -> (source, key, label)
    'series/geometry/launch_distance_m': ('metrics', 'launch_distance_m'),
    'series/geometry/long_side_m': ('metrics', 'long_side_m'),
    'series/geometry/short_side_m': ('metrics', 'short_side_m'),
    'series/area/area_m2': ('metrics', 'area_m2'),
    'series/area/perimeter_area_m2': ('metrics', 'perimeter_area_m2'),
    'series/energy/total_j': ('diagnostics', 'energy_j'),
    'series/real_time/factor': ('diagnostics', 'real_time_factor_achieved'),
}


def blueprint() -> rrb.Blueprint:
    """The rerun layout: the 3-D scene beside the deployment and capture plots."""
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(name='net and target', origin='/', contents=['net/**', 'target/**']),
        rrb.Vertical(
            rrb.TimeSeriesView(name='launch distance, sides (m)', origin='series/geometry'),
            rrb.TimeSeriesView(name='area (m^2)', origin='series/area'),
            rrb.TimeSeriesView(name='towing tension (N)', origin='series/tension'),
            rrb.TimeSeriesView(name='energy (J)', origin='series/energy'),
            rrb.TimeSeriesView(name='real-time factor', origin='series/real_time')),
        column_shares=[3, 2]))


def _time(values) -> list:
    return [rr.TimeColumn('sim_time', duration=np.asarray(values, float))]


def send(rec: rr.RecordingStream, data: LogData) -> None:
    """Every entity of the run, one send_columns call each."""
    if data.segments:
        counts = [len(s) for s in data.segments]
        rec.send_columns('net/tethers', indexes=_time(data.marker_t),
                         columns=rr.LineStrips3D.columns(
                             strips=np.concatenate(data.segments),
                             colors=np.concatenate(data.segment_colors)).partition(counts))
        rec.send_columns('net/nodes', indexes=_time(data.marker_t),
                         columns=rr.Points3D.columns(
                             positions=np.concatenate(data.nodes)).partition(
                             [len(n) for n in data.nodes]))
        for entity, strips, colour in (('net/closing_line', data.closing_lines, CLOSING_RGBA),
                                       ('net/main_tether', data.tethers, TETHER_RGBA)):
            present = [k for k, s in enumerate(strips) if s is not None]
            if present:
                rec.send_columns(entity, indexes=_time(data.marker_t[present]),
                                 columns=rr.LineStrips3D.columns(
                                     strips=[strips[k] for k in present],
                                     colors=[colour] * len(present)).partition(
                                     [1] * len(present)))
        for label, is_wing in (('body', False), ('wings', True)):
            frames = [[b for b in boxes if b[3] == is_wing] for boxes in data.boxes]
            if not any(frames):
                continue
            rec.send_columns(f'target/{label}', indexes=_time(data.marker_t),
                             columns=rr.Boxes3D.columns(
                                 centers=[b[0] for f in frames for b in f],
                                 half_sizes=[b[1] for f in frames for b in f],
                                 quaternions=[rr.Quaternion(xyzw=b[2]) for f in frames
                                              for b in f]).partition([len(f) for f in frames]))
    if len(data.block_t):
        n_blocks = data.block_xyz.shape[1]
        rec.send_columns('net/blocks', indexes=_time(data.block_t),
                         columns=rr.Points3D.columns(
                             positions=data.block_xyz.reshape(-1, 3),
                             radii=np.full(len(data.block_t) * n_blocks, 0.12)).partition(
                             [n_blocks] * len(data.block_t)))
        trails, lengths = [], []
        for k, t in enumerate(data.block_t):
            start = int(np.searchsorted(data.block_t, t - TRAIL_S))
            window = data.block_xyz[start:k + 1]
            if len(window) < 2:
                window = np.repeat(data.block_xyz[k:k + 1], 2, axis=0)
            trails += [window[:, b] for b in range(n_blocks)]
            lengths.append(n_blocks)
        rec.send_columns('net/blocks/trails', indexes=_time(data.block_t),
                         columns=rr.LineStrips3D.columns(strips=trails).partition(lengths))
        if len(data.block_tension):
            rec.send_columns('series/tension/towing_max_n', indexes=_time(data.block_t),
                             columns=rr.Scalars.columns(scalars=data.block_tension.max(axis=1)))
    for path, (source, key) in SERIES.items():
        times = data.metric_t if source == 'metrics' else data.diag_t
        values = (data.metrics if source == 'metrics' else data.diagnostics).get(key)
        if values is not None and len(values):
            rec.send_columns(path, indexes=_time(times), columns=rr.Scalars.columns(
                scalars=values))


def replay(path: Path, *, save: Path | None = None, spawn: bool = False,
           serve: bool = False, port: int = 9876, data: LogData | None = None) -> Path | None:
    """Convert `path`; write `save` (.rrd), and/or show it in a viewer. `data`: the log
    already read (`load(path)`), not read again."""
    data = load(path) if data is None else data
    rec = rr.RecordingStream(APP_ID, recording_id=Path(path).stem)
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(save), default_blueprint=blueprint())
    elif serve:
        pid = _start_server(port)
        print(f'serving on rerun+http://127.0.0.1:{port}/proxy (server pid {pid}; '
              f'`rerun --connect rerun+http://127.0.0.1:{port}/proxy` to view, kill {pid} '
              'to stop)')
        rec.connect_grpc(f'rerun+http://127.0.0.1:{port}/proxy', default_blueprint=blueprint())
    elif spawn:
        rec.spawn(default_blueprint=blueprint())
    send(rec, data)
    rec.flush(timeout_sec=60.0)
    rec.disconnect()
    return save


def _start_server(port: int) -> int:
    """A rerun gRPC server bound to 127.0.0.1 (the SDK's own serve binds every interface);
    it keeps running after the replay for a viewer to connect. Returns its pid."""
    exe = shutil.which('rerun', path=str(Path(sys.executable).parent)) or shutil.which('rerun')
    return subprocess.Popen([exe, '--serve-grpc', '--bind', '127.0.0.1', '--port', str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True).pid
