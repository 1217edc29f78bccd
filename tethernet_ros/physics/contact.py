"""Tether-tether self-contact kernels (eq. 3-9): the narrow phase and its speculative impulses.

Formulation: velocity-level constraints with a one-step look-ahead ("speculative contacts").
After the force update, each candidate pair's gap at the end of the step is predicted from
its closest points and relative normal velocity; if it would close below the sum of the
tether radii, a normal impulse (pushing only, eq. 7) removes exactly the approach that would
penetrate, and a Coulomb friction impulse |j_t| <= mu j_n (eq. 8) opposes the sliding
(eq. 9). Impulses are equal and opposite (eq. 6), spread to the segment nodes by the
barycentric weights of the contact points. Nothing can tunnel: a pair crossing at 30 m/s is
stopped in the step before it would cross. No penalty stiffness, so contact does not lower
the stable time step.

The candidate list (broad phase) is `contact_list`'s.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from tethernet_ros.config import Config
from tethernet_ros.physics.model import NetModel, tether_properties

# stats layout (float64 array, accumulated)
S_REBUILDS, S_CANDIDATES, S_ACTIVE, S_STEPS, S_MAX_PENETRATION = 0, 1, 2, 3, 4
N_STATS = 5
ITERATIONS = 4   # sequential-impulse passes over the contacts of a step
PUSHOUT = 0.2    # fraction of an existing penetration removed per step


@njit(cache=True, boundscheck=False)
def point(x, i):
    """Row i of an (n, 3) array as a tuple (x, y, z)."""
    return x[i, 0], x[i, 1], x[i, 2]


@njit(cache=True, boundscheck=False)
def closest_params(a, b, c, d):
    """Parameters (s, u) of the closest points a + s(b-a), c + u(d-c) of two segments given
    by their end points (x, y, z) (Ericson, Real-Time Collision Detection, 5.1.9)."""
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    dx, dy, dz = d
    d1x, d1y, d1z = bx - ax, by - ay, bz - az
    d2x, d2y, d2z = dx - cx, dy - cy, dz - cz
    rx, ry, rz = ax - cx, ay - cy, az - cz
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        return 0.0, 0.0
    if a <= eps:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d1x * rx + d1y * ry + d1z * rz
    if e <= eps:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps * a * e else 0.0
    u = (b * s + f) / e
    if u < 0.0:
        u = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif u > 1.0:
        u = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, u


@njit(cache=True, boundscheck=False, inline='always')
def segment_distance_sq(x, a, b, c, d):
    """The squared distance (m^2) between the segments from node a to b and from c to d."""
    s, u = closest_params(point(x, a), point(x, b), point(x, c), point(x, d))
    gx = (1 - s) * x[a, 0] + s * x[b, 0] - (1 - u) * x[c, 0] - u * x[d, 0]
    gy = (1 - s) * x[a, 1] + s * x[b, 1] - (1 - u) * x[c, 1] - u * x[d, 1]
    gz = (1 - s) * x[a, 2] + s * x[b, 2] - (1 - u) * x[c, 2] - u * x[d, 2]
    return gx * gx + gy * gy + gz * gz


@njit(cache=True, boundscheck=False)
def lines_apart(x, a, b, c, d, reach):
    """True if the lines through nodes a, b and through c, d are further apart than `reach`
    (m): then so are the segments. Never for parallel lines. No division, no root: a cheap
    reject before `closest_params`."""
    d1x, d1y, d1z = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    d2x, d2y, d2z = x[d, 0] - x[c, 0], x[d, 1] - x[c, 1], x[d, 2] - x[c, 2]
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    w = (x[c, 0] - x[a, 0]) * nx + (x[c, 1] - x[a, 1]) * ny + (x[c, 2] - x[a, 2]) * nz
    return w * w > reach * reach * (nx * nx + ny * ny + nz * nz)


@njit(cache=True, boundscheck=False)
def self_contact(net, state, contact, dt):
    """Apply speculative normal and friction impulses to v (n, 3) for every contact.

    The contacts of a step are the non-adjacent element pairs whose surface gap is at most
    `closing_reach`, twice what the pair closes in one step at its nodes' relative speeds
    (penetrating pairs included): a set that depends on the state only, not on the broad
    phase. They are relaxed together, in element-pair order (sequential impulses with
    accumulated, clamped normal impulses: ITERATIONS passes) so that a node touching several
    tethers ends the step approaching none of them.

    Candidates: `gaps` holds a lower bound on each one's surface gap, its exact gap at the
    build, then lowered at every call by what it can have lost since the last (at most the
    larger displacement of each element's nodes, less any common displacement: `x_prev`
    holds the positions of the last call) and raised to the exact gap whenever that is
    computed. A candidate whose bound exceeds the larger of 2 dt |v_i - v_mean| of each
    element (at least its closing_reach) is skipped without computing its closest points,
    so pairs far apart cost a subtraction per step until they can have closed. Pairs off
    the list are further apart still (`contact_list.needs_rebuild`).
    """
    x, v = state.x, state.v
    inv_mass, elem_i, elem_j, radius = net.inv_mass, net.elem_i, net.elem_j, net.elem_radius
    pairs, gaps, mu, stats = contact.pairs, contact.gaps, contact.friction, contact.stats
    n_pairs = pairs.shape[0]
    cap = 256                      # contacts, grown when needed (most pairs are not)
    geo = np.empty((cap, 11))      # s, u, nx, ny, nz, gap, the 4 node weights w_k / m_k, w
    node = np.empty((cap, 4), np.int64)
    count = 0
    worst = 0.0
    # per node: its displacement since the last call, less the mean (what a pair's gap can
    # have lost is at most the larger of each element's), and its speed about the mean
    # velocity (2 dt times the larger of each element's bounds the pair's closing_reach)
    n = x.shape[0]
    x_prev = contact.x_prev
    shift = np.empty((n, 3))
    mean_shift = np.zeros(3)
    mean_v = np.zeros(3)
    for i in range(n):
        for k in range(3):
            shift[i, k] = x[i, k] - x_prev[i, k]
            mean_shift[k] += shift[i, k]
            mean_v[k] += v[i, k]
    mean_shift /= n
    mean_v /= n
    lost = np.empty(n)
    speed = np.empty(n)
    for i in range(n):
        lost[i] = math.sqrt((shift[i, 0] - mean_shift[0]) ** 2 + (shift[i, 1] - mean_shift[1]) ** 2
                            + (shift[i, 2] - mean_shift[2]) ** 2)
        speed[i] = 2.0 * dt * math.sqrt((v[i, 0] - mean_v[0]) ** 2 + (v[i, 1] - mean_v[1]) ** 2
                                        + (v[i, 2] - mean_v[2]) ** 2)
        for k in range(3):
            x_prev[i, k] = x[i, k]
    # the same per element (the larger of its nodes'), read by every candidate it is in
    n_elements = elem_i.shape[0]
    elem_lost = np.empty(n_elements)
    elem_speed = np.empty(n_elements)
    for e in range(n_elements):
        elem_lost[e] = max(lost[elem_i[e]], lost[elem_j[e]])
        elem_speed[e] = max(speed[elem_i[e]], speed[elem_j[e]])
    for p in range(n_pairs):
        e1 = pairs[p, 0]
        e2 = pairs[p, 1]
        gaps[p] -= elem_lost[e1] + elem_lost[e2]
        reach_step = elem_speed[e1] + elem_speed[e2]
        if gaps[p] > reach_step:
            continue
        a = elem_i[e1]
        b = elem_j[e1]
        c = elem_i[e2]
        d = elem_j[e2]
        # cheap reject: bounding spheres of the two segments, with that approach
        mx = 0.5 * (x[a, 0] + x[b, 0] - x[c, 0] - x[d, 0])
        my = 0.5 * (x[a, 1] + x[b, 1] - x[c, 1] - x[d, 1])
        mz = 0.5 * (x[a, 2] + x[b, 2] - x[c, 2] - x[d, 2])
        h1 = 0.5 * math.sqrt((x[b, 0] - x[a, 0]) ** 2 + (x[b, 1] - x[a, 1]) ** 2
                             + (x[b, 2] - x[a, 2]) ** 2)
        h2 = 0.5 * math.sqrt((x[d, 0] - x[c, 0]) ** 2 + (x[d, 1] - x[c, 1]) ** 2
                             + (x[d, 2] - x[c, 2]) ** 2)
        reach = h1 + h2 + radius[e1] + radius[e2] + reach_step
        if (mx * mx + my * my + mz * mz > reach * reach
                or lines_apart(x, a, b, c, d, radius[e1] + radius[e2] + reach_step)):
            gaps[p] = reach_step  # the gap is larger
            continue
        s, u = closest_params(point(x, a), point(x, b), point(x, c), point(x, d))
        nx = (1 - s) * x[a, 0] + s * x[b, 0] - (1 - u) * x[c, 0] - u * x[d, 0]
        ny = (1 - s) * x[a, 1] + s * x[b, 1] - (1 - u) * x[c, 1] - u * x[d, 1]
        nz = (1 - s) * x[a, 2] + s * x[b, 2] - (1 - u) * x[c, 2] - u * x[d, 2]
        dist = math.sqrt(nx * nx + ny * ny + nz * nz)
        gap = dist - radius[e1] - radius[e2]
        gaps[p] = gap
        if dist < 1e-15 or gap > 0.0 and gap > closing_reach(v, a, b, c, d, dt):
            continue
        if -gap > worst:
            worst = -gap
        if count == cap:
            geo, node = grown(geo), grown(node)
            cap *= 2
        geo[count, 0] = s
        geo[count, 1] = u
        geo[count, 2] = nx / dist
        geo[count, 3] = ny / dist
        geo[count, 4] = nz / dist
        geo[count, 5] = gap
        wa = (1 - s) * inv_mass[a]
        wb = s * inv_mass[b]
        wc = (1 - u) * inv_mass[c]
        wd = u * inv_mass[d]
        geo[count, 6] = wa
        geo[count, 7] = wb
        geo[count, 8] = wc
        geo[count, 9] = wd
        geo[count, 10] = (1 - s) * wa + s * wb + (1 - u) * wc + u * wd
        node[count, 0] = a
        node[count, 1] = b
        node[count, 2] = c
        node[count, 3] = d
        count += 1
    acc = np.zeros(count)          # accumulated normal impulse
    # A contact that did not push is revisited only once its nodes have taken enough kicks
    # since to make it push: its normal velocity vn moves by at most (1 - s)|dv_a| + s|dv_b|
    # + (1 - u)|dv_c| + u|dv_d|, and a push kicks each of its nodes by at most w_k |jn|
    # sqrt(1 + mu^2). Exact: a relaxation that does not push changes nothing (same bits).
    kicked = np.zeros(n)             # per node: the bound on its |dv| summed over the pushes
    slack = np.full(count, -1.0)     # per contact, at its last pass: vn - target_vn, if >= 0
    seen = np.zeros(count)           # ... and its weighted kicks then
    fan = math.sqrt(1.0 + mu * mu)   # |impulse| / |normal impulse| at most
    active = 0
    for it in range(ITERATIONS):
        for k in range(count):
            now = weighted_kicks(kicked, geo, node, k)
            if acc[k] == 0.0 and cannot_push(now - seen[k], slack[k]):
                continue
            before = acc[k]
            slack[k] = _relax(v, geo, node, acc, k, mu, dt)
            seen[k] = now
            if slack[k] < 0.0:
                kick_nodes(kicked, geo, node, k, abs(acc[k] - before) * fan)
                if it == 0:
                    active += 1
    stats[S_CANDIDATES] += n_pairs
    stats[S_ACTIVE] += active
    if worst > stats[S_MAX_PENETRATION]:
        stats[S_MAX_PENETRATION] = worst


@njit(cache=True, boundscheck=False)
def grown(a):
    """A copy of the 2-d array `a` with twice its rows (the first half `a`)."""
    out = np.empty((2 * a.shape[0], a.shape[1]), a.dtype)
    out[:a.shape[0]] = a
    return out


@njit(cache=True, boundscheck=False)
def corner_speed(v, a, b, c, d):
    """The largest |v_i - v_j| over i in (a, b), j in (c, d) (m/s)."""
    top = 0.0
    for i in (a, b):
        for j in (c, d):
            top = max(top, (v[i, 0] - v[j, 0]) ** 2 + (v[i, 1] - v[j, 1]) ** 2
                      + (v[i, 2] - v[j, 2]) ** 2)
    return math.sqrt(top)


@njit(cache=True, boundscheck=False)
def closing_reach(v, a, b, c, d, dt):
    """2 dt max |v_i - v_j|, i in (a, b), j in (c, d): twice what segments a-b and c-d can
    close in one step at their nodes' velocities (m)."""
    return 2.0 * dt * corner_speed(v, a, b, c, d)


