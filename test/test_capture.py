"""The capture mission: conservation with a free target, wing strike, the wrap criterion."""
import numpy as np
import pytest

from tethernet_ros.capture.outcome import rotations
from tethernet_ros.capture.simulation import ensemble_seeds, simulate
from tethernet_ros.capture.statistics import ensemble_summary
from tethernet_ros.config import load_config
from tethernet_ros.physics.model import build_model
from tethernet_ros.physics.solver import Solver
from tethernet_ros.reference import PAPER_BASELINE, TOLERANCE

from conftest import CONFIG_DIR

MISSION = CONFIG_DIR / 'default.yaml'
WRAP_ONLY = ['closing.enabled=false', 'tether.enabled=false', 'solver.duration_s=4']


def test_contact_conserves_momentum_of_net_plus_free_target():
    """No external force: the net hits and wraps a free, spinning target with friction on
    both contacts; linear and angular momentum of net plus target stay put to 1e-6."""
    cfg = load_config(MISSION, ['solver.duration_s=2.3', 'closing.enabled=false',
                                'tether.enabled=false'])
    s = Solver(build_model(cfg, 0), cfg)
    p0, l0 = s.momentum(), s.angular_momentum()
    while s.time_s < 2.3:
        s.advance(50)
    assert s.events[0] > 0  # the net did touch the target
    assert np.linalg.norm(s.tstate[3:6]) > 1e-3  # and pushed it
    assert np.linalg.norm(s.momentum() - p0) <= 1e-6 * np.linalg.norm(p0)
    assert np.linalg.norm(s.angular_momentum() - l0) <= 1e-6 * np.linalg.norm(l0)


@pytest.fixture(scope='module')
def mission():
    """The paper's design: the default mission without closing line and tether, 4 s."""
    return simulate(load_config(MISSION, WRAP_ONLY))


def test_default_mission_captures(mission):
    out = mission.outcome
    assert out['result'] == 'captured' and out['captured'] and out['wrapped']
    assert not out['wing_strike'] and not out['missed']
    assert 1.0 < out['first_contact_s'] < out['wrap_time_s'] < 4.0
    assert out['spin_before_deg_s'] == pytest.approx(15.0)
    assert out['peak_contact_force_n'] > 0


def _spin_deg_s(angular_momentum, quaternion, inertia):
    """|omega| (deg/s) of a rigid body with principal `inertia` (body frame), attitude
    `quaternion` (w, x, y, z) and world angular momentum about its centre: by hand, not
    through the outcome's code."""
    w, x, y, z = quaternion / np.linalg.norm(quaternion)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return np.degrees(np.linalg.norm(rot @ ((rot.T @ angular_momentum) / inertia)))


def test_the_net_despins_the_target_by_the_angular_momentum_it_takes(mission):
    """Net and target are a closed system here (no closing line, tether or gravity), so the
    target's spin angular momentum at the end is the initial total less what the net and the
    target's drift carry: the reported spin after must be that body's spin, to within what
    the recorded total drifts (|d omega| <= |d L| / I_min), and below the 15 deg/s it
    started with by more than that, since only the net can have taken its angular momentum."""
    from tethernet_ros.physics.target import T_IX, T_IY, T_IZ, T_MASS, build_target
    m, out = mission.model, mission.outcome
    params = build_target(mission.config).params
    inertia, mass_t = np.array([params[T_IX], params[T_IY], params[T_IZ]]), params[T_MASS]

    def orbital(k):  # of the net's nodes and the target's centre, about the origin
        x, v, t = mission.positions[k], mission.velocities[k], mission.target_states[k]
        return (np.sum(np.cross(x, m.mass[:, None] * v), axis=0)
                + np.cross(t[0:3], mass_t * t[3:6]))

    first, last = mission.target_states[0], mission.target_states[-1]
    total = orbital(0) + first[10:13]
    drift = np.linalg.norm(orbital(-1) + last[10:13] - total)
    # the recorded frames (velocities half a step behind the positions) conserve the total
    # to 1.2e-5 of it over these 4 s (measured: 3.2e-3 of 262 kg m^2/s); 1e-4 is the bound
    assert drift <= 1e-4 * np.linalg.norm(total)
    tolerance = np.degrees(drift / inertia.min())
    assert _spin_deg_s(first[10:13], first[6:10], inertia) == pytest.approx(15.0)
    expected = _spin_deg_s(total - orbital(-1), last[6:10], inertia)
    assert out['spin_after_deg_s'] == pytest.approx(expected, abs=tolerance)
    assert out['spin_after_deg_s'] < out['spin_before_deg_s'] - tolerance


def test_a_body_moved_out_of_the_wrapped_net_is_released():
    """Constructed: the wrap-only mission until the net wraps, then the body is moved 50 m
    up along z, out of the net's reach (its sides are 16 m by 7.5 m): no contact after
    that, so the run is `released` at the first record instant capture.release_s after the
    net last touched the body, and stays so."""
    from tethernet_ros.capture.run import RELEASED, CaptureRun
    from tethernet_ros.physics.target import E_LAST_BODY, target_state
    cfg = load_config(MISSION, WRAP_ONLY)
    run = CaptureRun(cfg)
    run.launch()
    while run.wrap_time_s is None:
        assert not run.finished, 'the constructed case needs the net to wrap'
        run.advance(run.stride)
    moved_s = run.time_s
    target_state(run.solver.tstate).position[2] += 50.0
    while not run.finished:
        run.advance(run.stride)
        assert run.released_s is None or run.state == RELEASED
    out, interval = run.outcome(), run.stride * run.solver.dt_s
    last_contact = run.solver.events[E_LAST_BODY]
    assert 0 < last_contact <= moved_s + 1e-9  # (times summed two ways: round-off)
    assert out['result'] == 'released' and run.state == RELEASED and out['wrapped']
    gap = out['released_s'] - last_contact  # whole record intervals after the last contact
    assert cfg.capture.release_s <= gap < cfg.capture.release_s + interval + 1e-9
    assert moved_s < out['released_s'] <= moved_s + cfg.capture.release_s + interval + 1e-9


