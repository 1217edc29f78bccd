"""The settled net asleep on the target: net and target as one rigid body (docs/model.md,
section 13). No I/O.

`merge` turns the net's nodes and the target into one rigid body with the same linear and
angular momentum (the nodes' motion relative to the body is lost: the merge dissipates, it
never adds energy); `split` gives every node its place in the body's frame and the body's
velocity field, and the target its own state, with the composite's momenta unchanged (to
round-off). Asleep, `advance_asleep` steps the composite, the main tether (each of the two,
tether.attachments 2) pulling at the bridle's body-fixed point and the chaser: the net's
elements, the closing line and every contact are out of the solver's work.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tethernet_ros.physics.target import (
    N_TPARAMS,
    STATE_SIZE,
    T_BOUND,
    T_IX,
    T_MASS,
    T_MU,
    angular_velocity,
    integrate_target,
    inverse_inertia_world,
    norm3,
    rotation,
    spin_rate_deg_s,
    target_state,
)
from tethernet_ros.physics.tether import pull_on_chaser, wrench_step
from tethernet_ros.physics.wander import BridleGive, BridleWander, tangential_pull


@dataclass
class Composite:
    """Net and target as one rigid body: its state (the composite's centre of mass, attitude
    of its principal axes), params (mass, principal moments), and the parts in its frame."""

    state: np.ndarray        # (STATE_SIZE,) the target.TargetState layout
    params: np.ndarray       # (N_TPARAMS,)
    nodes_body: np.ndarray   # (n, 3) m, the net's nodes in the composite's frame
    target_body: np.ndarray  # (3,) m, the target's centre in the composite's frame
    target_axes: np.ndarray  # (3, 3) the target's attitude relative to the composite's
    bridle_body: np.ndarray  # (3,) m, the bridle's centroid in the composite's frame
    bridle2_body: np.ndarray  # (3,) m, the second tether's (= bridle_body with one tether)


@njit(cache=True, boundscheck=False)
def quaternion_of(r):
    """The unit quaternion (w, x, y, z) of a proper rotation matrix (Shepperd's method: the
    largest of the four candidates' divisors)."""
    q = np.empty(4)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    k = 0
    best = trace
    for i in range(3):
        if r[i, i] > best:
            k, best = i + 1, r[i, i]
    if k == 0:
        w = math.sqrt(1.0 + trace) / 2
        q[0], q[1] = w, (r[2, 1] - r[1, 2]) / (4 * w)
        q[2], q[3] = (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[m, m]) * 2
        q[0] = (r[m, j] - r[j, m]) / s
        q[1 + i] = s / 4
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + m] = (r[m, i] + r[i, m]) / s
    norm = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    if q[0] < 0.0:
        norm = -norm  # w >= 0: one of the two quaternions of r
    for n in range(4):
        q[n] /= norm
    return q


def _inertia_world(r: np.ndarray, moments: np.ndarray) -> np.ndarray:
    return (r * moments) @ r.T


