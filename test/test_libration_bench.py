"""bench/libration.py's split of the bridle axis's motion into its swing and its cone."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

SPEC = importlib.util.spec_from_file_location(
    'libration', Path(__file__).resolve().parent.parent / 'bench' / 'libration.py')
libration = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(libration)

THETA = np.radians(20.0)
LINE = np.array([1.0, 0.0, 0.0])
AXIS = np.array([np.cos(THETA), 0.0, np.sin(THETA)])  # tilted from the line toward +z


def test_a_turn_in_the_plane_of_axis_and_line_is_all_swing():
    # omega along -y moves a toward +z: away from the line, theta grows
    theta, radial, azimuthal = libration.axis_motion(AXIS, LINE, np.array([0.0, -0.1, 0.0]))
    assert theta == pytest.approx(THETA)
    assert radial == pytest.approx(0.1 * np.cos(THETA))
    assert azimuthal == pytest.approx(0.0, abs=1e-15)


def test_a_turn_about_the_line_is_all_cone():
    theta, radial, azimuthal = libration.axis_motion(AXIS, LINE, np.array([0.1, 0.0, 0.0]))
    assert radial == pytest.approx(0.0, abs=1e-15)
    assert azimuthal == pytest.approx(0.1 * np.sin(THETA))


def test_windows_report_the_angles_and_the_mean_power():
    t = np.arange(0.0, 20.0, 0.5)
    rows = np.column_stack([t, np.full_like(t, THETA), np.full_like(t, 0.01), np.zeros_like(t),
                            np.full_like(t, 0.01), np.full_like(t, 15.0), np.full_like(t, 15.5),
                            np.where(t < 10.0, -0.002, 0.001)])
    out = libration.windows(rows, 0.0, 10.0)
    assert [w['from_s'] for w in out] == [0.0, 10.0]
    assert out[0]['theta_mean_deg'] == pytest.approx(20.0)
    assert out[0]['radial_rms_deg_s'] == pytest.approx(np.degrees(0.01))
    assert [w['power_mean_mw'] for w in out] == pytest.approx([-2.0, 1.0])
