"""A long tow logged as `tethernet simulate --mcap` logs it: wall time, resident memory over
the run, the split bag, every file read back (docs/benchmarks.md, "Long tows").

    nice -n 5 .venv/bin/python bench/long_tow.py                    # 3600 s, split every 300 s
    .venv/bin/python bench/long_tow.py --duration 600 --figures     # shorter, with --out's files

The default mission with towing.net_model rigid (the settled net rides the target), run
through the functions `tethernet simulate --mcap BAG --json` runs (the kernels warmed up
first, the frames kept: only the last; with --figures the CSV and the figures of --out too).
Resident memory (VmRSS of /proc/self/status) is sampled every SAMPLE_S of simulated time
from the launch to the last record instant; growth_mib is its largest rise over the first
sample, slope_mib_per_hour a straight-line fit over the second half of the run (what an hour
more would add); closed_mib once the bag is closed, after_figures_mib once the figures are
drawn. Then every file of the bag is decoded by mcap's reader (mcap-ros2-support, file by
file, every message unless --decode-stride) and the bag by rosbags (AnyReader), counted
against metadata.yaml. Beside them the truss-only ns per element-step of the same process
(bench/solver.py's row) and the load average. Writes bench/results/long_tow.json (or --out).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tethernet_ros.capture.metrics import frame_geometry  # noqa: E402
from tethernet_ros.capture.run import CaptureRun  # noqa: E402
from tethernet_ros.capture.timeseries import TimeseriesCsv  # noqa: E402
from tethernet_ros.cli.main import FIGURE_FRAMES  # noqa: E402
from tethernet_ros.config import load_config  # noqa: E402
from tethernet_ros.physics import kernels  # noqa: E402
from tethernet_ros.ros.export import simulate_logged  # noqa: E402

MISSION = ROOT / 'config' / 'default.yaml'
SAMPLE_S = 10.0  # simulated seconds between memory samples


def rss_mib() -> float:
    """This process's resident set (MiB), from /proc/self/status."""
    with open('/proc/self/status') as fh:
        for line in fh:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    raise RuntimeError('no VmRSS in /proc/self/status')


def tow(cfg, bag: Path, out: Path | None) -> dict:
    """The run, its memory samples and wall times."""
    kernels.warm_up()
    run = CaptureRun(cfg)
    frame_geometry(run.model, run.solver.x)  # the metrics' kernel loaded before the samples
    samples, clock = [], {'sim_s': 0.0, 'next_s': 0.0}
    start = time.perf_counter()

    def progress(sim_s: float) -> None:
        clock['sim_s'] += sim_s
        if clock['sim_s'] >= clock['next_s']:
            samples.append((clock['sim_s'], time.perf_counter() - start, rss_mib()))
            clock['next_s'] += SAMPLE_S
    tables = [] if out is None else [TimeseriesCsv(out / 'timeseries.csv', run.model)]
    result, log = simulate_logged(run, bag, progress=progress,
                                  keep=0 if out is None else FIGURE_FRAMES, on_block=tables)
    wall = time.perf_counter() - start
    for table in tables:
        table.close()
    closed_mib, figures_s, figures_mib = rss_mib(), None, None  # the bag closed
    if out is not None:
        from tethernet_ros.plots.figures import (
            capture_sequence,
            capture_snapshots,
            deployment_panels,
        )
        t0 = time.perf_counter()
        deployment_panels([result], out / 'fig15_deployment.png')
        capture_snapshots(result, out / 'fig14_snapshots.png')
        capture_sequence(result, out / 'fig1_sequence.png')
        figures_s, figures_mib = time.perf_counter() - t0, rss_mib()
    sim, _, rss = np.array(samples).T
    half = sim >= sim[-1] / 2
    slope = float(np.polyfit(sim[half], rss[half], 1)[0] * 3600) if half.sum() > 2 else None
    outcome = result.outcome or {}
    return {'sim_s': float(result.time_s[-1]), 'frames': run.n_frames, 'wall_s': wall,
            'stepping_and_recording_wall_s': result.wall_s, 'logging_wall_s': wall - result.wall_s,
            'real_time_factor': float(result.time_s[-1]) / wall, 'figures_wall_s': figures_s,
            'kept_frames': len(result.time_s),
            'rss': {'first_mib': float(rss[0]), 'last_mib': float(rss[-1]),
                    'max_mib': float(rss.max()), 'growth_mib': float(rss.max() - rss[0]),
                    'slope_mib_per_hour': slope, 'closed_mib': closed_mib,
                    'after_figures_mib': figures_mib},
            'outcome': {k: outcome.get(k) for k in ('result', 'net_asleep_share', 'net_sleeps',
                                                    'net_wakes', 'residual_rate_deg_s')},
            'messages': sum(log.counts.values()),
            'samples': [{'sim_s': s, 'wall_s': w, 'rss_mib': r} for s, w, r in samples]}


