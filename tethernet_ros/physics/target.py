"""The rotating target: a free 6-DOF rigid body of boxes, and tether-box contact kernels.

State (float64[STATE_SIZE], named views by `target_state`): centre of mass c (3), velocity
V (3), attitude quaternion q = (w, x, y, z) body-to-launcher (4), angular momentum L in the
launcher frame (3). Carrying L rather than the body rate makes the torque-free rotation
conserve angular momentum exactly: each step L += torques dt, omega = R I^-1 R^T L, q
advanced by the exact rotation omega dt.

Boxes (`boxes`, float64[nb, N_BOX]): centre offset in the body frame (3, from B_CENTRE), half
extents (3, from B_HALF), kind (B_KIND: BODY or WING). Contact is the same speculative
impulse scheme as tether-tether contact (see contact.py): tether nodes against box faces, and
tether segments against box edges so an edge cannot cut through a tether. Every impulse acts
on the target at the tether point it was applied to, so linear and angular momentum of net
plus target are conserved exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from tethernet_ros.config import Config
from tethernet_ros.physics.contact import PUSHOUT, closest_params, point

STATE_SIZE = 13
BODY, WING = 0, 1
# boxes layout: columns B_CENTRE + (0, 1, 2), B_HALF + (0, 1, 2), B_KIND
B_CENTRE, B_HALF, B_KIND = 0, 3, 6
N_BOX = 7
# tparams layout
T_MASS, T_IX, T_IY, T_IZ, T_MU, T_BOUND = 0, 1, 2, 3, 4, 5
N_TPARAMS = 6
# events layout (float64[N_EVENTS]); times are -1 until they happen
E_FIRST_CONTACT, E_FIRST_WING, E_WING_X, E_WING_Y, E_WING_Z = 0, 1, 2, 3, 4
E_STREAK_START, E_LAST_BODY, E_LONGEST_STREAK, E_PEAK_FORCE, E_BODY_STEPS = 5, 6, 7, 8, 9
N_EVENTS = 10
# target.cull's book layout (float64[N_BOOK]): the drift (m), 1 if the bounds hold, the
# count of box passes
K_DRIFT, K_VALID, K_PASS = 0, 1, 2
N_BOOK = 3
STREAK_GAP_S = 0.02  # body contact is "continuous" across gaps shorter than this

# the 12 edges of a box as pairs of corner indices; corner k has signs from its bits
EDGES = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7],
                  [0, 4], [1, 5], [2, 6], [3, 7]], dtype=np.int64)


class TargetState(NamedTuple):
    """Named views into a target state array (..., STATE_SIZE); writing a view writes it."""

    position: np.ndarray          # (..., 3) m, centre of mass, launcher frame
    velocity: np.ndarray          # (..., 3) m/s
    quaternion: np.ndarray        # (..., 4) (w, x, y, z), body to launcher
    angular_momentum: np.ndarray  # (..., 3) kg m^2/s, about the centre, launcher frame


def target_state(state: np.ndarray) -> TargetState:
    """The named views of one state (STATE_SIZE,) or of a history (T, STATE_SIZE)."""
    return TargetState(state[..., 0:3], state[..., 3:6], state[..., 6:10], state[..., 10:13])


@dataclass(frozen=True)
class TargetModel:
    """Geometry and mass of the target, and its initial state."""

    boxes: np.ndarray      # (nb, N_BOX)
    params: np.ndarray     # (N_TPARAMS,)
    state0: np.ndarray     # (STATE_SIZE,)
    spin_rate_deg_s: float

    @property
    def mass_kg(self) -> float:
        """The target's mass (kg)."""
        return float(self.params[T_MASS])


