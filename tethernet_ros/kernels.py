"""numba nopython kernels of the truss solver: arrays in, arrays written in place.

No I/O, no globals; the caller owns the loop and the recording.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def truss_forces(x, v, elem_i, elem_j, rest_length, stiffness, damping, force, tension):
    """Add tension-only truss forces (eq. 1-2) to `force` (n, 3); write `tension` (e,) in N.

    An element pulls with k (l - l0) + c dl/dt when stretched, clipped at zero: tethers
    never push. Slack elements carry nothing.
    """
    for e in range(elem_i.shape[0]):
        i = elem_i[e]
        j = elem_j[e]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        stretch = length - rest_length[e]
        if stretch <= 0.0:
            tension[e] = 0.0
            continue
        inv = 1.0 / length
        ux = dx * inv
        uy = dy * inv
        uz = dz * inv
        rate = ((v[j, 0] - v[i, 0]) * ux + (v[j, 1] - v[i, 1]) * uy
                + (v[j, 2] - v[i, 2]) * uz)
        t = stiffness[e] * stretch + damping[e] * rate
        if t < 0.0:
            t = 0.0
        tension[e] = t
        force[i, 0] += t * ux
        force[i, 1] += t * uy
        force[i, 2] += t * uz
        force[j, 0] -= t * ux
        force[j, 1] -= t * uy
        force[j, 2] -= t * uz


@njit(cache=True, fastmath=False)
def integrate(x, v, force, inv_mass, gravity, in_cabin, cabin_force, cabin_mouth_x,
              dt):
    """Central difference (eq. 10-12) with the cabin's Coulomb resistance.

    v(t+dt/2) = v(t-dt/2) + dt a(t); x(t+dt) = x(t) + dt v(t+dt/2). A node still in the
    cabin loses up to dt*F/m of speed, never more than it has (friction cannot reverse a
    velocity); it leaves the cabin once it is past the mouth, x > cabin_mouth_x.
    """
    for i in range(x.shape[0]):
        vx = v[i, 0] + dt * (force[i, 0] * inv_mass[i] + gravity[0])
        vy = v[i, 1] + dt * (force[i, 1] * inv_mass[i] + gravity[1])
        vz = v[i, 2] + dt * (force[i, 2] * inv_mass[i] + gravity[2])
        if in_cabin[i]:
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            loss = dt * cabin_force[i] * inv_mass[i]
            keep = 0.0 if loss >= speed else 1.0 - loss / speed
            vx *= keep
            vy *= keep
            vz *= keep
        v[i, 0] = vx
        v[i, 1] = vy
        v[i, 2] = vz
        x[i, 0] += dt * vx
        x[i, 1] += dt * vy
        x[i, 2] += dt * vz
        if in_cabin[i] and x[i, 0] > cabin_mouth_x:
            in_cabin[i] = False


@njit(cache=True, fastmath=False)
def advance(x, v, inv_mass, elem_i, elem_j, rest_length, stiffness, damping, gravity,
            in_cabin, cabin_force, cabin_mouth_x, dt, n_steps,
            force, tension, tension_sum):
    """Take `n_steps` steps of size `dt` in place.

    `tension` holds the last step's element tensions; `tension_sum` accumulates them (the
    caller divides by n_steps for a box-filtered tension). Returns False as soon as the
    state is no longer finite.
    """
    for _ in range(n_steps):
        force[:, :] = 0.0
        truss_forces(x, v, elem_i, elem_j, rest_length, stiffness, damping, force, tension)
        for e in range(tension.shape[0]):
            tension_sum[e] += tension[e]
        integrate(x, v, force, inv_mass, gravity, in_cabin, cabin_force, cabin_mouth_x, dt)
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
