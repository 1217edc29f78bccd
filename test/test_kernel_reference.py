"""The numba kernel equals the plain-numpy reference step (bench/numpy_reference.py)."""
import sys

import numpy as np

from tethernet_ros.config import load_config
from tethernet_ros.model import build_model
from tethernet_ros.solver import Solver

from conftest import ROOT

sys.path.insert(0, str(ROOT / 'bench'))
import numpy_reference  # noqa: E402


def test_kernel_equals_numpy_reference(paper_config_path):
    cfg = load_config(paper_config_path, ['net.subdivisions=2'])
    fast = Solver(build_model(cfg, 3), cfg)
    ref = Solver(build_model(cfg, 3), cfg)
    m = ref.model
    for _ in range(500):  # past the first snaps and the first nodes leaving the cabin
        numpy_reference.step(ref.x, ref.v, m.inv_mass, m.elem_i, m.elem_j, m.rest_length,
                             m.stiffness, m.damping, m.gravity, ref.in_cabin, ref.cabin_force,
                             0.0, ref.dt_s)
    fast.advance(500)
    assert 0 < fast.in_cabin.sum() < fast.in_cabin.size
    np.testing.assert_array_equal(fast.in_cabin, ref.in_cabin)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.v, ref.v, rtol=0, atol=1e-7)