def build_target(cfg: Config) -> TargetModel:
    """The target of `cfg`: boxes, mass and inertia, initial state."""
    t = cfg.target
    size = np.array([t.body_x_m, t.body_y_m, t.body_z_m])
    boxes = [[0.0, 0.0, 0.0, *(size / 2), BODY]]
    if t.wings_enabled:
        half_span = t.wing_span_m / 2
        reach = size[2] / 2 + t.wing_gap_m + half_span
        half = [t.wing_thickness_m / 2, t.wing_width_m / 2, half_span]
        boxes += [[0.0, 0.0, reach, *half, WING], [0.0, 0.0, -reach, *half, WING]]
    boxes = np.array(boxes, dtype=float)
    # inertia of the body as a uniform solid box; the wings are taken as massless panels
    ix = t.mass_kg / 12 * (size[1] ** 2 + size[2] ** 2)
    iy = t.mass_kg / 12 * (size[0] ** 2 + size[2] ** 2)
    iz = t.mass_kg / 12 * (size[0] ** 2 + size[1] ** 2)
    bound = float(np.max(np.linalg.norm(boxes[:, B_CENTRE:B_CENTRE + 3], axis=1)
                         + np.linalg.norm(boxes[:, B_HALF:B_HALF + 3], axis=1)))
    params = np.array([t.mass_kg, ix, iy, iz, t.friction, bound])
    axis = np.array([t.spin_axis_x, t.spin_axis_y, t.spin_axis_z], float)
    axis /= np.linalg.norm(axis)
    omega = math.radians(t.spin_rate_deg_s) * axis
    state = np.zeros(STATE_SIZE)
    views = target_state(state)
    views.position[:] = (t.distance_m, t.offset_y_m, t.offset_z_m)
    views.quaternion[0] = 1.0
    views.angular_momentum[:] = np.array([ix, iy, iz]) * omega  # body = launcher at t = 0
    return TargetModel(boxes=boxes, params=params, state0=state,
                       spin_rate_deg_s=t.spin_rate_deg_s)


