"""The stepper: owns the state, calls the kernels, detects divergence. No I/O."""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .config import Config
from .errors import DivergenceError, ModelError
from .model import NetModel
from .stability import StableStep, stable_step

ENERGY_RUNAWAY_FACTOR = 2.0  # total energy above this x (initial + work of gravity) diverged


def element_wave_speed(cfg: Config, model: NetModel) -> np.ndarray:
    net = cfg.net
    modulus = np.array([net.main_modulus_pa, net.side_modulus_pa, net.towing_modulus_pa])
    return np.sqrt(modulus[model.elem_type] / net.density_kg_m3)


class Solver:
    """Explicit truss solver for one model. `advance(n)` steps; the caller owns the loop."""

    def __init__(self, model: NetModel, cfg: Config, *, dt_s: float | None = None,
                 allow_unstable: bool = False):
        self.model = model
        self.stable: StableStep = stable_step(model, cfg.solver.damping_ratio,
                                              element_wave_speed(cfg, model))
        requested = cfg.solver.dt_s if dt_s is None else dt_s
        if requested > self.stable.dt_s and not allow_unstable:
            raise ModelError(
                f'solver.dt_s = {requested:g} s exceeds the stable step {self.stable.dt_s:.4g} s '
                f'computed for this model (omega_max {self.stable.omega_max_rad_s:.4g} rad/s); '
                'use a smaller dt_s or 0 for automatic')
        self.dt_s = requested if requested > 0 else cfg.solver.cfl_fraction * self.stable.dt_s
        self.x = model.x0.copy()
        self.v = model.v0.copy()
        launch = cfg.launch
        self.force = np.zeros_like(self.x)
        self.folded = np.ones(model.n_elements, dtype=np.bool_)
        self.unfold_force = launch.unfold_resistance_n
        self.tension = np.zeros(model.n_elements)
        self.tension_sum = np.zeros(model.n_elements)
        self.steps = 0
        self.initial_energy = self.energy()['total_j']

    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    def advance(self, n_steps: int) -> None:
        """Take n_steps; raise DivergenceError on a non-finite state or runaway energy."""
        m = self.model
        finite = kernels.advance(
            self.x, self.v, m.inv_mass, m.elem_i, m.elem_j, m.rest_length, m.stiffness,
            m.damping, m.reduced_mass, self.folded, self.unfold_force, m.gravity,
            self.dt_s, n_steps, self.force, self.tension, self.tension_sum)
        self.steps += n_steps
        if not finite:
            raise DivergenceError(f'solver diverged at t = {self.time_s:.4f} s: non-finite '
                                  f'state (dt {self.dt_s:.3g} s, stable {self.stable.dt_s:.3g} s)',
                                  time_s=self.time_s)
        energy = self.energy()['total_j']
        if energy > ENERGY_RUNAWAY_FACTOR * self.initial_energy + 1e-9:
            raise DivergenceError(
                f'solver diverged at t = {self.time_s:.4f} s: energy {energy:.4g} J is over '
                f'{ENERGY_RUNAWAY_FACTOR:g}x the initial {self.initial_energy:.4g} J',
                time_s=self.time_s)

    def take_mean_tension(self, n_steps: int) -> np.ndarray:
        """Element tension averaged over the last n_steps (box filter); resets the sum."""
        mean = self.tension_sum / max(n_steps, 1)
        self.tension_sum[:] = 0.0
        return mean

    def energy(self) -> dict[str, float]:
        """Kinetic (half-step velocities), elastic and gravitational energy in J."""
        m = self.model
        kinetic = 0.5 * float(np.sum(m.mass * np.einsum('ij,ij->i', self.v, self.v)))
        d = self.x[m.elem_j] - self.x[m.elem_i]
        stretch = np.maximum(np.sqrt(np.einsum('ij,ij->i', d, d)) - m.rest_length, 0.0)
        elastic = 0.5 * float(np.sum(m.stiffness * stretch ** 2))
        potential = -float(np.sum(m.mass * (self.x @ m.gravity)))
        potential -= -float(np.sum(m.mass * (m.x0 @ m.gravity)))
        return {'kinetic_j': kinetic, 'elastic_j': elastic, 'potential_j': potential,
                'total_j': kinetic + elastic + potential}

    def momentum(self) -> np.ndarray:
        return self.model.mass @ self.v


def steps_per_interval(dt_s: float, interval_s: float) -> int:
    return max(1, int(math.ceil(interval_s / dt_s - 1e-9)))
