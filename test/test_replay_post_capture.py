"""The post-capture phase in the replay and the plots: a mission flown through capture_node into
the tow (`tethernet mission`, 11 s), its `mission.rrd` read back with rerun's own reader and
its post-capture figure, both against the bag read by mcap-ros2-support (not our decoder);
a clipped chaser force on a `tethernet simulate` bag, asked above applied."""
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
from tethernet_ros.logs.reader import load
from tethernet_ros.plots.from_log import plot_log

from conftest import series, visible_axes
from ros_harness import claimed_domain

# 11 s: the line closes at 5.7 s and the detumble law starts at 7.7 s (the default mission,
# seed 0: closed_s + towing.delay_s), so the log holds 3.3 s of it; as fast as the node can
DURATION_S = 11.0
TARGET, CHASER, TETHER, CONTROL, METRICS, DIAGNOSTICS = (names.resolved(n) for n in (
    names.TARGET_ODOM, names.CHASER_ODOM, names.TETHER_STATE, names.CONTROL_STATE,
    names.METRICS, names.DIAGNOSTICS))
BRAKE, TOWING, DETUMBLE, EXTERNAL = (names.CONTROL_MODES.index(m) for m in (
    'brake', 'towing', 'detumble', 'external'))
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


def _decoded(bag):
    """The bag's state topics, control state, metrics and diagnostics: topic -> [(stamp s,
    message)], decoded by mcap-ros2-support."""
    out = defaultdict(list)
    with open(next(bag.glob('*.mcap')), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
                topics=[TARGET, CHASER, TETHER, CONTROL, METRICS, DIAGNOSTICS]):
            out[channel.topic].append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                                       msg))
    return out


@pytest.fixture(scope='module')
def logged(mission):
    return _decoded(mission[1])


def _control(logged):
    """~/control/state as [(stamp, CONTROL_NAMES -> value, with |force| asked and applied)]."""
    out = []
    for t, m in logged[CONTROL]:
        assert tuple(m.name) == names.CONTROL_NAMES
        c = dict(zip(m.name, m.position))
        c['asked_n'], c['applied_n'] = (np.linalg.norm([c[f'{p}_{a}_n'] for a in 'xyz'])
                                        for p in ('force_cmd', 'force'))
        out.append((t, c))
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
    # tension and paid-out length, three instants: ~/tether/state effort and position
    tether = {t: m for t, m in logged[TETHER]}
    for t in _three(list(tether), outcome):
        assert _at(rec['/post/tension/tension_n'], t) == tether[t].effort[0]
        assert _at(rec['/post/paid_out/paid_out_m'], t) == tether[t].position[0]
    # the control in force, as ~/control/state logged it (not recomputed), three instants:
    # the winch setpoint asked and applied, the tension limit, |force| asked and applied, the
    # force limit and the mode (towing schedule, then the detumble law)
    control = dict(_control(logged))
    for t, mode in zip(_three(list(control), outcome), (TOWING, DETUMBLE, DETUMBLE)):
        c = control[t]
        assert _at(rec['/post/tension/setpoint_cmd_n'], t) == c['winch_setpoint_cmd_n']
        assert _at(rec['/post/tension/setpoint_n'], t) == c['winch_setpoint_n']
        assert _at(rec['/post/tension/limit_n'], t) == c['tension_limit_n'] == 30.0
        assert _at(rec['/post/force/commanded_n'], t) == pytest.approx(c['asked_n'], rel=1e-12)
        assert _at(rec['/post/force/applied_n'], t) == pytest.approx(c['applied_n'], rel=1e-12)
        assert _at(rec['/post/force/limit_n'], t) == c['max_force_n'] == 40.0
        assert _at(rec['/post/mode/control'], t) == c['mode'] == mode
    # (tether.tension_limit_n, chaser.max_force_n: the bag's configuration, the default's)
    assert control[_three(list(control), outcome)[2]]['applied_n'] > 0.0  # the law thrusts
    assert rec['/post/mode/changes']['TextLog:text'] == [[m] for m in (
        'brake', 'towing', 'detumble')]
    modes = {v for (v,) in rec['/post/mode/control']['Scalars:scalars']}
    assert modes == {c['mode'] for c in control.values()} == {BRAKE, TOWING, DETUMBLE}
    # (no GNC node commanded here: never external)
    # what a single tether does not reach, as ~/metrics logged it (from the line's closing;
    # three instants after it): the rate about the centre-to-bridle axis and the two shares
    for t in _three(sorted(metrics), outcome):
        for path, key in (('/post/rate/axial_rate_deg_s', 'target_axial_rate_deg_s'),
                          ('/post/momentum/along_line', 'momentum_along_line'),
                          ('/post/momentum/along_bridle_axis', 'momentum_along_bridle_axis')):
            assert _at(rec[path], t) == metrics[t][key] >= 0.0, (path, t)
    # from the first ~/metrics logged at or after the closing (it goes out at metrics_rate_hz
    # of wall time, so whether one falls on the closing instant itself depends on the timing)
    first = min(t for t in metrics if t >= outcome['closed_s'] - 1e-9)
    assert min(rec['/post/rate/axial_rate_deg_s']['sim_time']) == pytest.approx(first, abs=1e-9)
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
    # the rate about the centre-to-bridle axis: ~/metrics' from the line's closing on
    axial = sorted((t, dict(zip(m.name, m.position))['target_axial_rate_deg_s'])
                   for t, m in logged[METRICS] if t >= report['outcome']['closed_s'] - 1e-9)
    x, y = series(rate)[2]
    np.testing.assert_array_equal(x, [t for t, _ in axial])
    np.testing.assert_array_equal(y, [v for _, v in axial])
    x, y = series(tension)[0]
    tether = [(t, m) for t, m in logged[TETHER] if t >= wrap]
    np.testing.assert_array_equal(x, [t for t, _ in tether])
    np.testing.assert_array_equal(y, [m.effort[0] for _, m in tether])
    control = [(t, c) for t, c in _control(logged) if t >= wrap]  # as tether: every message
    for (x, y), key in zip(series(tension)[1:], ('winch_setpoint_cmd_n', 'winch_setpoint_n',
                                                 'tension_limit_n'), strict=True):
        np.testing.assert_array_equal(x, [t for t, _ in control])
        np.testing.assert_array_equal(y, [c[key] for _, c in control])
    x, y = series(separation)[0]
    metrics = {t: dict(zip(m.name, m.position))['chaser_distance_m'] for t, m in logged[METRICS]}
    np.testing.assert_allclose(y, [metrics[t] for t in x], rtol=1e-12)
    for (x, y), key in zip(series(thrust), ('asked_n', 'applied_n', 'max_force_n'),
                           strict=True):
        np.testing.assert_array_equal(x, [t for t, _ in control])
        np.testing.assert_allclose(y, [c[key] for _, c in control], rtol=1e-12)
    assert series(thrust)[1][1].max() > 0.0  # the law thrusts


