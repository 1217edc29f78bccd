"""The `fast` tether-tether contact scheme (contact.scheme fast): contact.py's candidate list
and speculative impulses, with less work per step in a dense wrap.

Against the reference (`contact.self_contact`) three things change:

- Tighter skip bounds: a candidate rejected by the bounding-sphere test keeps the gap that
  test proves (centre distance less half-lengths and radii), not merely "more than this
  step's reach", so it is not tested again until its nodes can have closed that distance.
- A tighter contact set: a pair is relaxed if its gap is at most what it closes in the step
  at its present normal approach plus a slop, dt (max(0, -v_n) + SLOP_SPEED_MPS), or if it
  overlaps, instead of twice its nodes' largest relative speed times dt. A pair left out
  and pushed towards its neighbour by the other contacts of the step can sink by at most
  dt (its induced approach - SLOP_SPEED_MPS) before it is taken up the step after (and its
  overlap pushed out as in the reference).
- A convergence tolerance on the relaxation: passes stop (at most ITERATIONS) after one in
  which no contact's normal velocity changed by more than RELAX_TOL_MPS; what is left is an
  approach of at most that, dt RELAX_TOL_MPS of overlap per step.

Friction, momentum and the pushing-only normal impulse are those of `contact._relax`. One
thread, element-pair order: deterministic, the same on any thread count.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from tethernet_ros.physics.contact import (
    ITERATIONS,
    PUSHOUT,
    S_ACTIVE,
    S_CANDIDATES,
    S_MAX_PENETRATION,
    apply_impulse,
    cannot_push,
    closest_params,
    corner_speed,
    grown,
    kick_nodes,
    lines_apart,
    point,
    weighted_kicks,
)

SCHEMES = ('reference', 'fast')  # contact.scheme, as ContactState.scheme holds it
FAST = 1
SLOP_SPEED_MPS = 0.5   # approach speed allowed for in the contact set beyond the present one
RELAX_TOL_MPS = 1e-3   # the relaxation stops when a pass changes no normal velocity by more


@njit(cache=True, boundscheck=False)
def fast_contact(net, state, contact, dt):
    """Apply speculative normal and friction impulses to v (n, 3): `contact.self_contact`'s
    job with the module's tighter bounds, contact set and relaxation tolerance."""
    x, v = state.x, state.v
    inv_mass, elem_i, elem_j, radius = net.inv_mass, net.elem_i, net.elem_j, net.elem_radius
    pairs, gaps, mu, stats = contact.pairs, contact.gaps, contact.friction, contact.stats
    n_pairs = pairs.shape[0]
    n = x.shape[0]
    x_prev = contact.x_prev
    mean_shift = np.zeros(3)
    mean_v = np.zeros(3)
    for i in range(n):
        for k in range(3):
            mean_shift[k] += x[i, k] - x_prev[i, k]
            mean_v[k] += v[i, k]
    mean_shift /= n
    mean_v /= n
    lost = np.empty(n)    # displacement since the last call, less the mean (m)
    speed = np.empty(n)   # dt |v - mean v| (m)
    for i in range(n):
        lost[i] = math.sqrt((x[i, 0] - x_prev[i, 0] - mean_shift[0]) ** 2
                            + (x[i, 1] - x_prev[i, 1] - mean_shift[1]) ** 2
                            + (x[i, 2] - x_prev[i, 2] - mean_shift[2]) ** 2)
        speed[i] = dt * math.sqrt((v[i, 0] - mean_v[0]) ** 2 + (v[i, 1] - mean_v[1]) ** 2
                                  + (v[i, 2] - mean_v[2]) ** 2)
    slop = dt * SLOP_SPEED_MPS
    cap = 256
    geo = np.empty((cap, 11))      # s, u, nx, ny, nz, gap, the 4 node weights w_k / m_k, w
    node = np.empty((cap, 4), np.int64)
    count = 0
    worst = 0.0
    for p in range(n_pairs):
        e1 = pairs[p, 0]
        e2 = pairs[p, 1]
        a = elem_i[e1]
        b = elem_j[e1]
        c = elem_i[e2]
        d = elem_j[e2]
        # what the pair can close in the step (|v_rel| <= |v_i - mean| + |v_j - mean|), slop
        gap_bound = gaps[p] - max(lost[a], lost[b]) - max(lost[c], lost[d])
        reach = max(speed[a], speed[b]) + max(speed[c], speed[d]) + slop
        if gap_bound > reach:
            gaps[p] = gap_bound
            continue
        # near: the same bounds from the nodes' relative displacements and velocities
        # (the gap changes by at most the largest of its corners' relative displacements)
        gap_bound = gaps[p] - _corner_max(x, x_prev, a, b, c, d)
        reach = dt * corner_speed(v, a, b, c, d) + slop
        gaps[p] = gap_bound
        if gap_bound > reach:
            continue
        rr = radius[e1] + radius[e2]
        mx = 0.5 * (x[a, 0] + x[b, 0] - x[c, 0] - x[d, 0])
        my = 0.5 * (x[a, 1] + x[b, 1] - x[c, 1] - x[d, 1])
        mz = 0.5 * (x[a, 2] + x[b, 2] - x[c, 2] - x[d, 2])
        h1 = 0.5 * math.sqrt((x[b, 0] - x[a, 0]) ** 2 + (x[b, 1] - x[a, 1]) ** 2
                             + (x[b, 2] - x[a, 2]) ** 2)
        h2 = 0.5 * math.sqrt((x[d, 0] - x[c, 0]) ** 2 + (x[d, 1] - x[c, 1]) ** 2
                             + (x[d, 2] - x[c, 2]) ** 2)
        apart = math.sqrt(mx * mx + my * my + mz * mz) - h1 - h2 - rr
        if apart > reach:
            gaps[p] = apart  # a lower bound on the gap (bounding spheres)
            continue
        if lines_apart(x, a, b, c, d, rr + reach):
            gaps[p] = reach
            continue
        s, u = closest_params(point(x, a), point(x, b), point(x, c), point(x, d))
        nx = (1 - s) * x[a, 0] + s * x[b, 0] - (1 - u) * x[c, 0] - u * x[d, 0]
        ny = (1 - s) * x[a, 1] + s * x[b, 1] - (1 - u) * x[c, 1] - u * x[d, 1]
        nz = (1 - s) * x[a, 2] + s * x[b, 2] - (1 - u) * x[c, 2] - u * x[d, 2]
        dist = math.sqrt(nx * nx + ny * ny + nz * nz)
        gap = dist - rr
        gaps[p] = gap
        if dist < 1e-15 or gap > reach:
            continue
        nx /= dist
        ny /= dist
        nz /= dist
        if gap > 0.0:
            vn = ((1 - s) * (v[a, 0] * nx + v[a, 1] * ny + v[a, 2] * nz)
                  + s * (v[b, 0] * nx + v[b, 1] * ny + v[b, 2] * nz)
                  - (1 - u) * (v[c, 0] * nx + v[c, 1] * ny + v[c, 2] * nz)
                  - u * (v[d, 0] * nx + v[d, 1] * ny + v[d, 2] * nz))
            if gap > slop - dt * min(vn, 0.0):
                continue
        elif -gap > worst:
            worst = -gap
        if count == cap:
            geo, node = grown(geo), grown(node)
            cap *= 2
        wa = (1 - s) * inv_mass[a]
        wb = s * inv_mass[b]
        wc = (1 - u) * inv_mass[c]
        wd = u * inv_mass[d]
        g = geo[count]
        g[0], g[1], g[2], g[3], g[4], g[5] = s, u, nx, ny, nz, gap
        g[6], g[7], g[8], g[9] = wa, wb, wc, wd
        g[10] = (1 - s) * wa + s * wb + (1 - u) * wc + u * wd
        node[count, 0] = a
        node[count, 1] = b
        node[count, 2] = c
        node[count, 3] = d
        count += 1
    x_prev[:, :] = x
    acc = np.zeros(count)
    # as in the reference: a contact not pushing is revisited only once the pushes since its
    # last update can have moved its normal velocity past its slack (contact.self_contact)
    kicked = np.zeros(n)
    slack = np.full(count, -1.0)
    seen = np.zeros(count)
    fan = math.sqrt(1.0 + mu * mu)
    active = 0
    for it in range(ITERATIONS):
        change = 0.0
        for k in range(count):
            now = weighted_kicks(kicked, geo, node, k)
            if acc[k] == 0.0 and cannot_push(now - seen[k], slack[k]):
                continue
            before = acc[k]
            dvn, slack[k] = _relax(v, geo, node, acc, k, mu, dt)
            seen[k] = now
            if dvn > 0.0:
                kick_nodes(kicked, geo, node, k, abs(acc[k] - before) * fan)
                if it == 0 and acc[k] > 0.0:
                    active += 1
                change = max(change, dvn)
        if change <= RELAX_TOL_MPS:
            break
    stats[S_CANDIDATES] += n_pairs
    stats[S_ACTIVE] += active
    if worst > stats[S_MAX_PENETRATION]:
        stats[S_MAX_PENETRATION] = worst