@njit(cache=True, boundscheck=False)
def rotation(q):
    """The rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - w * z)
    r[0, 2] = 2 * (x * z + w * y)
    r[1, 0] = 2 * (x * y + w * z)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - w * x)
    r[2, 0] = 2 * (x * z - w * y)
    r[2, 1] = 2 * (y * z + w * x)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return r


@njit(cache=True, boundscheck=False)
def inverse_inertia_world(r, tparams):
    """R I^-1 R^T: the inverse inertia in the launcher frame, for rotation `r`."""
    inv = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            inv[i, j] = (r[i, 0] * r[j, 0] / tparams[T_IX] + r[i, 1] * r[j, 1] / tparams[T_IY]
                         + r[i, 2] * r[j, 2] / tparams[T_IZ])
    return inv


@njit(cache=True, boundscheck=False)
def angular_velocity(inv_i, angular_momentum):
    """Omega = I^-1 L (rad/s), with the world-frame inverse inertia."""
    return _angular_velocity_into(inv_i, angular_momentum, np.empty(3))


@njit(cache=True, boundscheck=False)
def _angular_velocity_into(inv_i, angular_momentum, out):
    """`angular_velocity` written into `out` (3,) and returned: no allocation per impulse."""
    lx, ly, lz = angular_momentum[0], angular_momentum[1], angular_momentum[2]
    for i in range(3):
        out[i] = inv_i[i, 0] * lx + inv_i[i, 1] * ly + inv_i[i, 2] * lz
    return out


@njit(cache=True, boundscheck=False)
def rigid_motion(target, out):
    """The body's motion now into `out` (9,): velocity (3), angular velocity (3), centre
    (3): the layout of contact_list.FRAME_*."""
    out[0:3] = target.velocity
    w = angular_velocity(inverse_inertia_world(rotation(target.quaternion), target.params),
                         target.angular_momentum)
    out[3:6] = w
    out[6:9] = target.position


@njit(cache=True, boundscheck=False)
def body_omega(quaternion, angular_momentum, params):
    """Omega = R I^-1 R^T L (rad/s) of a rigid body: one call from Python."""
    return angular_velocity(inverse_inertia_world(rotation(quaternion), params),
                            angular_momentum)


def norm3(v: np.ndarray) -> float:
    """|v| of a 3-vector, as np.linalg.norm computes it (the square root of the dot, the same
    bits), without its overhead (the record instants call it some ten times each)."""
    return math.sqrt(v.dot(v))


def spin_rate_deg_s(state: np.ndarray, params: np.ndarray) -> float:
    """|omega| (deg/s) of the target in one state (STATE_SIZE,)."""
    views = target_state(state)
    rot = rotation(views.quaternion)
    inertia = np.array([params[T_IX], params[T_IY], params[T_IZ]])
    omega = rot @ ((rot.T @ views.angular_momentum) / inertia)
    return math.degrees(norm3(omega))


@njit(cache=True, boundscheck=False)
def integrate_target(target, dt):
    """Advance the free rigid body one step: c += dt V; q <- exp(omega dt) q."""
    position, velocity, quaternion = target.position, target.velocity, target.quaternion
    for k in range(3):
        position[k] += dt * velocity[k]
    r = rotation(quaternion)
    w = angular_velocity(inverse_inertia_world(r, target.params), target.angular_momentum)
    angle = dt * math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    if angle < 1e-300:
        return
    s = math.sin(0.5 * angle) / angle * dt
    dw, dx, dy, dz = math.cos(0.5 * angle), s * w[0], s * w[1], s * w[2]
    qw, qx, qy, qz = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    nw = dw * qw - dx * qx - dy * qy - dz * qz
    nx = dw * qx + dx * qw + dy * qz - dz * qy
    ny = dw * qy - dx * qz + dy * qw + dz * qx
    nz = dw * qz + dx * qy - dy * qx + dz * qw
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    quaternion[0] = nw / norm
    quaternion[1] = nx / norm
    quaternion[2] = ny / norm
    quaternion[3] = nz / norm


@njit(cache=True, boundscheck=False, inline="always")
def _impulse(v, inv_mass, nodes, weights, count, contact, body, dt):
    """One speculative contact between a tether point and the target; returns j_n (N s).

    The tether point: its first `count` nodes and their barycentric weights. contact:
    (point, normal, gap, relative velocity), 3-tuples but the gap (m). body: the target's
    (centre, velocity, angular momentum, params, world inverse inertia, angular velocity),
    built once per step (arrays from the structref or fresh per impulse would cost reference
    counting or an allocation on every impulse; so would a call: it is inlined, as are the
    small helpers of target_contact). Updates v and the target's velocity, angular momentum
    and angular velocity.
    """
    centre, velocity, momentum, tparams, inv_i, w_vec = body
    (px, py, pz), (nx, ny, nz), gap, (rvx, rvy, rvz) = contact
    vn = rvx * nx + rvy * ny + rvz * nz
    if gap + dt * vn >= 0.0:
        return 0.0
    w_net = 0.0
    for k in range(count):
        w_net += weights[k] * weights[k] * inv_mass[nodes[k]]
    rx, ry, rz = px - centre[0], py - centre[1], pz - centre[2]
    cx, cy, cz = ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx
    ix = inv_i[0, 0] * cx + inv_i[0, 1] * cy + inv_i[0, 2] * cz
    iy = inv_i[1, 0] * cx + inv_i[1, 1] * cy + inv_i[1, 2] * cz
    iz = inv_i[2, 0] * cx + inv_i[2, 1] * cy + inv_i[2, 2] * cz
    w = w_net + 1.0 / tparams[T_MASS] + cx * ix + cy * iy + cz * iz
    target_vn = -gap / dt if gap >= 0.0 else -PUSHOUT * gap / dt
    jn = (target_vn - vn) / w
    if jn <= 0.0:
        return 0.0
    jx, jy, jz = jn * nx, jn * ny, jn * nz
    tx, ty, tz = rvx - vn * nx, rvy - vn * ny, rvz - vn * nz
    vt = math.sqrt(tx * tx + ty * ty + tz * tz)
    mu = tparams[T_MU]
    if vt > 1e-12 and mu > 0.0:
        jt = min(vt / (w_net + 1.0 / tparams[T_MASS]), mu * jn) / vt
        jx -= jt * tx
        jy -= jt * ty
        jz -= jt * tz
    for k in range(count):
        i = nodes[k]
        f = weights[k] * inv_mass[i]
        v[i, 0] += f * jx
        v[i, 1] += f * jy
        v[i, 2] += f * jz
    m = tparams[T_MASS]
    velocity[0] -= jx / m
    velocity[1] -= jy / m
    velocity[2] -= jz / m
    momentum[0] -= ry * jz - rz * jy
    momentum[1] -= rz * jx - rx * jz
    momentum[2] -= rx * jy - ry * jx
    _angular_velocity_into(inv_i, momentum, w_vec)
    return jn


@njit(cache=True, boundscheck=False)
def target_contact(net, state, target, dt, time_s):
    """Tether nodes vs box faces and tether segments vs box edges: impulses on the net's
    velocities and the target's state; contact events recorded at `time_s`.

    Culling (docs/model.md, contact): `margin` bounds how much closer any tether point and
    box point can get within the step. target.cull carries, per box, a lower bound on each
    node's distance to the box and on each segment's distance to its edges, lowered every
    step by the drift: the largest displacement of a node relative to the target's centre
    plus what the rotation moved any box point (both measured from the last step's
    positions, so any change made between steps is seen). A node or segment is looked at
    only when its bound is within its radius plus the margin; only then is a node taken into
    the box's frame and its bound renewed (a segment's: from its nodes' bounds and length,
    else from its box-frame bounding box). A node is tested against the faces only if it is
    within its radius plus the margin of the box, a segment against an edge only if its
    box-frame bounding box, grown by its radius plus the margin, contains the edge's line in
    the two axes across the edge and overlaps its span along it (a point of the segment that
    near the edge lies in that box); with the margin narrowed, for both, to the gap from
    which their relative velocity can push (`_pushing_gap`). All these tests are
    conservative, so the contacts, their order and the impulses are those of testing every
    node and segment.
    """
    x, v = state.x, state.v
    inv_mass, elem_i, elem_j = net.inv_mass, net.elem_i, net.elem_j
    elem_radius, node_radius = net.elem_radius, net.node_radius
    centre, velocity, tparams = target.position, target.velocity, target.params
    boxes, events, cull = target.boxes, target.events, target.cull
    c0, c1, c2 = centre[0], centre[1], centre[2]
    r = rotation(target.quaternion)
    inv_i = inverse_inertia_world(r, tparams)
    w_vec = _angular_velocity_into(inv_i, target.angular_momentum, np.empty(3))
    body = (centre, velocity, target.angular_momentum, tparams, inv_i, w_vec)  # for _impulse
    n = x.shape[0]
    # how much closer any tether point and box point can get within this step
    spin = math.sqrt(w_vec[0] ** 2 + w_vec[1] ** 2 + w_vec[2] ** 2) * tparams[T_BOUND]
    top = 0.0
    for i in range(n):
        top = max(top, (v[i, 0] - velocity[0]) ** 2 + (v[i, 1] - velocity[1]) ** 2
                  + (v[i, 2] - velocity[2]) ** 2)
    margin = 2.0 * dt * (math.sqrt(top) + spin) + 2.0 * np.max(node_radius) + 1e-3
    far = tparams[T_BOUND] + margin + 2.0 * np.max(elem_radius) + 2.0
    any_near = False
    for i in range(n):
        if (x[i, 0] - c0) ** 2 + (x[i, 1] - c1) ** 2 + (x[i, 2] - c2) ** 2 < far * far:
            any_near = True
            break
    nb = boxes.shape[0]
    _size_cull(cull, nb, n, elem_i.shape[0], N_BOX)
    book = cull.book
    if not any_near:
        book[K_VALID] = 0.0
        return
    drift = _drift(cull, x, centre, r, boxes, tparams[T_BOUND])
    node_keys, elem_keys, local, stamp = cull.node_keys, cull.elem_keys, cull.local, cull.stamp
    nodes = np.empty(2, np.int64)
    weights = np.empty(2)
    total_jn = 0.0
    touched_body = False
    corners = np.empty((nb, 8, 3))
    for b in range(nb):
        o0, o1, o2 = boxes[b, B_CENTRE], boxes[b, B_CENTRE + 1], boxes[b, B_CENTRE + 2]
        h0, h1, h2 = boxes[b, B_HALF], boxes[b, B_HALF + 1], boxes[b, B_HALF + 2]
        for k in range(8):
            loc0 = o0 + (h0 if k & 1 else -h0)
            loc1 = o1 + (h1 if k & 2 else -h1)
            loc2 = o2 + (h2 if k & 4 else -h2)
            for a in range(3):
                corners[b, k, a] = (centre[a] + r[a, 0] * loc0 + r[a, 1] * loc1
                                    + r[a, 2] * loc2)
    half_edges = np.empty((nb, 12))
    for b in range(nb):
        for k in range(12):
            ca = EDGES[k, 0]
            cb = EDGES[k, 1]
            half_edges[b, k] = 0.5 * math.sqrt((corners[b, cb, 0] - corners[b, ca, 0]) ** 2
                                               + (corners[b, cb, 1] - corners[b, ca, 1]) ** 2
                                               + (corners[b, cb, 2] - corners[b, ca, 2]) ** 2)
    p = np.empty(3)
    q = np.empty(3)
    ln = np.empty(3)
    reach = margin
    slack = 1e-9  # m, for the rounding of the box-frame coordinates in the culls
    for b in range(nb):
        kind = boxes[b, B_KIND]
        hb0, hb1, hb2 = boxes[b, B_HALF], boxes[b, B_HALF + 1], boxes[b, B_HALF + 2]
        box_pass = book[K_PASS] + 1.0  # marks the nodes taken into this box's frame
        book[K_PASS] = box_pass
        # nodes against faces
        for i in range(n):
            if inv_mass[i] == 0.0:
                continue
            lim = reach + node_radius[i] + slack
            if node_keys[b, i] - drift > lim:
                continue
            outside_sq = _localize(local, stamp, node_keys, b, i, x, centre, r, boxes, drift,
                                   box_pass)
            if outside_sq > lim * lim:
                continue
            d0, d1, d2 = x[i, 0] - c0, x[i, 1] - c1, x[i, 2] - c2
            bvx = velocity[0] + w_vec[1] * d2 - w_vec[2] * d1
            bvy = velocity[1] + w_vec[2] * d0 - w_vec[0] * d2
            bvz = velocity[2] + w_vec[0] * d1 - w_vec[1] * d0
            rvx, rvy, rvz = v[i, 0] - bvx, v[i, 1] - bvy, v[i, 2] - bvz
            if outside_sq > 0.0 and (math.sqrt(outside_sq) - node_radius[i]
                                     > _pushing_gap(rvx * rvx + rvy * rvy + rvz * rvz, dt)):
                continue
            inside = True
            for a in range(3):
                p[a] = local[i, a]
                h = boxes[b, B_HALF + a]
                q[a] = min(max(p[a], -h), h)
                if abs(p[a]) > h:
                    inside = False
            if inside:
                best, face = 1e300, 0
                for a in range(3):
                    depth = boxes[b, B_HALF + a] - abs(p[a])
                    if depth < best:
                        best, face = depth, a
                ln[:] = 0.0
                ln[face] = 1.0 if p[face] >= 0.0 else -1.0
                dist = -best
            else:
                dist = math.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2)
                for a in range(3):
                    ln[a] = (p[a] - q[a]) / dist
            if dist - node_radius[i] > reach:
                continue
            nx = r[0, 0] * ln[0] + r[0, 1] * ln[1] + r[0, 2] * ln[2]
            ny = r[1, 0] * ln[0] + r[1, 1] * ln[1] + r[1, 2] * ln[2]
            nz = r[2, 0] * ln[0] + r[2, 1] * ln[1] + r[2, 2] * ln[2]
            gap = dist - node_radius[i]
            if gap + dt * (rvx * nx + rvy * ny + rvz * nz) >= 0.0:
                continue  # _impulse's own test: it would not push
            nodes[0] = i
            weights[0] = 1.0
            hit = (point(x, i), (nx, ny, nz), gap, (rvx, rvy, rvz))
            jn = _impulse(v, inv_mass, nodes, weights, 1, hit, body, dt)
            if jn > 0.0:
                total_jn += jn
                _note_contact(events, kind, time_s, point(x, i))
                touched_body |= kind == BODY
        # segments against edges
        for e in range(elem_i.shape[0]):
            i = elem_i[e]
            j = elem_j[e]
            lim = reach + elem_radius[e] + slack
            if elem_keys[b, e] - drift > lim:
                continue
            # (elem_keys bound the distance to the box's edges.) Distance to the box is
            # 1-Lipschitz: the segment is no nearer to it (so to its edges) than half the sum
            # of its ends' bounds less its length
            ends = node_keys[b, i] + node_keys[b, j] - 2.0 * (drift + lim + slack)
            seg_sq = ((x[j, 0] - x[i, 0]) ** 2 + (x[j, 1] - x[i, 1]) ** 2
                      + (x[j, 2] - x[i, 2]) ** 2)
            if ends > 0.0 and ends * ends > seg_sq:
                elem_keys[b, e] = 0.5 * (ends - math.sqrt(seg_sq)) + lim + drift
                continue
            if stamp[i] != box_pass:
                _localize(local, stamp, node_keys, b, i, x, centre, r, boxes, drift,
                          box_pass)
            if stamp[j] != box_pass:
                _localize(local, stamp, node_keys, b, j, x, centre, r, boxes, drift,
                          box_pass)
            # the segment lies in its box-frame bounding box: no nearer to an edge than it
            lo0, hi0, lo1, hi1, lo2, hi2 = _grown(local, i, j, 0.0)
            apart = math.sqrt(_edge_gap_sq(lo0, hi0, lo1, hi1, lo2, hi2, hb0, hb1, hb2)) - slack
            elem_keys[b, e] = apart + drift
            if apart > lim:
                continue
            # the segment's velocity relative to the box is a convex combination of its
            # nodes': none of its points can push from a gap beyond the larger node's
            # _pushing_gap (until an impulse changes the velocities: then back to `lim`)
            tight = elem_radius[e] + slack + _pushing_gap(
                max(_relative_speed_sq(x, v, i, centre, velocity, w_vec),
                    _relative_speed_sq(x, v, j, centre, velocity, w_vec)), dt)
            if apart > tight:
                continue
            lo0, hi0, lo1, hi1, lo2, hi2 = _grown(local, i, j, min(tight, lim))
            seg = math.sqrt(seg_sq)
            for k in range(12):
                ca = EDGES[k, 0]
                cb = EDGES[k, 1]
                # the edge's line across its two fixed axes, its span along the third
                e0 = hb0 if ca & 1 else -hb0
                e1 = hb1 if ca & 2 else -hb1
                e2 = hb2 if ca & 4 else -hb2
                varying = ca ^ cb
                if varying != 1 and (e0 < lo0 or e0 > hi0):
                    continue
                if varying != 2 and (e1 < lo1 or e1 > hi1):
                    continue
                if varying != 4 and (e2 < lo2 or e2 > hi2):
                    continue
                # bounding spheres of segment and edge
                half_edge = half_edges[b, k]
                mx = 0.5 * (x[i, 0] + x[j, 0] - corners[b, ca, 0] - corners[b, cb, 0])
                my = 0.5 * (x[i, 1] + x[j, 1] - corners[b, ca, 1] - corners[b, cb, 1])
                mz = 0.5 * (x[i, 2] + x[j, 2] - corners[b, ca, 2] - corners[b, cb, 2])
                lim_s = 0.5 * seg + half_edge + margin + elem_radius[e]
                if mx * mx + my * my + mz * mz > lim_s * lim_s:
                    continue
                s, u = closest_params(point(x, i), point(x, j), _corner(corners, b, ca),
                                      _corner(corners, b, cb))
                if s <= 0.0 or s >= 1.0:
                    continue  # segment ends are nodes: handled against the faces
                px = (1 - s) * x[i, 0] + s * x[j, 0]
                py = (1 - s) * x[i, 1] + s * x[j, 1]
                pz = (1 - s) * x[i, 2] + s * x[j, 2]
                ex = (1 - u) * corners[b, ca, 0] + u * corners[b, cb, 0]
                ey = (1 - u) * corners[b, ca, 1] + u * corners[b, cb, 1]
                ez = (1 - u) * corners[b, ca, 2] + u * corners[b, cb, 2]
                if not _in_edge_region((px - c0, py - c1, pz - c2), r, boxes[b], ca, cb):
                    continue  # the box is nearest elsewhere: a face (nodes) or another edge
                nx, ny, nz = px - ex, py - ey, pz - ez
                dist = math.sqrt(nx * nx + ny * ny + nz * nz)
                if dist - elem_radius[e] > reach or dist < 1e-12:
                    continue
                nx /= dist
                ny /= dist
                nz /= dist
                d0, d1, d2 = px - c0, py - c1, pz - c2
                bvx = velocity[0] + w_vec[1] * d2 - w_vec[2] * d1
                bvy = velocity[1] + w_vec[2] * d0 - w_vec[0] * d2
                bvz = velocity[2] + w_vec[0] * d1 - w_vec[1] * d0
                rvx = (1 - s) * v[i, 0] + s * v[j, 0] - bvx
                rvy = (1 - s) * v[i, 1] + s * v[j, 1] - bvy
                rvz = (1 - s) * v[i, 2] + s * v[j, 2] - bvz
                nodes[0] = i
                nodes[1] = j
                weights[0] = 1 - s
                weights[1] = s
                hit = ((px, py, pz), (nx, ny, nz), dist - elem_radius[e], (rvx, rvy, rvz))
                if hit[2] + dt * (rvx * nx + rvy * ny + rvz * nz) >= 0.0:
                    continue  # _impulse's own test: it would not push
                jn = _impulse(v, inv_mass, nodes, weights, 2, hit, body, dt)
                if jn > 0.0:
                    total_jn += jn
                    _note_contact(events, kind, time_s, (px, py, pz))
                    touched_body |= kind == BODY
                    lo0, hi0, lo1, hi1, lo2, hi2 = _grown(local, i, j, lim)
    if touched_body:
        if events[E_LAST_BODY] < 0.0 or time_s - events[E_LAST_BODY] > STREAK_GAP_S:
            events[E_STREAK_START] = time_s
        events[E_LAST_BODY] = time_s
        events[E_BODY_STEPS] += 1
        streak = time_s - events[E_STREAK_START]
        if streak > events[E_LONGEST_STREAK]:
            events[E_LONGEST_STREAK] = streak
    force = total_jn / dt
    if force > events[E_PEAK_FORCE]:
        events[E_PEAK_FORCE] = force


@njit(cache=True, boundscheck=False)
def _size_cull(cull, nb, n, ne, n_box):
    """Allocate the arrays of target.cull for nb boxes, n nodes, ne elements (invalid) unless
    they have those sizes."""
    keys = cull.node_keys
    if (cull.book.shape[0] == N_BOOK and keys.shape[0] == nb and keys.shape[1] == n
            and cull.elem_keys.shape[1] == ne):
        return
    cull.node_keys = np.empty((nb, n))
    cull.elem_keys = np.empty((nb, ne))
    cull.x_prev = np.empty((n, 3))
    cull.boxes_prev = np.empty((nb, n_box))
    cull.local = np.empty((n, 3))
    cull.stamp = np.full(n, -1.0)
    cull.book = np.zeros(N_BOOK)


@njit(cache=True, boundscheck=False)
def _drift(cull, x, centre, r, boxes, bound):
    """The drift (m) now: its value at the last step plus the largest displacement of a node
    relative to the target's centre since then plus |R - R_prev|_F `bound`, what the rotation
    can have moved a box point (each bound lowered by it stays a lower bound). Starts afresh
    (every bound unknown, drift 0) if the bounds are invalid, the boxes changed or the drift
    is large enough to cost its keys precision. Stores this step's positions."""
    book, x_prev, pose = cull.book, cull.x_prev, cull.pose_prev
    fresh = book[K_VALID] == 0.0 or book[K_DRIFT] > 1e3
    for b in range(boxes.shape[0]):
        for k in range(boxes.shape[1]):
            fresh |= cull.boxes_prev[b, k] != boxes[b, k]
            cull.boxes_prev[b, k] = boxes[b, k]
    if fresh:
        cull.node_keys[:] = -np.inf
        cull.elem_keys[:] = -np.inf
        book[K_DRIFT] = 0.0
        book[K_VALID] = 1.0
    else:
        m0, m1, m2 = centre[0] - pose[0], centre[1] - pose[1], centre[2] - pose[2]
        top = 0.0
        for i in range(x.shape[0]):
            x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
            top = max(top, (x0 - x_prev[i, 0] - m0) ** 2 + (x1 - x_prev[i, 1] - m1) ** 2
                      + (x2 - x_prev[i, 2] - m2) ** 2)
            x_prev[i, 0], x_prev[i, 1], x_prev[i, 2] = x0, x1, x2
        turn = 0.0
        for a in range(3):
            for c in range(3):
                turn += (r[a, c] - pose[3 + 3 * a + c]) ** 2
        book[K_DRIFT] += (math.sqrt(top) + math.sqrt(turn) * bound) * (1.0 + 1e-9) + 1e-12
    if fresh:
        x_prev[:] = x
    for a in range(3):
        pose[a] = centre[a]
        for c in range(3):
            pose[3 + 3 * a + c] = r[a, c]
    return book[K_DRIFT]


