"""The built-in detumble controller (issue 19, item 4): its law's parts, its refusal without
closing, and the outcome keys' rules. The detumbling itself: test_hold.py."""
import numpy as np
import pytest

from tethernet_ros.capture.detumble_outcome import (
    ENVELOPE_S,
    axial_rate_deg_s,
    momentum_shares,
    out_of_reach,
    rate_envelope,
    reach_outcome,
)
from tethernet_ros.capture.run import CaptureRun
from tethernet_ros.config import load_config
from tethernet_ros.control.detumble import detumble_command, lever_offset_m
from tethernet_ros.control.law import DetumbleLaw, TwoPointLaw, builtin_law
from tethernet_ros.control.sense import Sense, line_and_swing
from tethernet_ros.errors import ConfigError, ConfigWarning

MISSION = 'config/default.yaml'


def sense(omega=(0.0, 0.0, 0.2), chaser=(-40.0, 0.0, 0.0), bridle=(-1.0, 0.0, 0.0),
          momentum=None, chaser_v=(0.0, 0.0, 0.0), chaser_omega=(0.0, 0.0, 0.0),
          target_v=(0.0, 0.0, 0.0)):
    """The target at the origin, the spool 0.75 m along +x (the spool face's normal) from the
    chaser's centre; masses 1500 and 500 kg, the chaser's inertia 187.5 kg m^2."""
    omega = np.array(omega, float)
    chaser = np.array(chaser, float)
    return Sense(np.zeros(3), np.array(target_v, float), omega,
                 1000.0 * omega if momentum is None else np.array(momentum, float),
                 chaser, np.array(chaser_v, float), np.array(chaser_omega, float),
                 chaser + [0.75, 0, 0],
                 np.array([1.0, 0, 0]), np.array(bridle, float), 1500.0, 500.0, 187.5)


def test_the_swing_is_the_bridle_speed_toward_the_chaser():
    # spin about z, bridle at -x: omega x r = (0, -0.2, 0); the line along -x: no swing
    u, swing = line_and_swing(sense())
    assert np.allclose(u, [-1, 0, 0]) and swing == pytest.approx(0.0, abs=1e-15)
    # bridle off the line at +y: the rotation moves it along -x, toward the chaser
    _, swing = line_and_swing(sense(bridle=(0.0, 1.0, 0.0)))
    assert swing > 0.0


def test_the_winch_pulls_hard_while_the_bridle_swings_away_and_eases_as_it_comes_back():
    cfg = load_config(MISSION)
    d = cfg.detumble
    toward = detumble_command(cfg, sense(bridle=(0.0, 1.0, 0.0)), 40.0)
    away = detumble_command(cfg, sense(omega=(0, 0, -0.2), bridle=(0.0, 1.0, 0.0)), 40.0)
    assert toward.winch_tension_n == d.mean_tension_n - d.tension_swing_n
    assert away.winch_tension_n == d.mean_tension_n + d.tension_swing_n
    # the power on the body's rotation T s is negative on both halves' balance
    assert toward.winch_tension_n * 1.0 + away.winch_tension_n * -1.0 < 0.0
    # inside the proportional band |s| < s_ref (0.02 m/s): the chaser and the bridle both at
    # y = 1 put the line along -x exactly and r = (0, 1, 0), so s = u . (omega x r) = omega_z
    assert d.swing_speed_mps == 0.02
    half = detumble_command(cfg, sense(omega=(0, 0, 0.01), chaser=(-40.0, 1.0, 0),
                                       bridle=(0.0, 1.0, 0.0)), 40.0)
    assert half.winch_tension_n == pytest.approx(15.5 - 14.0 * 0.5)  # 8.5 N
    back = detumble_command(cfg, sense(omega=(0, 0, -0.005), chaser=(-40.0, 1.0, 0),
                                       bridle=(0.0, 1.0, 0.0)), 40.0)
    assert back.winch_tension_n == pytest.approx(15.5 + 14.0 * 0.25)  # 19 N


