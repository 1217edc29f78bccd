"""The post-capture phase in the replay and the plots: a mission flown through capture_node into
the tow (`tethernet mission`, 11 s), its `mission.rrd` read back with rerun's own reader and
its post-capture figure, both against the bag read by mcap-ros2-support (not our decoder)."""
import json
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rerun.chunk import RrdReader

from tethernet_ros import interface as names
from tethernet_ros.logs import replay as rp
from tethernet_ros.logs.post_capture import EXTERNAL, MODE_NAMES
from tethernet_ros.logs.reader import load
from tethernet_ros.plots.from_log import plot_log

from conftest import series, visible_axes
from ros_harness import claimed_domain

# 11 s: the line closes at 5.7 s and the detumble law starts at 7.7 s (the default mission,
# seed 0: closed_s + towing.delay_s), so the log holds 3.3 s of it; as fast as the node can
DURATION_S = 11.0
TARGET, CHASER, TETHER, METRICS, DIAGNOSTICS = (names.resolved(n) for n in (
    names.TARGET_ODOM, names.CHASER_ODOM, names.TETHER_STATE, names.METRICS, names.DIAGNOSTICS))
F32 = 1e-6  # rerun keeps positions as float32: relative error of a float32 round trip


@pytest.fixture(scope='module')
def mission(tmp_path_factory):
    out = tmp_path_factory.mktemp('mission')
    with claimed_domain() as domain:
        proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'mission', '--out',
                               str(out), '--json', '--set', f'solver.duration_s={DURATION_S}',
                               '--set', 'node.real_time_factor=0.0'],
                              capture_output=True, text=True, timeout=900,
                              env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    assert proc.returncode == 0, proc.stderr[-3000:] + proc.stdout
    report = json.loads(proc.stdout)
    bag = Path(report['files'][0])
    return out, bag, report


@pytest.fixture(scope='module')
def logged(mission):
    """The bag's state topics, metrics and diagnostics: topic -> [(stamp s, message)],
    decoded by mcap-ros2-support."""
    _, bag, _ = mission
    out = defaultdict(list)
    with open(next(bag.glob('*.mcap')), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
                topics=[TARGET, CHASER, TETHER, METRICS, DIAGNOSTICS]):
            out[channel.topic].append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                                       msg))
    return out


def _rrd(path):
    """(recording: entity -> {column: values, 'sim_time': s}, blueprint: entity -> record
    batch), chunks of an entity joined, static chunks under '<entity>#static'."""
    reader = RrdReader(path)
    rec = defaultdict(lambda: defaultdict(list))
    for chunk in reader.store(store=reader.recordings()[0]).stream().collect().stream():
        batch = chunk.to_record_batch()
        key = str(chunk.entity_path) + ('' if 'sim_time' in batch.schema.names else '#static')
        for name in batch.schema.names:
            column = batch.column(name)
            if name == 'sim_time':
                rec[key][name] += [1e-9 * v for v in column.cast(pa.int64()).to_pylist()]
            elif ':' in name:
                rec[key][name] += column.to_pylist()
    blueprint = {}
    for chunk in reader.store(store=reader.blueprints()[0]).stream().collect().stream():
        blueprint[str(chunk.entity_path)] = chunk.to_record_batch()
    return rec, blueprint


@pytest.fixture(scope='module')
def rrd(mission):
    out, _, report = mission
    assert str(out / 'mission.rrd') in report['files']
    return _rrd(out / 'mission.rrd')


def _at(entity, t):
    """The scalar an rrd series holds at stamp t."""
    k = int(np.argmin(np.abs(np.array(entity['sim_time']) - t)))
    assert entity['sim_time'][k] == pytest.approx(t, abs=1e-9)  # stamps to the nanosecond
    return entity['Scalars:scalars'][k][0]


def _three(times, outcome):
    """Three logged instants: in the towing schedule (closed, law not started), at the law's
    start and at the end."""
    times = np.asarray(times)
    picks = [(outcome['closed_s'] + outcome['detumble_start_s']) / 2,
             outcome['detumble_start_s'] + 0.5, times[-1]]
    return [float(times[np.argmin(np.abs(times - p))]) for p in picks]


