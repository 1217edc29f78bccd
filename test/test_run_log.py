"""Run logs: rosbag2 bag directories, read back with independent readers (mcap +
mcap-ros2-support, no rclpy; rosbags for the bag as a whole)."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import pytest
import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as BagReader

from tethernet_ros import interface as names
from tethernet_ros.capture.metrics import AREA_LIMIT_M2_FRACTION

from conftest import CONFIG_DIR, series, visible_axes

MISSION = CONFIG_DIR / 'default.yaml'
NODE_TOPICS = {names.resolved(n, block=k) for n, *_ in names.TOPICS for k in range(1, 11)}
BLOCK_STATE, MARKERS, METRICS, POSES = (names.resolved(n) for n in (
    names.BLOCK_STATE, names.NET_MARKERS, names.METRICS, names.BLOCK_POSES))


def _cli(*args):
    return subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', *args],
                          capture_output=True, text=True)


def _mcap(bag):
    """The MCAP file of a bag directory, by rosbag2's naming (not through our own code)."""
    return bag / f'{bag.name}_0.mcap'


def _read_all(path):
    """(topic -> [(log_time_ns, decoded)]) with every schema decoded, from an MCAP file."""
    out = defaultdict(list)
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic].append((message.log_time, decoded))
    return out


@pytest.fixture(scope='module')
def cli_log(tmp_path_factory):
    bag = tmp_path_factory.mktemp('log') / 'run'
    proc = _cli('simulate', '--mcap', str(bag), '--json', '--set', 'solver.duration_s=2.5')
    assert proc.returncode == 0, proc.stderr
    return bag, json.loads(proc.stdout)


def test_cli_log_reads_back_completely(cli_log):
    bag, summary = cli_log
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert summary['mcap']['path'] == str(_mcap(bag))
    topics = _read_all(_mcap(bag))
    assert set(topics) == NODE_TOPICS
    assert sum(len(v) for v in topics.values()) == summary['mcap']['messages']
    frames = len(topics[names.CLOCK])
    stride = math.ceil(0.01 / summary['dt_s'] - 1e-9)  # steps per 10 ms record frame
    assert frames == round(2.5 / (stride * summary['dt_s'])) + 1  # one per record frame
    for topic, messages in topics.items():
        times = [t for t, _ in messages]
        assert times == sorted(times), topic
    # values equal what the run computed
    first_state = topics[BLOCK_STATE][0][1]
    assert max(first_state.velocity) == pytest.approx(30.0)
    markers = topics[MARKERS][0][1]
    assert len(markers.markers[0].points) == 2 * summary['elements']
    metrics = dict(zip(topics[METRICS][-1][1].name, topics[METRICS][-1][1].position))
    assert metrics['wrapped'] == 1.0 and metrics['first_contact_s'] == pytest.approx(
        summary['outcome']['first_contact_s'])


def test_cli_log_draws_the_closing_line_and_the_tether(cli_log):
    """Every markers message of the default mission carries the closing line's loop (closed:
    first point repeated) and the main tether, each in its own namespace."""
    bag, _ = cli_log
    for _, msg in _read_all(_mcap(bag))[MARKERS]:
        by = {(m.ns, m.id): m for m in msg.markers}
        line = by[(names.MARKER_NS_CLOSING, names.MARKER_CLOSING_LINE)]
        tether = by[(names.MARKER_NS_TETHER, names.MARKER_MAIN_TETHER)]
        assert len(line.points) > 10 and line.points[0] == line.points[-1]
        assert len(tether.points) == 2
        assert (names.MARKER_NS_TETHER, names.MARKER_CHASER) in by


