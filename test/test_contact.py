"""Contact: no tunnelling, Coulomb friction, conservation, no energy gain, wing strike."""

import numpy as np
import pytest
from numba import njit

from tethernet_ros.config import load_config
from tethernet_ros.physics.contact import S_REBUILDS, closest_params
from tethernet_ros.physics.contact_list import build_pairs
from tethernet_ros.physics.model import SIDE, build_model
from tethernet_ros.physics.solver import Solver
from tethernet_ros.physics.state import NetState

from conftest import CONFIG_DIR, chain, make_model

RADIUS = 1e-3  # side tether: 2 mm diameter

NO_RIG = ['closing.enabled=false', 'tether.enabled=false']  # hand-built nets: no perimeter


SCHEMES = ('reference', 'fast')


def _crossing_solver(speed_mps, friction=0.2, scheme='reference'):
    a, ea = chain((0.0, -1.0, 0.0), (0.0, 1.0, 0.0), 10)
    b, eb = chain((0.03, 0.0, -1.0), (0.03, 0.0, 1.0), 10)
    x0 = np.vstack([a, b])
    v0 = np.zeros_like(x0)
    v0[len(a):, 0] = -speed_mps
    elems = ea + [(i + len(a), j + len(a)) for i, j in eb]
    cfg = load_config(overrides=['target.enabled=false', f'contact.friction={friction}',
                                 f'contact.scheme={scheme}', *NO_RIG])
    s = Solver(make_model(x0, v0, elems, [SIDE] * len(elems), 2e-3, cfg=cfg), cfg)
    s.folded[:] = False  # straight tethers, not folded ones
    return s, len(ea)  # A's elements come first; A has len(ea) + 1 nodes


def _min_distance(s, n_a):
    m = s.model
    best = np.inf
    for e1 in range(n_a):
        for e2 in range(n_a, m.n_elements):
            a, b, c, d = (s.x[n] for n in (m.elem_i[e1], m.elem_j[e1], m.elem_i[e2],
                                           m.elem_j[e2]))
            u, w = closest_params(tuple(a), tuple(b), tuple(c), tuple(d))
            p = (1 - u) * a + u * b
            q = (1 - w) * c + w * d
            best = min(best, float(np.linalg.norm(p - q)))
    return best


@pytest.mark.parametrize('scheme', SCHEMES)
@pytest.mark.parametrize('speed, allowed', [(30.0, 0.1), (100.0, 0.6)])
def test_crossing_tethers_never_pass_through(speed, allowed, scheme):
    """At 30 m/s penetration stays below 10 % of the contact distance (twice the radius),
    checked after every step; at 100 m/s below 60 % of it, and they never cross."""
    s, n_a = _crossing_solver(speed, scheme=scheme)
    mid_a, mid_b = 5, n_a + 1 + 5
    p0 = s.momentum()
    for _ in range(int(0.01 / s.dt_s)):
        s.advance(1)
        assert _min_distance(s, n_a) > (1 - allowed) * 2 * RADIUS
        assert s.x[mid_b, 0] > s.x[mid_a, 0]  # B is still on its side of A
    assert s.x[mid_a, 0] < -0.01  # and has pushed A along
    np.testing.assert_allclose(s.momentum(), p0, rtol=0, atol=1e-12 * np.abs(p0).max())


@pytest.mark.parametrize('scheme', SCHEMES)
def test_contact_off_lets_them_pass(scheme):
    """The same throw without contact does cross: the test above is not vacuous."""
    s, n_a = _crossing_solver(30.0, scheme=scheme)
    s.self_contact = False
    s.advance(int(0.01 / s.dt_s))
    assert s.x[n_a + 1 + 5, 0] < s.x[5, 0]


def _box_target_cfg(**extra):
    sets = ['target.enabled=true', 'target.wings_enabled=false', 'target.mass_kg=1e6',
            'target.spin_rate_deg_s=0', 'target.distance_m=1.0', 'target.body_x_m=0.1',
            'target.body_y_m=4', 'target.body_z_m=1', 'solver.damping_ratio=0', *NO_RIG]
    sets += [f'{k}={v}' for k, v in extra.items()]
    return load_config(overrides=sets)


def test_tether_sliding_over_a_box_edge_decelerates_as_coulomb_predicts():
    """A tether across a thin plate rests on its two top edges and slides along them:
    v(t) = v0 - mu g t."""
    mu, g, v0 = 0.3, 9.81, 2.0
    cfg = _box_target_cfg(**{'target.friction': mu})
    top = 0.5 + RADIUS  # plate top at z = 0.5, centre x = 1
    x0 = [(0.5, 0.0, top), (1.5, 0.0, top)]
    s = Solver(make_model(x0, [(0.0, v0, 0.0)] * 2, [(0, 1)], [SIDE], 0.05, gravity=(0, 0, -g),
                          cfg=cfg), cfg)
    s.folded[:] = False
    t_end = 0.4
    s.advance(int(round(t_end / s.dt_s)))
    expected = v0 - mu * g * s.time_s
    assert s.v[:, 1].mean() == pytest.approx(expected, rel=0.02)
    assert s.x[:, 2].min() > 0.5  # still on the edges, not through them


def test_node_resting_on_a_face_gains_no_energy():
    cfg = _box_target_cfg(**{'target.body_x_m': 2.0})
    x0 = [(1.0, 0.0, 0.5 + RADIUS), (1.2, 0.0, 0.5 + RADIUS)]
    s = Solver(make_model(x0, np.zeros((2, 3)), [(0, 1)], [SIDE], 0.01, gravity=(0, 0, -9.81),
                          cfg=cfg), cfg)
    e0 = s.energy()['total_j']
    worst = 0.0
    for _ in range(100):
        s.advance(1000)
        worst = max(worst, s.energy()['total_j'] - e0)
    assert s.steps == 100_000
    assert worst <= 1e-12 * max(e0, 1.0)
    # the (free, 1e6 kg) plate is pushed along by the node's weight; the node rides on it
    assert s.x[0, 2] - (s.tstate[2] + 0.5) == pytest.approx(RADIUS, abs=1e-6)


