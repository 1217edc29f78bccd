"""The paper's baseline deployment (Table 3) and its parameter trends, as ensembles."""
import pytest

from tethernet_ros.capture.simulation import ensemble_seeds, simulate
from tethernet_ros.capture.statistics import ensemble_summary
from tethernet_ros.config import load_config
from tethernet_ros.reference import PAPER_BASELINE, TOLERANCE

ENSEMBLE = 8


def _ensemble(cfg):
    return ensemble_summary([simulate(cfg, seed=s).summary()
                             for s in ensemble_seeds(cfg.run.seed, ENSEMBLE)])


@pytest.fixture(scope='module')
def baseline(paper_config_path):
    return _ensemble(load_config(paper_config_path))


@pytest.mark.parametrize('key', ['max_long_side_m', 'max_short_side_m', 'max_area_m2',
                                 'deployment_distance_m'])
def test_baseline_index_within_tolerance(baseline, key):
    assert baseline[key]['mean'] == pytest.approx(PAPER_BASELINE[key], abs=TOLERANCE[key])


def test_baseline_shape_preserving_range(baseline):
    start, end = baseline['shape_preserving_m']
    assert start['count'] == end['count'] == ENSEMBLE
    ref_start, ref_end = PAPER_BASELINE['shape_preserving_m']
    assert start['mean'] == pytest.approx(ref_start, abs=TOLERANCE['shape_preserving_m'])
    assert end['mean'] == pytest.approx(ref_end, abs=TOLERANCE['shape_preserving_m'])


def test_baseline_rebounds_after_the_maximum(baseline):
    """Every member's area falls below 25 % of its maximum within 4 s of launch."""
    assert baseline['rebound_time_s']['count'] == ENSEMBLE
    assert baseline['rebound_time_s']['max'] <= 4.0


def test_main_tether_tension_peaks_at_full_deployment_like_the_papers(baseline):
    """Fig. 9 way (most loaded main element, 0.1 s average): within a factor of 2 of the
    paper's 2.6 N, inside 1.0-2.0 s. (Side and towing: docs/validation.md.)"""
    paper = PAPER_BASELINE['peak_tension_n']['main']
    assert paper / 2 <= baseline['fig9_tension_n']['main']['mean'] <= 2 * paper
    when = baseline['fig9_tension_time_s']['main']
    assert 1.0 <= when['min'] and when['max'] <= 2.0


def test_ensemble_is_reproducible(paper_config_path):
    cfg = load_config(paper_config_path)
    a = simulate(cfg, seed=42).summary()
    b = simulate(cfg, seed=42).summary()
    a.pop('wall_s'), b.pop('wall_s')
    assert a == b


@pytest.fixture(scope='module')
def sweeps(paper_config_path):
    base = load_config(paper_config_path)
    out = {}
    for key, values in (('launch.block_mass_kg', (0.15, 0.17, 0.19)),
                        ('launch.speed_mps', (20.0, 30.0, 40.0))):
        out[key] = [_ensemble(base.replace(**{key: v, 'solver.duration_s': 6.0}))
                    for v in values]
    return out


@pytest.mark.parametrize('key', ['launch.block_mass_kg', 'launch.speed_mps'])
@pytest.mark.parametrize('index', ['max_area_m2', 'max_long_side_m', 'max_short_side_m'])
def test_deployment_grows_with_block_mass_and_launch_speed(sweeps, key, index):
    means = [s[index]['mean'] for s in sweeps[key]]
    assert means[0] < means[1] < means[2], means


def test_at_20_mps_the_area_never_reaches_80_percent(sweeps):
    slow = sweeps['launch.speed_mps'][0]
    assert slow['max_area_m2']['max'] < 0.8 * 128.0
    assert slow['shape_preserving_m'] is None


def test_faster_launch_widens_the_shape_preserving_range(sweeps):
    _, mid, fast = sweeps['launch.speed_mps']
    def width(stats):
        start, end = stats['shape_preserving_m']
        return end['mean'] - start['mean']
    assert width(fast) > width(mid)
