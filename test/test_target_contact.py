"""Target contact's carried distance bounds: an edit of the state between advances is seen."""

import pytest

from tethernet_ros.config import load_config
from tethernet_ros.physics.model import SIDE
from tethernet_ros.physics.solver import Solver
from tethernet_ros.physics.target import target_state

from conftest import make_model

RADIUS = 1e-3  # side tether: 2 mm diameter
FACE_X = 1.05  # the plate spans x in [0.95, 1.05]


def _plate_and_tether(plate=True):
    """A 0.1 m thick plate at x = 1 (or none) and a tether 1.5 m off its face moving along it
    at 2 m/s (the energy the throw below has: the runaway check measures from it)."""
    cfg = load_config(overrides=[
        f'target.enabled={str(plate).lower()}', 'target.wings_enabled=false', 'target.mass_kg=1e6',
        'target.spin_rate_deg_s=0', 'target.distance_m=1.0', 'target.body_x_m=0.1',
        'target.body_y_m=4', 'target.body_z_m=1', 'solver.damping_ratio=0',
        'closing.enabled=false', 'tether.enabled=false'])
    x0 = [(2.5, -0.1, 0.0), (2.5, 0.1, 0.0)]
    s = Solver(make_model(x0, [(0.0, 0.0, 2.0)] * 2, [(0, 1)], [SIDE], 0.01, cfg=cfg), cfg)
    s.folded[:] = False
    s.advance(100)  # the bounds now hold the tether 1.5 m from the plate
    return s


@pytest.mark.parametrize('moved', ['tether', 'target'])
def test_a_jump_between_advances_is_seen_by_the_carried_bounds(moved):
    """Moving the tether (or the plate) 5 mm off the face in place, the tether heading into
    it at 2 m/s: it is stopped on the face, not let through on the stale bounds."""
    s = _plate_and_tether()
    if moved == 'tether':
        s.x[:, 0] = FACE_X + RADIUS + 0.005
    else:
        target_state(s.tstate).position[0] += s.x[0, 0] - (FACE_X + RADIUS + 0.005)
    face = target_state(s.tstate).position[0] + 0.05
    s.v[:] = (-2.0, 0.0, 0.0)
    s.advance(int(round(0.05 / s.dt_s)))  # 10 cm of travel: through the plate if unseen
    assert s.x[:, 0].min() > face
    assert s.v[:, 0].max() > -0.1  # the approach was stopped


def test_without_the_jump_the_tether_would_pass():
    """The same throw without the plate crosses where it was: the test above can fail."""
    s = _plate_and_tether(plate=False)
    s.x[:, 0] = FACE_X + RADIUS + 0.005
    s.v[:] = (-2.0, 0.0, 0.0)
    s.advance(int(round(0.05 / s.dt_s)))
    assert s.x[:, 0].max() < FACE_X - 0.05