@njit(cache=True, boundscheck=False, inline='always')
def weighted_kicks(kicked, geo, node, k):
    """(1 - s) kicked_a + s kicked_b + (1 - u) kicked_c + u kicked_d of contact k: a bound
    on how far its normal velocity has moved since the nodes' kicks were zero."""
    s, u = geo[k, 0], geo[k, 1]
    return ((1 - s) * kicked[node[k, 0]] + s * kicked[node[k, 1]] + (1 - u) * kicked[node[k, 2]]
            + u * kicked[node[k, 3]])


@njit(cache=True, boundscheck=False, inline='always')
def cannot_push(moved, slack):
    """A contact whose normal velocity lay `slack` (>= 0) above its target and has moved by
    at most `moved` since, with a margin for rounding: it would not push now."""
    return moved < slack * (1.0 - 1e-9) - 1e-12


@njit(cache=True, boundscheck=False, inline='always')
def kick_nodes(kicked, geo, node, k, impulse):
    """Add to contact k's nodes' kicks the bound w_k |impulse| on their velocity change."""
    for m in range(4):
        kicked[node[k, m]] += geo[k, 6 + m] * impulse


@njit(cache=True, boundscheck=False)
def _relax(v, geo, node, acc, k, mu, dt):
    """One sequential-impulse update of contact k: -1.0 if it pushed, else its slack
    vn - target_vn >= 0 (by how much its normal velocity may drop before it pushes)."""
    s, u = geo[k, 0], geo[k, 1]
    nx, ny, nz, gap = geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 5]
    a, b, c, d = node[k, 0], node[k, 1], node[k, 2], node[k, 3]
    rvx = (1 - s) * v[a, 0] + s * v[b, 0] - (1 - u) * v[c, 0] - u * v[d, 0]
    rvy = (1 - s) * v[a, 1] + s * v[b, 1] - (1 - u) * v[c, 1] - u * v[d, 1]
    rvz = (1 - s) * v[a, 2] + s * v[b, 2] - (1 - u) * v[c, 2] - u * v[d, 2]
    vn = rvx * nx + rvy * ny + rvz * nz
    w = geo[k, 10]
    if w <= 0.0:
        return math.inf
    target_vn = -gap / dt if gap >= 0.0 else -PUSHOUT * gap / dt
    total = max(acc[k] + (target_vn - vn) / w, 0.0)
    jn = total - acc[k]
    acc[k] = total
    if total <= 0.0:
        return max(vn - target_vn, 0.0)
    apply_impulse(v, geo, node, k, jn, rvx, rvy, rvz, vn, mu)
    return -1.0