def test_cli_log_schemas_are_rosbag2_style(cli_log):
    bag, _ = cli_log
    with open(_mcap(bag), 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.chunk_indexes
    marker = next(s for s in summary.schemas.values()
                  if s.name == 'visualization_msgs/msg/MarkerArray')
    text = marker.data.decode()
    assert marker.encoding == 'ros2msg' and 'MSG: visualization_msgs/MeshFile' in text
    assert '=' * 80 + '\nMSG: std_msgs/Header' in text
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert 'offered_qos_profiles' in channel.metadata
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')


@pytest.mark.parametrize('inside', [False, True], ids=['bag directory', 'mcap file'])
def test_log_info_takes_the_bag_or_its_mcap(cli_log, inside):
    bag, summary = cli_log
    info = _cli('log', 'info', str(_mcap(bag) if inside else bag), '--json')
    assert info.returncode == 0, info.stderr
    report = json.loads(info.stdout)
    assert report['path'] == str(_mcap(bag)) and report['bag'] == str(bag)
    assert report['messages'] == summary['mcap']['messages']
    assert report['result']['outcome']['result'] == summary['outcome']['result']


def test_resimulation_from_the_log(cli_log):
    bag, summary = cli_log
    again = _cli('simulate', '--from-log', str(bag), '--json')
    assert again.returncode == 0, again.stderr
    redo = json.loads(again.stdout)
    for key in ('max_area_m2', 'max_long_side_m', 'deployment_distance_m', 'outcome'):
        assert redo[key] == summary[key], key


def test_mcap_with_an_ensemble_is_refused(tmp_path):
    proc = _cli('simulate', '--mcap', str(tmp_path / 'x.mcap'), '--ensemble', '2')
    assert proc.returncode == 2 and 'use --ensemble 1' in proc.stderr


def test_info_on_a_non_log_is_a_clear_error(tmp_path):
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'not an mcap file')
    proc = _cli('log', 'info', str(bad))
    assert proc.returncode == 2 and 'not an MCAP log' in proc.stderr
    for path, fragment in ((tmp_path / 'nothing', 'no such bag directory or .mcap file'),
                           (tmp_path, 'not an MCAP log')):  # a directory holding it
        proc = _cli('log', 'info', str(path))
        assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    (tmp_path / 'other.mcap').write_bytes(b'')
    proc = _cli('log', 'info', str(tmp_path))
    assert proc.returncode == 2 and 'no metadata.yaml and 2 .mcap files' in proc.stderr


def test_mcap_into_an_existing_path_is_refused_before_the_run(tmp_path):
    (tmp_path / 'taken').mkdir()
    proc = _cli('simulate', '--mcap', str(tmp_path / 'taken'))
    assert proc.returncode == 2 and 'already exists' in proc.stderr
    assert 'max_area_m2' not in proc.stdout  # refused before simulating
    assert list((tmp_path / 'taken').iterdir()) == []


# -- the bag as rosbag2 tools see it ----------------------------------------------------------
def _rosbags_decoded(bag):
    """Topic -> [(log_time_ns, message)] for every message of the bag, decoded by rosbags."""
    decoded = defaultdict(list)
    with AnyReader([bag]) as reader:
        for conn, stamp, raw in reader.messages():
            decoded[conn.topic].append((stamp, reader.deserialize(raw, conn.msgtype)))
    return decoded


def _bag_counts(bag):
    """Topic -> message count as rosbags lists it, checked against the messages it reads."""
    with BagReader(bag) as reader:
        listed = {c.topic: c.msgcount for c in reader.connections}
        read = Counter(c.topic for c, _, _ in reader.messages())
        assert reader.message_count == sum(listed.values())
    assert read == listed
    return listed


def test_metadata_yaml_is_jazzy_rosbag2s(cli_log):
    bag, _ = cli_log
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert (info['version'], info['storage_identifier'], info['ros_distro']) == (9, 'mcap',
                                                                                 'jazzy')
    assert (info['compression_format'], info['compression_mode']) == ('', '')
    assert info['relative_file_paths'] == ['run_0.mcap']
    with open(_mcap(bag), 'rb') as fh:
        summary = make_reader(fh).get_summary()
    stats = summary.statistics
    (file,) = info['files']
    assert file['path'] == 'run_0.mcap' and file['message_count'] == stats.message_count
    assert info['message_count'] == stats.message_count
    assert info['starting_time'] == {'nanoseconds_since_epoch': stats.message_start_time}
    assert info['duration'] == {
        'nanoseconds': stats.message_end_time - stats.message_start_time} == file['duration']
    channels = {c.topic: (cid, c) for cid, c in summary.channels.items()}
    assert {t['topic_metadata']['name'] for t in info['topics_with_message_count']} == set(
        channels) == NODE_TOPICS
    for topic in info['topics_with_message_count']:
        meta = topic['topic_metadata']
        cid, channel = channels[meta['name']]
        assert topic['message_count'] == stats.channel_message_counts[cid]
        assert meta['type'] == summary.schemas[channel.schema_id].name
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == channel.metadata['topic_type_hash']
        assert meta['type_description_hash'].startswith('RIHS01_')
        (qos,) = meta['offered_qos_profiles']  # version 9: a list, policies by name
        assert (qos['reliability'], qos['durability'], qos['liveliness']) == (
            'reliable', 'volatile', 'automatic')
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == [qos]
    assert not list(bag.glob('.*'))  # the temporary file was renamed away