def test_the_log_reader_keeps_the_command_counts(mission, logged):
    """Every status of /diagnostics: the commands' counts of the node's second status (the
    reader kept only the first, issue 29)."""
    data = load(mission[1])
    diags = logged[DIAGNOSTICS]
    assert len(data.diag_t) == len(diags)
    for key in ('wrench_received', 'winch_received', 'force_clipped', 'rejected', 'timed_out'):
        expected = [float({kv.key: kv.value for kv in m.status[1].values}[key])
                    for _, m in diags]
        assert data.diagnostics[key].tolist() == expected, key
    assert data.diag_state == [m.status[0].message for _, m in diags]


def test_the_recording_holds_the_post_capture_entities_with_the_bags_values(mission, logged,
                                                                            rrd):
    rec, _ = rrd
    outcome = mission[2]['outcome']
    assert outcome['result'] == 'secured' and outcome['detumble_start_s'] < DURATION_S - 1
    for path in [*rp.POST_SERIES, 'chaser/body', 'target/frame', 'target/momentum',
                 'net/main_tether', 'post/mode/changes']:
        assert rec[f'/{path}']['sim_time'], path
    for path in ('chaser/body', 'target/frame'):
        assert rec[f'/{path}#static']['TransformAxes3D:axis_length'], path
    assert rec['/chaser/body/box#static']['Boxes3D:half_sizes']
    # the bodies: poses as logged
    for topic, entity in ((CHASER, '/chaser/body'), (TARGET, '/target/frame')):
        got = rec[entity]
        assert np.allclose(got['sim_time'], [t for t, _ in logged[topic]], rtol=0, atol=1e-9)
        pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                         m.pose.pose.position.z] for _, m in logged[topic]])
        np.testing.assert_allclose(np.concatenate(got['Transform3D:translation']), pos,
                                   rtol=F32, atol=F32)
    # rate and separation, three instants each: |body rate| of ~/target/odom; |chaser -
    # target| of the two odometries, equal to the node's own ~/metrics chaser_distance_m
    metrics = {t: dict(zip(m.name, m.position)) for t, m in logged[METRICS]}
    odom = {topic: {t: m for t, m in logged[topic]} for topic in (TARGET, CHASER)}
    for t in _three([t for t, _ in logged[TARGET]], outcome):
        w = odom[TARGET][t].twist.twist.angular
        assert _at(rec['/post/rate/rate_deg_s'], t) == pytest.approx(
            np.degrees(np.linalg.norm([w.x, w.y, w.z])), rel=1e-12)
        p, q = (odom[topic][t].pose.pose.position for topic in (CHASER, TARGET))
        separation = _at(rec['/post/separation/separation_m'], t)
        assert separation == pytest.approx(np.linalg.norm([p.x - q.x, p.y - q.y, p.z - q.z]),
                                           rel=1e-12)
        assert separation == pytest.approx(metrics[t]['chaser_distance_m'], rel=1e-12)
        assert _at(rec['/post/separation/safe_distance_m'], t) == 20.0  # chaser.safe_distance_m
        # (the default mission's: the bag's configuration)
    # the envelope: the largest logged rate over the last 10 s, at the last instant
    times = np.array([t for t, _ in logged[TARGET]])
    rates = np.array([np.degrees(np.linalg.norm([m.twist.twist.angular.x,
                                                 m.twist.twist.angular.y,
                                                 m.twist.twist.angular.z]))
                      for _, m in logged[TARGET]])
    assert _at(rec['/post/rate/envelope_deg_s'], times[-1]) == pytest.approx(
        rates[times >= times[-1] - 10.0].max(), rel=1e-12)
    # tension, three instants: ~/tether/state effort; the limit: tether.tension_limit_n
    tether = {t: m for t, m in logged[TETHER]}
    for t in _three(list(tether), outcome):
        assert _at(rec['/post/tension/tension_n'], t) == tether[t].effort[0]
        assert _at(rec['/post/paid_out/paid_out_m'], t) == tether[t].position[0]
        assert _at(rec['/post/tension/limit_n'], t) == 30.0
    # setpoint, thrust, mode at three instants of the law's series (not logged: recomputed
    # from the logged state, logs/post_capture.py): before the law, the configured
    # tether.tension_setpoint_n and the towing schedule (no thrust until towing.delay_s after
    # closing, when the law takes over); from the law's start, the law's own setpoint on the
    # logged state, within its swing about detumble.mean_tension_n, and the thrust saturated
    cfg = load(mission[1]).config
    law_t = rec['/post/tension/setpoint_n']['sim_time']
    towing, started, end = _three(law_t, outcome)
    assert _at(rec['/post/tension/setpoint_n'], towing) == cfg.tether.tension_setpoint_n
    assert _at(rec['/post/force/commanded_n'], towing) == 0.0
    assert _at(rec['/post/mode/control'], towing) == 1   # towing schedule
    d = cfg.detumble
    for t in (started, end):
        assert (d.mean_tension_n - d.tension_swing_n <= _at(rec['/post/tension/setpoint_n'], t)
                <= d.mean_tension_n + d.tension_swing_n)
        assert _at(rec['/post/mode/control'], t) == 2    # detumble law
        commanded = _at(rec['/post/force/commanded_n'], t)
        assert commanded > 0.0
        assert _at(rec['/post/force/applied_n'], t) == min(commanded, cfg.chaser.max_force_n)
    assert rec['/post/mode/changes']['TextLog:text'] == [[MODE_NAMES[k]] for k in (0, 1, 2)]
    modes = {v for (v,) in rec['/post/mode/control']['Scalars:scalars']}
    assert modes == {0, 1, 2} and EXTERNAL not in modes  # no GNC node commanded here
    # the momentum's arrow: from the target's centre, along H = R I w
    arrows = rec['/target/momentum']
    assert np.allclose(np.linalg.norm(np.concatenate(arrows['Arrows3D:vectors']), axis=1),
                       rp.MOMENTUM_ARROW_M, rtol=F32)