# the law asks (1 + m_c / m_t) T_0 along the line, about 14 N in the default mission (14.1 to
# 14.6 N measured over 7.7-8.5 s of this run): a 12 N limit clips it from the law's start
CLIPPED_LIMIT_N = 12.0


def test_a_clipped_force_shows_asked_above_applied(tmp_path, drawn):
    """With chaser.max_force_n below what the law asks, the replay's and the figure's force
    series are the bag's: asked above applied, applied at the limit."""
    bag = tmp_path / 'run'
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--mcap',
                           str(bag), '--set', 'solver.duration_s=8.5',
                           '--set', f'chaser.max_force_n={CLIPPED_LIMIT_N}'],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    control = _control(_decoded(bag))
    clipped = [(t, c) for t, c in control if c['asked_n'] > CLIPPED_LIMIT_N]
    assert len(clipped) > 10  # the law's 0.8 s
    for _, c in clipped:
        assert c['applied_n'] == pytest.approx(CLIPPED_LIMIT_N, rel=1e-12)
    rp.replay(bag, save=tmp_path / 'run.rrd')
    rec, _ = _rrd(tmp_path / 'run.rrd')
    for t, c in (clipped[0], clipped[len(clipped) // 2], clipped[-1]):
        assert _at(rec['/post/force/commanded_n'], t) == pytest.approx(c['asked_n'], rel=1e-12)
        assert _at(rec['/post/force/applied_n'], t) == pytest.approx(CLIPPED_LIMIT_N, rel=1e-12)
        assert _at(rec['/post/force/limit_n'], t) == CLIPPED_LIMIT_N
    plot_log(bag, tmp_path)
    thrust = visible_axes(drawn['post_capture.png'])[3]
    (x, asked), (_, applied), (_, limit) = series(thrust)
    k = np.searchsorted(x, [t for t, _ in clipped])
    np.testing.assert_allclose(asked[k], [c['asked_n'] for _, c in clipped], rtol=1e-12)
    np.testing.assert_allclose(applied[k], CLIPPED_LIMIT_N, rtol=1e-12)
    assert np.all(limit == CLIPPED_LIMIT_N)