def test_the_thrust_matches_the_mean_tension_and_holds_the_separation():
    cfg = load_config(MISSION)
    held = detumble_command(cfg, sense(omega=(0, 0, 0)), 40.0)
    expected = (1 + 500.0 / 1500.0) * cfg.detumble.mean_tension_n
    assert np.allclose(held.force_n, [-expected, 0, 0])
    closer = detumble_command(cfg, sense(omega=(0, 0, 0), chaser=(-35.0, 0, 0)), 40.0)
    assert -closer.force_n[0] > expected  # too close: thrust harder away


def test_the_law_interface_holds_the_separation_of_its_first_sense():
    """DetumbleLaw (control/law.py, what CaptureRun and the example node fly) is
    detumble_command at the centres' distance of the first Sense it gets, kept after."""
    cfg = load_config(MISSION)
    law = DetumbleLaw(cfg)
    first = law.command(sense(omega=(0, 0, 0)))  # the centres 40 m apart
    assert law.separation_ref_m == 40.0
    assert np.array_equal(first.force_n, detumble_command(cfg, sense(omega=(0, 0, 0)),
                                                          40.0).force_n)
    closer = law.command(sense(omega=(0, 0, 0), chaser=(-35.0, 0, 0)))  # still held at 40 m
    assert law.separation_ref_m == 40.0
    assert np.array_equal(closer.force_n, detumble_command(
        cfg, sense(omega=(0, 0, 0), chaser=(-35.0, 0, 0)), 40.0).force_n)
    assert isinstance(builtin_law(cfg), DetumbleLaw) and not isinstance(builtin_law(cfg),
                                                                        TwoPointLaw)
    two = load_config(MISSION, ['tether.attachments=2'])
    assert isinstance(builtin_law(two), TwoPointLaw)


def test_the_separation_damping_opposes_the_relative_velocity():
    """At d_ref (no position error, no spin: H = 0, the line is the separation's direction
    -x), F = (1 + 500/1500) 15.5 e_sep - m_c c v_rel with c = 0.15 /s, m_c = 500 kg: 75 N
    per m/s of relative velocity, against it."""
    cfg = load_config(MISSION)
    assert cfg.detumble.hold_damping_per_s == 0.15 and cfg.detumble.mean_tension_n == 15.5
    mean = 4.0 / 3.0 * 15.5
    going = detumble_command(cfg, sense(omega=(0, 0, 0), chaser_v=(-0.1, 0.2, 0)), 40.0)
    assert np.allclose(going.force_n, [-mean + 7.5, -15.0, 0.0])  # moving away: less thrust
    coming = detumble_command(cfg, sense(omega=(0, 0, 0), chaser_v=(0.1, 0, 0)), 40.0)
    assert np.allclose(coming.force_n, [-mean - 7.5, 0.0, 0.0])  # closing in: more
    together = detumble_command(cfg, sense(omega=(0, 0, 0), chaser_v=(0.1, 0.2, 0),
                                           target_v=(0.1, 0.2, 0)), 40.0)
    assert np.allclose(together.force_n, [-mean, 0.0, 0.0])  # the relative velocity only


def test_the_torque_turns_the_spool_face_to_the_bridle_and_damps_the_rotation():
    """The torque I (k a x (-u) - c omega_c), a the spool face's normal; I = 187.5 kg m^2,
    k = 0.05 /s^2, c = 0.5 /s."""
    cfg = load_config(MISSION)
    d = cfg.detumble
    assert (d.attitude_gain_per_s2, d.attitude_damping_per_s) == (0.05, 0.5)
    # spool at (-21, -15, 0), bridle at (-1, 0, 0): -u = (0.8, 0.6, 0); the face's normal
    # +x turned toward it about +z: a x (-u) = (0, 0, 0.6)
    turn = detumble_command(cfg, sense(omega=(0, 0, 0), chaser=(-21.75, -15.0, 0)), 40.0)
    assert np.allclose(turn.torque_nm, [0.0, 0.0, 187.5 * 0.05 * 0.6])  # 5.625 N m
    # the face on the line (-u = +x = a): the damping alone, against the rotation
    damp = detumble_command(cfg, sense(omega=(0, 0, 0), chaser_omega=(0.1, 0, -0.2)), 40.0)
    assert np.allclose(damp.torque_nm, [-9.375, 0.0, 18.75])
    both = detumble_command(cfg, sense(omega=(0, 0, 0), chaser=(-21.75, -15.0, 0),
                                       chaser_omega=(0.1, 0, -0.2)), 40.0)
    assert np.allclose(both.torque_nm, [-9.375, 0.0, 5.625 + 18.75])


