"""Mesh convergence of the paper's case (docs/model.md section 8): with the damping and the
unfolding resistance properties of the tether segment, refining 4 to 8 elements per segment
changes little. (From 2 to 4 it does not yet: docs/validation.md.)

The deployment is chaotic (one seed's indices move by up to 0.4 % with the stowed state), so
the check is on ensemble means, docs/validation.md's ensemble of 8 seeds at both resolutions, and it
also checks that this verdict cannot flip with the seeds: the limit clears the observed change
by three standard errors of the difference of the two means."""
import numpy as np
import pytest

from tethernet_ros.capture.simulation import ensemble_seeds, simulate
from tethernet_ros.config import load_config

INDICES = ('max_long_side_m', 'max_short_side_m', 'max_area_m2', 'deployment_distance_m')
SEEDS = 8
# the project's convergence criterion (docs/model.md section 8): a refinement changes every
# index by at most 3 % and the shape-preserving distances by at most 1 m
RELATIVE_LIMIT, SHAPE_LIMIT_M = 0.03, 1.0


@pytest.fixture(scope='module')
def ensembles(paper_config_path):
    """Per subdivisions 4 and 8: the summaries of the same 8 stowed-state seeds."""
    out = {}
    for n in (4, 8):
        cfg = load_config(paper_config_path, [f'net.subdivisions={n}'])
        out[n] = [simulate(cfg, seed=s).summary() for s in ensemble_seeds(cfg.run.seed, SEEDS)]
    return out


def _mean_and_error(rows, get):
    values = np.array([get(r) for r in rows])
    return values.mean(), values.std(ddof=1) / np.sqrt(len(values))


@pytest.mark.parametrize('key', INDICES)
def test_the_index_converges_from_4_to_8_subdivisions(ensembles, key):
    (coarse, se_c), (fine, se_f) = (_mean_and_error(ensembles[n], lambda r: r[key])
                                    for n in (4, 8))
    change, error = fine / coarse - 1.0, np.hypot(se_c, se_f) / coarse
    assert abs(change) + 3 * error <= RELATIVE_LIMIT, (key, change, error)


def test_the_shape_preserving_range_converges_from_4_to_8_subdivisions(ensembles):
    """Its start and its end: every run of both ensembles keeps its shape over one range."""
    ranges = {n: np.array([r['shape_preserving_m'] for r in rows]) for n, rows in
              ensembles.items()}
    assert ranges[4].shape == ranges[8].shape == (SEEDS, 2)
    means = {n: r.mean(axis=0) for n, r in ranges.items()}
    errors = {n: r.std(axis=0, ddof=1) / np.sqrt(SEEDS) for n, r in ranges.items()}
    for a, b, se_a, se_b in zip(means[4], means[8], errors[4], errors[8], strict=True):
        assert abs(b - a) + 3 * np.hypot(se_a, se_b) <= SHAPE_LIMIT_M, (a, b)