@njit(cache=True, boundscheck=False)
def _corner_max(y, y0, a, b, c, d):
    """The largest |(y_i - y0_i) - (y_j - y0_j)| over i in (a, b), j in (c, d)."""
    top = 0.0
    for i in (a, b):
        for j in (c, d):
            top = max(top, (y[i, 0] - y0[i, 0] - y[j, 0] + y0[j, 0]) ** 2
                      + (y[i, 1] - y0[i, 1] - y[j, 1] + y0[j, 1]) ** 2
                      + (y[i, 2] - y0[i, 2] - y[j, 2] + y0[j, 2]) ** 2)
    return math.sqrt(top)


@njit(cache=True, boundscheck=False)
def _relax(v, geo, node, acc, k, mu, dt):
    """One sequential-impulse update of contact k (`contact._relax`'s); returns by how much
    it changed the contact's normal velocity (m/s, 0 if not at all) and, if not at all, its
    slack vn - target_vn >= 0 (else -1)."""
    s, u = geo[k, 0], geo[k, 1]
    nx, ny, nz, gap = geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 5]
    a, b, c, d = node[k, 0], node[k, 1], node[k, 2], node[k, 3]
    w = geo[k, 10]
    if w <= 0.0:
        return 0.0, math.inf
    rvx = (1 - s) * v[a, 0] + s * v[b, 0] - (1 - u) * v[c, 0] - u * v[d, 0]
    rvy = (1 - s) * v[a, 1] + s * v[b, 1] - (1 - u) * v[c, 1] - u * v[d, 1]
    rvz = (1 - s) * v[a, 2] + s * v[b, 2] - (1 - u) * v[c, 2] - u * v[d, 2]
    vn = rvx * nx + rvy * ny + rvz * nz
    target_vn = -gap / dt if gap >= 0.0 else -PUSHOUT * gap / dt
    total = max(acc[k] + (target_vn - vn) / w, 0.0)
    jn = total - acc[k]
    acc[k] = total
    if jn == 0.0:
        return 0.0, max(vn - target_vn, 0.0)
    apply_impulse(v, geo, node, k, jn, rvx, rvy, rvz, vn, mu)
    return abs(jn) * w, -1.0
