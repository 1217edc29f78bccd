"""The stepper against closed forms and conservation laws."""
import math

import numpy as np
import pytest

from tethernet_ros.config import load_config
from tethernet_ros.errors import DivergenceError, ModelError
from tethernet_ros.physics import kernels
from tethernet_ros.physics.model import build_model
from tethernet_ros.physics.solver import Solver
from tethernet_ros.physics.state import Net, NetState


def _advance(x, v, inv_mass, ei, ej, l0, k, c, gravity, n_steps, dt):
    """n_steps of a bare truss (no contact, nothing folded); returns the last tensions.
    `mass` and the radii are read only by energies and contact, not here."""
    n, e = len(x), len(ei)
    net = Net(mass=np.ones(n), inv_mass=inv_mass, elem_i=ei, elem_j=ej, rest_length=l0,
              stiffness=k, damping=c, segment_reduced_mass=np.ones(e), elem_radius=np.zeros(e),
              node_radius=np.zeros(n), gravity=gravity, unfold_force_n=0.0, unfold_dt_s=1.0,
              segment_elements=1)
    tension = np.zeros(e)
    state = NetState(x=x, v=v, force=np.zeros_like(x), tension=tension,
                     folded=np.zeros(e, np.bool_))
    assert kernels.advance(net, state, dt, n_steps)
    return tension


def test_two_node_spring_matches_its_closed_form():
    """Two masses flying apart snap a slack tether taut: it holds for half a period
    pi / omega with omega = sqrt(2 k / m), stretches by v_rel sqrt(mu / k), and returns
    them with the relative speed reversed (undamped, elastic)."""
    k, m, v0, l0, dt = 500.0, 0.2, 1.5, 1.0, 2e-5
    omega = math.sqrt(2 * k / m)
    x = np.array([[0.0, 0, 0], [0.9, 0, 0]])
    v = np.array([[-v0, 0, 0], [v0, 0, 0]])
    args = (np.full(2, 1 / m), np.array([0]), np.array([1]), np.array([l0]), np.array([k]),
            np.array([0.0]), np.zeros(3))
    taut_steps, stretch = 0, 0.0
    for _ in range(int(0.3 / dt)):
        tension = _advance(x, v, *args, 1, dt)
        taut_steps += tension[0] > 0
        stretch = max(stretch, x[1, 0] - x[0, 0] - l0)
    assert taut_steps * dt == pytest.approx(math.pi / omega, rel=2e-3)
    assert stretch == pytest.approx(2 * v0 * math.sqrt(m / 2 / k), rel=2e-3)
    assert v[1, 0] - v[0, 0] == pytest.approx(-2 * v0, rel=2e-3)


def test_tension_only_slack_element_carries_nothing():
    x = np.array([[0.0, 0, 0], [0.9, 0, 0]])
    v = np.array([[0.0, 0, 0], [-1.0, 0, 0]])
    tension = _advance(x, v, np.ones(2), np.array([0]), np.array([1]), np.array([1.0]),
                       np.array([1e4]), np.array([5.0]), np.zeros(3), 1, 1e-4)
    assert tension[0] == 0.0
    np.testing.assert_array_equal(v, [[0.0, 0, 0], [-1.0, 0, 0]])


def test_wave_speed_along_a_tether():
    """A tensile step travels at sqrt(E / rho) along a finely divided tether."""
    E, rho, d, n, length = 748.7e6, 1440.0, 0.5e-3, 400, 20.0
    area = math.pi / 4 * d ** 2
    le = length / n
    mass = np.full(n + 1, rho * area * le)
    mass[[0, -1]] /= 2
    x = np.zeros((n + 1, 3))
    x[:, 0] = np.linspace(0, length, n + 1)
    v = np.zeros_like(x)
    v[-1, 0] = 0.5  # the far end pulled away
    inv = 1.0 / mass
    inv[-1] = 0.0   # ... at a constant speed
    ei, ej = np.arange(n), np.arange(1, n + 1)
    l0 = np.full(n, le)
    k = E * area / l0
    c = np.zeros(n)
    dt = 0.5 * le / math.sqrt(E / rho)
    probe = n // 4
    t = 0.0
    while True:
        tension = _advance(x, v, inv, ei, ej, l0, k, c, np.zeros(3), 1, dt)
        t += dt
        if tension[probe] > 0.5 * (E * area * 0.5 / math.sqrt(E / rho)):
            break
    travelled = length - x[probe, 0]
    assert travelled / t == pytest.approx(math.sqrt(E / rho), rel=0.03)


@pytest.fixture(scope='module')
def free_cfg(paper_config_path):
    """The paper's net in space: no external force."""
    return load_config(paper_config_path)


def test_momentum_conserved_without_external_force(free_cfg):
    s = Solver(build_model(free_cfg, 0), free_cfg)
    p0 = s.momentum()
    for _ in range(20):
        s.advance(100)
    assert np.linalg.norm(s.momentum() - p0) / np.linalg.norm(p0) < 1e-9