def test_rosbags_opens_the_simulated_bag_and_decodes_it(cli_log):
    bag, summary = cli_log
    counts = _bag_counts(bag)
    assert set(counts) == NODE_TOPICS
    assert sum(counts.values()) == summary['mcap']['messages']
    expected = _read_all(_mcap(bag))
    assert counts == {t: len(m) for t, m in expected.items()}
    decoded = _rosbags_decoded(bag)
    assert {t: len(m) for t, m in decoded.items()} == counts  # every topic, metrics included
    metrics = [dict(zip(m.name, m.position)) for _, m in decoded[METRICS]]
    assert metrics == [dict(zip(m.name, m.position)) for _, m in expected[METRICS]]
    assert all(len(m.velocity) == len(m.effort) == len(m.name) for _, m in decoded[METRICS])
    clock = [(t, m.clock.sec * 10**9 + m.clock.nanosec) for t, m in decoded['/clock']]
    assert clock == [(t, m.clock.sec * 10**9 + m.clock.nanosec) for t, m in expected['/clock']]
    ours, theirs = expected['/tethernet_capture/net_markers'][-1][1], decoded[
        '/tethernet_capture/net_markers'][-1][1]
    assert [(p.x, p.y, p.z) for p in ours.markers[0].points] == [
        (p.x, p.y, p.z) for p in theirs.markers[0].points]
    state = decoded['/tethernet_capture/blocks/state'][0][1]
    assert max(state.velocity) == pytest.approx(30.0)


# -- the node's logs --------------------------------------------------------------------------
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from ros_harness import (  # noqa: E402
    NODE_START_S,
    Client,
    NodeProcess,
    claimed_domain,
    diagnostic_values,
    fresh_domain_id,
)


def _node_run(tmp_path, *extra):
    domain = fresh_domain_id()
    proc = NodeProcess(MISSION, f'log.directory:={tmp_path}', *extra, domain_id=domain)
    client = Client(domain)
    clock = client.subscribe(Clock, names.CLOCK)
    client.call(Trigger, names.resolved(names.RESET), timeout=NODE_START_S)
    assert client.call(Trigger, names.resolved(names.LAUNCH)).success
    return proc, client, clock


def _t(msg):
    return msg.clock.sec + 1e-9 * msg.clock.nanosec


def _pause_after(client, clock, time_s):
    """Pause the run once the clock passes time_s; the held time, once every message sent
    before the pause is in (the clock repeats), and the run's state while paused."""
    diag = client.subscribe(DiagnosticArray, names.DIAGNOSTICS)
    clock.wait_for(lambda m: _t(m[-1]) > time_s, timeout=30.0)
    assert client.call(SetBool, names.resolved(names.PAUSE), SetBool.Request(data=True)).success
    held = _t(clock.wait_for(lambda m: len(m) >= 2 and _t(m[-1]) == _t(m[-2]) and m[-1],
                             timeout=30.0))
    paused = diag.wait_for(lambda m: next((d for d in m if diagnostic_values(d)['paused']
                                           == 'True'), None), timeout=30.0)
    return held, paused.status[0].message


