"""Run-log benchmark: prints one JSON object. Run: python bench/log.py

- recording cost: what logging adds to publishing, per wall second, for every message the
  node publishes at its default rates (markers 30 Hz, blocks 100 Hz, metrics 100 Hz,
  diagnostics 2 Hz, /clock every 100 Hz tick), as a fraction of the step budget (1 s of wall
  time per wall second). The node serialises each message once and publishes the bytes, so
  the added cost is the MCAP write (chunking, zstd compression, indexing); building and
  serialising the messages, which publishing needs anyway, is reported beside it;
- bytes per simulated second of the logged default mission;
- the time its log takes to read (beside mcap-ros2-support's generic decoder on the same
  messages, in the same run), and then to convert to .rrd (`tethernet replay`) and to plot
  (`tethernet plot`), the log read once as the mission does.
"""
from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.logs.reader import BLOCK_POSES, BLOCK_STATE, DIAGNOSTICS, MARKERS, METRICS, load
from tethernet_ros.logs.replay import replay
from tethernet_ros.logs.writer import RunLog
from tethernet_ros.physics.model import build_model
from tethernet_ros.physics.solver import Solver
from tethernet_ros.plots.from_log import plot_log
from tethernet_ros.ros import messages as ros_messages
from tethernet_ros.ros.export import simulate_logged

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / 'config' / 'default.yaml'


def recording_cost(subdivisions: int, tmp: Path) -> dict:
    cfg = load_config(MISSION, [f'net.subdivisions={subdivisions}'])
    s = Solver(build_model(cfg, 0), cfg)
    s.advance(int(1.2 / s.dt_s))  # a deployed net
    n = cfg.node
    log = RunLog(tmp / f'cost_sub{subdivisions}', cfg, source='bench')
    per_second = {'markers': n.markers_rate_hz, 'blocks': n.blocks_rate_hz,
                  'metrics': n.metrics_rate_hz, 'diagnostics': n.diagnostics_rate_hz,
                  'clock': n.step_rate_hz}
    boxes, tstate = s.boxes, s.tstate
    build = {  # (topic, type name, serialised message), as the node builds them
        'markers': lambda t: [('/m', ros_messages.MARKER_ARRAY, ros_messages.markers_message(
            ros_messages.net_markers(s.model, s.x, s.tension, boxes, tstate, 10.0), t))],
        'blocks': lambda t: _blocks(ros_messages.block_messages(s.model, s.x, s.v, s.tension,
                                                                t)),
        'metrics': lambda t: [('/x', ros_messages.JOINT_STATE,
                               ros_messages.metrics({'area_m2': 1.0}, t))],
        'diagnostics': lambda t: [('/d', *_serialised(
            ros_messages.diagnostics(b'\x00', 'ok', {'a': 1}, t)))],
        'clock': lambda t: [('/c', ros_messages.CLOCK, ros_messages.clock(t))],
    }
    cost, serialise = {}, {}
    for name, rate in per_second.items():
        writes, sers = [], []
        for rep in range(50):
            t0 = time.perf_counter()
            blobs = build[name](rep * 0.01)
            t1 = time.perf_counter()
            for topic, kind, data in blobs:
                log.write(topic + kind, kind, data, rep)
            writes.append(time.perf_counter() - t1)
            sers.append(t1 - t0)
        cost[name] = statistics.median(writes) * rate  # s of CPU per wall second
        serialise[name] = statistics.median(sers) * rate
    t0 = time.perf_counter()
    log.close()
    total = sum(cost.values())
    return {'subdivisions': subdivisions, 'recording_s_per_wall_s': total,
            'fraction_of_step_budget': total, 'by_stream_s_per_wall_s': cost,
            'build_and_serialise_s_per_wall_s': sum(serialise.values()),
            'close_s': time.perf_counter() - t0}


def _serialised(msg) -> tuple[str, bytes]:
    return ros_messages.type_name(msg), serialize_message(msg)


def _blocks(blocks) -> list[tuple[str, str, bytes]]:
    return [('/b', ros_messages.POSE_ARRAY, blocks.poses), ('/b', ros_messages.JOINT_STATE,
            blocks.state)] + [('/b', ros_messages.ODOMETRY, o) for o in blocks.odometry]


def replay_row(tmp: Path) -> dict:
    """The default mission's log read, replayed to .rrd and plotted; the read beside the
    same topics decoded by mcap-ros2-support's generic decoder (what the reader used before
    logs/decode.py), in the same run."""
    result, log = simulate_logged(CaptureRun(load_config(MISSION)), tmp / 'mission.mcap')
    t0 = time.perf_counter()
    data = load(log.path)
    t1 = time.perf_counter()
    replay(log.path, save=tmp / 'mission.rrd', data=data)
    t2 = time.perf_counter()
    plot_log(log.path, tmp / 'plots', data)
    t3 = time.perf_counter()
    generic = DecoderFactory()
    with open(log.path, 'rb') as fh:
        for schema, channel, message in make_reader(fh).iter_messages(
                topics=[MARKERS, BLOCK_STATE, BLOCK_POSES, METRICS, DIAGNOSTICS]):
            generic.decoder_for(channel.message_encoding, schema)(message.data)
    generic_s = time.perf_counter() - t3
    return {'sim_s': float(result.time_s[-1]), 'messages': sum(log.counts.values()),
            'mcap_bytes': log.path.stat().st_size,
            'bytes_per_sim_s': log.path.stat().st_size / float(result.time_s[-1]),
            'read_wall_s': t1 - t0, 'generic_decoder_read_wall_s': generic_s,
            'read_speedup': generic_s / (t1 - t0), 'replay_wall_s': t2 - t1,
            'plot_wall_s': t3 - t2, 'rrd_bytes': (tmp / 'mission.rrd').stat().st_size}


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rows = [recording_cost(n, tmp) for n in (1, 2)]
        print(json.dumps({'benchmark': 'log', 'recording': rows, 'replay': replay_row(tmp)},
                         indent=2))


if __name__ == '__main__':
    main()
