"""Launcher interior ballistics (eq. 20) against an independent solver, recoil (eq. 22)."""
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tethernet_ros.config import load_config
from tethernet_ros.rehearsal.ballistics import (
    fire,
    launcher_from_config,
    pressure,
    propellant_for_speed,
    recoil_impulse,
    summary,
)

from conftest import series, visible_axes


def test_integrator_matches_scipy_on_the_same_equations():
    L = launcher_from_config(load_config())
    omega = 0.7e-3
    ours = fire(L, omega)

    def rhs(t, y):
        z, v, x = y
        p = max(pressure(L, omega, min(z, 1.0), v, x), 0.0)
        dz = L.burn_rate * p ** L.n if z < 1.0 else 0.0
        moving = v > 0 or x > 0 or p >= L.shot_start_pa
        return [dz, L.s_m2 * p / (L.phi * L.m_kg) if moving else 0.0, v if moving else 0.0]

    muzzle = lambda t, y: y[2] - L.travel_m  # noqa: E731
    muzzle.terminal = True
    ref = solve_ivp(rhs, (0, 1.0), [L.ignition_z, 0, 0], method='LSODA', events=muzzle,
                    rtol=1e-9, atol=[1e-12, 1e-9, 1e-12], max_step=2e-5, dense_output=True)
    t_muzzle = ref.t_events[0][0]
    assert ours.time_in_bore_s == pytest.approx(t_muzzle, rel=1e-3)
    assert ours.muzzle_speed_mps == pytest.approx(ref.y_events[0][0][1], rel=1e-3)
    grid = np.linspace(0, t_muzzle, 400)
    ref_p = [max(pressure(L, omega, min(z, 1.0), v, x), 0.0) for z, v, x in ref.sol(grid).T]
    assert ours.peak_pressure_pa == pytest.approx(max(ref_p), rel=5e-3)


def test_pressure_rise_before_shot_start_is_the_closed_form():
    """At rest (v = l = 0) with psi = Z and n = 1: p = C Z, dZ/dt = b p, so
    p(t) = C Z0 exp(b C t), C = f omega / (S l_psi): the blocks start when p reaches p_start."""
    L = launcher_from_config(load_config())
    omega = 0.6e-3
    shot = fire(L, omega)
    c = L.force_j_kg * omega / (L.s_m2 * L.l_psi_m)
    t_start = math.log(L.shot_start_pa / (c * L.ignition_z)) / (L.burn_rate * c)
    k = int(np.nonzero(shot.travel_m > 0)[0][0])
    assert shot.time_s[k - 1] <= t_start + 1e-5 and shot.time_s[k] >= t_start - 1e-5
    early = shot.time_s < 0.9 * t_start
    np.testing.assert_allclose(shot.pressure_pa[early],
                               c * L.ignition_z * np.exp(L.burn_rate * c * shot.time_s[early]),
                               rtol=1e-6)


def test_baseline_is_sized_to_the_paper():
    result, shot = summary(load_config())
    assert result['muzzle_speed_mps'] == pytest.approx(30.0, abs=0.01)
    assert result['peak_pressure_mpa'] == pytest.approx(2.9, abs=0.15)
    assert result['recoil_impulse_total_ns'] == pytest.approx(49.0, abs=0.05)


def test_recoil_is_eq_22():
    per_block, total = recoil_impulse(0.15, 30.0, 16.0)
    assert per_block == pytest.approx(0.15 * 30.0 * math.cos(math.radians(16.0)))
    assert per_block == pytest.approx(4.3, abs=0.05)  # the paper's printed figure
    assert total == pytest.approx(10 * per_block)


@pytest.mark.parametrize('key, values', [('launch.block_mass_kg', (0.15, 0.17, 0.19)),
                                         ('launch.speed_mps', (20.0, 30.0, 40.0))])
def test_pressure_and_recoil_grow_with_mass_and_speed(key, values):
    rows = [summary(load_config(overrides=[f'{key}={v}']))[0] for v in values]
    for name in ('peak_pressure_mpa', 'recoil_impulse_total_ns', 'propellant_mass_g'):
        got = [r[name] for r in rows]
        assert got[0] < got[1] < got[2], (name, got)


def test_cli_json_and_figure(tmp_path, drawn, capsys):
    """The command's JSON and its figure: pressure (MPa) and block speed (m/s) against the
    time in the bore (ms), their peaks the JSON's peak pressure and muzzle speed."""
    from tethernet_ros.cli.main import main
    assert main(['ballistics', '--json', '--out', str(tmp_path),
                 '--set', 'launch.block_mass_kg=0.15']) == 0
    out = json.loads(capsys.readouterr().out)
    assert {'propellant_mass_g', 'peak_pressure_mpa', 'muzzle_speed_mps', 'time_in_bore_ms',
            'recoil_impulse_per_block_ns', 'recoil_impulse_total_ns'} <= set(out)
    assert (tmp_path / 'pressure_curve.png').is_file()
    pressure_ax, speed_ax = visible_axes(drawn['pressure_curve.png'])  # one panel and its twin
    ((t_ms, p_mpa),), ((t2_ms, v_mps),) = series(pressure_ax), series(speed_ax)
    np.testing.assert_array_equal(t_ms, t2_ms)
    assert t_ms[0] == 0.0 and t_ms[-1] == pytest.approx(out['time_in_bore_ms'], rel=1e-3)
    assert p_mpa.max() == pytest.approx(out['peak_pressure_mpa'], rel=1e-3)
    assert v_mps[0] == 0.0 and v_mps[-1] == pytest.approx(out['muzzle_speed_mps'], rel=1e-3)
    assert pressure_ax.get_ylim()[1] >= p_mpa.max() and speed_ax.get_ylim()[1] >= v_mps.max()


def test_too_little_propellant_is_a_clear_error():
    from tethernet_ros.errors import ModelError
    L = launcher_from_config(load_config())
    with pytest.raises(ModelError, match='too little propellant'):
        fire(L, 1e-7, t_max_s=0.05)
    assert propellant_for_speed(L, 10.0).muzzle_speed_mps == pytest.approx(10.0, abs=0.01)