@njit(cache=True, boundscheck=False, inline='always')
def apply_impulse(v, geo, node, k, jn, rvx, rvy, rvz, vn, mu):
    """Contact k's normal impulse jn (its geometry in geo[k], its nodes node[k], its relative
    velocity rv and normal part vn before it) with Coulomb friction, at most mu jn against
    the tangential relative velocity, applied to its four nodes' velocities."""
    nx, ny, nz, w = geo[k, 2], geo[k, 3], geo[k, 4], geo[k, 10]
    a, b, c, d = node[k, 0], node[k, 1], node[k, 2], node[k, 3]
    jx = jn * nx
    jy = jn * ny
    jz = jn * nz
    tx = rvx - vn * nx
    ty = rvy - vn * ny
    tz = rvz - vn * nz
    vt = math.sqrt(tx * tx + ty * ty + tz * tz)
    if vt > 1e-12 and mu > 0.0 and jn > 0.0:
        jt = min(vt / w, mu * jn) / vt
        jx -= jt * tx
        jy -= jt * ty
        jz -= jt * tz
    wa, wb, wc, wd = geo[k, 6], geo[k, 7], geo[k, 8], geo[k, 9]
    v[a, 0] += wa * jx
    v[a, 1] += wa * jy
    v[a, 2] += wa * jz
    v[b, 0] += wb * jx
    v[b, 1] += wb * jy
    v[b, 2] += wb * jz
    v[c, 0] -= wc * jx
    v[c, 1] -= wc * jy
    v[c, 2] -= wc * jz
    v[d, 0] -= wd * jx
    v[d, 1] -= wd * jy
    v[d, 2] -= wd * jz


def element_radius(model: NetModel, cfg: Config) -> np.ndarray:
    """(e,) m, each element's tether radius."""
    diameter, _ = tether_properties(cfg)
    return 0.5 * diameter[model.elem_type]
