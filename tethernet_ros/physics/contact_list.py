"""Tether-tether contact's candidate list (broad phase): the element pairs that can touch
before the list is next checked, kept valid step by step.

A Verlet list. Each element's bounding box is inflated by its tether radius plus
a per-node budget (the skin plus the node's speed relative to the bulk of the net times a
horizon); pairs whose boxes overlap are candidates, found with a sweep along the axis
of largest spread. The list is rebuilt only when some node has moved (relative to the
build's reference frame) more than its budget allows for the next step, so a pair outside
the list can never touch before the next rebuild.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from tethernet_ros.physics.contact import S_REBUILDS, grown, lines_apart, segment_distance_sq

# frame layout (float64[N_FRAME]): the build's reference frame, a rigid motion
FRAME_VELOCITY, FRAME_SPIN, FRAME_ORIGIN = 0, 3, 6
N_FRAME = 9
# bounds layout (float64[N_BOUNDS]): written by needs_rebuild
B_FACTOR, B_SPIN_REACH = 0, 1
N_BOUNDS = 2
# what needs_rebuild finds: the list holds, must be rebuilt, or only lacks unfolded elements
LIST_HOLDS, LIST_REBUILD, LIST_GROWS = 0, 1, 2


@njit(cache=True, boundscheck=False)
def node_budgets(state, contact, body, body_on):
    """Choose the build's reference frame; per-node inflation skin + |v - u(x)| horizon_s (m).

    The frame is a rigid motion at constant velocity, u(x) = V + w x (x - c): either the
    translation at the component-wise median node velocity (w = 0; at launch the net is at
    rest and only the blocks fly, later most of the net moves together), or, if `body_on`,
    the motion of a rigid body at this instant, `body` (N_FRAME,) in the frame layout (the
    target: the net wrapped on a spinning body turns with it), whichever gives the smaller
    sum of node speeds relative to it.
    Distances are the same in any rigid frame, so gaps can be bounded from displacements in
    it. Writes the frame (FRAME_* slots) and budget, and resets the frame's elapsed time.
    """
    x, v, frame, budget = state.x, state.v, contact.frame, contact.budget
    skin, horizon_s = contact.skin_m, contact.horizon_s
    n = v.shape[0]
    frame[:] = 0.0
    for k in range(3):
        frame[FRAME_VELOCITY + k] = np.median(v[:, k])
    if body_on:
        u0, u1, u2 = frame[0], frame[1], frame[2]
        vt = body[FRAME_VELOCITY:FRAME_VELOCITY + 3]
        w = body[FRAME_SPIN:FRAME_SPIN + 3]
        c = body[FRAME_ORIGIN:FRAME_ORIGIN + 3]
        moving = 0.0
        turning = 0.0
        for i in range(n):
            moving += math.sqrt((v[i, 0] - u0) ** 2 + (v[i, 1] - u1) ** 2 + (v[i, 2] - u2) ** 2)
            r0, r1, r2 = x[i, 0] - c[0], x[i, 1] - c[1], x[i, 2] - c[2]
            turning += math.sqrt((v[i, 0] - vt[0] - w[1] * r2 + w[2] * r1) ** 2
                                 + (v[i, 1] - vt[1] - w[2] * r0 + w[0] * r2) ** 2
                                 + (v[i, 2] - vt[2] - w[0] * r1 + w[1] * r0) ** 2)
        if turning < moving:
            frame[:] = body
    contact.frame_elapsed_s = 0.0
    u0, u1, u2 = frame[FRAME_VELOCITY], frame[FRAME_VELOCITY + 1], frame[FRAME_VELOCITY + 2]
    w0, w1, w2 = frame[FRAME_SPIN], frame[FRAME_SPIN + 1], frame[FRAME_SPIN + 2]
    o0, o1, o2 = frame[FRAME_ORIGIN], frame[FRAME_ORIGIN + 1], frame[FRAME_ORIGIN + 2]
    for i in range(n):
        r0, r1, r2 = x[i, 0] - o0, x[i, 1] - o1, x[i, 2] - o2
        rel = math.sqrt((v[i, 0] - u0 - w1 * r2 + w2 * r1) ** 2
                        + (v[i, 1] - u1 - w2 * r0 + w0 * r2) ** 2
                        + (v[i, 2] - u2 - w0 * r1 + w1 * r0) ** 2)
        budget[i] = skin + rel * horizon_s


@njit(cache=True, boundscheck=False)
def build_pairs(net, state, budget):
    """Candidate element pairs (k, 2) and their surface gaps (k,) at build time: non-adjacent
    pairs closer than their radii plus budgets.

    Boxes inflated by radius + budget are swept for overlaps, then each overlapping pair's
    exact segment distance is tested, which keeps the list tight when the net is bunched.

    Folded elements take no part: until a tether has been pulled straight its chord is not
    where the tether is, and the rubbing of its folds is the unfolding resistance.
    """
    x, folded = state.x, state.folded
    elem_i, elem_j, radius = net.elem_i, net.elem_j, net.elem_radius
    live = np.nonzero(~folded)[0]
    ne = live.shape[0]
    lo = np.empty((ne, 3))
    hi = np.empty((ne, 3))
    pads = np.empty(ne)
    if ne < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    for p in range(ne):
        e = live[p]
        i = elem_i[e]
        j = elem_j[e]
        pads[p] = radius[e] + max(budget[i], budget[j])
        for k in range(3):
            a = x[i, k]
            b = x[j, k]
            lo[p, k] = min(a, b) - pads[p]
            hi[p, k] = max(a, b) + pads[p]
    # sweep along the axis where the boxes spread most
    best, axis = -1.0, 0
    for k in range(3):
        spread = np.max(hi[:, k]) - np.min(lo[:, k])
        if spread > best:
            best, axis = spread, k
    order = np.argsort(lo[:, axis], kind='mergesort')
    k1 = (axis + 1) % 3
    k2 = (axis + 2) % 3
    # boxes in sweep order, contiguous: the inner loop then reads memory sequentially
    slo = np.empty((ne, 3))
    shi = np.empty((ne, 3))
    ends = np.empty((ne, 2), np.int64)
    pad = np.empty(ne)
    for p in range(ne):
        e = order[p]
        pad[p] = pads[e]
        slo[p, 0], slo[p, 1], slo[p, 2] = lo[e, axis], lo[e, k1], lo[e, k2]
        shi[p, 0], shi[p, 1], shi[p, 2] = hi[e, axis], hi[e, k1], hi[e, k2]
        ends[p, 0] = elem_i[live[e]]
        ends[p, 1] = elem_j[live[e]]
    cap = 4 * ne
    pairs = np.empty((cap, 2), np.int64)
    gaps = np.empty(cap)
    count = 0
    for p in range(ne):
        top = shi[p, 0]
        ai = ends[p, 0]
        aj = ends[p, 1]
        for q in range(p + 1, ne):
            if slo[q, 0] > top:
                break
            if (slo[q, 1] > shi[p, 1] or shi[q, 1] < slo[p, 1] or slo[q, 2] > shi[p, 2]
                    or shi[q, 2] < slo[p, 2]):
                continue
            bi = ends[q, 0]
            bj = ends[q, 1]
            if ai == bi or ai == bj or aj == bi or aj == bj:
                continue
            # exact test: can the two tethers touch before the next rebuild?
            ea = live[order[p]]
            eb = live[order[q]]
            reach = pad[p] + pad[q]
            if lines_apart(x, ai, aj, bi, bj, reach):
                continue
            dist_sq = segment_distance_sq(x, ai, aj, bi, bj)
            if dist_sq > reach * reach:
                continue
            if count == cap:
                grown = np.empty((2 * cap, 2), np.int64)
                grown[:cap] = pairs
                pairs = grown
                more = np.empty(2 * cap)
                more[:cap] = gaps
                gaps = more
                cap *= 2
            pairs[count, 0] = min(ea, eb)
            pairs[count, 1] = max(ea, eb)
            gaps[count] = math.sqrt(dist_sq) - radius[ea] - radius[eb]
            count += 1
    # in element order, whatever the sweep's: the impulses are relaxed in this order, so the
    # result does not depend on when the list was built or how much it was inflated
    rank = _pair_order(pairs, count, elem_i.shape[0])
    return pairs[rank], gaps[rank]


@njit(cache=True, boundscheck=False)
def _pair_order(pairs, count, n_elements):
    """The permutation putting pairs[:count] in element-pair order: a counting sort on the
    first element, then an insertion sort on the second within each (short) run. np.argsort
    takes some ten times longer on a few thousand pairs."""
    start = np.zeros(n_elements + 1, np.int64)
    for p in range(count):
        start[pairs[p, 0] + 1] += 1
    for e in range(n_elements):
        start[e + 1] += start[e]
    fill = start[:n_elements].copy()
    rank = np.empty(count, np.int64)
    for p in range(count):
        e = pairs[p, 0]
        rank[fill[e]] = p
        fill[e] += 1
    for e in range(n_elements):
        for k in range(start[e] + 1, start[e + 1]):
            item = rank[k]
            second = pairs[item, 1]
            m = k - 1
            while m >= start[e] and pairs[rank[m], 1] > second:
                rank[m + 1] = rank[m]
                m -= 1
            rank[m + 1] = item
    return rank


@njit(cache=True, boundscheck=False)
def update_list(net, state, contact, body, body_on, dt):
    """Keep the candidate list valid for this step: rebuild it if `needs_rebuild` says so
    (`node_budgets` for the frame and the budgets, each grown to what its node can reach in
    this step if it falls short, then `build_pairs`), or add the elements unfolded since
    (`add_unfolded`) if that is all that changed; `moved` and `step` then hold this step's
    values."""
    change = needs_rebuild(net, state, contact, dt)
    if change == LIST_HOLDS:
        return
    if change == LIST_GROWS and contact.listed.shape[0] == net.elem_i.shape[0]:
        if add_unfolded(net, state, contact):
            return
    node_budgets(state, contact, body, body_on)
    contact.x_build[:, :] = state.x
    needs_rebuild(net, state, contact, dt)  # this step's bounds in the new frame
    _cover_step(contact)
    contact.pairs, contact.gaps = build_pairs(net, state, contact.budget)
    contact.x_prev[:, :] = state.x
    contact.listed = ~state.folded
    contact.stats[S_REBUILDS] += 1


@njit(cache=True, boundscheck=False)
def _cover_step(contact):
    """Grow each node's budget to at least what `needs_rebuild` requires of it in this step
    (k times its step bound plus half the spin reach, with a margin for the rounding of its
    displacement since the build): a skin and horizon too small for the node's speed would
    otherwise leave the new list short of this step's contacts. With the defaults the
    budgets already exceed it: the list is the same."""
    budget, steps, bounds = contact.budget, contact.step, contact.bounds
    factor, half_spin = bounds[B_FACTOR], 0.5 * bounds[B_SPIN_REACH]
    for i in range(budget.shape[0]):
        need = (factor * steps[i] + half_spin) * (1.0 + 1e-9) + 1e-9
        if budget[i] < need:
            budget[i] = need


@njit(cache=True, boundscheck=False)
def add_unfolded(net, state, contact):
    """Add to the list the pairs of the elements unfolded since it was built: each tested
    against every listed element as `build_pairs` would have tested it at the build (the
    build's positions x_build and budgets), which holds while its nodes stay within their
    budgets, as `needs_rebuild` checks for every live element from now on. The new pairs'
    gap bounds are -1 (their closest points computed at the next step). False (nothing
    added) if more than an eighth of the elements unfolded: a rebuild is cheaper then."""
    folded, listed = state.folded, contact.listed
    elem_i, elem_j, radius = net.elem_i, net.elem_j, net.elem_radius
    xb, budget = contact.x_build, contact.budget
    ne = elem_i.shape[0]
    fresh = np.nonzero(~folded & ~listed)[0]
    if 8 * fresh.shape[0] > ne:
        return False
    cap = 64
    added = np.empty((cap, 2), np.int64)
    count = 0
    for e in fresh:
        i = elem_i[e]
        j = elem_j[e]
        pad_e = radius[e] + max(budget[i], budget[j])
        for f in range(ne):
            if not listed[f]:
                continue
            c = elem_i[f]
            d = elem_j[f]
            if i == c or i == d or j == c or j == d:
                continue
            reach = pad_e + radius[f] + max(budget[c], budget[d])
            if lines_apart(xb, i, j, c, d, reach):
                continue
            if segment_distance_sq(xb, i, j, c, d) > reach * reach:
                continue
            if count == cap:
                added = grown(added)
                cap *= 2
            added[count, 0] = min(e, f)
            added[count, 1] = max(e, f)
            count += 1
        listed[e] = True  # the later fresh elements are tested against this one too
    k = contact.pairs.shape[0]
    pairs = np.empty((k + count, 2), np.int64)
    pairs[:k] = contact.pairs
    pairs[k:] = added[:count]
    gaps = np.full(k + count, -1.0)
    gaps[:k] = contact.gaps
    rank = _pair_order(pairs, k + count, ne)
    contact.pairs, contact.gaps = pairs[rank], gaps[rank]
    return True


@njit(cache=True, boundscheck=False)
def needs_rebuild(net, state, contact, dt):
    """Whether the candidate list holds every contact of this step (see `contact.self_contact`):
    LIST_HOLDS, LIST_REBUILD (it may miss one), or LIST_GROWS (it would hold, but elements
    have unfolded since it was built: `add_unfolded` takes them in).

    Writes each node's displacement since the build, in the build's frame, into the
    contact's `moved` and a bound on its displacement in this step, in that frame, into its
    `step` (m). After tau of the frame's elapsed time a node at x is at
    y = R(-w tau) (x - c - u tau) in the frame (c its origin at the build); in the step it
    moves in the frame by at most dt |v - u - w x z| + (w dt)^2 / 2 (|z| + dt |v - u|)
    + dt^2 |w| |v - u|, z = x - c - u tau (the first term alone without spin), and the
    first term bounds dt |v - u(x)|, u(x) the frame's velocity at x.

    Two nodes i, j then approach at most at |v_i - u(x_i)| + |v_j - u(x_j)| + |w| |x_i - x_j|,
    so a pair's `closing_reach` is at most k (step_i + step_j) + spin_reach, k = 2 / (1 - s),
    spin_reach = s L / (1 - s), s = 2 dt |w|, L twice the longest element and radius (the
    nodes of a pair within its reach are at most that plus the reach apart); both go into
    the contact's `bounds`. Rebuild when a live element's larger displacement plus k times
    its larger step plus half the spin reach exceeds its inflation (the larger budget of its
    nodes): an unlisted pair, further apart than the sum of its elements' inflations at the
    build, is then further apart than its closing_reach. Folded elements are not listed; one
    that has unfolded since the build is within its budget too when no rebuild is due, so
    its pairs can be found from the build's positions (LIST_GROWS).
    """
    x, v, x_build, frame = state.x, state.v, contact.x_build, contact.frame
    budget, moved, steps = contact.budget, contact.moved, contact.step
    bounds, tau = contact.bounds, contact.frame_elapsed_s
    elem_i, elem_j, folded = net.elem_i, net.elem_j, state.folded
    u0, u1, u2 = frame[FRAME_VELOCITY], frame[FRAME_VELOCITY + 1], frame[FRAME_VELOCITY + 2]
    w0, w1, w2 = frame[FRAME_SPIN], frame[FRAME_SPIN + 1], frame[FRAME_SPIN + 2]
    o0, o1, o2 = frame[FRAME_ORIGIN], frame[FRAME_ORIGIN + 1], frame[FRAME_ORIGIN + 2]
    p0, p1, p2 = o0 + u0 * tau, o1 + u1 * tau, o2 + u2 * tau
    spin = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    # R(-w tau) z = z cos(phi) - (k x z) sin(phi) + k (k . z) (1 - cos(phi)), k = w / |w|
    phi = spin * tau
    cos_phi, sin_phi = math.cos(phi), math.sin(phi)
    k0, k1, k2 = (w0 / spin, w1 / spin, w2 / spin) if spin > 0.0 else (0.0, 0.0, 0.0)
    turn = 0.5 * (spin * dt) ** 2
    spin_reach = 0.0
    s = 2.0 * dt * spin
    if spin > 0.0:
        longest_sq = 0.0
        for e in range(elem_i.shape[0]):
            i = elem_i[e]
            j = elem_j[e]
            longest_sq = max(longest_sq, (x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2
                             + (x[j, 2] - x[i, 2]) ** 2)
        spin_reach = s * 2.0 * (math.sqrt(longest_sq) + np.max(net.elem_radius)) / (1.0 - s)
    factor = 2.0 / (1.0 - s)
    bounds[B_FACTOR] = factor
    bounds[B_SPIN_REACH] = spin_reach
    for i in range(x.shape[0]):
        z0, z1, z2 = x[i, 0] - p0, x[i, 1] - p1, x[i, 2] - p2
        if spin > 0.0:
            kz = k0 * z0 + k1 * z1 + k2 * z2
            y0 = z0 * cos_phi - (k1 * z2 - k2 * z1) * sin_phi + k0 * kz * (1.0 - cos_phi)
            y1 = z1 * cos_phi - (k2 * z0 - k0 * z2) * sin_phi + k1 * kz * (1.0 - cos_phi)
            y2 = z2 * cos_phi - (k0 * z1 - k1 * z0) * sin_phi + k2 * kz * (1.0 - cos_phi)
        else:
            y0, y1, y2 = z0, z1, z2
        d = math.sqrt((y0 - x_build[i, 0] + o0) ** 2 + (y1 - x_build[i, 1] + o1) ** 2
                      + (y2 - x_build[i, 2] + o2) ** 2)
        a0, a1, a2 = v[i, 0] - u0, v[i, 1] - u1, v[i, 2] - u2
        step = dt * math.sqrt((a0 - w1 * z2 + w2 * z1) ** 2 + (a1 - w2 * z0 + w0 * z2) ** 2
                              + (a2 - w0 * z1 + w1 * z0) ** 2)
        if spin > 0.0:
            drift = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            step += (turn * (math.sqrt(z0 * z0 + z1 * z1 + z2 * z2) + dt * drift)
                     + dt * dt * spin * drift)
        moved[i] = d
        steps[i] = step
    listed = contact.listed
    sized = listed.shape[0] == elem_i.shape[0]  # not before the first build
    rebuild = grows = False
    for e in range(elem_i.shape[0]):
        if folded[e]:
            continue
        grows = grows or not (sized and listed[e])
        i = elem_i[e]
        j = elem_j[e]
        if (max(moved[i], moved[j]) + factor * max(steps[i], steps[j]) + 0.5 * spin_reach
                > max(budget[i], budget[j])):
            rebuild = True
    if rebuild:
        return LIST_REBUILD
    return LIST_GROWS if grows else LIST_HOLDS