def test_the_thrust_moves_the_line_across_the_angular_momentum():
    """H along +y, the chaser 5 m off the plane through the target normal to H: pushed back
    toward it (along -y), nothing along z."""
    cfg = load_config(MISSION)
    cmd = detumble_command(cfg, sense(omega=(0, 0.1, 0), chaser=(-40.0, 5.0, 0)), 40.0)
    assert cmd.force_n[1] < 0.0 and cmd.force_n[2] == pytest.approx(0.0, abs=1e-12)


def test_momentum_shares_along_the_line_and_the_bridle_axis():
    """The bridle off the line: at (0, 4, 0), r_hat = (0, 1, 0); the spool at (-24, -3, 0),
    so u = (-24, -7, 0) / 25. H = (0, 3, 4), |H| = 5: |H . u| / 5 = 0.84 / 5 = 0.168 along
    the line, |H . r_hat| / 5 = 0.6 along the bridle axis."""
    s = sense(chaser=(-24.75, -3.0, 0.0), bridle=(0.0, 4.0, 0.0), momentum=(0.0, 3.0, 4.0))
    shares = momentum_shares(s)
    assert shares == {'along_line': pytest.approx(0.168), 'along_bridle_axis': pytest.approx(0.6)}
    assert momentum_shares(sense(momentum=(0.0, 0.0, 0.0))) == {
        'along_line': 0.0, 'along_bridle_axis': 0.0}


def test_the_axial_rate_is_the_spin_about_the_centre_to_bridle_axis():
    """The target at the origin, the bridle 4 m along +y (|r| = 4: the axis is r / |r|).
    Spinning purely about that axis (either sense): the axial rate is the whole rate;
    spinning about z or x, across it: none; omega = (0.3, 0.4, 0) rad/s: the 0.4 along y."""
    bridle = (0.0, 4.0, 0.0)
    for omega in ((0.0, 0.2, 0.0), (0.0, -0.2, 0.0)):
        s = sense(omega=omega, bridle=bridle)
        assert axial_rate_deg_s(s) == pytest.approx(np.degrees(0.2), rel=1e-12)
        assert axial_rate_deg_s(s) == pytest.approx(
            np.degrees(np.linalg.norm(s.target_omega_rad_s)), rel=1e-12)
    for omega in ((0.0, 0.0, 0.2), (0.2, 0.0, 0.0)):
        assert axial_rate_deg_s(sense(omega=omega, bridle=bridle)) == 0.0
    s = sense(omega=(0.3, 0.4, 0.0), bridle=bridle)
    assert axial_rate_deg_s(s) == pytest.approx(np.degrees(0.4), rel=1e-12)
    assert out_of_reach(s) == {
        'momentum_along_line': momentum_shares(s)['along_line'],
        'momentum_along_bridle_axis': momentum_shares(s)['along_bridle_axis'],
        'target_axial_rate_deg_s': axial_rate_deg_s(s)}


