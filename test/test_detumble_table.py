"""bench/detumble.py --markdown: the robustness table from result files (no runs)."""
import json
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / 'bench'))
import detumble  # noqa: E402


def _run(case, seed, residual, detumbled_s=None, axial=None):
    return {'case': case, 'seed': seed, 'result': 'secured', 'wing_strike': False,
            'residual_rate_deg_s': residual, 'detumbled_s': detumbled_s,
            'axial_rate_deg_s': axial, 'momentum_along_line_at_closing': 0.01,
            'momentum_along_bridle_axis_at_closing': 0.1, 'closest_approach_m': 40.0 + seed,
            'tether_peak_tension_n': 15.0 + seed}


def _write(path, overrides, runs):
    path.write_text(json.dumps({'overrides': overrides, 'runs': runs}))
    return path


def _rows(text):
    return [line.split(' | ') for line in text.splitlines()[2:]]


def test_one_row_per_case_and_rig_with_the_p90_judged_against_10_percent(tmp_path):
    one = _write(tmp_path / 'one.json', ['detumble.law=damping'],  # the mission's own law
                 [_run('spin 30 deg/s', 0, 2.0), _run('spin 30 deg/s', 1, 4.0, 120.0)])
    two = _write(tmp_path / 'two.json', ['tether.attachments=2'],
                 [_run('spin 30 deg/s', 0, 1.0, 100.0, 0.1),
                  _run('spin 30 deg/s', 1, 1.2, 110.0, 0.3)])
    rows = _rows(detumble.markdown([one, two]))
    assert [r[:3] for r in rows] == [['| spin 30 deg/s', 'one tether', '0-1'],
                                     ['| spin 30 deg/s', 'two attachments', '0-1']]
    # p90 by linear interpolation: 3.80 > 3.0 (10 % of 30 deg/s), 1.18 within it
    assert rows[0][5:9] == ['3.00 / 3.80 / 4.00', '3.00; no', '0/2', '1; 120.0']
    assert rows[1][5:10] == ['1.10 / 1.18 / 1.20', '3.00; yes', '2/2', '2; 105.0',
                             '0.20 / 0.30']
    assert rows[0][9] == '- / -'  # no axial rate recorded
    assert rows[1][-2:] == ['40.0', '16.0 |']


def test_a_seed_in_two_files_is_counted_once_and_must_agree(tmp_path):
    a = _write(tmp_path / 'a.json', [], [_run('base', 0, 1.4), _run('base', 1, 1.6)])
    b = _write(tmp_path / 'b.json', [], [_run('base', 0, 1.4), _run('base', 3, 1.0)])
    rows = _rows(detumble.markdown([a, b]))
    assert [r[2:4] for r in rows] == [['0 1 3', '3/3']]
    c = _write(tmp_path / 'c.json', [], [_run('base', 1, 1.7)])
    with pytest.raises(SystemExit, match='base seed 1 on one tether differs'):
        detumble.markdown([a, c])