def test_sigterm_leaves_a_complete_indexed_log(tmp_path):
    """Stopped while paused, so the state and time the log reports are known: those the
    node was paused in (a run left going reaches other phases during a slow shutdown)."""
    proc, client, clock = _node_run(tmp_path)
    held, state = _pause_after(client, clock, 1.7)  # after the first contact (1.54 s)
    client.close()
    rc = proc.stop(signal.SIGTERM)
    assert rc == 0, proc.output()
    (bag,) = tmp_path.glob('tethernet_*')
    path = _mcap(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', path.name]
    topics = _read_all(path)
    assert set(topics) == NODE_TOPICS
    with open(path, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.message_count == sum(len(v) for v in topics.values())
    times = [t for t, _ in topics[names.CLOCK]]
    assert times == sorted(times) and times[-1] > 1.0e9
    report = json.loads(_cli('log', 'info', str(path), '--json').stdout)
    assert report['source'] == 'capture_node' and report['result']['state'] == state
    assert report['result']['sim_time_s'] == pytest.approx(held, abs=1e-9)
    assert times[-1] == round(held * 1e9)
    # every message the node published during the run is in the file, and in the bag
    assert report['result']['published'] == {t: len(m) for t, m in topics.items()}
    assert _bag_counts(bag) == report['result']['published']
    # and rosbags decodes every one of them (its CDR reader, not only its index)
    decoded = _rosbags_decoded(bag)
    assert {t: len(m) for t, m in decoded.items()} == report['result']['published']
    last = dict(zip(decoded[METRICS][-1][1].name, decoded[METRICS][-1][1].position))
    assert last == dict(zip(topics[METRICS][-1][1].name, topics[METRICS][-1][1].position))
    assert json.loads(_cli('log', 'info', str(bag), '--json').stdout) == report


def _readable(path):
    """(topic -> log times) of the messages a non-seeking reader gets from a log cut short:
    up to the end of the last whole chunk; running into the cut is the only error allowed."""
    kept = defaultdict(list)
    with open(path, 'rb') as fh:
        try:
            for _, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                kept[channel.topic].append(message.log_time)
        except EndOfFile:
            pass  # the file ends inside the chunk open at the kill (or before its footer)
    return kept


def test_sigkill_loses_only_the_unflushed_chunk_and_recover_fixes_it(tmp_path):
    """The writer closes a chunk at least every log.flush_s of wall time. Paused at a known
    time, the node goes on writing /clock at that time every tick, so within a flush window
    the file holds every message up to the pause; killed then, the log keeps all of them.
    Chunks as large as allowed (64 MiB), so only the flush window closes them."""
    proc, client, clock = _node_run(tmp_path, 'log.flush_s:=0.5', 'log.chunk_kib:=65536')
    held, _ = _pause_after(client, clock, 2.0)
    held_ns = round(held * 1e9)
    (bag,) = tmp_path.glob('tethernet_*')
    path = _mcap(bag)
    deadline = time.monotonic() + 30.0  # a file has no event to await: read it until then
    while held_ns not in _readable(path)[names.CLOCK]:
        assert time.monotonic() < deadline, 'the paused clock never reached the file'
        time.sleep(0.1)
    os.kill(proc.proc.pid, signal.SIGKILL)
    proc.stop()  # reaps it, gives its domain back
    received = sorted(round(_t(m) * 1e9) for m in clock.messages)
    client.close()
    assert [p.name for p in bag.iterdir()] == [path.name]  # no metadata.yaml: not a bag yet
    with pytest.raises(FileNotFoundError, match='metadata'):
        BagReader(bag)
    with open(path, 'rb') as fh, pytest.raises(McapError):
        make_reader(fh).get_summary()  # no footer: the seeking reader fails
    readable = _readable(path)
    kept = Counter({topic: len(times) for topic, times in readable.items()})
    assert set(kept) == NODE_TOPICS
    assert max(max(times) for times in readable.values()) == held_ns  # nothing after it
    logged = Counter(readable[names.CLOCK])
    before = Counter(t for t in received if 0 < t < held_ns)  # the ticks after the launch
    assert before and not before - logged, 'a /clock message sent before the pause is lost'
    fixed = tmp_path / 'fixed'
    result = _cli('log', 'recover', str(bag), str(fixed))
    assert result.returncode == 0, result.stderr
    assert [p.name for p in bag.iterdir()] == [path.name]  # the broken log is left as it was
    with open(_mcap(fixed), 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.message_count == sum(kept.values())
    assert _bag_counts(fixed) == kept  # the recovered bag opens, with what was kept



# -- replay and plots -------------------------------------------------------------------------
def _rrd_columns(path):
    from rerun.chunk import RrdReader
    out = defaultdict(list)
    for chunk in RrdReader(str(path)).stream().collect().stream():
        batch = chunk.to_record_batch()
        out[str(chunk.entity_path)].append(batch)
    return out


def test_replay_writes_a_recording_with_the_logged_values(cli_log, tmp_path):
    bag, _ = cli_log
    rrd = tmp_path / 'run.rrd'
    proc = _cli('replay', str(bag), '--save', str(rrd))
    assert proc.returncode == 0, proc.stderr
    entities = _rrd_columns(rrd)
    for name in ('/net/tethers', '/net/nodes', '/net/blocks', '/net/blocks/trails',
                 '/target/body', '/target/wings', '/series/area/area_m2',
                 '/series/geometry/long_side_m', '/series/tension/towing_max_n',
                 '/net/closing_line', '/net/main_tether'):
        assert name in entities, sorted(entities)
    topics = _read_all(_mcap(bag))
    for entity, ns in (('/net/closing_line', names.MARKER_NS_CLOSING),
                       ('/net/main_tether', names.MARKER_NS_TETHER)):
        logged = next(m for m in topics[MARKERS][-1][1].markers if m.ns == ns and m.id == 0)
        batch = entities[entity][-1]
        col = next(c for c in batch.schema.names if c.endswith('strips'))
        last = batch.column(col).to_pylist()[-1][0]
        assert len(last) == len(logged.points) >= 2
        assert last[0] == pytest.approx([logged.points[0].x, logged.points[0].y,
                                         logged.points[0].z], rel=1e-6)
    logged_area = [dict(zip(m.name, m.position))['area_m2']
                   for _, m in topics[METRICS]]
    replayed = []
    for batch in entities['/series/area/area_m2']:
        col = next(c for c in batch.schema.names if c.endswith('scalars'))
        replayed += [row[0] for row in batch.column(col).to_pylist()]
    assert replayed == pytest.approx(logged_area)
    poses = topics[POSES]
    first = [(p.position.x, p.position.y, p.position.z) for p in poses[0][1].poses]
    batch = entities['/net/blocks'][0]
    col = next(c for c in batch.schema.names if c.endswith('positions'))
    import numpy as np
    np.testing.assert_allclose(np.array(batch.column(col).to_pylist()[0]), np.array(first),
                               rtol=1e-6)  # rerun stores float32


@pytest.mark.parametrize('inside', [False, True], ids=['bag directory', 'mcap file'])
def test_plot_writes_the_figures(cli_log, tmp_path, inside, drawn, capsys):
    """The figures of a log draw what the log holds: the Fig. 15 panels are the logged
    metrics against their log times (read here with the independent reader)."""
    import numpy as np

    from tethernet_ros.cli.main import main
    bag, summary = cli_log
    assert main(['plot', str(_mcap(bag) if inside else bag), '--out', str(tmp_path)]) == 0
    capsys.readouterr()
    assert set(drawn) == {'fig15_deployment.png', 'fig14_snapshots.png', 'fig1_sequence.png',
                          'post_capture.png'}  # a chaser: the post-capture figure
    assert all((tmp_path / name).is_file() for name in drawn)
    logged = _read_all(_mcap(bag))[METRICS]
    t = np.array([stamp for stamp, _ in logged]) / 1e9
    panels = visible_axes(drawn['fig15_deployment.png'])
    for ax, key in zip(panels, ('launch_distance_m', 'long_side_m', 'short_side_m',
                                'area_m2'), strict=True):
        x, y = series(ax)[0]  # the one run's curve
        np.testing.assert_allclose(x, t, rtol=0, atol=1e-9)  # stamps to the nanosecond
        np.testing.assert_array_equal(y, [dict(zip(m.name, m.position))[key]
                                          for _, m in logged])
    assert max(series(panels[3])[0][1]) == pytest.approx(summary['max_area_m2'], rel=1e-12)
    assert len(visible_axes(drawn['fig14_snapshots.png'])) % 2 == 0  # side and front views
    assert visible_axes(drawn['fig1_sequence.png'])


def test_mission_runs_end_to_end(tmp_path):
    with claimed_domain() as domain:
        proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'mission', '--out',
                               str(tmp_path), '--json', '--set', 'solver.duration_s=2.5'],
                              capture_output=True, text=True, timeout=600,
                              env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert '2.5/2.5 sim-s, done' in proc.stderr  # the progress bar, to the run's end
    report = json.loads(proc.stdout)
    assert report['outcome']['result'] == 'captured'
    # the net opens past the shape-preserving threshold, 80 % of its nominal 16 m x 8 m
    # (measured offline for this config: 112.7 m^2 at 1.66 s)
    assert report['indices']['max_area_m2'] > AREA_LIMIT_M2_FRACTION * 128.0
    bag, *files = map(Path, report['files'])
    assert bag.parent == tmp_path / 'logs' and bag.is_dir()
    assert set(_bag_counts(bag)) == NODE_TOPICS
    for f in files:
        assert f.stat().st_size > 0
    assert any(f.suffix == '.rrd' for f in files)


def test_sequence_times_follow_the_capture():
    from tethernet_ros.config import load_config
    from tethernet_ros.plots.figures import sequence_times
    cfg = load_config(MISSION)
    times = sequence_times(20.0, {'closed_s': 5.4, 'result': 'secured'}, cfg)
    tow = 5.4 + cfg.towing.delay_s
    assert [t for t, _ in times] == pytest.approx([1, 2, 3, 4, 5.4, tow, (tow + 20) / 2, 20])
    assert times[-1][1] == 'end (secured)'
    assert [t for t, _ in sequence_times(3.0, {'result': 'captured'}, cfg)] == [1, 2, 3]


# -- what a single tether does not reach, over the tow ---------------------------------------

TOWED_S = 10.0  # the line closes at 5.66 s (default mission, seed 0): 4.3 s of samples
REACH = ('momentum_along_line', 'momentum_along_bridle_axis', 'target_axial_rate_deg_s')


@pytest.fixture(scope='module')
def towed_log(tmp_path_factory):
    bag = tmp_path_factory.mktemp('towed') / 'run'
    proc = _cli('simulate', '--mcap', str(bag), '--json', '--set',
                f'solver.duration_s={TOWED_S}')
    assert proc.returncode == 0, proc.stderr
    return bag, json.loads(proc.stdout)['outcome']


def _metrics(topics):
    """~/metrics as (stamps s, name -> values), one row a record instant."""
    import numpy as np
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                       for _, m in topics[METRICS]])
    table = np.array([m.position for _, m in topics[METRICS]])
    return stamps, {n: table[:, k] for k, n in enumerate(topics[METRICS][0][1].name)}


