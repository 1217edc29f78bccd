"""The model builder: topology, layout, masses, the stowed state."""
import math

import numpy as np
import pytest

from tethernet_ros.capture.metrics import geometry_series
from tethernet_ros.config import load_config
from tethernet_ros.physics.model import MAIN, SIDE, TOWING, build_model


@pytest.fixture(scope='module')
def cfg(paper_config_path):
    return load_config(paper_config_path)


def test_grid_topology(cfg):
    m = build_model(cfg, 0)
    assert m.grid_shape == (21, 11)
    counts = np.bincount(m.elem_type, minlength=3)
    assert counts[MAIN] + counts[SIDE] == 430
    assert counts[SIDE] == 60 and counts[TOWING] == 10
    assert m.n_nodes == 231 + 10


def test_towing_tether_lengths_match_the_reconstructed_layout(cfg):
    m = build_model(cfg, 0)
    lengths = np.sort(m.rest_length[m.elem_type == TOWING])
    expected = np.sort([2.6] * 2 + [10.6 - math.hypot(8, 4)] * 4 + [10.6 - math.hypot(4, 4)] * 4)
    np.testing.assert_allclose(lengths, expected, atol=1e-9)
    radius = np.linalg.norm(m.x_ref[m.block_nodes][:, 1:], axis=1)
    np.testing.assert_allclose(radius, 10.6)
    az = np.degrees(m.block_azimuth_rad)
    np.testing.assert_allclose(az[:5], [45, 26.565, 0, -26.565, -45], atol=1e-3)


def test_masses(cfg):
    m = build_model(cfg, 0)
    line = lambda d: cfg.net.density_kg_m3 * math.pi / 4 * d ** 2  # noqa: E731
    tether_mass = (370 * 0.8 * line(cfg.net.main_diameter_m) + 48 * line(cfg.net.side_diameter_m)
                   + np.sum(m.rest_length[m.elem_type == TOWING]) * line(2e-3))
    assert m.mass.sum() == pytest.approx(tether_mass + 10 * 0.17, rel=1e-12)


def test_flat_net_area_is_nominal(cfg):
    m = build_model(cfg, 0)
    series = geometry_series(m, m.x_ref[None])
    assert series['area_m2'][0] == pytest.approx(128.0)
    assert series['perimeter_area_m2'][0] == pytest.approx(128.0)
    assert series['long_side_m'][0] == pytest.approx(16.0)
    assert series['short_side_m'][0] == pytest.approx(8.0)


def test_subdivision(cfg):
    m = build_model(cfg.replace(**{'net.subdivisions': 4}), 0)
    assert m.n_elements == 4 * 440
    towing = np.sort(m.rest_length[m.elem_type == TOWING])
    assert towing[-1] == pytest.approx((10.6 - math.hypot(4, 4)) / 4)
    np.testing.assert_allclose(m.rest_length[m.elem_type != TOWING], 0.2)


@pytest.mark.parametrize('n', [2, 4])
def test_a_seed_stows_the_same_net_at_every_subdivision(cfg, n):
    """Grid nodes and blocks start where they do at subdivisions 1; the subdivision nodes
    lie on the chords between their segment's ends, evenly, so every element starts slack."""
    coarse = build_model(cfg, 5)
    fine = build_model(cfg.replace(**{'net.subdivisions': n}), 5)
    grid = coarse.grid_shape[0] * coarse.grid_shape[1]
    np.testing.assert_array_equal(fine.x0[:grid], coarse.x0[:grid])
    np.testing.assert_array_equal(fine.x0[fine.block_nodes], coarse.x0[coarse.block_nodes])
    chords = fine.x0[fine.elem_j] - fine.x0[fine.elem_i]
    spans = coarse.x0[coarse.elem_j] - coarse.x0[coarse.elem_i]
    np.testing.assert_allclose(chords.reshape(-1, n, 3),
                               np.repeat(spans[:, None] / n, n, axis=1), atol=1e-12)
    assert np.all(np.linalg.norm(chords, axis=1) < fine.rest_length)


def test_stowed_state_is_slack_seeded_and_blocks_fly_at_launch_speed(cfg):
    a, b, c = build_model(cfg, 1), build_model(cfg, 1), build_model(cfg, 2)
    np.testing.assert_array_equal(a.x0, b.x0)
    assert not np.array_equal(a.x0, c.x0)
    d = a.x0[a.elem_j] - a.x0[a.elem_i]
    assert np.all(np.linalg.norm(d, axis=1) < a.rest_length)
    speed = np.linalg.norm(a.v0[a.block_nodes], axis=1)
    np.testing.assert_allclose(speed, 30.0)
    axial = a.v0[a.block_nodes] @ a.launch_axis
    np.testing.assert_allclose(axial, 30.0 * math.cos(math.radians(16.0)))