def _point_inertia(mass: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """The inertia sum m (|r|^2 1 - r r^T) of point masses (n,) at arms (n, 3)."""
    return (np.eye(3) * float(mass @ np.einsum('ij,ij->i', arm, arm))
            - np.einsum('i,ij,ik->jk', mass, arm, arm))


def merge(x: np.ndarray, v: np.ndarray, mass: np.ndarray, tstate: np.ndarray,
          tparams: np.ndarray, bridle: np.ndarray,
          bridle2: np.ndarray | None = None) -> Composite:
    """The composite of the net (positions x, velocities v, masses) and the target (its state
    and params) with the momenta of both; `bridle` the bridle's nodes (`bridle2` the second
    tether's, if any)."""
    t = target_state(tstate)
    m_t = float(tparams[T_MASS])
    total = m_t + float(mass.sum())
    centre = (m_t * t.position + mass @ x) / total
    velocity = (m_t * t.velocity + mass @ v) / total
    arm_t = t.position - centre
    arms = x - centre
    r_t = rotation(np.ascontiguousarray(t.quaternion))
    momentum = (t.angular_momentum + np.cross(arm_t, m_t * (t.velocity - velocity))
                + np.cross(arms, mass[:, None] * (v - velocity)).sum(axis=0))
    inertia = (_inertia_world(r_t, tparams[T_IX:T_IX + 3])
               + _point_inertia(np.array([m_t]), arm_t[None, :]) + _point_inertia(mass, arms))
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    state = np.zeros(STATE_SIZE)
    body = target_state(state)
    body.position[:] = centre
    body.velocity[:] = velocity
    body.quaternion[:] = quaternion_of(axes)
    body.angular_momentum[:] = momentum
    params = np.zeros(N_TPARAMS)
    params[T_MASS], params[T_IX:T_IX + 3] = total, moments
    params[T_MU], params[T_BOUND] = tparams[T_MU], tparams[T_BOUND]
    frame = rotation(body.quaternion)  # the normalised quaternion's matrix, used by split
    bridle_body = (x[bridle].mean(axis=0) - centre) @ frame
    return Composite(state, params, arms @ frame, arm_t @ frame, frame.T @ r_t, bridle_body,
                     bridle_body if bridle2 is None else
                     (x[bridle2].mean(axis=0) - centre) @ frame)


def split(c: Composite, x: np.ndarray, v: np.ndarray, tstate: np.ndarray,
          tparams: np.ndarray) -> None:
    """Write the net's nodes (x, v) and the target's state from the composite, in place."""
    _split(c.state, c.params, c.nodes_body, c.target_body, c.target_axes, x, v, tstate,
           tparams)


@njit(cache=True, boundscheck=False, fastmath={'contract'})
def _rotate(r, b, out):
    """Write the 3x3 r @ b into out, no new array (summed and fused as BLAS gemv does)."""
    for k in range(3):
        out[k] = r[k, 0] * b[0] + r[k, 1] * b[1] + r[k, 2] * b[2]


@njit(cache=True, boundscheck=False)
def _split(state, params, nodes_body, target_body, target_axes, x, v, tstate, tparams):
    frame = rotation(state[6:10])
    omega = angular_velocity(inverse_inertia_world(frame, params), state[10:13])
    centre, velocity = state[0:3], state[3:6]
    arm = np.empty(3)
    for i in range(x.shape[0]):
        _rotate(frame, nodes_body[i], arm)
        for k in range(3):
            x[i, k] = centre[k] + arm[k]
        v[i, 0] = velocity[0] + omega[1] * arm[2] - omega[2] * arm[1]
        v[i, 1] = velocity[1] + omega[2] * arm[0] - omega[0] * arm[2]
        v[i, 2] = velocity[2] + omega[0] * arm[1] - omega[1] * arm[0]
    arm = frame @ target_body
    r_t = frame @ target_axes
    tstate[0:3] = centre + arm
    tstate[3] = velocity[0] + omega[1] * arm[2] - omega[2] * arm[1]
    tstate[4] = velocity[1] + omega[2] * arm[0] - omega[0] * arm[2]
    tstate[5] = velocity[2] + omega[0] * arm[1] - omega[1] * arm[0]
    tstate[6:10] = quaternion_of(r_t)
    local = r_t.T @ omega
    for k in range(3):
        local[k] *= tparams[T_IX + k]
    tstate[10:13] = r_t @ local


def bridle_point(c: Composite) -> np.ndarray:
    """The bridle's centroid now (m, launcher frame)."""
    body = target_state(c.state)
    return body.position + rotation(np.ascontiguousarray(body.quaternion)) @ c.bridle_body


@njit(cache=True, boundscheck=False)
def _pull_at(body, point_body, chaser, attach_body, state, params, dt):
    """One tether's pull on the composite `body` at its body-fixed point `point_body` and on
    the chaser (tether.pull_on_chaser), the impulse applied to the composite, reversed."""
    r = rotation(body.quaternion)
    arm = r @ point_body
    w = angular_velocity(inverse_inertia_world(r, body.params), body.angular_momentum)
    pos, vel = body.position, body.velocity
    j = pull_on_chaser(
        pos[0] + arm[0], pos[1] + arm[1], pos[2] + arm[2],
        vel[0] + w[1] * arm[2] - w[2] * arm[1], vel[1] + w[2] * arm[0] - w[0] * arm[2],
        vel[2] + w[0] * arm[1] - w[1] * arm[0], chaser, attach_body, state, params, dt)
    inv_m = 1.0 / body.params[T_MASS]
    ang = body.angular_momentum
    for k in range(3):
        vel[k] -= j[k] * inv_m
    ang[0] -= arm[1] * j[2] - arm[2] * j[1]
    ang[1] -= arm[2] * j[0] - arm[0] * j[2]
    ang[2] -= arm[0] * j[1] - arm[1] * j[0]


@njit(cache=True, boundscheck=False, nogil=True)
def advance_asleep(body, bridle_body, bridle2_body, rig, contact, dt, n_steps):
    """`kernels.advance_contact` with the net asleep: per step the tether's pull at the
    bridle's body-fixed point (after the velocity update, as on the nodes), the second
    tether's at its bridle's (`bridle2_body`, read when rig.tether2_on), the chaser's
    wrench, then both rigid bodies' update. `body` is the composite (a state.Target); the
    contact's frame ages as awake (its candidate list is judged on waking)."""
    for _ in range(n_steps):
        contact.frame_elapsed_s += dt
        if rig.tether_on:
            _pull_at(body, bridle_body, rig.chaser, rig.attach_body, rig.tether_state,
                     rig.tether_params, dt)
            if rig.tether2_on:
                _pull_at(body, bridle2_body, rig.chaser, rig.attach_body2, rig.tether2_state,
                         rig.tether2_params, dt)
            wrench_step(rig.chaser, rig.wrench, dt)
        integrate_target(body, dt)
        if rig.tether_on:
            integrate_target(rig.chaser, dt)


WAKE_CAUSES = ('tension', 'direction', 'command')


class NetSleep:
    """When the net falls asleep on the target and when it wakes (towing.net_model rigid).

    Judged by the caller at record instants (`quiet`, `wake_cause`), from the line's closing
    on: asleep once the nodes' median displacement on the target over towing.sleep_hold_s is
    below towing.sleep_speed_mps x that hold, the net touching the body within it and the
    tension below the largest it carried awake by towing.sleep_tension_margin; awake again
    when the tether's tension exceeds the largest it carried awake since the line closed by
    towing.wake_tension_fraction plus towing.wake_tension_n, when the pull's direction in the
    body's frame turns more than towing.wake_angle_deg from its direction at sleep (judged
    above wake_tension_n), or on `wake()`. Asleep with one tether, the bridle point gives
    under the pull and wanders on the body (physics/wander.py; towing.bridle_give_*,
    towing.bridle_wander_*), moved at each `wander_bridle`."""

    def __init__(self, towing, seed: int, *, bridle_moves: bool = True):
        self.speed_mps = towing.sleep_speed_mps
        self.hold_s = towing.sleep_hold_s
        self.tension_margin = towing.sleep_tension_margin
        self.tension_fraction = towing.wake_tension_fraction
        self.tension_n = towing.wake_tension_n
        self.cos_angle = math.cos(math.radians(towing.wake_angle_deg))
        self.composite: Composite | None = None
        self._judged: tuple[float, np.ndarray] | None = None  # last judged instant, nodes
        self.proof_n = 0.0  # the largest tension the awake net has carried since closing
        self.wake_above_n = math.inf
        self.wander = BridleWander(towing.bridle_wander_m if bridle_moves else 0.0,
                                   towing.bridle_wander_period_s, towing.bridle_wander_damping,
                                   seed)
        self.give = BridleGive(towing.bridle_give_m_per_n if bridle_moves else 0.0,
                               towing.bridle_give_lag_s, towing.bridle_give_below_deg_s,
                               towing.bridle_give_limit_m)
        self._anchor = np.zeros(3)  # the bridle point at sleep, composite frame
        self._wandered_s = 0.0      # the instant the wander was last stepped to
        self.pull_body = np.zeros(3)  # the pull's direction at sleep, composite frame
        self.asleep_s = 0.0        # simulated time asleep so far
        self.sleeps = 0
        self.wakes = dict.fromkeys(WAKE_CAUSES, 0)

    @property
    def asleep(self) -> bool:
        """The net rides the target as one rigid body."""
        return self.composite is not None

    def pull_direction(self, attach_point: np.ndarray) -> np.ndarray:
        """The pull's unit vector from the bridle toward the chaser's attach point, in the
        composite's frame (asleep only)."""
        body = target_state(self.composite.state)
        line = attach_point - bridle_point(self.composite)
        frame = rotation(np.ascontiguousarray(body.quaternion))
        return frame.T @ line / max(norm3(line), 1e-12)

    def wake_cause(self, tension_n: float, attach_point: np.ndarray) -> str | None:
        """Why the load wakes the sleeping net now, or None."""
        if tension_n > self.wake_above_n:
            return 'tension'
        if (tension_n > self.tension_n
                and self.pull_direction(attach_point) @ self.pull_body < self.cos_angle):
            return 'direction'
        return None

    def judging(self, time_s: float) -> bool:
        """A hold has passed since the last judged instant (or none was judged yet)."""
        return self._judged is None or time_s - self._judged[0] >= self.hold_s - 1e-9

    def quiet(self, time_s: float, nodes_body: np.ndarray | None, touching: bool,
              tension_n: float) -> bool:
        """Note one awake record instant (`nodes_body`: the nodes in the target's frame, read
        only when `judging`, else None);
        True when the net may fall asleep now: a hold has passed since the last judged
        instant, over which the nodes' median displacement on the body, per second, stayed
        below sleep_speed_mps (a mean over the hold: the instants' speeds jitter with the
        contact impulses), the net touching the body within it, and the tension now below
        the largest carried awake by sleep_tension_margin."""
        self.proof_n = max(self.proof_n, tension_n)
        if not self.judging(time_s):
            return False
        last, self._judged = self._judged, (time_s, nodes_body.copy())
        if (last is None or not touching
                or tension_n > (1.0 - self.tension_margin) * self.proof_n):
            return False
        moved = np.sqrt(np.median(np.einsum('ij,ij->i', nodes_body - last[1],
                                            nodes_body - last[1])))
        return moved < self.speed_mps * (time_s - last[0])

    def fall_asleep(self, composite: Composite, attach_point: np.ndarray, time_s: float,
                    tension_n: float) -> None:
        """Asleep from now on (`time_s`) as `composite`; the load's reference is the largest
        tension carried awake and the pull's direction now; the wander starts at rest, the
        give at zero under the tether's `tension_n` now."""
        self.composite = composite
        self._anchor = composite.bridle_body.copy()
        self.wander.restart()
        self._wandered_s = time_s
        self.wake_above_n = self.proof_n * (1.0 + self.tension_fraction) + self.tension_n
        self.pull_body = self.pull_direction(attach_point)
        if self.give.compliance > 0.0:
            self.give.restart(self._tangential(self.pull_body, tension_n))
        self._judged = None
        self.sleeps += 1

    def _tangential(self, pull: np.ndarray, tension_n: float) -> np.ndarray:
        """The tangential pull at the bridle's place at sleep (N, the target's frame)."""
        c = self.composite
        axes = c.target_axes  # the target's frame to the composite's
        return axes.T @ tangential_pull(self._anchor - c.target_body, pull, tension_n)

    def wander_bridle(self, time_s: float, attach_point: np.ndarray, tension_n: float) -> None:
        """Asleep: step the bridle point's give and wander to `time_s` (a record instant),
        the pull toward the chaser's `attach_point` at the tether's `tension_n`; their parts
        along the pull removed."""
        h, self._wandered_s = time_s - self._wandered_s, time_s
        if h <= 0.0 or self.wander.noise == 0.0 and self.give.compliance == 0.0:
            return
        pull = self.pull_direction(attach_point)
        offset = self.wander.step(pull, h)
        if self.give.compliance > 0.0:
            c = self.composite
            give = self.give.step(self._tangential(pull, tension_n), h,
                                  spin_rate_deg_s(c.state, c.params))
            offset = offset + c.target_axes @ give
            offset -= (offset @ pull) * pull
        self.composite.bridle_body[:] = self._anchor + offset

    def wake(self, cause: str) -> Composite:
        """Awake (cause in WAKE_CAUSES); returns the composite to split."""
        composite, self.composite = self.composite, None
        self.wakes[cause] += 1
        return composite
