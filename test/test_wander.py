"""The asleep bridle's wander and give (physics/wander.py): the wander's statistics are the
configured ones, it stays perpendicular to the pull, it is seeded, and off it draws nothing;
the give follows the tangential pull's change through its lag."""
from __future__ import annotations

import math

import numpy as np
import pytest

from tethernet_ros.physics.wander import BridleGive, BridleWander, tangential_pull

STD_M, PERIOD_S, DAMPING = 0.107, 51.7, 0.05


def _ensemble(n_runs=64, duration_s=1600.0, h=0.1):
    """|offset|^2 and |velocity|^2 over the second half of n_runs seeded wanders (the first
    is some 5 decay times 1 / (zeta omega0)), the pull turning slowly (as the body's rotation
    turns it in the composite's frame)."""
    off2, vel2, along = [], [], 0.0
    for seed in range(n_runs):
        w = BridleWander(STD_M, PERIOD_S, DAMPING, seed)
        for k in range(int(duration_s / h)):
            a = 0.01 * k * h
            pull = np.array([math.cos(a), math.sin(a), 0.0])
            offset = w.step(pull, h)
            along = max(along, abs(float(offset @ pull)))
            if k * h >= duration_s / 2:
                off2.append(float(offset @ offset))
                vel2.append(float(w.velocity @ w.velocity))
    return np.mean(off2), np.mean(vel2), along


def test_the_wander_has_the_configured_spread_and_speed():
    off2, vel2, along = _ensemble()
    omega0 = 2 * math.pi / PERIOD_S
    # two directions perpendicular to the pull, each of standard deviation STD_M; the speed's
    # std_m omega0 per direction (64 runs x 800 s, some 300 decay times: 8 % on each)
    assert off2 == pytest.approx(2 * STD_M ** 2, rel=0.25)
    assert vel2 == pytest.approx(2 * (STD_M * omega0) ** 2, rel=0.25)
    assert along < 1e-12  # never along the pull: the tension does no work on the motion


def test_the_wander_is_seeded_and_off_draws_nothing():
    pull = np.array([0.0, 0.0, 1.0])
    runs = []
    for seed in (5, 5, 6):
        w = BridleWander(STD_M, PERIOD_S, DAMPING, seed)
        runs.append(np.array([w.step(pull, 0.01).copy() for _ in range(500)]))
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])
    assert np.abs(runs[0]).max() > 1e-4
    off = BridleWander(0.0, PERIOD_S, DAMPING, 5)
    assert not off.step(pull, 0.01).any()
    assert off._rng.bit_generator.state == BridleWander(0.0, PERIOD_S, DAMPING, 5) \
        ._rng.bit_generator.state


def test_the_give_follows_the_pull_through_its_lag_whatever_the_steps():
    """From sleep the give is the compliance times the tangential pull's change through a
    first-order lag: after a step change of the pull held for t, C dF (1 - exp(-t / lag)),
    the same in steps of 0.01 s or 0.3 s; zero at sleep; held (unchanged) while the target
    turns faster than below_deg_s."""
    compliance, lag_s, below = 0.032, 1.0, 6.0
    at_sleep, now = np.array([1.0, -2.0, 0.0]), np.array([4.0, 0.5, 0.0])
    for h in (0.01, 0.3):
        give = BridleGive(compliance, lag_s, below)
        give.restart(at_sleep)
        assert not give.step(at_sleep, h, 3.0).any()
        for _ in range(int(round(3.0 / h))):
            offset = give.step(now, h, 3.0).copy()
        expected = compliance * (now - at_sleep) * (1.0 - math.exp(-3.0 / lag_s))
        np.testing.assert_allclose(offset, expected, rtol=1e-12)
        held = [give.step(2.0 * now, h, 8.0).copy() for _ in range(10)]
        np.testing.assert_allclose(held, [offset] * 10, rtol=1e-12)
        assert np.linalg.norm(give.step(2.0 * now, h, 5.0) - offset) > 1e-6  # gives again


def test_the_give_is_at_most_its_limit_along_its_direction():
    give = BridleGive(0.032, 1.0, 6.0, limit_m=0.05)
    give.restart(np.zeros(3))
    pull = np.array([0.0, 30.0, 40.0])  # a 50 N change: 1.6 m unlimited
    for _ in range(100):
        offset = give.step(pull, 0.1, 3.0)
    np.testing.assert_allclose(offset, 0.05 * pull / 50.0, rtol=1e-6)


def test_the_tangential_pull_is_the_pull_less_its_radial_part():
    bridle, pull = np.array([0.0, 0.0, 2.0]), np.array([0.6, 0.0, 0.8])
    np.testing.assert_allclose(tangential_pull(bridle, pull, 10.0), [6.0, 0.0, 0.0])