def test_the_outcome_keeps_the_last_10_s_axial_rate_and_every_nth_share():
    """Samples every 0.5 s from a closing at 5 s to 30 s: the axial rate 20 deg/s until
    15 s, then 1 deg/s but for 3 deg/s at 21 s and at 19.5 s (outside the last ENVELOPE_S:
    10 s before 30 s). axial_rate_deg_s is the largest over 20-30 s: 3 (not 20, and not the
    instant's 1); the shares every 4th sample: at 5, 7, 9, ... s, as given."""
    t = np.arange(5.0, 30.01, 0.5)
    axial = np.where(t < 15.0, 20.0, 1.0)
    axial[np.isin(t, (19.5, 21.0))] = 3.0
    k = np.arange(len(t))
    samples = {'momentum_along_line': 0.01 * k, 'momentum_along_bridle_axis': 0.5 - 0.01 * k,
               'target_axial_rate_deg_s': axial}
    out = reach_outcome(t, samples, 4)
    assert out['axial_rate_deg_s'] == 3.0
    shares = out['momentum_shares']
    assert shares['time_s'] == t[::4].tolist() and shares['time_s'][:3] == [5.0, 7.0, 9.0]
    assert shares['along_line'] == [0.01 * k for k in range(0, len(t), 4)]
    assert shares['along_bridle_axis'] == [0.5 - 0.01 * k for k in range(0, len(t), 4)]
    assert reach_outcome(np.zeros(0), {}, 4) == {'axial_rate_deg_s': None,
                                                 'momentum_shares': None}


def test_the_rate_envelope_and_the_detumbled_instant():
    t = np.arange(0.0, 60.0, 0.5)
    rate = np.where(t < 20.0, 15.0, 1.0)
    rate[t == 30.0] = 2.0  # one last instant at the done rate
    out = rate_envelope(t, rate, 1.5)
    assert out == {'residual_rate_deg_s': 1.0, 'detumbled_s': 30.0 + ENVELOPE_S}
    assert rate_envelope(t[t < 35.0], rate[t < 35.0], 1.5) == {
        'residual_rate_deg_s': 2.0, 'detumbled_s': None}


def test_without_closing_the_controller_refuses_to_start_and_says_why():
    with pytest.warns(ConfigWarning, match='closing.enabled = false: the detumble controller '
                      'will not start'):
        cfg = load_config(MISSION, ['closing.enabled=false', 'solver.duration_s=3'])
    run = CaptureRun(cfg)
    assert 'closing line has closed' in run.detumble_refusal
    run.launch()
    while not run.finished:
        run.advance(100 * run.stride)
    # without the line nothing closes and the winch never takes over: the controller stays
    # off whatever the refusal says (the next test has the refusal alone keep it off)
    assert run.detumble_start_s is None and not run.solver.rig.wrench[:6].any()


def test_a_refusal_alone_keeps_the_controller_off_a_closed_line():
    """No config gives a refusal the controller could otherwise fly through: its two causes
    (closing.enabled, tether.enabled false) leave no closing or no chaser. So the default
    mission (line and tether) carries one, set on the run: past towing.delay_s after the
    closing the command in force is still the towing schedule (thrust along -launch_axis,
    no torque, tether.tension_setpoint_n); cleared, the controller starts at the next
    record instant."""
    cfg = load_config(MISSION, ['solver.duration_s=10'])
    run = CaptureRun(cfg)
    assert run.detumble_refusal is None
    run.detumble_refusal = 'set by the test'
    run.launch()
    while run.closed_s is None or run.time_s < run.closed_s + cfg.towing.delay_s + 1.0:
        run.advance(run.stride)
    assert run.detumble_start_s is None
    force, torque = run.solver.rig.wrench[:3], run.solver.rig.wrench[3:6]
    axis = run.model.launch_axis
    assert force @ axis < 0.0 and np.allclose(np.cross(force, axis), 0.0)
    assert not torque.any()
    assert run.tether_state()['setpoint_n'] == cfg.tether.tension_setpoint_n
    run.detumble_refusal = None
    run.advance(run.stride)
    assert run.detumble_start_s == run.time_s
    assert run.solver.rig.wrench[3:6].any()  # the attitude PD flies the chaser


def test_a_tension_swing_past_the_winch_range_is_refused():
    with pytest.raises(ConfigError, match=r'detumble.mean_tension_n -/\+ detumble'):
        load_config(MISSION, ['detumble.tension_swing_n=20'])