def read_back(bag: Path, stride: int) -> dict:
    """The bag's files as metadata.yaml lists them; each decoded by mcap's reader, the bag
    by rosbags."""
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files, t0 = [], time.perf_counter()
    for entry in info['files']:
        path = bag / entry['path']
        with open(path, 'rb') as fh:
            reader = make_reader(fh)
            factory, decoders, count, decoded = DecoderFactory(), {}, 0, 0
            for schema, channel, message in reader.iter_messages():
                if count % stride == 0:
                    if schema.id not in decoders:
                        decoders[schema.id] = factory.decoder_for(channel.message_encoding,
                                                                  schema)
                    decoders[schema.id](message.data)
                    decoded += 1
                count += 1
        files.append({'file': entry['path'], 'bytes': path.stat().st_size,
                      'messages': entry['message_count'], 'mcap_read': count,
                      'mcap_decoded': decoded,
                      'span_s': entry['duration']['nanoseconds'] / 1e9})
    mcap_s = time.perf_counter() - t0
    t0, count, decoded = time.perf_counter(), 0, 0
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            if count % stride == 0:
                reader.deserialize(raw, conn.msgtype)
                decoded += 1
            count += 1
    rosbags_s = time.perf_counter() - t0
    on_disk = sorted((p.name for p in bag.glob('*.mcap')),
                     key=lambda name: int(name[:-len('.mcap')].rsplit('_')[-1]))
    listed = info['relative_file_paths']
    return {'files': files, 'listed_every_file': listed == on_disk == [f['file'] for f in files],
            'bytes': sum(f['bytes'] for f in files), 'messages': info['message_count'],
            'decode_stride': stride,
            'mcap': {'read': sum(f['mcap_read'] for f in files),
                     'decoded': sum(f['mcap_decoded'] for f in files), 'wall_s': mcap_s,
                     'every_file_whole': all(f['mcap_read'] == f['messages'] for f in files)},
            'rosbags': {'read': count, 'decoded': decoded, 'wall_s': rosbags_s,
                        'whole': count == info['message_count']}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--duration', type=float, default=3600.0, help='simulated s (3600)')
    p.add_argument('--split-s', type=float, default=300.0, help='log.max_bag_duration_s')
    p.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE')
    p.add_argument('--figures', action='store_true', help="also --out's CSV and figures")
    p.add_argument('--decode-stride', type=int, default=1,
                   help='decode every n-th message (1: all; every one is read)')
    p.add_argument('--out', type=Path, default=ROOT / 'bench' / 'results' / 'long_tow.json')
    args = p.parse_args()
    overrides = ['towing.net_model=rigid', f'solver.duration_s={args.duration}',
                 f'log.max_bag_duration_s={args.split_s}', *args.overrides]
    cfg = load_config(MISSION, overrides)
    work = Path(tempfile.mkdtemp(prefix='long_tow_'))
    try:
        out = work / 'out' if args.figures else None
        row = tow(cfg, work / 'bag', out)
        row['bag'] = read_back(work / 'bag', args.decode_stride)
    finally:
        shutil.rmtree(work)
    sys.path.insert(0, str(ROOT / 'bench'))
    from towing import truss_only_ns
    report = {'benchmark': 'long_tow', 'case': MISSION.name, 'overrides': overrides,
              'truss_only_ns_per_element_step': truss_only_ns(),
              'load_average_1min': os.getloadavg()[0],
              'subdivisions': cfg.net.subdivisions,
              'record_interval_s': cfg.solver.record_interval_s, 'figures': args.figures,
              'machine': platform.processor() or platform.machine(), **row}
    args.out.write_text(json.dumps(report, indent=2) + '\n')
    print(json.dumps({k: v for k, v in report.items() if k != 'samples'}, indent=2))


if __name__ == '__main__':
    main()
