"""Split bags: a long run's log in rosbag2-style files (log.max_bag_duration_s,
log.max_bag_size_mb), listed in one metadata.yaml, read by every reader as the unsplit log."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import struct
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from test_run_log import _read_all, _rosbags_decoded  # mcap-ros2's and rosbags' reads

from tethernet_ros import interface as names

from conftest import series, visible_axes

DURATION_S = 1.5  # simulated: enough for the net to open and the topics to be logged
MAX_BAG_S = 0.4   # a new file past 0.4 s of simulated time: 1.5 / 0.4 gives 4 files
METRICS = names.resolved(names.METRICS)


def _cli(*args):
    return subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', *args],
                          capture_output=True, text=True)


def _files(bag):
    """The bag's .mcap files by rosbag2's naming, in split order (not through our own code)."""
    return sorted(bag.glob('*.mcap'), key=lambda p: int(p.stem.rpartition('_')[2]))


def _info(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _stats(path):
    with open(path, 'rb') as fh:
        return make_reader(fh).get_summary().statistics


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """The same run logged whole and split by `tethernet simulate --mcap`."""
    root = tmp_path_factory.mktemp('split')
    out = {}
    for name, extra in (('whole', []), ('split', ['--set', f'log.max_bag_duration_s={MAX_BAG_S}'])):
        proc = _cli('simulate', '--mcap', str(root / name), '--json', '--set',
                    f'solver.duration_s={DURATION_S}', *extra)
        assert proc.returncode == 0, proc.stderr
        out[name] = root / name, json.loads(proc.stdout)['mcap']
    return out


def test_metadata_lists_every_file_with_its_span_and_count(bags):
    (split, logged), (whole, _) = bags['split'], bags['whole']
    info, files = _info(split), _files(split)
    assert len(files) == logged['files'] >= math.floor(DURATION_S / MAX_BAG_S)
    assert info['relative_file_paths'] == [f.name for f in files] == [
        f'split_{k}.mcap' for k in range(len(files))]
    previous_start = None
    for entry, file in zip(info['files'], files, strict=True):
        stats = _stats(file)
        assert entry['path'] == file.name
        assert entry['message_count'] == stats.message_count > 0
        assert entry['starting_time'] == {'nanoseconds_since_epoch': stats.message_start_time}
        assert entry['duration'] == {
            'nanoseconds': stats.message_end_time - stats.message_start_time}
        # rosbag2's rule: a file ends before the message more than max_bag_duration_s after
        # its first one
        assert entry['duration']['nanoseconds'] <= MAX_BAG_S * 1e9
        if previous_start is not None:
            assert stats.message_start_time - previous_start > MAX_BAG_S * 1e9
        previous_start = stats.message_start_time
    one = _info(whole)
    assert sum(e['message_count'] for e in info['files']) == info['message_count'] == one[
        'message_count'] == logged['messages']
    assert (info['starting_time'], info['duration']) == (one['starting_time'], one['duration'])
    counts = lambda i: {t['topic_metadata']['name']: t['message_count']  # noqa: E731
                        for t in i['topics_with_message_count']}
    assert counts(info) == counts(one)
    assert not list(split.glob('.*'))  # the temporary file was renamed away


def test_every_file_decodes_with_mcap_and_the_bag_with_rosbags(bags):
    (split, _), (whole, _) = bags['split'], bags['whole']
    expected = _read_all(whole / 'whole_0.mcap')
    joined = defaultdict(list)
    for entry, file in zip(_info(split)['files'], _files(split), strict=True):
        per_file = _read_all(file)  # each file whole on its own: summary, index, schemas
        assert sum(map(len, per_file.values())) == entry['message_count']
        for topic, messages in per_file.items():
            joined[topic] += messages
    stamps = lambda d: {t: [s for s, _ in m] for t, m in d.items()}  # noqa: E731
    assert stamps(joined) == stamps(expected)  # every message, in order, last stamps included
    decoded = _rosbags_decoded(split)
    assert stamps(decoded) == stamps(expected)
    for got in (joined, decoded):
        last = got[METRICS][-1][1]
        want = expected[METRICS][-1][1]
        assert dict(zip(last.name, last.position)) == dict(zip(want.name, want.position))
        assert got['/clock'][-1][1].clock.nanosec == expected['/clock'][-1][1].clock.nanosec


def _assert_same(a, b, where):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same(a[key], b[key], f'{where}[{key!r}]')
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f'{where}[{k}]')
    else:
        assert a == b, where


def test_replay_plot_and_info_read_the_split_bag_as_the_unsplit(bags, tmp_path, drawn,
                                                                 capsys):
    from tethernet_ros.cli.main import main
    from tethernet_ros.logs.reader import LogData, load
    (split, logged), (whole, _) = bags['split'], bags['whole']
    got, want = load(split), load(whole)
    assert len(got.marker_t) and len(got.metric_t) and len(got.block_t)
    log = dataclasses.replace(want.config.log, max_bag_duration_s=MAX_BAG_S)
    assert got.config == dataclasses.replace(want.config, log=log)
    for f in dataclasses.fields(LogData):
        if f.name != 'config':
            _assert_same(getattr(got, f.name), getattr(want, f.name), f.name)
    rrd = tmp_path / 'split.rrd'
    proc = _cli('replay', str(split), '--save', str(rrd))
    assert proc.returncode == 0, proc.stderr
    from rerun.chunk import RrdReader
    area = []
    for chunk in RrdReader(str(rrd)).stream().collect().stream():
        if str(chunk.entity_path) == '/series/area/area_m2':
            batch = chunk.to_record_batch()
            col = next(c for c in batch.schema.names if c.endswith('scalars'))
            area += [row[0] for row in batch.column(col).to_pylist()]
    assert area == pytest.approx(want.metrics['area_m2'].tolist())  # the whole run replayed
    assert main(['plot', str(split), '--out', str(tmp_path)]) == 0
    capsys.readouterr()
    assert {'fig15_deployment.png', 'fig14_snapshots.png'} <= set(drawn)
    x, _ = series(visible_axes(drawn['fig15_deployment.png'])[0])[0]
    np.testing.assert_array_equal(x, want.metric_t)  # every file's metrics drawn
    report = json.loads(_cli('log', 'info', str(split), '--json').stdout)
    assert report['messages'] == logged['messages']
    assert [Path(p).name for p in report['files']] == [f.name for f in _files(split)]
    one = json.loads(_cli('log', 'info', str(whole), '--json').stdout)
    assert (report['topics'], report['duration_s']) == (one['topics'], one['duration_s'])
    wall = ('wall_s',)  # the solver's wall time, the one result that differs between two runs
    assert {k: v for k, v in report['result'].items() if k not in wall} == {
        k: v for k, v in one['result'].items() if k not in wall}  # read from the last file


# -- the writer itself ------------------------------------------------------------------------
CHUNK_BYTES = 16 * 1024
POSITIONS = 100  # floats per JointState: 800 bytes of data, about 20 messages a chunk
WRITER = r'''
import sys
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from tethernet_ros.config import Config
from tethernet_ros.logs.writer import RunLog

bag, n, chunk, positions = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
split = dict(arg.split('=') for arg in sys.argv[5:])
log = RunLog(bag, Config(), source='test', chunk_bytes=chunk, flush_s=3600.0,
             **{k: float(v) for k, v in split.items()})
noise = np.random.default_rng(0)
for k in range(n):  # message k at k x 10 ms, its index first among its positions
    msg = JointState(position=[float(k), *noise.random(positions - 1)], velocity=[0.0],
                     effort=[0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 10_000_000, 10**9)
    log.write('/joints', 'sensor_msgs/msg/JointState', serialize_message(msg), k * 10_000_000)
print(len(log.files), len(serialize_message(msg)), flush=True)
if sys.stdin.readline() == 'close\n':
    log.close()
    print('closed', flush=True)
else:
    sys.stdin.read()  # held open, never closed: killed here
'''


def _writer(bag, n, *split):
    return subprocess.Popen([sys.executable, '-c', WRITER, str(bag), str(n), str(CHUNK_BYTES),
                             str(POSITIONS), *split], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)


def _joints(bag):
    """The index (first position) of every /joints message rosbags decodes, in order."""
    return [int(m.position[0]) for _, m in _rosbags_decoded(bag)['/joints']]


def test_a_killed_split_writer_keeps_its_finished_files_and_recover_adds_the_last(tmp_path):
    """Killed 0.49 s into its fourth file (1 s each): the three finished files read as a bag
    at once (metadata.yaml written at each split); `log recover` adds the last file's closed
    chunks, so only its open chunk is lost (mcap's writer closing chunks itself kept the last
    closed one in memory: 5 messages more lost)."""
    bag, n = tmp_path / 'killed', 350  # 3.5 s at 10 ms
    proc = _writer(bag, n, 'max_bag_duration_s=1.0')
    opened, size = map(int, proc.stdout.readline().split())  # every message written
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert opened == 4
    finished = [f'killed_{k}.mcap' for k in range(3)]
    assert _info(bag)['relative_file_paths'] == finished
    assert _joints(bag) == list(range(303))  # 0-1.00 s, 1.01-2.01 s, 2.02-3.02 s
    with open(bag / 'killed_3.mcap', 'rb') as fh, pytest.raises(McapError):
        make_reader(fh).get_summary()  # no footer: the seeking reader fails
    before = sorted(p.name for p in bag.iterdir())
    fixed = tmp_path / 'fixed'
    result = _cli('log', 'recover', str(bag), str(fixed))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in bag.iterdir()) == before  # the broken bag left as it was
    info = _info(fixed)
    assert info['relative_file_paths'] == [f'fixed_{k}.mcap' for k in range(4)]
    kept = _joints(fixed)
    # a chunk closes at CHUNK_BYTES of data (flush_s never fires), on disk at once: of the
    # 47 messages of the last file every closed chunk's are kept, the open one's lost
    per_chunk = math.ceil(CHUNK_BYTES / size)  # every message has the same size
    assert kept == list(range(303 + (n - 303) // per_chunk * per_chunk))
    assert n - len(kept) == (n - 303) % per_chunk > 0
    assert info['message_count'] == len(kept) == sum(e['message_count'] for e in info['files'])
    for entry, file in zip(info['files'], _files(fixed), strict=True):
        assert _stats(file).message_count == entry['message_count']


def _summary_start(path):
    """Where the summary section starts: the MCAP footer's summary_start (bytes 28-20 from
    the end: summary_start, summary_offset_start, crc, then the magic)."""
    data = path.read_bytes()
    return struct.unpack('<Q', data[-28:-20])[0]


def test_size_split_closes_each_file_once_its_chunks_reach_the_size(tmp_path):
    bag, n, limit_mb = tmp_path / 'sized', 300, 0.05
    proc = _writer(bag, n, f'max_bag_size_mb={limit_mb}')
    opened, _ = map(int, proc.stdout.readline().split())
    proc.stdin.write('close\n')
    proc.stdin.flush()
    assert proc.stdout.readline() == 'closed\n'
    assert proc.wait() == 0
    files = _files(bag)
    # 300 x ~850 bytes of random floats (zstd keeps them near their size) over 50 kB files
    assert len(files) == opened >= 3
    info = _info(bag)
    assert info['relative_file_paths'] == [f.name for f in files]
    limit = limit_mb * 1e6
    for file in files[:-1]:
        # closed at the first message after the finished chunks reached the limit: over it by
        # less than one chunk (CHUNK_BYTES of data, its records' headers and message index
        # well under a second CHUNK_BYTES)
        assert limit <= _summary_start(file) < limit + 2 * CHUNK_BYTES
    assert _joints(bag) == list(range(n))