def _row(i, residual, detumbled, closest, axial):
    """A campaign's result row, its outcome the towed phase's keys only."""
    return {'index': i, 'overrides': {}, 'blocks': {}, 'stowed_seed': i,
            'indices': dict.fromkeys(('max_long_side_m', 'max_short_side_m',
                                      'max_area_m2', 'deployment_distance_m'), 1.0),
            'outcome': {'result': 'secured', 'residual_rate_deg_s': residual,
                        'axial_rate_deg_s': axial, 'detumbled_s': detumbled,
                        'closest_approach_m': closest, 'closest_approach_unsafe': closest < 20.0,
                        'momentum_shares': {'time_s': [5.0], 'along_line': [0.1],
                                            'along_bridle_axis': [0.2]}}}


def test_campaigns_summarise_the_towed_phase():
    from tethernet_ros.rehearsal.campaign import summarise
    report = summarise([_row(0, 1.0, 120.0, 40.0, 0.25), _row(1, 3.0, None, 15.0, 0.75)])
    d = report['detumble']
    assert d['residual_rate_deg_s']['mean'] == 2.0 and d['residual_rate_deg_s']['max'] == 3.0
    assert d['axial_rate_deg_s']['mean'] == 0.5 and d['axial_rate_deg_s']['max'] == 0.75
    assert d['detumbled_s']['count'] == 1 and d['detumbled_runs'] == 1
    assert d['closest_approach_m']['min'] == 15.0 and d['unsafe_approach_runs'] == 1


def test_the_report_shows_the_axial_rate_next_to_the_residual_rate(tmp_path):
    """A campaign directory (campaign.json from summarise, results.jsonl) and a sweep's rows
    (the keys run_sweep writes; test_campaign.py runs a real sweep): in report.md the towed
    phase's table has an axial_rate_deg_s row right after residual_rate_deg_s, the sweep's
    table a column right after it, with the values given."""
    import json

    from tethernet_ros.rehearsal.campaign import summarise
    from tethernet_ros.rehearsal.report import write_report
    from tethernet_ros.rehearsal.sweep import COLUMNS
    rows = [_row(0, 1.0, 120.0, 40.0, 0.25), _row(1, 3.0, None, 15.0, 0.75)]
    (tmp_path / 'campaign.json').write_text(json.dumps(summarise(rows)))
    (tmp_path / 'results.jsonl').write_text(''.join(json.dumps(r) + '\n' for r in rows))
    sweep = [{'detumble.mean_tension_n': n, **dict.fromkeys(COLUMNS, 1.0),
              **{f'{k}_sd': 0.0 for k in COLUMNS}, 'peak_pressure_mpa': 1.0,
              'recoil_impulse_total_ns': 1.0 + k, 'propellant_mass_g': 1.0,
              'residual_rate_deg_s': 1.5, 'axial_rate_deg_s': axial}
             for k, (n, axial) in enumerate(((12.0, 0.125), (16.0, 0.375)))]
    (tmp_path / 'sweep.json').write_text(json.dumps(sweep))
    write_report(tmp_path)
    lines = (tmp_path / 'report.md').read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith('| residual_rate_deg_s |'))
    assert lines[k + 1].startswith('| axial_rate_deg_s | 0.500 | ')
    assert lines[k + 1].split(' | ')[4:6] == ['0.250', '0.750']  # min, max (after 10th, 90th)
    header = next(line for line in lines if line.startswith('| detumble.mean_tension_n |'))
    cells = [c.strip() for c in header.strip('|').split('|')]
    assert cells[cells.index('residual_rate_deg_s') + 1] == 'axial_rate_deg_s'
    body = [[c.strip() for c in line.strip('|').split('|')]
            for line in lines[lines.index(header) + 2:][:2]]
    assert [r[cells.index('axial_rate_deg_s')] for r in body] == ['0.125', '0.375']


