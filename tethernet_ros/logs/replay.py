"""`tethernet replay`: a run log converted into a rerun recording, whole columns at a time.

rerun's own MCAP loader shows MarkerArray only as generic fields, so the net, blocks, target,
closing line and main tether are converted to rerun archetypes here, on a `sim_time`
timeline, with a default blueprint of two tabs: `deployment` (the net and its plots) and
`post-capture` (the chaser, the tether and the target's axes and momentum, followed in 3-D,
beside the tow's and the detumble's series, logged or derived from the logged state:
logs/post_capture.py says which).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from tethernet_ros.colours import CHASER_RGBA, CLOSING_RGBA, TETHER_RGBA, tension_rgba
from tethernet_ros.interface import CONTROL_MODES
from tethernet_ros.logs.post_capture import PostCapture, post_capture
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


DEPLOYMENT_TAB, POST_CAPTURE_TAB = 'deployment', 'post-capture'
# entity path -> (PostCapture attribute of the times, of the values, legend); a scalar: constant
POST_SERIES = {
    'post/rate/rate_deg_s': ('t', 'rate_deg_s', 'target rate'),
    'post/rate/envelope_deg_s': ('t', 'envelope_deg_s', 'largest over the last 10 s'),
    'post/rate/axial_rate_deg_s': ('share_t', 'axial_rate_deg_s',
                                   'about the centre-to-bridle axis'),
    'post/tension/tension_n': ('tether_t', 'tension_n', 'main tether tension'),
    'post/tension/setpoint_cmd_n': ('control_t', 'setpoint_cmd_n', 'winch setpoint asked'),
    'post/tension/setpoint_n': ('control_t', 'setpoint_n', 'winch setpoint applied'),
    'post/tension/limit_n': ('control_t', 'tension_limit_n', 'tension limit'),
    'post/paid_out/paid_out_m': ('tether_t', 'paid_out_m', 'paid-out length'),
    'post/separation/separation_m': ('t', 'separation_m', 'chaser to target centres'),
    'post/separation/safe_distance_m': ('t', 'safe_distance_m', 'safe distance'),
    'post/force/commanded_n': ('control_t', 'force_cmd_n', '|force| asked'),
    'post/force/applied_n': ('control_t', 'force_n', '|force| applied (saturated)'),
    'post/force/limit_n': ('control_t', 'max_force_n', 'force limit'),
    'post/momentum/along_line': ('share_t', 'share_along_line', 'along the pull\'s line'),
    'post/momentum/along_bridle_axis': ('share_t', 'share_along_bridle_axis',
                                        'along the centre-to-bridle axis'),
    'post/mode/control': ('control_t', 'mode', 'controller mode (' + ', '.join(
        f'{k} {name}' for k, name in enumerate(CONTROL_MODES)) + ')'),
}
MOMENTUM_ARROW_M = 4.0  # the angular momentum's direction drawn this long from the centre


def blueprint() -> rrb.Blueprint:
    """The rerun layout, two tabs: the deployment (the net and its plots) and the
    post-capture phase (the bodies followed in 3-D beside the tow's and detumble's plots)."""
    deployment = rrb.Horizontal(
        rrb.Spatial3DView(name='net and target', origin='/', contents=['net/**', 'target/**']),
        rrb.Vertical(
            rrb.TimeSeriesView(name='launch distance, sides (m)', origin='series/geometry'),
            rrb.TimeSeriesView(name='area (m^2)', origin='series/area'),
            rrb.TimeSeriesView(name='towing tension (N)', origin='series/tension'),
            rrb.TimeSeriesView(name='energy (J)', origin='series/energy'),
            rrb.TimeSeriesView(name='real-time factor', origin='series/real_time')),
        column_shares=[3, 2], name=DEPLOYMENT_TAB)
    post = rrb.Horizontal(
        rrb.Spatial3DView(name='chaser, tether and target', origin='/',
                          contents=['target/**', 'chaser/**', 'net/main_tether',
                                    'net/closing_line', 'net/tethers'],
                          eye_controls=rrb.EyeControls3D(tracking_entity='target/frame')),
        rrb.Vertical(
            rrb.TimeSeriesView(name='target rate (deg/s)', origin='post/rate'),
            rrb.TimeSeriesView(name='main tether tension (N)', origin='post/tension'),
            rrb.TimeSeriesView(name='paid-out length (m)', origin='post/paid_out'),
            rrb.TimeSeriesView(name='separation (m)', origin='post/separation'),
            rrb.TimeSeriesView(name='chaser force (N)', origin='post/force'),
            rrb.TimeSeriesView(name='momentum shares', origin='post/momentum'),
            rrb.TimeSeriesView(name='controller mode', origin='post/mode')),
        column_shares=[3, 2], name=POST_CAPTURE_TAB)
    return rrb.Blueprint(rrb.Tabs(deployment, post, name='tethernet'))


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
        tether_rgba = _tether_colours(data)
        for entity, strips, colours in (
                ('net/closing_line', data.closing_lines, [CLOSING_RGBA] * len(data.marker_t)),
                ('net/main_tether', data.tethers, tether_rgba)):
            present = [k for k, s in enumerate(strips) if s is not None]
            if present:
                rec.send_columns(entity, indexes=_time(data.marker_t[present]),
                                 columns=rr.LineStrips3D.columns(
                                     strips=[strips[k] for k in present],
                                     colors=[colours[k] for k in present]).partition(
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
    send_post_capture(rec, data, post_capture(data))


def _tether_colours(data: LogData) -> list:
    """The main tether's colour at each marker instant: by the logged tension (the nearest
    `~/tether/state` sample), blue at 0 N to red at the tension limit; grey when slack. Its
    marker's own colour is on node.tension_scale_n (the net's 10 N), red all the tow."""
    if not len(data.tether_t):
        return [TETHER_RGBA] * len(data.marker_t)
    k = np.clip(np.searchsorted(data.tether_t, data.marker_t), 0, len(data.tether_t) - 1)
    return list(tension_rgba(data.tether_tension_n[k], data.config.tether.tension_limit_n))


def send_post_capture(rec: rr.RecordingStream, data: LogData, post: PostCapture) -> None:
    """The chaser as a body with its axes, the target's axes and its angular momentum's
    direction, and the post-capture series (POST_SERIES); nothing without a chaser."""
    if not post.present:
        return
    cfg = data.config
    for entity, t, pose, axis_m in (('chaser/body', data.chaser_t, data.chaser_pose,
                                     cfg.chaser.size_m),
                                    ('target/frame', data.target_t, data.target_pose,
                                     max(cfg.target.body_x_m, cfg.target.body_y_m,
                                         cfg.target.body_z_m))):
        rec.send_columns(entity, indexes=_time(t), columns=rr.Transform3D.columns(
            translation=pose[:, :3], quaternion=pose[:, 3:7]))
        rec.log(entity, rr.TransformAxes3D(axis_length=axis_m), static=True)
    rec.log('chaser/body/box', rr.Boxes3D(half_sizes=[[cfg.chaser.size_m / 2] * 3],
                                          colors=[CHASER_RGBA]), static=True)
    centres = data.target_pose[np.searchsorted(data.target_t, post.t), :3]
    rec.send_columns('target/momentum', indexes=_time(post.t), columns=rr.Arrows3D.columns(
        origins=centres, vectors=MOMENTUM_ARROW_M * post.momentum_dir))
    for path, (times, values, label) in POST_SERIES.items():
        t = getattr(post, times)
        v = getattr(post, values)
        v = np.full(len(t), v, float) if np.isscalar(v) else np.asarray(v, float)
        if len(t):
            rec.log(path, rr.SeriesLines(names=label), static=True)
            rec.send_columns(path, indexes=_time(t), columns=rr.Scalars.columns(scalars=v))
    changes = np.flatnonzero(np.diff(post.mode, prepend=-1))
    if len(changes):
        rec.send_columns('post/mode/changes', indexes=_time(post.control_t[changes]),
                         columns=rr.TextLog.columns(
                             text=[CONTROL_MODES[m] for m in post.mode[changes]]))
    states = [k for k, s in enumerate(data.diag_state) if k == 0 or s != data.diag_state[k - 1]]
    if states:
        rec.send_columns('post/mode/run_state', indexes=_time(data.diag_t[states]),
                         columns=rr.TextLog.columns(text=[data.diag_state[k] for k in states]))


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
