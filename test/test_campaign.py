"""Sweeps and Monte Carlo campaigns: tables equal single runs, worker-count independence,
resumption, clear errors, the report."""
import json
import subprocess
import sys

import numpy as np
import pytest

from tethernet_ros.capture.simulation import ensemble_seeds, simulate
from tethernet_ros.config import ConfigError, dump_params_file, load_config
from tethernet_ros.rehearsal.campaign import (
    batch_size,
    completed,
    draw,
    parse_spec,
    run_campaign,
    run_one,
    summarise,
    wilson,
)
from tethernet_ros.rehearsal.report import write_report
from tethernet_ros.rehearsal.sweep import parse_vary, run_sweep

from conftest import CONFIG_DIR, series, visible_axes

CAMPAIGN = CONFIG_DIR / 'campaign.yaml'
SHORT = ['solver.duration_s=3']  # the machinery, not the outcome: 3 s runs


def test_sweep_rows_equal_single_runs(paper_config_path, tmp_path, drawn):
    cfg = load_config(paper_config_path)
    rows = run_sweep(cfg, parse_vary(['launch.speed_mps=25,35']), ensemble=2, seed=3,
                     out=tmp_path)
    assert [r['launch.speed_mps'] for r in rows] == [25.0, 35.0]
    first_seed = []  # the curves drawn: each point's first seed
    for row in rows:
        point = cfg.replace(**{'launch.speed_mps': row['launch.speed_mps']})
        runs = [simulate(point, seed=s) for s in ensemble_seeds(3, 2)]
        areas = [r.summary()['max_area_m2'] for r in runs]
        assert row['max_area_m2'] == pytest.approx(sum(areas) / 2, rel=1e-12)
        first_seed.append(runs[0])
    assert rows[0]['peak_pressure_mpa'] < rows[1]['peak_pressure_mpa']
    table = (tmp_path / 'sweep.md').read_text().splitlines()
    assert len(table) == 2 + len(rows)
    assert (tmp_path / 'sweep.csv').read_text().count('\n') == 1 + len(rows)
    # Figs. 17/19: area and launch distance against time, one curve per sweep point
    area_ax, distance_ax = visible_axes(drawn['sweep_curves.png'])
    for ax, key in ((area_ax, 'area_m2'), (distance_ax, 'launch_distance_m')):
        curves = series(ax)
        assert len(curves) == len(rows)
        for (t, y), run in zip(curves, first_seed, strict=True):
            np.testing.assert_array_equal(t, run.time_s)
            np.testing.assert_array_equal(y, run.series[key])
        assert ax.get_xlim()[0] <= 0.0 and ax.get_xlim()[1] >= first_seed[0].time_s[-1]
    assert [t.get_text() for t in area_ax.get_legend().get_texts()] == [
        'launch.speed_mps=25.0', 'launch.speed_mps=35.0']


def test_the_shipped_campaign_flies_the_whole_default_mission():
    spec = parse_spec(CAMPAIGN)
    assert spec.config.flat() == load_config(CONFIG_DIR / 'default.yaml').flat()
    assert spec.config.solver.duration_s == 180.0 and spec.config.detumble.enabled
    assert spec.runs == 200 and {d.key for d in spec.dispersions} == {
        'launch.block_mass_kg', 'launch.speed_mps', 'launch.angle_deg', 'pointing_deg',
        'target.spin_rate_deg_s', 'target.spin_axis_x', 'target.spin_axis_y',
        'target.distance_m'}


def test_runs_are_drawn_from_their_own_seed():
    spec = parse_spec(CAMPAIGN, runs=5, seed=7, overrides=SHORT)
    assert draw(spec, 3) == draw(spec, 3)
    assert draw(spec, 3) != draw(spec, 4)
    params = draw(spec, 2)
    assert len(params['blocks']['launch.block_mass_kg']) == 10
    assert all(0.15 <= m <= 0.19 for m in params['blocks']['launch.block_mass_kg'])
    assert 10.0 <= params['overrides']['target.spin_rate_deg_s'] <= 20.0


@pytest.fixture(scope='module')
def short_spec():
    return parse_spec(CAMPAIGN, runs=20, seed=11, overrides=SHORT)


