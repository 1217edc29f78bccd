"""numba nopython kernels of the truss solver: containers in, their arrays written in place.

No I/O, no globals; the caller owns the loop and the recording. The containers (state.py)
name what each kernel reads and writes: `Net` (frozen), `NetState`, `ContactState`, `Target`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from tethernet_ros.physics.closing import free_line_energy, line_forces, reel_in
from tethernet_ros.physics.contact import N_STATS, S_STEPS, self_contact
from tethernet_ros.physics.contact_fast import FAST, SCHEMES, fast_contact
from tethernet_ros.physics.contact_list import N_BOUNDS, N_FRAME, update_list
from tethernet_ros.physics.rigging import (
    L_ACTIVE,
    L_DRUM,
    L_PEAK,
    L_REST,
    L_TENSION,
    L_WORK,
    LP_DAMPING,
    LP_EA,
    LP_MIN,
    LP_MU,
    LP_SPEED,
    LP_STALL,
    LP_WINCHES,
    idle_rig,
)
from tethernet_ros.physics.sleep import advance_asleep, merge, split
from tethernet_ros.physics.state import ContactState, Net, NetState, Target
from tethernet_ros.physics.target import (
    BODY,
    N_BOX,
    N_EVENTS,
    N_TPARAMS,
    STATE_SIZE,
    angular_velocity,
    body_omega,
    integrate_target,
    inverse_inertia_world,
    new_events,
    rigid_motion,
    rotation,
    target_contact,
    target_state,
)
from tethernet_ros.physics.tether import tether_step, wrench_step


@njit(cache=True, boundscheck=False)
def _element_rate(x, v, i, j, dx, dy, dz, inv):
    """Elongation rate (m/s) of the element from node i to node j, chord (dx, dy, dz)."""
    return ((v[j, 0] - v[i, 0]) * dx + (v[j, 1] - v[i, 1]) * dy
            + (v[j, 2] - v[i, 2]) * dz) * inv


@njit(cache=True, boundscheck=False, inline='always')
def _resistance(net, e, growth):
    """The unfolding resistance law (N) of element e's segment, its chord lengthening at
    `growth` (m/s): min(F_u, m_red growth / dt_1) while it lengthens, else nothing."""
    if growth <= 0.0:
        return 0.0
    return min(net.unfold_force_n, net.segment_reduced_mass[e] * growth / net.unfold_dt_s)


@njit(cache=True, boundscheck=False, inline='always')
def _chord(x, i, j):
    """The vector (m) from node i to node j."""
    return x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2]


@njit(cache=True, boundscheck=False, inline='always')
def _taut(stiffness, damping, rest_length, length, rate):
    """Tension (N) of a taut element, `length` (m) lengthening at `rate` (m/s):
    k (l - l0) + c dl/dt, clipped at zero: tethers never push (eq. 1-2)."""
    t = stiffness * (length - rest_length) + damping * rate
    if t < 0.0:
        t = 0.0
    return t


@njit(cache=True, boundscheck=False, inline='always')
def _pull(force, i, j, t, inv, dx, dy, dz):
    """Add tension t (N) along the chord (dx, dy, dz) of length 1 / inv: +node i, -node j."""
    s = t * inv
    fx = s * dx
    fy = s * dy
    fz = s * dz
    force[i, 0] += fx
    force[i, 1] += fy
    force[i, 2] += fz
    force[j, 0] -= fx
    force[j, 1] -= fy
    force[j, 2] -= fz


@njit(cache=True, boundscheck=False)
def _any_folded(folded, per_segment):
    """True if some segment (its first element) is still folded."""
    for first in range(0, folded.shape[0], per_segment):
        if folded[first]:
            return True
    return False


@njit(cache=True, boundscheck=False)
def truss_forces(net, state):
    """Add tether forces to the state's `force` (n, 3); write its `tension` (e,) in N.

    Taut: k (l - l0) + c dl/dt, clipped at zero: tethers never push (eq. 1-2). Slack: nothing,
    except in a segment still `folded` (never yet pulled out), where every slack element
    carries the segment's unfolding resistance (`_resistance`).

    One pass over the elements, segment by segment (a segment's elements are consecutive):
    a folded segment's length is summed as its elements are stepped, and its slack elements,
    whose tension needs that sum, get their force once the segment is done. A node inside a
    segment has no other element, a segment's end nodes one each from it: the forces are
    added in the same order, to the bit, as by a pass per element. Once every segment is
    pulled out, a plain loop over the elements.
    """
    x, v, force, tension, folded = state.x, state.v, state.force, state.tension, state.folded
    elem_i, elem_j, rest_length = net.elem_i, net.elem_j, net.rest_length
    stiffness, damping = net.stiffness, net.damping
    per_segment = net.segment_elements
    if per_segment == 1:  # each element is its segment (the hot case): its chord
        for e in range(elem_i.shape[0]):
            i = elem_i[e]
            j = elem_j[e]
            dx, dy, dz = _chord(x, i, j)
            length_sq = dx * dx + dy * dy + dz * dz
            l0 = rest_length[e]
            t = 0.0
            inv = 0.0
            if length_sq > l0 * l0:
                folded[e] = False  # pulled out
                length = math.sqrt(length_sq)
                inv = 1.0 / length
                t = _taut(stiffness[e], damping[e], l0, length,
                          _element_rate(x, v, i, j, dx, dy, dz, inv))
            elif folded[e] and length_sq > 1e-24:
                inv = 1.0 / math.sqrt(length_sq)
                t = _resistance(net, e, _element_rate(x, v, i, j, dx, dy, dz, inv))
            tension[e] = t
            if t > 0.0:
                _pull(force, i, j, t, inv, dx, dy, dz)
        return
    if not _any_folded(folded, per_segment):  # every segment pulled out: elastic only
        for e in range(elem_i.shape[0]):
            i = elem_i[e]
            j = elem_j[e]
            dx, dy, dz = _chord(x, i, j)
            length_sq = dx * dx + dy * dy + dz * dz
            l0 = rest_length[e]
            t = 0.0
            if length_sq > l0 * l0:
                length = math.sqrt(length_sq)
                inv = 1.0 / length
                t = _taut(stiffness[e], damping[e], l0, length,
                          _element_rate(x, v, i, j, dx, dy, dz, inv))
                if t > 0.0:
                    _pull(force, i, j, t, inv, dx, dy, dz)
            tension[e] = t
        return
    for first in range(0, elem_i.shape[0], per_segment):
        last = first + per_segment - 1
        unfolding = folded[first]
        path = 0.0  # the folded segment's length along its elements
        for e in range(first, last + 1):
            i = elem_i[e]
            j = elem_j[e]
            dx, dy, dz = _chord(x, i, j)
            length_sq = dx * dx + dy * dy + dz * dz
            l0 = rest_length[e]
            t = 0.0
            if length_sq > l0 * l0:
                length = math.sqrt(length_sq)
                path += length
                inv = 1.0 / length
                t = _taut(stiffness[e], damping[e], l0, length,
                          _element_rate(x, v, i, j, dx, dy, dz, inv))
                if t > 0.0:
                    _pull(force, i, j, t, inv, dx, dy, dz)
            elif unfolding:
                path += math.sqrt(length_sq)
                if length_sq > 1e-24:
                    t = -1.0  # slack in a folded segment: its resistance, once the sum is known
            tension[e] = t
        if not unfolding:
            continue
        resistance = 0.0
        if path > rest_length[first] * per_segment:  # pulled out, for good
            for e in range(first, last + 1):
                folded[e] = False
        else:
            i = elem_i[first]
            j = elem_j[last]
            dx, dy, dz = _chord(x, i, j)
            length_sq = dx * dx + dy * dy + dz * dz
            if length_sq > 1e-24:
                resistance = _resistance(net, first, _element_rate(
                    x, v, i, j, dx, dy, dz, 1.0 / math.sqrt(length_sq)))
        for e in range(first, last + 1):
            if tension[e] < 0.0:
                tension[e] = resistance
                if resistance > 0.0:
                    i = elem_i[e]
                    j = elem_j[e]
                    dx, dy, dz = _chord(x, i, j)
                    _pull(force, i, j, resistance, 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz),
                          dx, dy, dz)


@njit(cache=True, boundscheck=False)
def integrate(net, state, dt):
    """Central difference (eq. 10-12): v(t+dt/2) = v(t-dt/2) + dt a(t), x(t+dt) = x(t) + dt v.

    Consumes `force`: it is zeroed for the next step.
    """
    x, v, force = state.x, state.v, state.force
    inv_mass, gravity = net.inv_mass, net.gravity
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for i in range(x.shape[0]):
        im = inv_mass[i]
        vx = v[i, 0] + dt * (force[i, 0] * im + gx)
        vy = v[i, 1] + dt * (force[i, 1] * im + gy)
        vz = v[i, 2] + dt * (force[i, 2] * im + gz)
        v[i, 0] = vx
        v[i, 1] = vy
        v[i, 2] = vz
        x[i, 0] += dt * vx
        x[i, 1] += dt * vy
        x[i, 2] += dt * vz
        force[i, 0] = 0.0
        force[i, 1] = 0.0
        force[i, 2] = 0.0


@njit(cache=True, boundscheck=False)
def all_finite(a):
    """True if every entry of `a` is finite."""
    for value in a.flat:
        if not math.isfinite(value):
            return False
    return True


@njit(cache=True, boundscheck=False, nogil=True)
def advance(net, state, dt, n_steps):
    """Take `n_steps` steps of size `dt` in place; `force` must be zero on entry (and is on
    exit). `tension` holds the last step's element tensions. Returns False if the state is no
    longer finite.
    """
    for _ in range(n_steps):
        truss_forces(net, state)
        integrate(net, state, dt)
    return all_finite(state.x) and all_finite(state.v)


@njit(cache=True, boundscheck=False)
def update_velocity(net, state, dt):
    """v(t+dt/2) = v(t-dt/2) + dt a(t); consumes (zeroes) `force`."""
    v, force, inv_mass, gravity = state.v, state.force, net.inv_mass, net.gravity
    for i in range(v.shape[0]):
        im = inv_mass[i]
        for k in range(3):
            v[i, k] += dt * (force[i, k] * im + gravity[k])
            force[i, k] = 0.0


@njit(cache=True, boundscheck=False)
def update_position(state, dt):
    """x(t + dt) = x(t) + dt v(t + dt/2)."""
    x, v = state.x, state.v
    for i in range(x.shape[0]):
        for k in range(3):
            x[i, k] += dt * v[i, k]


@njit(cache=True, boundscheck=False, nogil=True)
def advance_contact(net, state, contact, target, rig, dt, n_steps, time_s, self_on, target_on):
    """`advance` with contact, in the stage order: tether forces, velocity update,
    self-contact impulses (if `self_on`; rebuilding the candidate list when needed), target
    contact impulses (if `target_on`), position update, target update. `time_s` is the time
    at entry. Returns False if the state is no longer finite."""
    body = np.zeros(N_FRAME)  # the target's motion, for the self-contact frame
    for step in range(n_steps):
        truss_forces(net, state)
        if rig.line_on and rig.line_state[L_ACTIVE] > 0.0:
            closing_line_forces(state, rig)
        update_velocity(net, state, dt)
        if rig.tether_on:
            tether_step(state.x, state.v, net.inv_mass, rig.bridle, rig.chaser, rig.attach_body,
                        rig.tether_state, rig.tether_params, dt)
            if rig.tether2_on:
                tether_step(state.x, state.v, net.inv_mass, rig.bridle2, rig.chaser,
                            rig.attach_body2, rig.tether2_state, rig.tether2_params, dt)
            wrench_step(rig.chaser, rig.wrench, dt)
        if self_on:
            if target_on:
                rigid_motion(target, body)
            update_list(net, state, contact, body, target_on, dt)
            if contact.scheme == FAST:
                fast_contact(net, state, contact, dt)
            else:
                self_contact(net, state, contact, dt)
            contact.stats[S_STEPS] += 1
        if target_on:
            target_contact(net, state, target, dt, time_s + (step + 1) * dt)
        update_position(state, dt)
        contact.frame_elapsed_s += dt
        if target_on:
            integrate_target(target, dt)
        if rig.tether_on:
            integrate_target(rig.chaser, dt)
        if rig.line_on and rig.line_state[L_ACTIVE] > 0.0:
            reel_closing_line(rig, dt)
    return all_finite(state.x) and all_finite(state.v)


@njit(cache=True, boundscheck=False)
def closing_line_forces(state, rig):
    """Add the active closing line's forces to the state's `force`; note its tension."""
    p, ls = rig.line_params, rig.line_state
    t_w = line_forces(state.x, state.v, rig.path, rig.is_winch, ls[L_REST], p[LP_EA],
                      p[LP_DAMPING], p[LP_MU], state.force, rig.seg_len, rig.seg_dir, rig.ratio,
                      rig.seg_tension)
    ls[L_TENSION] = t_w
    ls[L_PEAK] = max(ls[L_PEAK], t_w)


@njit(cache=True, boundscheck=False)
def reel_closing_line(rig, dt):
    """One step of the closing line's winches: its rest length, their work, the drums."""
    p, ls = rig.line_params, rig.line_state
    rest, work, drum = reel_in(ls[L_REST], ls[L_TENSION], p[LP_WINCHES], p[LP_SPEED],
                               p[LP_STALL], p[LP_MIN], p[LP_EA], dt)
    ls[L_REST] = rest
    ls[L_WORK] += work
    ls[L_DRUM] += drum


@njit(cache=True, boundscheck=False)
def energies(net, state, x_ref):
    """(kinetic, elastic, gravitational) energy in J; potential relative to x_ref."""
    x, v, mass, gravity = state.x, state.v, net.mass, net.gravity
    elem_i, elem_j = net.elem_i, net.elem_j
    rest_length, stiffness = net.rest_length, net.stiffness
    kinetic = 0.0
    potential = 0.0
    for i in range(x.shape[0]):
        kinetic += 0.5 * mass[i] * (v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
        for k in range(3):
            potential -= mass[i] * gravity[k] * (x[i, k] - x_ref[i, k])
    elastic = 0.0
    for e in range(elem_i.shape[0]):
        i = elem_i[e]
        j = elem_j[e]
        length = math.sqrt((x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2
                           + (x[j, 2] - x[i, 2]) ** 2)
        if length > rest_length[e]:
            elastic += 0.5 * stiffness[e] * (length - rest_length[e]) ** 2
    return kinetic, elastic, potential


def warm_up() -> None:
    """Compile (or load from the cache) every kernel, on a two-node problem with the container
    types the Solver builds (the asleep net's too: its first sleep must not stall a run)."""
    x = np.zeros((2, 3))
    x[1, 0] = 1.1
    v, mass, one = np.zeros((2, 3)), np.ones(2), np.ones(1)
    net = Net(mass=mass, inv_mass=np.ones(2), elem_i=[0], elem_j=[1], rest_length=one,
              stiffness=one, damping=np.zeros(1), segment_reduced_mass=one,
              elem_radius=np.full(1, 1e-3), node_radius=np.full(2, 1e-3), gravity=np.zeros(3),
              unfold_force_n=0.0, unfold_dt_s=1.0, segment_elements=1)
    state = NetState(x=x, v=v, force=np.zeros((2, 3)), tension=np.zeros(1),
                     folded=np.ones(1, np.bool_))
    advance(net, state, 1e-3, 1)
    tstate = np.zeros(STATE_SIZE)
    views = target_state(tstate)
    views.quaternion[0] = 1.0
    tparams = np.ones(N_TPARAMS)
    target = Target(*views, params=tparams, events=np.zeros(N_EVENTS),
                    boxes=np.array([[0.0, 0.0, 0.0, 0.5, 0.5, 0.5, BODY]]))
    for scheme in range(len(SCHEMES)):
        contact = ContactState(pairs=np.zeros((0, 2), np.int64), gaps=np.zeros(0),
                               x_build=x.copy(), x_prev=x.copy(), frame=np.zeros(N_FRAME),
                               frame_elapsed_s=0.0,
                               budget=np.zeros(2), moved=np.zeros(2), step=np.zeros(2),
                               bounds=np.zeros(N_BOUNDS), friction=0.2, skin_m=0.01,
                               horizon_s=0.01, stats=np.zeros(N_STATS), scheme=scheme)
        advance_contact(net, state, contact, target, idle_rig(), 1e-3, 1, 0.0, True, True)
    energies(net, state, x)
    asleep = merge(x, v, mass, tstate, tparams, np.zeros(1, np.int64))
    body = Target(*target_state(asleep.state), asleep.params, np.zeros((0, N_BOX)), new_events())
    advance_asleep(body, asleep.bridle_body, asleep.bridle2_body, idle_rig(), contact, 1e-3, 1)
    split(asleep, x, v, tstate, tparams)
    # and those the record instants call from Python (energies, the law's Sense)
    free_line_energy(one, one, 0.5, 1.0)
    angular_velocity(inverse_inertia_world(rotation(views.quaternion), tparams),
                     np.ascontiguousarray(views.angular_momentum))
    body_omega(np.ascontiguousarray(views.quaternion),
               np.ascontiguousarray(views.angular_momentum), tparams)
