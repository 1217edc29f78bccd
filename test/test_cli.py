"""The `tethernet simulate` command: JSON contract, outputs, progress, exit codes."""
import csv
import json
import os
import subprocess
import sys

import pytest

from conftest import CONFIG_DIR, series, visible_axes

REQUIRED = ['max_long_side_m', 'max_short_side_m', 'max_area_m2', 'time_of_max_area_s',
            'deployment_distance_m', 'shape_preserving_m', 'min_area_after_max_m2',
            'peak_tension_n', 'fig9_tension_n', 'fig9_tension_time_s', 'stable_dt_s', 'dt_s',
            'elements', 'wall_s']


def _run(*args, **kw):
    return subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', *args],
                          capture_output=True, text=True, **kw)


def test_json_single_run_has_the_contract_keys():
    proc = _run('--config', str(CONFIG_DIR / 'paper_deployment.yaml'), '--json',
                '--set', 'solver.duration_s=2.5')
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(REQUIRED) <= set(out)
    assert set(out['peak_tension_n']) == set(out['fig9_tension_n']) == {'main', 'side', 'towing'}
    assert all(out['fig9_tension_n'][k] <= out['peak_tension_n'][k] for k in out['peak_tension_n'])
    assert out['elements'] == 440 and 0 < out['dt_s'] <= out['stable_dt_s']
    assert len(out['shape_preserving_m']) == 2


def test_json_ensemble_gives_statistics(tmp_path, drawn, capsys):
    from tethernet_ros.cli.main import main
    assert main(['simulate', '--config', str(CONFIG_DIR / 'paper_deployment.yaml'), '--json',
                 '--ensemble', '3', '--seed', '5', '--out', str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['ensemble'] == 3 and len(out['seeds']) == 3
    for key in ('max_area_m2', 'deployment_distance_m', 'wall_s'):
        assert set(out[key]) >= {'mean', 'sd', 'min', 'max'}
        assert out[key]['min'] <= out[key]['mean'] <= out[key]['max']
    assert set(out['peak_tension_n']['main']) >= {'mean', 'sd', 'min', 'max'}
    assert set(out['fig9_tension_time_s']['side']) >= {'mean', 'sd', 'min', 'max'}
    # Fig. 15: four panels against time, one curve per run (and the paper's deployment
    # point on the first); the area panel's curves peak at the ensemble's max areas
    panels = visible_axes(drawn['fig15_deployment.png'])
    assert [ax.get_ylabel() for ax in panels] == [
        'launch distance (m)', 'long side A-B (m)', 'short side C-D (m)',
        'deployment area (m$^2$)']
    assert [len(series(ax)) for ax in panels] == [3 + 1, 3, 3, 3]
    peaks = [y.max() for _, y in series(panels[3])]
    assert min(peaks) == out['max_area_m2']['min'] and max(peaks) == out['max_area_m2']['max']
    for ax in panels:
        t, _ = series(ax)[0]
        assert t[0] == 0.0 and t[-1] == pytest.approx(4.0, abs=0.01)  # 4 s, to a record step
        assert ax.get_xlim()[0] <= 0.0 and ax.get_xlim()[1] >= 4.0
    assert json.loads((tmp_path / 'summary.json').read_text()) == out
    tables = sorted(tmp_path.glob('timeseries_seed*.csv'))
    assert len(tables) == 3
    with tables[0].open() as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[0]['time_s']) == 0.0 and len(rows) > 300
    areas = [float(r['area_m2']) for r in rows]
    assert out['max_area_m2']['min'] * 0.999 <= max(areas) <= out['max_area_m2']['max'] * 1.001


def test_table_gives_each_kinds_fig9_tension_its_time_and_largest_sample():
    proc = _run('--config', str(CONFIG_DIR / 'paper_deployment.yaml'),
                '--set', 'solver.duration_s=2.5')
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    for kind, paper in (('main', '2.6'), ('side', '1.6'), ('towing', '4.5')):
        row = next(i for i, line in enumerate(lines) if line.startswith(f'tension {kind} (N)'))
        assert lines[row].endswith(f'{paper} (Fig. 9)')
        assert lines[row + 1].strip().startswith('at (s)')
        assert lines[row + 2].strip().startswith('largest sample (N)')


def test_progress_bar_goes_to_stderr_for_long_runs():
    """The bar appears after one second of work: this run takes several."""
    env = {**os.environ, 'TQDM_MININTERVAL': '0'}
    proc = _run('--config', str(CONFIG_DIR / 'paper_deployment.yaml'), '--json', '--set',
                'net.subdivisions=4', '--set', 'solver.duration_s=25', env=env)
    assert proc.returncode == 0, proc.stderr
    assert 'sim-s' in proc.stderr
    json.loads(proc.stdout)  # stdout stays one JSON object


def test_missing_config_file_is_a_clear_error(tmp_path):
    proc = _run('--config', str(tmp_path / 'nope.yaml'))
    assert proc.returncode == 2
    assert 'cannot read config' in proc.stderr and 'Traceback' not in proc.stderr


def test_a_surprising_config_warns_in_one_line_and_runs():
    proc = _run('--json', '--set', 'launch.speed_mps=5', '--set', 'solver.duration_s=0.3')
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if 'warning' in line]
    assert warnings and all(w.startswith('tethernet: warning: ') for w in warnings)
    assert any('the net cannot reach it' in w for w in warnings)
    assert json.loads(proc.stdout)['seed'] == 0


def test_from_log_takes_seed_and_set_on_top(tmp_path):
    log = tmp_path / 'run.mcap'
    short = ['--set', 'solver.duration_s=0.3', '--set', 'target.enabled=false']
    assert _run(*short, '--mcap', str(log)).returncode == 0
    again = _run('--from-log', str(log), '--seed', '4', '--set', 'launch.speed_mps=25', '--json')
    direct = _run(*short, '--seed', '4', '--set', 'launch.speed_mps=25', '--json')
    assert again.returncode == 0 and direct.returncode == 0, again.stderr + direct.stderr
    a, b = json.loads(again.stdout), json.loads(direct.stdout)
    assert a['seed'] == 4 and a['max_area_m2'] == b['max_area_m2']


def test_out_with_a_target_draws_the_capture_sequence(tmp_path, drawn, capsys):
    from tethernet_ros.cli.main import main
    from tethernet_ros.config import load_config
    from tethernet_ros.plots.figures import sequence_times
    assert main(['simulate', '--config', str(CONFIG_DIR / 'default.yaml'),
                 '--set', 'solver.duration_s=2.5', '--out', str(tmp_path)]) == 0
    assert 'fig1_sequence.png' in capsys.readouterr().out
    outcome = json.loads((tmp_path / 'summary.json').read_text())['outcome']
    # Fig. 14: side (x-z) and launcher (y-z) views of each snapshot, net and target drawn
    snapshots = visible_axes(drawn['fig14_snapshots.png'])
    columns = len(snapshots) // 2
    assert len(snapshots) == 2 * columns and columns >= 3
    assert [ax.get_xlabel() for ax in snapshots] == (['x (m), side view'] * columns
                                                     + ['y (m), from the launcher'] * columns)
    for ax in snapshots:
        assert ax.collections and ax.get_lines()  # tethers and the target's edges
    # Fig. 1: one side view per instant of the capture, titled with its time
    expected = sequence_times(2.5, outcome, load_config(CONFIG_DIR / 'default.yaml'))
    sequence = visible_axes(drawn['fig1_sequence.png'])
    assert [float(ax.get_title().split()[2]) for ax in sequence] == pytest.approx(
        [t for t, _ in expected], abs=0.01)