def test_energy_drift_bounded_without_damping(free_cfg):
    """Undamped, tension-only switching pumps energy near the linear limit (model.md 2.1), so this
    runs at a quarter of the stable step, where the drift must stay under 0.5 %."""
    cfg = free_cfg.replace(**{'solver.damping_ratio': 0.0, 'solver.cfl_fraction': 0.25,
                              'launch.unfold_resistance_n': 0.0})
    s = Solver(build_model(cfg, 0), cfg)
    e0 = s.energy()['total_j']
    drift = 0.0
    for _ in range(300):
        s.advance(40)
        drift = max(drift, abs(s.energy()['total_j'] - e0) / e0)
    assert drift < 0.005


def test_default_step_never_gains_energy(paper_config_path):
    """At the default dt and damping, energy only decreases (to 1e-4 of its initial value)."""
    cfg = load_config(paper_config_path)
    s = Solver(build_model(cfg, 0), cfg)
    previous = e0 = s.energy()['total_j']
    for _ in range(400):
        s.advance(10)
        now = s.energy()['total_j']
        assert now <= previous + 1e-4 * e0
        previous = now


def test_dt_above_the_stable_step_is_refused(paper_config_path):
    cfg = load_config(paper_config_path)
    model = build_model(cfg, 0)
    stable = Solver(model, cfg).stable.dt_s
    with pytest.raises(ModelError, match='exceeds the stable step'):
        Solver(model, cfg, dt_s=1.01 * stable)
    Solver(model, cfg, dt_s=0.99 * stable)


def test_stable_step_matches_the_element_wave_estimate(paper_config_path):
    cfg = load_config(paper_config_path)
    s = Solver(build_model(cfg, 0), cfg)
    # Gershgorin bound sits within the element wave-transit estimate of eq. 18-19.
    assert 0.5 * s.stable.element_wave_dt_s < s.stable.dt_s <= s.stable.element_wave_dt_s


def test_divergence_is_detected(paper_config_path):
    cfg = load_config(paper_config_path)
    model = build_model(cfg, 0)
    s = Solver(model, cfg, dt_s=3.0 * Solver(model, cfg).stable.dt_s, allow_unstable=True)
    with pytest.raises(DivergenceError) as err:
        for _ in range(200):
            s.advance(10)
    assert err.value.time_s > 0


def test_halving_the_step_changes_little(paper_config_path):
    """Time-step convergence: 0.9 and 0.45 of the stable step agree on energy and shape."""
    results = []
    for fraction in (0.9, 0.45):
        cfg = load_config(paper_config_path, [f'solver.cfl_fraction={fraction}'])
        s = Solver(build_model(cfg, 0), cfg)
        s.advance(int(round(1.6 / s.dt_s)))
        span = np.ptp(s.x[:, 1])
        results.append((s.energy()['total_j'], span))
    (e1, span1), (e2, span2) = results
    assert e1 == pytest.approx(e2, rel=0.01)
    assert span1 == pytest.approx(span2, rel=0.02)


@pytest.mark.parametrize('n', [1, 2, 4, 8])
def test_a_folded_segment_resists_the_same_at_every_subdivision(n):
    """The unfolding resistance belongs to the segment, not to its elements: a folded
    segment whose ends fly apart carries the same tension in each of its n elements,
    min(F_u, m_red (chord rate) / dt_1), whatever n and the step."""
    f_u, rest, chord, rate, m_red, dt_1 = 0.25, 0.8, 0.2, 1.0, 2e-4, 1e-3
    x = np.zeros((n + 1, 3))
    x[:, 0] = np.linspace(0.0, chord, n + 1)
    v = np.zeros((n + 1, 3))
    v[0, 0], v[n, 0] = -rate / 2, rate / 2
    mass = np.full(n + 1, 1e-4 / n)
    ei, ej = np.arange(n), np.arange(1, n + 1)
    net = Net(mass=mass, inv_mass=1 / mass, elem_i=ei, elem_j=ej,
              rest_length=np.full(n, rest / n), stiffness=np.full(n, 100.0 * n),
              damping=np.zeros(n), segment_reduced_mass=np.full(n, m_red),
              elem_radius=np.zeros(n), node_radius=np.zeros(n + 1), gravity=np.zeros(3),
              unfold_force_n=f_u, unfold_dt_s=dt_1, segment_elements=n)
    folded, tension, force = np.ones(n, np.bool_), np.zeros(n), np.zeros_like(x)
    state = NetState(x=x, v=v, force=force, tension=tension, folded=folded)
    kernels.truss_forces(net, state)
    np.testing.assert_allclose(tension, 0.2, rtol=1e-12)  # m_red rate / dt_1, below F_u
    np.testing.assert_allclose(force[1:n], 0.0, atol=1e-15)  # interior nodes balanced
    v *= 4.0
    kernels.truss_forces(net, state)
    np.testing.assert_allclose(tension, f_u, rtol=1e-12)
    assert folded.all()
    x[n, 0] = rest * 1.001  # pulled out past its rest length: unfolded for good
    kernels.truss_forces(net, state)
    assert not folded.any()