def test_campaign_same_results_on_one_and_two_workers(short_spec, tmp_path):
    one = run_campaign(short_spec, tmp_path / 'one', workers=1)
    two = run_campaign(short_spec, tmp_path / 'two', workers=2)
    assert one == two and one['runs'] == 20
    rows_one = completed(tmp_path / 'one' / 'results.jsonl')
    rows_two = completed(tmp_path / 'two' / 'results.jsonl')
    assert rows_one == rows_two
    lo, hi = one['capture_probability_95ci']
    assert lo <= one['capture_probability'] <= hi
    assert sum(one['outcomes'].values()) == 20


def test_a_campaign_row_is_what_simulate_records_for_the_run(short_spec):
    # run_one records only the positions: its indices and outcome are simulate's, bit for bit
    params = draw(short_spec, 4)
    row = run_one(dump_params_file(short_spec.config), params)
    blocks = params['blocks']
    summary = simulate(short_spec.config.replace(**params['overrides']),
                       seed=params['stowed_seed'], block_mass_kg=blocks['launch.block_mass_kg'],
                       block_speed_mps=blocks['launch.speed_mps']).summary()
    assert row['indices'] == {k: summary[k] for k in row['indices']}
    assert row['outcome'] == summary['outcome'] and row['outcome']['blocks_behind_max'] > 0


def test_runs_are_batched_while_every_worker_keeps_tasks():
    assert batch_size(200, 2) == 4  # at most 4 runs a task
    assert batch_size(24, 2) == 3   # 8 tasks: 4 per worker
    assert batch_size(6, 2) == 1
    assert batch_size(5, 0) == 1    # a cluster with no worker yet


def test_interrupted_campaign_resumes_without_repeating_or_losing(tmp_path):
    spec = parse_spec(CAMPAIGN, runs=6, seed=5, overrides=SHORT)
    full = run_campaign(spec, tmp_path / 'full', workers=2)
    part = tmp_path / 'part'
    part.mkdir()
    lines = (tmp_path / 'full' / 'results.jsonl').read_text().splitlines()
    # as if killed: three finished rows and a half-written one
    (part / 'results.jsonl').write_text('\n'.join(lines[:3]) + '\n' + lines[3][:40])
    resumed = run_campaign(spec, part, workers=2)
    assert resumed == full
    indices = [json.loads(row)['index'] for row in (part / 'results.jsonl').read_text().splitlines()
               if row.startswith('{') and row.endswith('}')]
    assert sorted(indices) == list(range(6))


@pytest.mark.parametrize('body, fragment', [
    ('launch.speed_mps: {distribution: gauss, sd: 1}', 'must be normal or uniform'),
    ('launch.speed_mps: {distribution: normal}', 'needs sd > 0'),
    ('launch.speed_mps: {distribution: uniform, min: 5}', 'finite min < max'),
    ('launch.speed: {distribution: normal, sd: 1}', 'not a numeric config key'),
    ('launch.speed_mps: {distribution: normal, sd: 1, max: 900}', 'allowed [0, 500]'),
    ('launch.angle_deg: {distribution: normal, sd: 1, per_block: true}', 'only for'),
])
def test_bad_dispersion_spec_is_a_clear_error(tmp_path, body, fragment):
    path = tmp_path / 'bad.yaml'
    nominal = (CONFIG_DIR / 'default.yaml').read_text()
    path.write_text(nominal + f'\ntethernet_campaign:\n  dispersions:\n    {body}\n')
    with pytest.raises(ConfigError) as err:
        parse_spec(path)
    assert fragment in str(err.value)
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'campaign', '--config',
                           str(path), '--runs', '2'], capture_output=True, text=True)
    assert proc.returncode == 2 and fragment in proc.stderr and 'Traceback' not in proc.stderr


