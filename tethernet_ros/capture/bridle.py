"""The bridle's place on the target, fitted from the main tether's length (docs/gnc.md, "The
example GNC node"). Arrays in, arrays out; no ROS (the example GNC node feeds it from its
estimate, the chaser's odometry and the tether's state, tethernet_ros/ros/gnc_example.py).

While the tether is taut it runs straight from the bridle to the spool, so with d the spool
seen from the target's centre in body axes and L the tether's stretched length,
|d - r_b| = L for the bridle r_b (body axes, from the centre). `BridleFit` keeps the samples
(d, L) of a sliding window and solves that least squares by Gauss-Newton from its last fit:
the residual f = |d - r_b| - L has the gradient -u (u the unit vector from the bridle to the
spool), so each step solves mean(u u^T) dr = mean(u f), in metres and unit vectors (no
squared 40 m lengths). A direction the window's u barely visits (the body has not turned
enough: an eigenvalue of mean(u u^T) under `min_spread`) is left where the last fit (at first
the guess at closing) put it; a step that would leave the body's reach is refused.
"""
from __future__ import annotations

from collections import deque

import numpy as np


def closing_guess(spool_body_m: np.ndarray, radius_m: float) -> np.ndarray:
    """The bridle guessed at the closing: on a sphere of `radius_m` toward the spool (body axes)."""
    d = np.asarray(spool_body_m, dtype=float)
    return radius_m * d / float(np.linalg.norm(d))


def stretched_length_m(paid_out_m: float, tension_n: float, axial_stiffness_n: float) -> float:
    """The tether's length under `tension_n`: the paid-out (unstretched) length times 1 + T/EA."""
    return paid_out_m * (1.0 + tension_n / axial_stiffness_n)


class BridleFit:
    """A body-fixed bridle from (d, L) samples taken while the tether is taut.

    guess_m: the bridle until the samples say better (body axes, m); reach_m: the largest
    |r_b| accepted (the body's half-diagonal); min_tension_n: a sample is taken only above
    this tension (below it the line may be slack and L too long; the default mission's law
    swings the setpoint down to 1.5 N, at which the line is still straight); window_s, period_s: the
    samples of the last window_s, at most one every period_s; min_spread: the smallest
    eigenvalue of mean(u u^T) along which the fit moves the bridle ((sin 13 deg)^2: the
    line's direction in body axes has swept at least that far from its mean plane).
    """

    ITERATIONS = 3  # Gauss-Newton steps per refit (from the last fit: it moves little)

    def __init__(self, guess_m: np.ndarray, *, reach_m: float, min_tension_n: float = 1.0,
                 window_s: float = 20.0, period_s: float = 0.1, min_spread: float = 0.05,
                 min_samples: int = 50):
        self.bridle_m = np.array(guess_m, dtype=float)
        self.reach_m = reach_m
        self.min_tension_n, self.window_s, self.period_s = min_tension_n, window_s, period_s
        self.min_spread, self.min_samples = min_spread, min_samples
        self._samples: deque[tuple[float, np.ndarray, float]] = deque()
        self.fitted_directions = 0  # how many of the three the last fit moved

    def add(self, time_s: float, spool_body_m: np.ndarray, length_m: float,
            tension_n: float) -> np.ndarray:
        """Take one sample (the spool from the centre in body axes, the stretched length and
        the tension at `time_s`) and refit when it is kept; the bridle (body axes, m)."""
        window = self._samples
        while window and window[0][0] < time_s - self.window_s:
            window.popleft()
        if tension_n < self.min_tension_n or (window and time_s - window[-1][0]
                                              < self.period_s - 1e-9):
            return self.bridle_m
        window.append((time_s, np.array(spool_body_m, dtype=float), float(length_m)))
        if len(window) >= self.min_samples:
            self._refit()
        return self.bridle_m

    def _refit(self) -> None:
        d = np.array([s[1] for s in self._samples])
        length = np.array([s[2] for s in self._samples])
        r = self.bridle_m
        for _ in range(self.ITERATIONS):
            span = d - r
            dist = np.linalg.norm(span, axis=1)
            u = span / dist[:, None]
            spread, axes = np.linalg.eigh(u.T @ u / len(u))
            kept = spread >= self.min_spread
            rhs = axes.T @ (u.T @ (dist - length) / len(u))
            step = axes[:, kept] @ (rhs[kept] / spread[kept])
            if float(np.linalg.norm(r + step)) > self.reach_m:
                return  # outside the body: the samples do not fit a body-fixed bridle
            r = r + step
        self.bridle_m, self.fitted_directions = r, int(kept.sum())