@njit(cache=True, boundscheck=False, inline="always")
def _localize(local, stamp, node_keys, b, i, x, centre, r, boxes, drift, box_pass):
    """Node i into box b's frame (`local`, from the box centre), stamped with `box_pass`,
    its bound in `node_keys` renewed; returns the square of its distance outside the box
    (m^2). The arrays are target.cull's, passed in: reading them from the container here
    would cost reference counting on every call."""
    d0, d1, d2 = x[i, 0] - centre[0], x[i, 1] - centre[1], x[i, 2] - centre[2]
    outside_sq = 0.0
    for a in range(3):
        local[i, a] = r[0, a] * d0 + r[1, a] * d1 + r[2, a] * d2 - boxes[b, B_CENTRE + a]
        outside_sq += max(abs(local[i, a]) - boxes[b, B_HALF + a], 0.0) ** 2
    stamp[i] = box_pass
    node_keys[b, i] = math.sqrt(outside_sq) - 1e-9 + drift
    return outside_sq


@njit(cache=True, boundscheck=False, inline="always")
def _edge_gap_sq(lo0, hi0, lo1, hi1, lo2, hi2, hb0, hb1, hb2):
    """The square of the distance (m^2) from the box [lo, hi] to the nearest edge of the box
    of half extents hb (an edge runs along one axis within +-hb, at +-hb on the two others)."""
    s0 = _apart(lo0, hi0, -hb0, hb0)
    s1 = _apart(lo1, hi1, -hb1, hb1)
    s2 = _apart(lo2, hi2, -hb2, hb2)
    p0 = min(_apart(lo0, hi0, -hb0, -hb0), _apart(lo0, hi0, hb0, hb0))
    p1 = min(_apart(lo1, hi1, -hb1, -hb1), _apart(lo1, hi1, hb1, hb1))
    p2 = min(_apart(lo2, hi2, -hb2, -hb2), _apart(lo2, hi2, hb2, hb2))
    return min(s0 * s0 + p1 * p1 + p2 * p2, p0 * p0 + s1 * s1 + p2 * p2,
               p0 * p0 + p1 * p1 + s2 * s2)