def test_report_from_a_campaign_and_a_sweep(tmp_path, paper_config_path, drawn, capsys):
    from tethernet_ros.cli.main import main
    run_campaign(parse_spec(CAMPAIGN, runs=3, seed=2, overrides=SHORT), tmp_path, workers=1)
    rows = run_sweep(load_config(paper_config_path),
                     parse_vary(['launch.block_mass_kg=0.15,0.19']), ensemble=1, seed=0,
                     out=tmp_path)
    assert main(['report', str(tmp_path)]) == 0, capsys.readouterr().err
    md = (tmp_path / 'report.md').read_text()
    assert 'capture probability' in md and 'Parameter sweep' in md and 'trade_off.png' in md
    assert '<table' in (tmp_path / 'report.html').read_text()
    # the trade-off: one point per sweep row, max area against the total recoil impulse
    (ax,) = visible_axes(drawn['trade_off.png'])
    ((recoil, area),) = series(ax)
    np.testing.assert_array_equal(recoil, [r['recoil_impulse_total_ns'] for r in rows])
    np.testing.assert_array_equal(area, [r['max_area_m2'] for r in rows])
    assert recoil[0] < recoil[1]  # heavier blocks, more recoil at the same speed
    # the towed phase of the three runs: their residual rates, in the table and the figure
    runs = list(completed(tmp_path / 'results.jsonl').values())
    rates = [r['outcome']['residual_rate_deg_s'] for r in runs]
    assert f'| residual_rate_deg_s | {np.median(rates):.3f} |' in md
    # net_asleep_share: a row exactly when the runs' outcomes have the key
    assert ('| net_asleep_share |' in md) == any('net_asleep_share' in r['outcome'] for r in runs)
    assert sum(p.get_height() for p in visible_axes(drawn['campaign.png'])[2].patches) == 3


def test_campaign_on_an_existing_cluster_via_scheduler(tmp_path):
    """`--scheduler tcp://...`: a cluster the user already runs (here one on 127.0.0.1)."""
    from dask.distributed import LocalCluster
    spec = parse_spec(CAMPAIGN, runs=3, seed=13, overrides=SHORT)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address='127.0.0.1:0', silence_logs=40) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        remote = run_campaign(spec, tmp_path / 'remote', scheduler=cluster.scheduler_address)
    local = run_campaign(spec, tmp_path / 'local', workers=1)
    assert remote == local


def test_capture_probability_counts_only_secured_runs():
    def row(i, res):
        return {'index': i, 'outcome': {'result': res}, 'overrides': {}, 'blocks': {},
                'stowed_seed': i, 'indices': dict.fromkeys(
                    ('max_long_side_m', 'max_short_side_m', 'max_area_m2',
                     'deployment_distance_m'), 1.0)}
    rows = [row(0, 'secured'), row(1, 'captured'), row(2, 'released'), row(3, 'secured')]
    report = summarise(rows)
    assert report['secured'] == 2 and report['capture_probability'] == 0.5
    assert [r['index'] for r in report['failed_runs']] == [1, 2]


def _towed_row(i, residual, detumbled, closest, asleep):
    outcome = {'result': 'secured', 'residual_rate_deg_s': residual, 'detumbled_s': detumbled,
               'closest_approach_m': closest,
               'closest_approach_unsafe': closest < 20.0}  # chaser.safe_distance_m
    if asleep is not None:
        outcome['net_asleep_share'] = asleep
    return {'index': i, 'outcome': outcome, 'overrides': {}, 'blocks': {}, 'stowed_seed': i,
            'indices': dict.fromkeys(('max_long_side_m', 'max_short_side_m', 'max_area_m2',
                                      'deployment_distance_m'), 1.0)}