@pytest.mark.parametrize('scheme', SCHEMES)
def test_the_broad_phase_does_not_change_the_result(scheme):
    """The contacts of a step and their order follow from the state alone: another skin and
    horizon (other candidate lists, rebuilt at other steps) give the same run to the bit,
    also a skin and horizon too small for the nodes' speeds (the budgets then grow to what
    a node can move in the step: without that, a rebuilt list would miss contacts)."""
    runs = []
    for skin, horizon in ((0.01, 0.01), (0.05, 0.03), (1e-4, 0.0)):
        cfg = load_config(CONFIG_DIR / 'default.yaml', [f'contact.skin_m={skin}',
                                                   f'contact.horizon_s={horizon}',
                                                   f'contact.scheme={scheme}'])
        s = Solver(build_model(cfg, 0), cfg)
        s.advance(int(round(2.2 / s.dt_s)))  # deployment, first touch and the wrap begins
        runs.append((s.x.copy(), s.v.copy(), s.tstate.copy(), s.contact_summary()))
    (x1, v1, t1, c1), (x2, v2, t2, c2), (x3, v3, t3, c3) = runs
    assert c1['contacts_per_step'] > 0.5 and c1['rebuilds'] != c2['rebuilds']
    assert c1['candidate_pairs_per_step'] < c2['candidate_pairs_per_step']
    assert c3['rebuilds'] > 0.9 * c3['steps']  # a rebuild at nearly every step
    for x, v, t in ((x2, v2, t2), (x3, v3, t3)):
        np.testing.assert_array_equal(x1, x)
        np.testing.assert_array_equal(v1, v)
        np.testing.assert_array_equal(t1, t)


def _stacked_solver(scheme, v_top=(0.0, 0.0, 0.0), friction=0.3):
    """Tether B (along y) lying across tether A (along x), A on the top face of a wide plate,
    under gravity: B rests on A at the crossing, A on the face."""
    cfg = _box_target_cfg(**{'target.body_x_m': 2.0, 'target.friction': 1.0,
                             'contact.friction': friction, 'contact.scheme': scheme})
    z_a = 0.5 + RADIUS
    z_b = z_a + 2 * RADIUS
    x0 = [(0.8, 0.0, z_a), (1.2, 0.0, z_a), (1.0, -0.1, z_b), (1.0, 0.1, z_b)]
    v0 = [(0.0, 0.0, 0.0)] * 2 + [v_top] * 2
    s = Solver(make_model(x0, v0, [(0, 1), (2, 3)], [SIDE] * 2, 0.01, gravity=(0, 0, -9.81),
                          cfg=cfg), cfg)
    s.folded[:] = False
    return s


@pytest.mark.parametrize('scheme', SCHEMES)
def test_tether_resting_on_a_tether_gains_no_energy(scheme):
    s = _stacked_solver(scheme)
    e0 = s.energy()['total_j']
    worst = 0.0
    for _ in range(20):
        s.advance(1000)
        worst = max(worst, s.energy()['total_j'] - e0)
    assert worst <= 1e-12 * max(e0, 1.0)
    # B still on A, at the contact distance: not thrown off, sunk by under 20 % of a radius
    assert s.x[2:, 2].mean() - s.x[:2, 2].mean() == pytest.approx(2 * RADIUS, abs=0.2 * RADIUS)
    assert s.contact_summary()['contacts_per_step'] > 0.9


@pytest.mark.parametrize('scheme', SCHEMES)
def test_tether_sliding_along_a_tether_decelerates_as_coulomb_predicts(scheme):
    """B slides along A (held on the plate by its friction): v(t) = v0 - mu g t."""
    mu, g, v0 = 0.3, 9.81, 1.0
    s = _stacked_solver(scheme, v_top=(v0, 0.0, 0.0), friction=mu)
    s.advance(int(round(0.2 / s.dt_s)))
    assert s.v[2:, 0].mean() == pytest.approx(v0 - mu * g * s.time_s, rel=0.02)
    assert abs(s.v[:2, 0]).max() < 1e-6  # A held by the plate


@njit
def _list_of(contact):
    return (contact.pairs.copy(), contact.x_build.copy(), contact.budget.copy(),
            contact.stats[S_REBUILDS], np.sum(contact.listed))


def test_an_unfolding_element_joins_the_list_as_the_build_would_have_listed_it():
    """Between rebuilds, an element that unfolds is added from the build's positions and
    budgets: the list is then the one a build at that instant's positions, with the
    elements unfolded now, would have made."""
    cfg = load_config(CONFIG_DIR / 'paper_deployment.yaml', ['contact.self_enabled=true'])
    s = Solver(build_model(cfg, 0), cfg)
    _, _, _, rebuilds, live = _list_of(s._contact)
    grown = 0
    for _ in range(int(round(1.2 / s.dt_s))):
        s.advance(1)
        pairs, x_build, budget, now_rebuilds, now_live = _list_of(s._contact)
        if now_rebuilds == rebuilds and now_live > live:
            grown += 1
            at_build = NetState(x=x_build, v=s.v.copy(), force=np.zeros_like(s.x),
                                tension=np.zeros(s.model.n_elements), folded=s.folded.copy())
            expected, _ = build_pairs(s._net, at_build, budget)
            np.testing.assert_array_equal(pairs, expected)
        rebuilds, live = now_rebuilds, now_live
    assert grown >= 10