def test_the_lever_law_moves_the_chaser_across_the_line_against_the_momentum():
    """The lever law, the hanging state of the damping law: H = 1000 (0, 0, 0.2) across the line
    -x, the bridle on it (r = (-1, 0, 0)). The damping law thrusts along the line alone; the
    lever law wants the chaser lever_offset_m (6 m) along -(h x r_hat) = +y, so at y = 0 the
    PD pulls it there: m_c k 6 = 500 0.01 6 = 30 N along +y. There the line u tilts toward
    +y and the tether's torque T r x u points along -z: against H; the lever law holds the
    chaser there (its pull toward the bridle axis, 10 m back, balances the lever's to
    L (1 - cos psi) = 0.32 m, 1.6 N; the damping law holds any point of the plane normal
    to H)."""
    damping = load_config(MISSION)
    lever = load_config(MISSION, ['detumble.law=lever'])
    assert damping.detumble.law == 'damping' and lever.detumble.lever_offset_m == 10.0
    along = (1 + 500.0 / 1500.0) * 15.5
    assert np.allclose(detumble_command(damping, sense(), 40.0).force_n, [-along, 0, 0])
    cmd = detumble_command(lever, sense(), 40.0)
    assert np.allclose(cmd.force_n, [-along, 50.0, 0.0])
    moved = sense(chaser=(-np.sqrt(40.0 ** 2 - 100.0), 10.0, 0.0))
    u, _ = line_and_swing(moved)
    r = moved.bridle_m - moved.target_position_m
    assert float(moved.target_momentum @ np.cross(r, u)) < 0.0
    held = detumble_command(lever, moved, 40.0).force_n
    back = detumble_command(damping, moved, 40.0).force_n
    e_sep = moved.chaser_position_m / 40.0
    across = [f - float(f @ e_sep) * e_sep for f in (held, back)]
    assert np.linalg.norm(across[0]) < 2.0 and np.linalg.norm(across[1]) < 1e-12
    # the winch's and the attitude's parts are the damping law's
    for law in (lever, damping):
        assert detumble_command(law, sense(), 40.0).winch_tension_n == cmd.winch_tension_n
    assert np.array_equal(cmd.torque_nm, detumble_command(damping, sense(), 40.0).torque_nm)


def test_the_lever_law_follows_the_bridle_axis_at_rest():
    """No spin (H = 0: no lever part), the body turned so the bridle axis points 37 deg off
    the line, toward -y: the lever law pulls the chaser toward it, by at most lever_offset_m
    (10 m: 50 N), so the pull does not turn the body back; the damping law does not."""
    still = sense(omega=(0, 0, 0), bridle=(-0.8, -0.6, 0.0))
    lever = detumble_command(load_config(MISSION, ['detumble.law=lever']), still, 40.0)
    damping = detumble_command(load_config(MISSION), still, 40.0)
    assert lever.force_n[1] == pytest.approx(-50.0) and damping.force_n[1] == 0.0


def test_the_lever_offset_is_at_most_its_largest_and_fades_with_the_rate():
    """Across the line and at most lever_offset_m whatever the state; none on a hanging top
    (H along r, the chaser on that axis: no pull has a lever arm there); the lever part
    scaled by rate / lever_rate_deg_s below that rate."""
    cfg = load_config(MISSION, ['detumble.law=lever', 'detumble.lever_rate_deg_s=2'])
    e_sep = np.array([-1.0, 0, 0])
    for omega, bridle in (((0, 0, 0.2), (-1, 0, 0)), ((0, 0.1, 0.1), (-1, 0.5, 0)),
                          ((0.3, 0, 0), (0.6, -0.8, 0)), ((0, 0, 0), (1, 0, 0))):
        s = sense(omega=omega, bridle=bridle)
        h = s.target_momentum / max(np.linalg.norm(s.target_momentum), 1e-300)
        off = lever_offset_m(s, e_sep, h, cfg.detumble)
        assert np.linalg.norm(off) <= 10.0 + 1e-12 and abs(float(off @ e_sep)) < 1e-12
    top = sense(omega=(-0.2, 0, 0))
    assert np.linalg.norm(lever_offset_m(top, e_sep, np.array([-1.0, 0, 0]),
                                         cfg.detumble)) == 0.0
    # 1 deg/s, half the full rate: half the pull toward the offset (25 N, not 50 N)
    slow = sense(omega=(0, 0, np.radians(1.0)))
    assert detumble_command(cfg, slow, 40.0).force_n[1] == pytest.approx(25.0)


def test_an_unknown_law_is_refused_naming_the_field():
    with pytest.raises(ConfigError, match='detumble.law'):
        load_config(MISSION, ['detumble.law=spin'])
