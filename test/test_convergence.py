"""Mesh convergence of the paper's case (docs/model.md section 8): with the damping and the
unfolding resistance properties of the tether segment, refining 4 to 8 elements per segment
changes little. (From 2 to 4 it does not yet: docs/validation.md.)"""
from tethernet_ros.capture.simulation import simulate
from tethernet_ros.config import load_config

INDICES = ('max_long_side_m', 'max_short_side_m', 'max_area_m2', 'deployment_distance_m')


def test_the_indices_converge_from_4_to_8_subdivisions(paper_config_path):
    coarse, fine = (simulate(load_config(paper_config_path, [f'net.subdivisions={n}']),
                             seed=0).summary() for n in (4, 8))
    for key in INDICES:
        assert abs(fine[key] / coarse[key] - 1.0) <= 0.03, key
    assert coarse['shape_preserving_m'] and fine['shape_preserving_m']
    for a, b in zip(coarse['shape_preserving_m'], fine['shape_preserving_m']):
        assert abs(b - a) <= 1.5
