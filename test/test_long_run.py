"""Long runs of `tethernet simulate`: recorded as they go (indices and tensions accumulated,
frames kept bounded), the bag streamed and split while the run lasts, every file read by
mcap's reader and the bag by rosbags. Memory and wall time: bench/long_tow.py."""
from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from tethernet_ros import interface as names
from tethernet_ros.capture.metrics import (
    AREA_LIMIT_M2_FRACTION,
    TENSION_WINDOW_S,
    DeploymentIndices,
    TensionPeaks,
    deployment_indices,
)
from tethernet_ros.config import load_config
from tethernet_ros.physics.model import TETHER_TYPES, build_model

from conftest import CONFIG_DIR

MISSION = CONFIG_DIR / 'default.yaml'
TOW_S = 60.0      # long enough for the rigid net to fall asleep (net_sleeps > 0)
SPLIT_S = 20.0    # log.max_bag_duration_s: 60 / 20 gives 3 files
TETHER, LINE, METRICS, CLOCK = (names.resolved(n) for n in (
    names.TETHER_STATE, names.CLOSING_LINE_STATE, names.METRICS, names.CLOCK))


# -- the accumulators against the whole-run formulas ------------------------------------------

def _fig9_reference(model, t, tension):
    """Fig. 9 peaks as the whole-run formula defines them: each element's frames averaged over
    the centred window (cumulative sums), the kind's largest, its first frame."""
    width = max(1, int(round(TENSION_WINDOW_S / (t[1] - t[0]))))
    cum = np.vstack([np.zeros((1, tension.shape[1])), np.cumsum(tension, axis=0)])
    k = np.arange(len(t))
    lo, hi = np.maximum(k - width // 2, 0), np.minimum(k - width // 2 + width, len(t))
    smooth = (cum[hi] - cum[lo]) / (hi - lo)[:, None]
    out = {}
    for code, name in enumerate(TETHER_TYPES):
        kind = smooth[:, model.elem_type == code]
        frame = np.unravel_index(int(np.argmax(kind)), kind.shape)[0]
        out[name] = (float(kind.max()), float(t[frame]))
    return out


@pytest.mark.parametrize('blocks', [[1, 1, 1, 500], [7] * 72, [128, 128, 128, 120], [504]],
                         ids=['singles first', 'odd', 'simulate', 'whole'])
def test_tension_peaks_are_the_same_fed_in_any_blocks(paper_config_path, blocks):
    """Random loads, the window 10 frames wide (0.0107 s frames): every split of the frames
    into blocks gives the whole-run formula's numbers exactly."""
    model = build_model(load_config(paper_config_path), 0)
    rng = np.random.default_rng(7)
    t = np.arange(504) * 0.0107
    tension = rng.exponential(1.0, size=(t.size, model.n_elements))
    acc, at = TensionPeaks(model), 0
    for size in blocks:
        acc.add(t[at:at + size], tension[at:at + size])
        at += size
    sample, sample_s, fig9, fig9_s = acc.peaks()
    reference = _fig9_reference(model, t, tension)
    assert {k: (fig9[k], fig9_s[k]) for k in fig9} == reference
    for code, name in enumerate(TETHER_TYPES):
        per_frame = tension[:, model.elem_type == code].max(axis=1)
        assert (sample[name], sample_s[name]) == (per_frame.max(), t[np.argmax(per_frame)])


def _indices_reference(t, area, dist, nominal):
    """The area indices as the whole-run scan defines them (argmax, then outwards)."""
    k, level = int(np.argmax(area)), AREA_LIMIT_M2_FRACTION * nominal

    def cross(k0, k1):
        if area[k1] == area[k0]:
            return float(dist[k1])
        return float(dist[k0] + (level - area[k0]) / (area[k1] - area[k0])
                     * (dist[k1] - dist[k0]))
    shape = None
    if area[k] > level:
        lo = hi = k
        while lo > 0 and area[lo - 1] > level:
            lo -= 1
        while hi < len(area) - 1 and area[hi + 1] > level:
            hi += 1
        shape = [cross(lo - 1, lo) if lo > 0 else float(dist[lo]),
                 cross(hi, hi + 1) if hi < len(area) - 1 else float(dist[hi])]
    below = np.nonzero(area[k:] < 0.25 * area[k])[0]
    return {'max_area_m2': float(area[k]), 'time_of_max_area_s': float(t[k]),
            'deployment_distance_m': float(dist[k]), 'shape_preserving_m': shape,
            'min_area_after_max_m2': float(area[k:].min()),
            'rebound_time_s': float(t[k + below[0]]) if below.size else None}


def test_deployment_indices_fed_frame_by_frame_match_the_whole_run_scan():
    """Random area histories crossing the 80 % level several times (a peak in a later
    excursion, runs above the level to the end, plateaus): the same indices exactly."""
    rng = np.random.default_rng(11)
    nominal = 128.0
    level = AREA_LIMIT_M2_FRACTION * nominal
    seen_shapes = seen_open_end = seen_rebound = 0
    for case in range(300):
        n = int(rng.integers(2, 60))
        area = np.abs(level + np.cumsum(rng.normal(0.0, 25.0, n)))
        area[rng.random(n) < 0.1] = level  # plateaus on the level itself
        t, dist = np.arange(n) * 0.01, np.cumsum(rng.random(n))
        ref = _indices_reference(t, area, dist, nominal)
        got = deployment_indices(t, {'area_m2': area, 'launch_distance_m': dist,
                                     'long_side_m': area, 'short_side_m': area,
                                     'perimeter_area_m2': area}, nominal)
        assert {k: got[k] for k in ref} == ref, case
        seen_shapes += ref['shape_preserving_m'] is not None
        seen_open_end += ref['shape_preserving_m'] is not None and area[-1] > level
        seen_rebound += ref['rebound_time_s'] is not None
    assert min(seen_shapes, seen_open_end, seen_rebound) >= 10  # every branch was exercised


def test_a_tie_keeps_the_first_peak():
    acc = DeploymentIndices(1.0)
    for k, area in enumerate([0.5, 0.9, 0.9, 0.1]):
        acc.add(k * 0.1, {'area_m2': area, 'launch_distance_m': float(k), 'long_side_m': 1.0,
                          'short_side_m': 1.0, 'perimeter_area_m2': 1.0})
    got = acc.indices()
    assert (got['time_of_max_area_s'], got['distance_at_max_long_side_m']) == (0.1, 0.0)
    assert got['rebound_time_s'] == pytest.approx(0.3)


# -- the frames a run keeps ---------------------------------------------------------------------

def test_a_bounded_run_keeps_its_first_frames_then_evenly_thinned_and_the_last():
    from tethernet_ros.capture.simulation import simulate
    cfg = load_config(MISSION, ['solver.duration_s=2.5'])
    every, bounded = simulate(cfg), simulate(cfg, keep=40)
    n = len(every.time_s)
    # the rule (simulate_run): 20 first, then every step-th frame, step the least power of two
    # keeping at most 20 of those, and the last
    step = next(2 ** j for j in range(20) if (n - 1 - 20) // 2 ** j + 1 <= 20)
    expected = [*range(20), *range(20, n, step)]
    expected += [n - 1] if expected[-1] != n - 1 else []
    assert n > 200 and step > 1  # thinned at least once
    np.testing.assert_array_equal(bounded.frame_index, expected)
    np.testing.assert_array_equal(every.frame_index, np.arange(n))
    for name in ('time_s', 'positions', 'velocities', 'tension', 'momentum', 'target_states',
                 'events_history', 'chaser_states'):
        np.testing.assert_array_equal(getattr(bounded, name), getattr(every, name)[expected],
                                      err_msg=name)
    for name in ('series', 'energy'):
        for key, values in getattr(every, name).items():
            np.testing.assert_array_equal(getattr(bounded, name)[key], values[expected])
    assert bounded.rig_history == [every.rig_history[k] for k in expected]
    assert bounded.control_history == [every.control_history[k] for k in expected]
    wall = lambda s: {k: v for k, v in s.items() if k != 'wall_s'}  # noqa: E731
    assert wall(bounded.summary()) == wall(every.summary())  # from every frame, kept or not


# -- an hour's tow in small: the bag streamed and split ----------------------------------------

@pytest.fixture(scope='module')
def tow(tmp_path_factory):
    """A 60 s tow (rigid net model, detumble off) logged with a split every 20 s; the
    files metadata.yaml listed whenever it changed during the run."""
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.ros.export import simulate_logged
    bag = tmp_path_factory.mktemp('tow') / 'tow'
    cfg = load_config(MISSION, [f'solver.duration_s={TOW_S}', 'towing.net_model=rigid',
                                'detumble.enabled=false', f'log.max_bag_duration_s={SPLIT_S}'])
    run = CaptureRun(cfg)
    listed, advanced, written = [], [0.0], [None]

    def progress(sim_s: float) -> None:
        advanced[0] += sim_s
        meta = bag / 'metadata.yaml'
        stat = meta.stat() if meta.exists() else None
        if not listed or stat is not None and (stat.st_mtime_ns, stat.st_ino) != written[0]:
            written[0] = stat and (stat.st_mtime_ns, stat.st_ino)  # rewritten: read it
            files = _listed(bag) if stat is not None else []
            if not listed or listed[-1][1] != files:
                listed.append((advanced[0], files))
    result, log = simulate_logged(run, bag, progress=progress)
    return bag, result, log, listed


def _listed(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['relative_file_paths']


def test_the_bag_splits_while_the_run_goes(tow):
    bag, result, log, listed = tow
    assert result.outcome['net_sleeps'] > 0  # the rigid model rode the target asleep
    files = sorted(p.name for p in bag.glob('*.mcap'))
    n = math.ceil(TOW_S / SPLIT_S)  # a file per 20 s of the 60 s
    assert _listed(bag) == [f'tow_{k}.mcap' for k in range(n)] == files
    assert [p.name for p in log.files] == files
    # each finished file listed at once, while the run went on: the first after 20 s and the
    # second after 40 s of simulated time (a file ends before the first message more than
    # 20 s after its own first one, which came at most a record interval after the split;
    # the export writes each instant when the next one comes)
    interval = result.time_s[1] - result.time_s[0]
    when = [t for t, _ in listed]
    assert [names for _, names in listed][:3] == [[], files[:1], files[:2]]
    for k, split_s in ((1, SPLIT_S), (2, 2 * SPLIT_S)):
        assert split_s < when[k] <= split_s + 3 * interval + 1e-9
    assert listed[-1][1] == files[:2]  # the last one listed when the bag closed


def test_every_file_decodes_with_mcaps_reader_and_the_bag_with_rosbags(tow):
    bag, result, log, _ = tow
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    stamps, joined = defaultdict(list), defaultdict(list)
    for entry in info['files']:
        with open(bag / entry['path'], 'rb') as fh:  # each file whole on its own
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            count = 0
            for _, channel, message, decoded in reader.iter_decoded_messages():
                stamps[channel.topic].append(message.log_time)
                if channel.topic in (TETHER, LINE, METRICS):
                    joined[channel.topic].append(decoded)
                count += 1
        assert count == entry['message_count'] > 0
    assert {t: len(s) for t, s in stamps.items()} == log.counts
    with AnyReader([bag]) as reader:
        read = defaultdict(list)
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            read[conn.topic].append(stamp)
            if conn.topic == METRICS:
                assert list(msg.name) == list(names.METRIC_NAMES)
    assert read == stamps  # every message, in order, on either side of the splits
    # every record instant once, none lost or doubled at a split
    assert stamps[CLOCK] == [int(round(t * 1e9)) for t in result.time_s]
    assert len(joined[METRICS]) == len(result.time_s)


def test_the_streamed_lines_rates_and_metrics_are_the_whole_runs(tow):
    """Written one instant behind the run, the lines' rates are np.gradient's over the whole
    run's record times and the ~/metrics values those of each instant with the run's final
    wrap time (what the export of a finished run wrote), exactly."""
    from tethernet_ros.capture.outcome import metric_values
    from tethernet_ros.physics.target import build_target
    bag, result, _, _ = tow
    decoded = defaultdict(list)
    for entry in yaml.safe_load((bag / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']['files']:
        with open(bag / entry['path'], 'rb') as fh:
            for _, channel, _, msg in make_reader(
                    fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    topics=[TETHER, LINE, METRICS]):
                decoded[channel.topic].append(msg)
    t = result.time_s
    for topic, key in ((TETHER, 'tether_paid_out_m'), (LINE, 'closing_rest_length_m')):
        values = np.array([r.get(key, np.nan) for r in result.rig_history])
        rate = np.gradient(values, t)
        logged = [m.velocity[0] for m in decoded[topic]]
        assert len(logged) == len(t)
        np.testing.assert_array_equal(logged, rate, err_msg=topic)
    target, wrap = build_target(result.config), result.outcome['wrap_time_s']
    for k in [*range(0, len(t), 7), len(t) - 1]:
        want = metric_values(result.model, target, result.positions[k], result.target_states[k],
                             result.events_history[k], time_s=float(t[k]), wrap_time_s=wrap,
                             finished=k == len(t) - 1, rig=result.rig_history[k])
        got = dict(zip(decoded[METRICS][k].name, decoded[METRICS][k].position))
        assert got == pytest.approx(want, rel=0, abs=0, nan_ok=True), k


def test_an_interrupted_run_leaves_its_bag_closed_with_the_runs_state(tmp_path):
    """Ctrl-C 0.5 s into the run (from the progress callback, as the signal would land):
    the bag is closed with every instant logged so far and the state as its result."""
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.logs.tools import info
    from tethernet_ros.ros.export import simulate_logged
    bag, advanced = tmp_path / 'cut', [0.0]

    def progress(sim_s: float) -> None:
        advanced[0] += sim_s
        if advanced[0] >= 0.5:
            raise KeyboardInterrupt
    run = CaptureRun(load_config(MISSION, ['solver.duration_s=2']))
    with pytest.raises(KeyboardInterrupt):
        simulate_logged(run, bag, progress=progress)
    report = info(bag)  # summary, index and metadata.yaml written
    assert report['result']['state'] == run.state == 'deploying'
    assert report['result']['sim_time_s'] == pytest.approx(0.5, abs=0.011)
    with open(bag / 'cut_0.mcap', 'rb') as fh:
        clock = [m.log_time for _, _, m in make_reader(fh).iter_messages(topics=[CLOCK])]
    # every instant up to the interrupt's (the pending one written at the close)
    assert clock == [int(round(float(k * run.stride) * run.solver.dt_s * 1e9))
                     for k in range(len(clock))]
    assert (len(clock) - 1) * run.stride * run.solver.dt_s == pytest.approx(advanced[0],
                                                                           abs=1e-9)