def _zigzag(lengths, angle_rad):
    """Nodes of a segment folded in the x-y plane: element k of length lengths[k] at
    +-angle_rad to x, alternately, so an even number of them ends back on the x axis."""
    x = np.zeros((len(lengths) + 1, 3))
    for k, length in enumerate(lengths):
        sign = 1.0 if k % 2 == 0 else -1.0
        x[k + 1] = x[k] + length * np.array([math.cos(angle_rad), sign * math.sin(angle_rad), 0])
    return x


def test_a_folded_segment_is_pulled_out_by_its_length_along_the_elements_not_its_chord():
    """docs/model.md 2.2: a segment stays folded until the sum of its elements' lengths first
    exceeds its rest length. A zig-zag of 4 elements (rest 0.2 m each, 0.8 m in all) at 30 deg
    has a chord of cos 30 deg = 0.87 of that sum, so the two rules part: at a sum of 0.85 m
    the chord is 0.74 m. Expected tensions in closed form, the ends flying apart at `rate`
    along x (the chord's direction), the interior nodes at rest:
    - folded (sum 0.76 m): every element slack, each carries min(F_u, m_red rate / dt_1);
    - folded, two elements taut (sum 0.79 m): their own elastic tension, k (l - l0), plus
      c (rate / 2) cos 30 deg for the one whose end moves; the slack ones the resistance;
    - pulled out (sum 0.85 m, chord 0.74 m < 0.8 m): unfolded for good, the taut elements
      k (l - l0) (+ c (rate / 2) cos 30 deg for the one whose end moves), the slack ones 0;
    - then refolded (sum 0.76 m again): still unfolded, slack, all 0."""
    n, rest, angle = 4, 0.2, math.radians(30.0)
    f_u, rate, m_red, dt_1, k, c = 0.25, 1.0, 2e-4, 1e-3, 400.0, 0.5
    resistance = min(f_u, m_red * rate / dt_1)  # 0.2 N: the rate-limited branch
    stretch_rate = rate / 2 * math.cos(angle)   # element 0: node 0 moves, node 1 does not
    mass = np.full(n + 1, 1e-4)
    net = Net(mass=mass, inv_mass=1 / mass, elem_i=np.arange(n), elem_j=np.arange(1, n + 1),
              rest_length=np.full(n, rest), stiffness=np.full(n, k), damping=np.full(n, c),
              segment_reduced_mass=np.full(n, m_red), elem_radius=np.zeros(n),
              node_radius=np.zeros(n + 1), gravity=np.zeros(3), unfold_force_n=f_u,
              unfold_dt_s=dt_1, segment_elements=n)
    v = np.zeros((n + 1, 3))
    v[0, 0], v[n, 0] = -rate / 2, rate / 2
    folded, tension = np.ones(n, np.bool_), np.zeros(n)

    def tensions(lengths):
        x = _zigzag(lengths, angle)
        assert x[n, 1] == pytest.approx(0.0, abs=1e-15)  # the chord lies along x
        state = NetState(x=x, v=v, force=np.zeros_like(x), tension=tension, folded=folded)
        kernels.truss_forces(net, state)
        return tension.copy(), np.linalg.norm(x[n] - x[0])

    got, chord = tensions([0.19] * 4)
    assert folded.all() and chord < 0.76
    np.testing.assert_allclose(got, resistance, rtol=1e-12)
    got, _ = tensions([0.205, 0.205, 0.19, 0.19])
    assert folded.all()
    np.testing.assert_allclose(got, [k * 0.005 + c * stretch_rate, k * 0.005, resistance,
                                     resistance], rtol=1e-9)
    got, chord = tensions([0.25, 0.25, 0.175, 0.175])
    assert chord == pytest.approx(0.85 * math.cos(angle)) and chord < n * rest
    assert not folded.any()  # pulled out by the length along it, though its chord is short
    np.testing.assert_allclose(got, [k * 0.05 + c * stretch_rate, k * 0.05, 0.0, 0.0],
                               rtol=1e-12, atol=1e-15)
    got, _ = tensions([0.19] * 4)
    assert not folded.any()  # unfolded for good
    np.testing.assert_array_equal(got, 0.0)


@pytest.mark.parametrize('n', [2, 4])
def test_a_segment_keeps_its_damping_at_every_subdivision(paper_config_path, n):
    """Its n dashpots are in series, each n times the one element's of subdivisions 1
    (docs/model.md section 2.1), and each element's damping ratio is about n times the
    configured one, up to twice that next to a block (the stable step takes the largest)."""
    cfg = load_config(paper_config_path)
    coarse = build_model(cfg, 0)
    fine = build_model(cfg.replace(**{'net.subdivisions': n}), 0)
    series = 1.0 / (1.0 / fine.damping).reshape(-1, n).sum(axis=1)
    np.testing.assert_allclose(series, coarse.damping, rtol=1e-12)
    assert coarse.element_damping_ratio == cfg.solver.damping_ratio
    assert n * 0.03 < fine.element_damping_ratio < n * 0.03 * 2