@njit(cache=True, boundscheck=False, inline="always")
def _apart(lo, hi, a, b):
    """The distance between the intervals [lo, hi] and [a, b]."""
    return max(lo - b, a - hi, 0.0)


@njit(cache=True, boundscheck=False, inline="always")
def _grown(local, i, j, lim):
    """(lo0, hi0, lo1, hi1, lo2, hi2): the box-frame bounding box of nodes i and j grown by
    `lim` (m)."""
    return (min(local[i, 0], local[j, 0]) - lim, max(local[i, 0], local[j, 0]) + lim,
            min(local[i, 1], local[j, 1]) - lim, max(local[i, 1], local[j, 1]) + lim,
            min(local[i, 2], local[j, 2]) - lim, max(local[i, 2], local[j, 2]) + lim)


@njit(cache=True, boundscheck=False, inline="always")
def _relative_speed_sq(x, v, i, centre, velocity, w_vec):
    """|v_i - (V + omega x (x_i - c))|^2: node i's speed relative to the box point there."""
    d0, d1, d2 = x[i, 0] - centre[0], x[i, 1] - centre[1], x[i, 2] - centre[2]
    rvx = v[i, 0] - (velocity[0] + w_vec[1] * d2 - w_vec[2] * d1)
    rvy = v[i, 1] - (velocity[1] + w_vec[2] * d0 - w_vec[0] * d2)
    rvz = v[i, 2] - (velocity[2] + w_vec[0] * d1 - w_vec[1] * d0)
    return rvx * rvx + rvy * rvy + rvz * rvz