def test_the_outcome_and_the_bag_carry_the_shares_over_time_and_the_axial_rate(towed_log):
    """`simulate --json`'s outcome: momentum_shares from the closing (its first sample the
    closing's shares) every SHARES_EVERY_S (to one record interval, 10.01 ms); the bag's
    ~/metrics: the three out_of_reach values, -1 before the closing, at every series instant
    the outcome's own values (the same floats), and axial_rate_deg_s the largest logged axial
    rate over the last 10 s. At the last markers instant the logged axial rate against the
    bag's own state: |omega . r| / |r|, omega from the target's odometry (body rates turned
    into the launcher frame), r from its centre to the main tether marker's bridle end
    (1e-9 relative: float64 messages, another route to the same numbers)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from tethernet_ros.capture.detumble_outcome import ENVELOPE_S, SHARES_EVERY_S
    bag, outcome = towed_log
    shares = outcome['momentum_shares']
    assert outcome['result'] == 'secured' and outcome['closed_s'] < TOWED_S - 4.0
    assert shares['time_s'][0] == outcome['closed_s']
    assert shares['along_line'][0] == outcome['momentum_along_line_at_closing']
    assert shares['along_bridle_axis'][0] == outcome['momentum_along_bridle_axis_at_closing']
    assert np.abs(np.diff(shares['time_s']) - SHARES_EVERY_S).max() < 0.0101
    assert len(shares['time_s']) == len(shares['along_line']) == len(
        shares['along_bridle_axis']) >= 4
    topics = _read_all(_mcap(bag))
    stamps, metrics = _metrics(topics)
    logged = tuple(topics[METRICS][0][1].name)
    assert logged[logged.index(REACH[0]):][:3] == REACH  # in that order
    before = stamps < outcome['closed_s'] - 1e-6
    assert before.any() and all((metrics[k][before] == -1.0).all() for k in REACH)
    assert all((metrics[k][~before] >= 0.0).all() for k in REACH)
    for t, line, axis in zip(shares['time_s'], shares['along_line'],
                             shares['along_bridle_axis'], strict=True):
        k = int(np.argmin(np.abs(stamps - t)))
        assert abs(stamps[k] - t) < 1e-6  # the stamp: t to the nanosecond
        assert (metrics['momentum_along_line'][k],
                metrics['momentum_along_bridle_axis'][k]) == (line, axis)
    last = stamps >= stamps[-1] - ENVELOPE_S - 1e-6
    assert outcome['axial_rate_deg_s'] == metrics['target_axial_rate_deg_s'][last].max()
    # a component of the rate: |omega . r| / |r| <= |omega| at every instant (measured here:
    # 1.68 of 15.5 deg/s, seed 0 at 10 s; zero would mean nothing was computed)
    assert 0.0 < outcome['axial_rate_deg_s'] <= outcome['residual_rate_deg_s']
    marker_t, markers = topics[MARKERS][-1]
    tether = next(m for m in markers.markers
                  if (m.ns, m.id) == (names.MARKER_NS_TETHER, names.MARKER_MAIN_TETHER))
    odom = next(m for t, m in topics[names.resolved(names.TARGET_ODOM)] if t == marker_t)
    p, q, w = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist.angular
    omega = Rotation.from_quat([q.x, q.y, q.z, q.w]).apply([w.x, w.y, w.z])
    b = tether.points[1]
    r = np.array([b.x - p.x, b.y - p.y, b.z - p.z])
    k = int(np.argmin(np.abs(stamps - 1e-9 * marker_t)))
    assert metrics['target_axial_rate_deg_s'][k] == pytest.approx(
        np.degrees(abs(omega @ r) / np.linalg.norm(r)), rel=1e-9)


def test_the_post_capture_series_read_the_logged_shares_and_axial_rate(towed_log):
    """logs/post_capture.py: the shares and the axial rate as ~/metrics logged them, at its
    instants from the closing on (not re-derived)."""
    import numpy as np

    from tethernet_ros.logs.post_capture import post_capture
    from tethernet_ros.logs.reader import load
    bag, outcome = towed_log
    post = post_capture(load(bag))
    stamps, metrics = _metrics(_read_all(_mcap(bag)))
    closed = stamps >= outcome['closed_s'] - 1e-6
    np.testing.assert_allclose(post.share_t, stamps[closed], rtol=0, atol=1e-9)
    for got, key in ((post.share_along_line, 'momentum_along_line'),
                     (post.share_along_bridle_axis, 'momentum_along_bridle_axis'),
                     (post.axial_rate_deg_s, 'target_axial_rate_deg_s')):
        np.testing.assert_array_equal(got, metrics[key][closed])


# -- the net asleep on the target ------------------------------------------------------------

def test_a_simulated_bag_slows_the_markers_while_the_net_is_asleep(tmp_path):
    """`simulate --mcap` with towing.net_model rigid logs the markers as the node publishes
    them: every 3rd frame awake (30 Hz on 10 ms frames), every 50th asleep (2 Hz), and at
    every frame the net fell asleep or woke at; the blocks' topics every frame awake (100 Hz),
    every 10th asleep (10 Hz) and at the turns; its ~/metrics carry net_asleep and the
    share."""
    bag = tmp_path / 'run'
    # towing.* at their limits (sleep_speed_mps 10, hold 0.01 s, margin 0): seed 0 falls asleep at
    # 5.67 s and the tension wakes it twice by 6.3 s (measured in-process)
    sets = ('solver.duration_s=7.5', 'towing.net_model=rigid', 'towing.sleep_speed_mps=10',
            'towing.sleep_hold_s=0.01', 'towing.sleep_tension_margin=0',
            'detumble.enabled=false')
    proc = _cli('simulate', '--mcap', str(bag), '--json', *(a for v in sets for a in ('--set', v)))
    assert proc.returncode == 0, proc.stderr
    outcome = json.loads(proc.stdout)['outcome']
    topics = _read_all(_mcap(bag))
    stamps, metrics = _metrics(topics)  # one row a frame (100 Hz on 10 ms frames)
    frame = {round(t * 1e9): k for k, t in enumerate(stamps)}
    asleep = metrics['net_asleep'] == 1.0
    turns = {k for k in range(1, len(asleep)) if asleep[k] != asleep[k - 1]}
    assert len(turns) == 2 * outcome['net_sleeps'] - (1 if asleep[-1] else 0) >= 4, turns
    want = sorted(turns | {k for k in range(len(asleep)) if k % (50 if asleep[k] else 3) == 0})
    got = [frame[round(m.markers[0].header.stamp.sec * 1e9 + m.markers[0].header.stamp.nanosec)]
           for _, m in topics[MARKERS]]
    assert got == want
    want = sorted(turns | {k for k in range(len(asleep)) if not asleep[k] or k % 10 == 0})
    for topic in (POSES, BLOCK_STATE, names.resolved(names.BLOCK_ODOM, block=10)):
        got = [frame[round(m.header.stamp.sec * 1e9 + m.header.stamp.nanosec)]
               for _, m in topics[topic]]
        assert got == want, topic
    # the share of the run asleep: frames asleep of all (the run's last frame the outcome's)
    assert metrics['net_asleep_share'][-1] == pytest.approx(outcome['net_asleep_share'])
