"""The asleep bridle's motion on the body (towing.net_model rigid; docs/model.md section 13):
its give under the pull and its wander. No I/O.

Awake, the towed net's bridle does not stay put on the body: on the full model (seeds 16-21,
the target's rate 1 to 3 deg/s; bench/bridle_wander.py) it moves perpendicular to the pull
smoothly, some 13 mm/s per direction, a decimetre or two about its mean with the tow's
libration (some 50 s). Asleep, the composite's bridle point may wander so (towing.bridle_wander_m
> 0; off by default: fitted, it overshoots the bias it was meant to take away): per direction
perpendicular to the pull a noise-driven damped oscillator,

    x'' = -w0^2 x - 2 zeta w0 x' + q xi(t),   q = std sqrt(4 zeta w0^3),

of stationary standard deviation `std` (white noise xi; seeded per run), started at rest at
the bridle's place at sleep, stepped at record instants (semi-implicit Euler; the parts along
the pull removed, so the tension does no work on the point's motion). The nodes do not move.

Awake, the bridle also gives under the pull's part tangential to the body like a spring
through a lag (on the same runs: 32 mm/N through about a second, three quarters of its
motion about its two-minute means): asleep it may give so (towing.bridle_give_m_per_n > 0),
from where it was at sleep, by the compliance times the tangential pull's change since,
through a first-order lag, at most towing.bridle_give_limit_m long (over 10 s the full
model's bridle gives in proportion to the pull's change up to some 5 N, then hardly
further), held while the target turns faster than towing.bridle_give_below_deg_s (early in
the tow, where the full model's bridle does not give so); the wander is then what the give
leaves.
"""
from __future__ import annotations

import math

import numpy as np

WANDER_STREAM = 0x77616E64  # the run seed's stream for the wander ('wand')


class BridleWander:
    """The offset of the asleep bridle point from its place at sleep (m, composite frame)."""

    def __init__(self, std_m: float, period_s: float, damping: float, seed: int):
        self.omega0 = 2.0 * math.pi / period_s
        self.damping = damping
        self.noise = std_m * math.sqrt(4.0 * damping * self.omega0 ** 3)
        self._rng = np.random.default_rng([seed, WANDER_STREAM])
        self.offset = np.zeros(3)
        self.velocity = np.zeros(3)

    def restart(self) -> None:
        """At rest at the bridle's place (on falling asleep)."""
        self.offset[:] = 0.0
        self.velocity[:] = 0.0

    def step(self, pull: np.ndarray, h: float) -> np.ndarray:
        """Advance by h (s), `pull` the pull's unit direction (composite frame); the offset."""
        if self.noise == 0.0:
            return self.offset
        w0, zeta = self.omega0, self.damping
        self.velocity += ((-w0 * w0 * self.offset - 2.0 * zeta * w0 * self.velocity) * h
                          + self.noise * math.sqrt(h) * self._rng.standard_normal(3))
        self.velocity -= (self.velocity @ pull) * pull
        self.offset += self.velocity * h
        self.offset -= (self.offset @ pull) * pull
        return self.offset


def tangential_pull(bridle_m: np.ndarray, pull: np.ndarray, tension_n: float) -> np.ndarray:
    """The pull's part tangential to the body at the bridle (N): T (u - (u . n) n), n the
    radial to `bridle_m` (from the target's centre), u the pull's unit direction."""
    radial = bridle_m / max(float(np.linalg.norm(bridle_m)), 1e-12)
    return tension_n * (pull - (pull @ radial) * radial)


class BridleGive:
    """The asleep bridle point's give under the pull's tangential part (m, the target's
    frame): the compliance times that part's change since sleep through a first-order lag,
    at most `limit_m` long, held while the target turns faster than `below_deg_s`."""

    def __init__(self, compliance_m_per_n: float, lag_s: float, below_deg_s: float,
                 limit_m: float = math.inf):
        self.compliance = compliance_m_per_n
        self.lag_s = lag_s
        self.below_deg_s = below_deg_s
        self.limit_m = limit_m
        self._lagged = np.zeros(3)
        self._zero = np.zeros(3)

    def restart(self, tangential_n: np.ndarray) -> None:
        """On falling asleep, under the tangential pull then (N): the give is zero."""
        self._lagged = tangential_n.copy()
        self._zero = tangential_n.copy()

    def step(self, tangential_n: np.ndarray, h: float, rate_deg_s: float) -> np.ndarray:
        """Advance by h (s) under the tangential pull now (N, held over the step), the
        target's rate `rate_deg_s`; the give."""
        change = (1.0 - math.exp(-h / self.lag_s)) * (tangential_n - self._lagged)
        self._lagged += change
        if rate_deg_s >= self.below_deg_s:
            self._zero += change  # held
        give = self.compliance * (self._lagged - self._zero)
        length = float(np.linalg.norm(give))
        return give if length <= self.limit_m else give * (self.limit_m / length)
