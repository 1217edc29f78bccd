"""Indices from recorded frames: the Fig. 9 tensions beside the largest samples."""
import numpy as np
import pytest

from tethernet_ros.capture.metrics import (
    TENSION_WINDOW_S,
    fig9_tensions,
    frame_geometry,
    geometry_series,
    peak_tensions,
)
from tethernet_ros.config import load_config
from tethernet_ros.physics.model import MAIN, SIDE, TOWING, build_model


@pytest.fixture(scope='module')
def model(paper_config_path):
    return build_model(load_config(paper_config_path), 0)


def test_fig9_tension_is_the_most_loaded_elements_smoothed_peak_not_a_spike(model):
    """A one-frame 20 N spike on one main element, a 3 N load held 0.4 s on another: the
    Fig. 9 figure is the held load and its time, the largest sample the spike."""
    t = np.arange(400) * 0.01
    tension = np.zeros((t.size, model.n_elements))
    main = np.flatnonzero(model.elem_type == MAIN)
    side = np.flatnonzero(model.elem_type == SIDE)
    tension[30, main[0]] = 20.0
    held = (t >= 1.2) & (t < 1.6)
    tension[held, main[5]] = 3.0
    tension[held, main[6]] = 2.0
    tension[:, side[3]] = 1.5  # constant from first to last frame: its own average, ends too
    peak, when = fig9_tensions(model, t, tension)
    sampled, sampled_when = peak_tensions(model, t, tension)
    assert peak['main'] == pytest.approx(3.0)
    assert 1.2 + TENSION_WINDOW_S / 2 - 0.01 <= when['main'] <= 1.6 - TENSION_WINDOW_S / 2
    assert sampled['main'] == 20.0 and sampled_when['main'] == pytest.approx(0.3)
    assert peak['side'] == pytest.approx(1.5) and sampled['side'] == 1.5
    assert peak['towing'] == 0.0 and np.any(model.elem_type == TOWING)


def test_fig9_tension_never_exceeds_the_largest_sample(model):
    rng = np.random.default_rng(3)
    t = np.arange(200) * 0.0107
    tension = rng.exponential(1.0, size=(t.size, model.n_elements))
    peak, _ = fig9_tensions(model, t, tension)
    sampled, _ = peak_tensions(model, t, tension)
    for kind in peak:
        assert 0.0 < peak[kind] < sampled[kind]


def test_one_frames_geometry_is_the_series_formula(model):
    """The metrics' single-frame pass (frame_geometry) gives the series' sides and areas of
    scattered and deployed frames to round-off, and a skewed frame's differ."""
    rng = np.random.default_rng(3)
    frames = model.x0 + rng.normal(size=(6, *model.x0.shape)) * np.arange(6)[:, None, None]
    series = geometry_series(model, frames)
    for k, x in enumerate(frames):
        got = frame_geometry(model, x)
        assert set(got) == set(series) - {'launch_distance_m'}
        for key, value in got.items():
            assert value == pytest.approx(series[key][k], rel=1e-12, abs=1e-12), key
    assert frame_geometry(model, frames[5])['area_m2'] != pytest.approx(series['area_m2'][4])