TABS = 1  # rerun's ContainerKind: 1 tabs, 2 horizontal, 3 vertical


def test_the_blueprint_names_both_tabs(rrd):
    """One tab container whose two tabs are named `deployment` and `post-capture`."""
    _, blueprint = rrd

    def field(entity, name):
        batch = blueprint[entity]
        return batch.column(name).to_pylist()[0] if name in batch.schema.names else None

    containers = [e for e in blueprint if e.startswith('/container/')]
    tabs = [e for e in containers if field(e, 'ContainerBlueprint:container_kind') == [TABS]]
    assert len(tabs) == 1
    children = field(tabs[0], 'ContainerBlueprint:contents')
    assert [field(f'/{c}', 'ContainerBlueprint:display_name') for c in children] == [
        [rp.DEPLOYMENT_TAB], [rp.POST_CAPTURE_TAB]]


def test_the_post_capture_figure_draws_the_bags_series(mission, logged, drawn, tmp_path):
    out, bag, report = mission
    assert str(out / 'post_capture.png') in report['files']
    written = plot_log(bag, tmp_path)
    assert tmp_path / 'post_capture.png' in written
    rate, tension, separation, thrust = visible_axes(drawn['post_capture.png'])
    wrap = report['outcome']['wrap_time_s']
    # one point per instant: the node logs the state of its last instant twice (same stamp,
    # same values)
    target = sorted({t: m for t, m in logged[TARGET] if t >= wrap}.items())
    x, y = series(rate)[0]
    np.testing.assert_array_equal(x, [t for t, _ in target])
    np.testing.assert_allclose(y, [np.degrees(np.linalg.norm(
        [m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z]))
        for _, m in target], rtol=1e-12)
    assert np.all(series(rate)[1][1] >= y)  # the envelope bounds the rate
    x, y = series(tension)[0]
    tether = [(t, m) for t, m in logged[TETHER] if t >= wrap]
    np.testing.assert_array_equal(x, [t for t, _ in tether])
    np.testing.assert_array_equal(y, [m.effort[0] for _, m in tether])
    x, y = series(tension)[1]  # the setpoint: from the line's closing, 10 N then the law's
    assert np.nanmin(y) >= 1.0 and np.nanmax(y) <= 30.0  # tether.setpoint_min_n, limit
    x, y = series(separation)[0]
    metrics = {t: dict(zip(m.name, m.position))['chaser_distance_m'] for t, m in logged[METRICS]}
    np.testing.assert_allclose(y, [metrics[t] for t in x], rtol=1e-12)
    (x, commanded), (_, applied) = series(thrust)
    np.testing.assert_array_equal(applied, np.minimum(commanded, 40.0))  # chaser.max_force_n
    assert applied.max() > 0.0
