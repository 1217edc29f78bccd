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
        self.stable: StableStep = stable_step(model, cfg.launch.block_mass_kg,
                                              cfg.solver.damping_ratio,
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
        self.force = np.zeros_like(self.x)
        self.folded = np.ones(model.n_elements, dtype=np.bool_)
        self.unfold_force = cfg.launch.unfold_resistance_n
        self.tension = np.zeros(model.n_elements)
        self._elem_i = model.elem_i.astype(np.uint64)  # unsigned: no wraparound checks
        self._elem_j = model.elem_j.astype(np.uint64)
        self.steps = 0
        self.initial_energy = self.energy()['total_j']

    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    def advance(self, n_steps: int) -> None:
        """Take n_steps; raise DivergenceError on a non-finite state or runaway energy."""
        m = self.model
        finite = kernels.advance(
            self.x, self.v, m.inv_mass, self._elem_i, self._elem_j, m.rest_length, m.stiffness,
            m.damping, m.reduced_mass, self.folded, self.unfold_force, m.gravity,
            self.dt_s, n_steps, self.force, self.tension)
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

    def energy(self) -> dict[str, float]:
        """Kinetic (half-step velocities), elastic and gravitational energy in J."""
        m = self.model
        kinetic, elastic, potential = kernels.energies(
            self.x, self.v, m.mass, self._elem_i, self._elem_j, m.rest_length, m.stiffness,
            m.gravity, m.x0)
        return {'kinetic_j': kinetic, 'elastic_j': elastic, 'potential_j': potential,
                'total_j': kinetic + elastic + potential}

    def momentum(self) -> np.ndarray:
        return self.model.mass @ self.v


def steps_per_interval(dt_s: float, interval_s: float) -> int:
    return max(1, int(math.ceil(interval_s / dt_s - 1e-9)))
