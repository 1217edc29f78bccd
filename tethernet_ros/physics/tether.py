"""The main tether: from a point on the chaser (a free rigid body) to the net's bridle.

The tether is massless between its ends: a tension-only spring of rest length s, the length
paid out from the chaser's spool, T = EA (d - s) / s + c dd/dt when positive (docs/model.md,
section 11). The bridle is a massless spreader: the tether ends at the centroid of
the bridle nodes (net nodes around the centre) and its pull is shared equally among them; the
pull's line passes through that centroid, so the pair of forces exerts no net torque. Its
spool works in one of two modes:
- BRAKE (deployment): the spool pays out whenever the tension would exceed the brake force,
  so T <= F_brake; the brake dissipates F_brake per metre paid out.
- WINCH (once the line has closed): tension control about a setpoint T_set: the winch reels
  in below it and pays out above it, at v clip((T - T_set) / T_set, -1, 1), never shorter than
  a minimum length, and slips at T_limit. Paying out under load dissipates: this is where the
  target's spin and the relative motion are taken out.
The chaser is a rigid body like the target (the state.Target container: centre, velocity,
attitude, angular momentum in the launcher frame; physics/target.integrate_target); the
tether's pull acts at the attach point, so linear and angular momentum of chaser + net
(+ target) are conserved without thrust.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from tethernet_ros.physics.target import T_MASS, angular_velocity, inverse_inertia_world, rotation

BRAKE, WINCH = 0.0, 1.0
# tether state layout (float64[N_TETHER_STATE])
S_PAID, S_MODE, S_TENSION, S_BRAKE_WORK, S_WINCH_WORK, S_SLIP_WORK, S_PEAK, S_RATE = range(8)
N_TETHER_STATE = 8  # S_RATE: the paid-out length's rate over the last step (m/s)
# tether params layout (float64[N_TETHER_PARAMS])
P_EA, P_BRAKE, P_LIMIT, P_SPEED, P_MIN, P_DAMPING, P_SETPOINT = 0, 1, 2, 3, 4, 5, 6
N_TETHER_PARAMS = 7
# the chaser's external load (float64[N_WRENCH]): force (N) and torque (N m), launcher frame,
# and the torque's work so far (J)
W_FORCE, W_TORQUE, W_TORQUE_WORK = 0, 3, 6
N_WRENCH = 7


@njit(cache=True, boundscheck=False)
def _pay_out(state, slot, tension, paid_m, ea):
    """Dissipated paying out `paid_m` of rest length at `tension`: the pull's work
    T (1 + eps) ds less the strain energy the paid-out line carries away, 0.5 EA eps^2 ds
    (the spool holds the line unstrained)."""
    state[slot] += tension * paid_m * (1.0 + 0.5 * tension / ea)


@njit(cache=True, boundscheck=False)
def tether_step(x, v, inv_mass, bridle, chaser, attach_body, state, params, dt):
    """One step of the tether, after the velocity update: the pull T dt acts as equal and
    opposite impulses on the bridle nodes (`bridle`, int array; shared equally) and on the
    chaser (a rigid body container, state.Target) at its attach point; the spool pays out or
    reels in. `state` and the chaser are updated in place."""
    share = 1.0 / bridle.shape[0]
    cx = cy = cz = cvx = cvy = cvz = 0.0
    for b in bridle:
        cx += share * x[b, 0]
        cy += share * x[b, 1]
        cz += share * x[b, 2]
        cvx += share * v[b, 0]
        cvy += share * v[b, 1]
        cvz += share * v[b, 2]
    j = pull_on_chaser(cx, cy, cz, cvx, cvy, cvz, chaser, attach_body, state, params, dt)
    if j[0] == 0.0 and j[1] == 0.0 and j[2] == 0.0:
        return
    for b in bridle:
        im = share * inv_mass[b]
        v[b, 0] -= j[0] * im
        v[b, 1] -= j[1] * im
        v[b, 2] -= j[2] * im


@njit(cache=True, boundscheck=False)
def pull_on_chaser(cx, cy, cz, cvx, cvy, cvz, chaser, attach_body, state, params, dt):
    """The tether's step between the net's end at (cx, cy, cz), moving at (cvx, cvy, cvz),
    and the chaser's attach point: the spool pays out or reels in, the chaser takes the
    impulse T dt toward the net; returns that impulse (3,) N s (zero when slack), which the
    caller applies, reversed, to the net's end."""
    j = np.zeros(3)
    r = rotation(chaser.quaternion)
    off = r @ attach_body
    pos, vel, ang = chaser.position, chaser.velocity, chaser.angular_momentum
    dx = cx - pos[0] - off[0]
    dy = cy - pos[1] - off[1]
    dz = cz - pos[2] - off[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d < 1e-12:
        state[S_TENSION] = 0.0
        return j
    ux, uy, uz = dx / d, dy / d, dz / d
    w = angular_velocity(inverse_inertia_world(r, chaser.params), ang)
    pvx = vel[0] + w[1] * off[2] - w[2] * off[1]   # attach point velocity V + omega x r
    pvy = vel[1] + w[2] * off[0] - w[0] * off[2]
    pvz = vel[2] + w[0] * off[1] - w[1] * off[0]
    rate = (cvx - pvx) * ux + (cvy - pvy) * uy + (cvz - pvz) * uz
    t = _spool(state, params, d, rate, dt)
    if t == 0.0:
        return j
    jx, jy, jz = t * ux * dt, t * uy * dt, t * uz * dt  # on the chaser, toward the net
    inv_m = 1.0 / chaser.params[T_MASS]
    vel[0] += jx * inv_m
    vel[1] += jy * inv_m
    vel[2] += jz * inv_m
    ang[0] += off[1] * jz - off[2] * jy
    ang[1] += off[2] * jx - off[0] * jz
    ang[2] += off[0] * jy - off[1] * jx
    j[0], j[1], j[2] = jx, jy, jz
    return j


@njit(cache=True, boundscheck=False)
def _spool(state, params, d, rate, dt):
    """The tension (N) at separation `d` (m) and its rate (m/s); pays out or reels in."""
    ea = params[P_EA]
    paid = state[S_PAID]
    braking = state[S_MODE] == BRAKE
    limit = params[P_BRAKE] if braking else params[P_LIMIT]
    t = ea * (d - paid) / paid + params[P_DAMPING] * rate if d > paid else 0.0
    if t > limit:  # the spool slips: it pays out (or holds) and the tether carries the limit
        # pay out to where the elastic part alone is the limit; when the damping term carried
        # the tension past it, that length is shorter than the line: the spool holds, it never
        # reels in (nor below the winch's minimum: it only pays out here)
        new_paid = max(paid, d * ea / (ea + limit))
        _pay_out(state, S_BRAKE_WORK if braking else S_SLIP_WORK, limit, new_paid - paid, ea)
        paid = new_paid
        t = limit
    elif not braking:  # tension control: reel in below the setpoint, pay out above it
        t = max(t, 0.0)
        set_n = params[P_SETPOINT]
        speed = params[P_SPEED] * min(1.0, max(-1.0, (t - set_n) / set_n))
        eps = t / ea
        new_paid = paid + speed * dt / (1.0 + eps)
        if speed < 0.0:  # reel in down to the minimum length, never out to it
            new_paid = max(min(paid, params[P_MIN]), new_paid)
            state[S_WINCH_WORK] += t * (paid - new_paid) * (1.0 + eps)
        else:
            _pay_out(state, S_SLIP_WORK, t, new_paid - paid, ea)
        paid = new_paid
    t = max(t, 0.0)
    state[S_RATE] = (paid - state[S_PAID]) / dt
    state[S_PAID] = paid
    state[S_TENSION] = t
    state[S_PEAK] = max(state[S_PEAK], t)
    return t


@njit(cache=True, boundscheck=False)
def wrench_step(chaser, wrench, dt):
    """One step of the chaser's external load `wrench` (W_* layout): the force (N, launcher
    frame) through its centre and the torque (N m, launcher frame) about it; the torque's work
    omega . tau dt is added to wrench[W_TORQUE_WORK]."""
    for k in range(3):
        f = wrench[W_FORCE + k]
        if f != 0.0:
            chaser.velocity[k] += dt * f / chaser.params[T_MASS]
    tx, ty, tz = wrench[W_TORQUE], wrench[W_TORQUE + 1], wrench[W_TORQUE + 2]
    if tx != 0.0 or ty != 0.0 or tz != 0.0:
        ang = chaser.angular_momentum
        ang[0] += dt * tx
        ang[1] += dt * ty
        ang[2] += dt * tz
        w = angular_velocity(inverse_inertia_world(rotation(chaser.quaternion), chaser.params),
                             ang)
        wrench[W_TORQUE_WORK] += dt * (w[0] * tx + w[1] * ty + w[2] * tz)


def elastic_energy(d: float, paid: float, ea: float) -> float:
    """Strain energy (J) of the free tether: 0.5 EA (d - s)^2 / s when taut."""
    return 0.5 * ea * (d - paid) ** 2 / paid if d > paid else 0.0
