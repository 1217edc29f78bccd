"""The stable time step of the explicit central-difference scheme (eq. 18-19)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import NetModel


@dataclass(frozen=True)
class StableStep:
    dt_s: float               # the limit used: Gershgorin bound with damping correction
    omega_max_rad_s: float    # upper bound of the highest natural frequency
    element_wave_dt_s: float  # the paper's estimate, min over elements of l0 / sqrt(E / rho)
    limiting_node: int


def stable_step(model: NetModel, damping_ratio: float, wave_speed: np.ndarray) -> StableStep:
    """Stable dt = 2/omega_max (sqrt(1 + zeta^2) - zeta).

    omega_max^2 <= max_i 2 sum_e k_e / m_i (Gershgorin's bound on M^-1 K for the axial
    stiffness of every element at node i): it holds in any configuration, folded or flat,
    so the step stays stable however the net moves. `wave_speed` is sqrt(E/rho) per element.
    """
    ksum = np.zeros(model.n_nodes)
    np.add.at(ksum, model.elem_i, model.stiffness)
    np.add.at(ksum, model.elem_j, model.stiffness)
    omega_sq = 2.0 * ksum * model.inv_mass
    node = int(np.argmax(omega_sq))
    omega = math.sqrt(omega_sq[node])
    dt = 2.0 / omega * (math.sqrt(1.0 + damping_ratio ** 2) - damping_ratio)
    wave_dt = float(np.min(model.rest_length / wave_speed))
    return StableStep(dt_s=dt, omega_max_rad_s=omega, element_wave_dt_s=wave_dt,
                      limiting_node=node)