@njit(cache=True, boundscheck=False, inline="always")
def _pushing_gap(speed_sq, dt):
    """The largest gap (m) from which a contact with relative speed sqrt(speed_sq) can push:
    _impulse pushes only if gap + dt v_n < 0, so gap < dt |v_rel|; the relative 1e-6 and the
    absolute 1e-12 m cover the rounding of v_n and of the gap."""
    return dt * math.sqrt(speed_sq) * (1.0 + 1e-6) + 1e-12


@njit(cache=True, boundscheck=False, inline="always")
def _corner(corners, b, k):
    """Corner k of box b as a tuple (no array view)."""
    return corners[b, k, 0], corners[b, k, 1], corners[b, k, 2]


@njit(cache=True, boundscheck=False, inline="always")
def _in_edge_region(d, r, box, ca, cb):
    """True if the point d (relative to the target centre, launcher frame) lies outside (or
    on) both faces of `box` (a row of boxes) that meet at the edge from corner ca to corner
    cb: its nearest box point is then on that edge."""
    d0, d1, d2 = d
    varying = ca ^ cb
    for a in range(3):
        if (varying >> a) & 1:
            continue
        local = r[0, a] * d0 + r[1, a] * d1 + r[2, a] * d2 - box[B_CENTRE + a]
        sign = 1.0 if (ca >> a) & 1 else -1.0
        if sign * local < box[B_HALF + a] * (1.0 - 1e-9):
            return False
    return True


@njit(cache=True, boundscheck=False, inline="always")
def _note_contact(events, kind, time_s, where):
    if events[E_FIRST_CONTACT] < 0.0:
        events[E_FIRST_CONTACT] = time_s
    if kind == WING and events[E_FIRST_WING] < 0.0:
        events[E_FIRST_WING] = time_s
        events[E_WING_X], events[E_WING_Y], events[E_WING_Z] = where


def new_events() -> np.ndarray:
    """An event record with no event yet (times -1)."""
    events = np.zeros(N_EVENTS)
    events[[E_FIRST_CONTACT, E_FIRST_WING, E_STREAK_START, E_LAST_BODY]] = -1.0
    return events
