"""numba nopython kernels of the truss solver: arrays in, arrays written in place.

No I/O, no globals; the caller owns the loop and the recording.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def truss_forces(x, v, elem_i, elem_j, rest_length, stiffness, damping, reduced_mass, folded,
                 unfold_force, dt, force, tension):
    """Add tether forces to `force` (n, 3); write `tension` (e,) in N.

    Taut: k (l - l0) + c dl/dt, clipped at zero: tethers never push (eq. 1-2). Slack: nothing,
    except that an element still `folded` (never yet pulled straight) resists lengthening
    with a Coulomb force up to `unfold_force`, capped so it cannot reverse the elongation
    rate within the step. An element is unfolded for good the first time it is taut.
    """
    for e in range(elem_i.shape[0]):
        i = elem_i[e]
        j = elem_j[e]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        stretch = length - rest_length[e]
        tension[e] = 0.0
        if stretch <= 0.0 and not folded[e] or length < 1e-12:
            continue
        inv = 1.0 / length
        ux = dx * inv
        uy = dy * inv
        uz = dz * inv
        rate = ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy
                + (v[j, 2] - v[i, 2]) * uz)
        if stretch > 0.0:
            folded[e] = False
            t = stiffness[e] * stretch + damping[e] * rate
            if t < 0.0:
                t = 0.0
        elif rate > 0.0:
            t = min(unfold_force, reduced_mass[e] * rate / dt)
        else:
            continue
        tension[e] = t
        force[i, 0] += t * ux
        force[i, 1] += t * uy
        force[i, 2] += t * uz
        force[j, 0] -= t * ux
        force[j, 1] -= t * uy
        force[j, 2] -= t * uz


@njit(cache=True, fastmath=False)
def integrate(x, v, force, inv_mass, gravity, dt):
    """Central difference (eq. 10-12): v(t+dt/2) = v(t-dt/2) + dt a(t), x(t+dt) = x(t) + dt v."""
    for i in range(x.shape[0]):
        for k in range(3):
            v[i, k] += dt * (force[i, k] * inv_mass[i] + gravity[k])
            x[i, k] += dt * v[i, k]


@njit(cache=True, fastmath=False)
def advance(x, v, inv_mass, elem_i, elem_j, rest_length, stiffness, damping, reduced_mass,
            folded, unfold_force, gravity, dt, n_steps, force, tension, tension_sum):
    """Take `n_steps` steps of size `dt` in place.

    `tension` holds the last step's element tensions; `tension_sum` accumulates them (the
    caller divides by n_steps for a box-filtered tension). Returns False as soon as the
    state is no longer finite.
    """
    for _ in range(n_steps):
        force[:, :] = 0.0
        truss_forces(x, v, elem_i, elem_j, rest_length, stiffness, damping, reduced_mass,
                     folded, unfold_force, dt, force, tension)
        for e in range(tension.shape[0]):
            tension_sum[e] += tension[e]
        integrate(x, v, force, inv_mass, gravity, dt)
    for i in range(x.shape[0]):
        if not (math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
                and math.isfinite(v[i, 0]) and math.isfinite(v[i, 1])
                and math.isfinite(v[i, 2])):
            return False
    return True


def warm_up() -> None:
    """Compile (or load from cache) the kernels on a two-node problem."""
    x = np.zeros((2, 3))
    x[1, 0] = 1.1
    v = np.zeros((2, 3))
    f = np.zeros((2, 3))
    advance(x, v, np.ones(2), np.array([0], np.int64), np.array([1], np.int64), np.ones(1),
            np.ones(1), np.zeros(1), np.zeros(3), np.zeros(2, np.bool_), np.zeros(2), 0.0, 1e-3, 1, f, np.zeros(1), np.zeros(1))
