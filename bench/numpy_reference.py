"""Plain-numpy reference of one solver step, kept beside the benchmark.

Same physics and stage order as `tethernet_ros.kernels.advance`, vectorised with numpy; the
tests check the two agree, the benchmark measures the speed ratio.
"""
from __future__ import annotations

import numpy as np


def step(x, v, inv_mass, elem_i, elem_j, rest_length, stiffness, damping, gravity,
         in_cabin, cabin_force, cabin_mouth_x, dt):
    """One central-difference step in place; returns the element tensions (N)."""
    d = x[elem_j] - x[elem_i]
    length = np.sqrt(np.einsum('ij,ij->i', d, d))
    u = d / length[:, None]
    rate = np.einsum('ij,ij->i', v[elem_j] - v[elem_i], u)
    stretch = length - rest_length
    tension = np.where(stretch > 0.0,
                       np.maximum(stiffness * stretch + damping * rate, 0.0), 0.0)
    pull = tension[:, None] * u
    force = np.zeros_like(x)
    for axis in range(3):
        force[:, axis] += np.bincount(elem_i, pull[:, axis], minlength=x.shape[0])
        force[:, axis] -= np.bincount(elem_j, pull[:, axis], minlength=x.shape[0])
    v += dt * (force * inv_mass[:, None] + gravity)
    speed = np.sqrt(np.einsum('ij,ij->i', v, v))
    loss = dt * cabin_force * inv_mass
    keep = np.where(loss >= speed, 0.0, 1.0 - loss / np.where(speed > 0, speed, 1.0))
    v[in_cabin] *= keep[in_cabin, None]
    x += dt * v
    in_cabin &= x[:, 0] <= cabin_mouth_x
    return tension