@pytest.mark.parametrize('asleep', [True, False])
def test_report_gives_the_towed_phase_of_the_runs(tmp_path, drawn, asleep):
    """Ten runs built by hand: residual rates 1 to 10 deg/s (out of order), four detumbled
    (100 to 160 s), two chasers within the 20 m safe distance; with or without the share
    asleep (an outcome key only a towing model has)."""
    rates = [7.0, 2.0, 10.0, 5.0, 1.0, 9.0, 3.0, 6.0, 8.0, 4.0]
    detumbled = [100.0, None, None, 120.0, None, 140.0, None, 160.0, None, None]
    closest = [40.0, 15.0, 38.0, 39.0, 18.0, 41.0, 42.0, 40.5, 39.5, 38.5]
    rows = [_towed_row(i, r, d, c, 0.05 * i if asleep else None)
            for i, (r, d, c) in enumerate(zip(rates, detumbled, closest, strict=True))]
    (tmp_path / 'results.jsonl').write_text(''.join(json.dumps(r) + '\n' for r in rows))
    report = summarise(rows)
    (tmp_path / 'campaign.json').write_text(json.dumps(report))
    towed = report['detumble']
    # numpy's linear percentiles of 1..10: p10 = 1 + 0.9, p90 = 9 + 0.1
    rate = towed['residual_rate_deg_s']
    assert (rate['median'], rate['p10'], rate['p90'], rate['min'], rate['max'],
            rate['count']) == pytest.approx((5.5, 1.9, 9.1, 1.0, 10.0, 10))
    assert towed['detumbled_runs'] == 4 and towed['detumbled_fraction'] == 0.4
    assert towed['detumbled_fraction_95ci'] == pytest.approx(wilson(4, 10))
    assert towed['detumbled_s']['median'] == 130.0 and towed['detumbled_s']['count'] == 4
    assert towed['closest_approach_m']['min'] == 15.0 and towed['unsafe_approach_runs'] == 2
    assert (towed['net_asleep_share'] is not None) == asleep
    write_report(tmp_path)
    md = (tmp_path / 'report.md').read_text()
    assert '| residual_rate_deg_s | 5.500 | 1.900 | 9.100 | 1.000 | 10.000 | 10 |' in md
    assert '| detumbled_s | 130.000 | 106.000 | 154.000 | 100.000 | 160.000 | 4 |' in md
    assert '| closest_approach_m | 39.250 |' in md
    assert '4 of 10 runs, fraction **0.400** (95 % Wilson interval 0.168 to 0.687)' in md
    assert 'chaser.safe_distance_m: 2 of 10 runs' in md
    # shares 0, 0.05, ..., 0.45: median 0.225
    assert ('| net_asleep_share | 0.225 |' in md) == asleep
    assert ('net_asleep_share' in md) == asleep
    # the residual-rate histogram: every run once, over their range
    _outcomes, _areas, histogram = visible_axes(drawn['campaign.png'])
    bars = histogram.patches
    assert sum(b.get_height() for b in bars) == 10
    assert bars[0].get_x() == 1.0
    assert bars[-1].get_x() + bars[-1].get_width() == pytest.approx(10.0, rel=1e-12)


def test_sweep_over_closing_delay_and_winch_speed(tmp_path, drawn):
    cfg = load_config(CONFIG_DIR / 'default.yaml',
                      ['closing.trigger=delay', 'solver.duration_s=2.5'])
    rows = run_sweep(cfg, parse_vary(['closing.delay_s=0,0.5', 'closing.reel_speed_mps=2,5'],
                                     cfg), ensemble=1, seed=0, out=tmp_path)
    assert [(r['closing.delay_s'], r['closing.reel_speed_mps']) for r in rows] == [
        (0.0, 2.0), (0.0, 5.0), (0.5, 2.0), (0.5, 5.0)]
    for r in rows:
        assert r['capture_probability'] in (0.0, 1.0)
        assert sum(r['outcomes'].values()) == 1
        lo, hi = r['capture_probability_95ci']
        assert lo <= r['capture_probability'] <= hi
    starts = {r['closing.delay_s']: r['closing_start_s'] for r in rows}
    assert starts[0.5] - starts[0.0] == pytest.approx(0.5, abs=0.02)
    # the towed phase's means, the axial rate beside the residual rate (None here: in 2.5 s
    # the line does not close, at 5.4 s at the earliest)
    keys = list(rows[0])
    assert keys[keys.index('residual_rate_deg_s') + 1] == 'axial_rate_deg_s'
    assert all(r['axial_rate_deg_s'] is None and r['closed_s'] is None for r in rows)
    # one curve per winch speed, capture probability against the delay with its Wilson
    # interval as error bars, on [0, 1]
    (ax,) = visible_axes(drawn['capture_probability.png'])
    assert len(ax.containers) == 2
    for bars, speed in zip(ax.containers, (2.0, 5.0), strict=True):
        group = [r for r in rows if r['closing.reel_speed_mps'] == speed]
        line, _caps, (ranges,) = bars.lines
        np.testing.assert_array_equal(line.get_xdata(), [0.0, 0.5])
        np.testing.assert_array_equal(line.get_ydata(), [r['capture_probability'] for r in group])
        spans = [segment[:, 1] for segment in ranges.get_segments()]
        np.testing.assert_allclose(spans, [r['capture_probability_95ci'] for r in group])
    assert ax.get_ylim() == (-0.05, 1.05)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        'closing.reel_speed_mps=2', 'closing.reel_speed_mps=5']
    assert 'capture_probability' in (tmp_path / 'sweep.md').read_text()