def body_far_face(target, states: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(T,) coordinate along `axis` of the main body's farthest corner at each frame, from
    its eight corners (independent of outcome.blocks_behind's one sum)."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = signs * target.boxes[0, 3:6]                     # (8, 3) body frame
    world = np.einsum('tij,kj->tki', rotations(states[:, 6:10]), corners)  # about the centre
    return states[:, 0:3] @ axis + (world @ axis).max(axis=1)


def test_wrap_criterion_holds_in_the_geometry(mission):
    """At the reported wrap time, check the criterion from the recorded frames directly."""
    cfg, m, out = mission.config, mission.model, mission.outcome
    k = int(np.searchsorted(mission.time_s, out['wrap_time_s']))
    from tethernet_ros.physics.target import build_target
    far = body_far_face(build_target(cfg), mission.target_states[k:k + 1], m.launch_axis)[0]
    blocks_x = mission.positions[k, m.block_nodes, 0]
    assert np.sum(blocks_x > far) >= cfg.capture.wrap_blocks
    # the body's far face is where the geometry says: centre + half depth (it spins about z)
    state = mission.target_states[k]
    assert state[0] < far <= state[0] + np.hypot(cfg.target.body_x_m, cfg.target.body_y_m) / 2
    # and the net touched the body before then, for at least the required time
    assert out['wrap_time_s'] - out['first_contact_s'] >= cfg.capture.wrap_contact_s
    assert out['longest_body_contact_s'] >= cfg.capture.wrap_contact_s


def test_a_launch_aimed_at_a_wing_is_a_wing_strike():
    cfg = load_config(MISSION, ['target.offset_z_m=-7.5', 'solver.duration_s=2.5'])
    res = simulate(cfg)
    out = res.outcome
    assert out['wing_strike'] and not out['captured'] and out['result'] == 'wing strike'
    x, y, z = out['wing_strike_point_m']
    # on the +z wing of the shifted target (it spins about z, so its z span does not move),
    # within a contact's reach: the gap two steps at the launch speed close (docs/model.md 4.1)
    t = cfg.target
    wing_lo = t.offset_z_m + t.body_z_m / 2 + t.wing_gap_m
    tol = 2 * cfg.launch.speed_mps * res.dt_s
    assert wing_lo - tol <= z <= wing_lo + t.wing_span_m + tol
    assert np.hypot(x - t.distance_m, y) <= np.hypot(t.wing_width_m, t.wing_thickness_m) / 2 + tol
    assert out['wing_strike_time_s'] == pytest.approx(out['first_contact_s'], abs=0.5)


def test_a_launch_far_off_target_misses():
    cfg = load_config(MISSION, ['target.offset_y_m=30', 'solver.duration_s=2.5'])
    out = simulate(cfg).outcome
    assert out['missed'] and out['first_contact_s'] is None and out['result'] == 'missed'


def test_reference_indices_stay_in_tolerance_with_self_contact(paper_config_path):
    cfg = load_config(paper_config_path, ['contact.self_enabled=true'])
    stats = ensemble_summary([simulate(cfg, seed=s).summary()
                              for s in ensemble_seeds(cfg.run.seed, 8)])
    for key in ('max_long_side_m', 'max_short_side_m', 'max_area_m2', 'deployment_distance_m'):
        assert stats[key]['mean'] == pytest.approx(PAPER_BASELINE[key], abs=TOLERANCE[key])
    for got, ref in zip(stats['shape_preserving_m'], PAPER_BASELINE['shape_preserving_m']):
        assert got['mean'] == pytest.approx(ref, abs=TOLERANCE['shape_preserving_m'])
    assert stats['contact']['candidate_pairs_per_step']['mean'] > 0


def test_capture_quality_is_the_share_of_body_points_inside_the_nets_hull():
    """Against an independent test of the same points (scipy's Delaunay), for nets that
    enclose all, part or none of the body, and zero for a flat net."""
    from scipy.spatial import Delaunay

    from tethernet_ros.capture.outcome import CQI_SCALE, capture_quality, rotations
    from tethernet_ros.physics.target import build_target
    cfg = load_config(CONFIG_DIR / 'default.yaml')
    model, target = build_model(cfg, 0), build_target(cfg)
    tstate = target.state0.copy()
    centre, half = tstate[0:3] + target.boxes[0, 0:3], target.boxes[0, 3:6]
    rng = np.random.default_rng(4)
    lattice = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)])
    world = tstate[0:3] + (lattice * CQI_SCALE * half + target.boxes[0, 0:3]) @ rotations(
        tstate[None, 6:10])[0].T
    seen = set()
    for shift in (0.0, 0.5, 1.0, 3.0):  # the cloud slides off the body along x
        x = centre + shift * np.array([2 * half[0], 0, 0]) + rng.uniform(
            -1.3, 1.3, (model.n_nodes, 3)) * half
        ours = capture_quality(model, target, x, tstate)
        net = np.delete(x, model.block_nodes, axis=0)
        assert ours == np.mean(Delaunay(net).find_simplex(world) >= 0)
        seen.add(ours)
    assert 1.0 in seen and 0.0 in seen and len(seen) > 2
    flat = np.column_stack([rng.uniform(-5, 5, (model.n_nodes, 2)), np.zeros(model.n_nodes)])
    assert capture_quality(model, target, flat + centre, tstate) == 0.0
