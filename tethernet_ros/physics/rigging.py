"""What turns a deployment into a capture: the closing line, the main tether and the chaser.

Built from the config and the net model as plain arrays (docs/model.md, sections 10-12);
`Rigging` owns their state and the kernels' `Rig` container (stepped inside
kernels.advance_contact by physics/closing.py and physics/tether.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.physics.closing import free_line_energy
from tethernet_ros.physics.model import NetModel
from tethernet_ros.physics.state import Rig, Target
from tethernet_ros.physics.target import (
    N_BOX,
    N_EVENTS,
    N_TPARAMS,
    STATE_SIZE,
    T_MASS,
    angular_velocity,
    inverse_inertia_world,
    norm3,
    rotation,
    target_state,
)
from tethernet_ros.physics.tether import (
    BRAKE,
    N_TETHER_PARAMS,
    N_TETHER_STATE,
    N_WRENCH,
    P_BRAKE,
    P_DAMPING,
    P_EA,
    P_LIMIT,
    P_MIN,
    P_SETPOINT,
    P_SPEED,
    S_MODE,
    S_PAID,
    S_PEAK,
    S_RATE,
    S_TENSION,
    S_WINCH_WORK,
    W_FORCE,
    W_TORQUE,
    W_TORQUE_WORK,
    WINCH,
    elastic_energy,
)

CORNER_BLOCKS = 'corners'
# closing line state layout (float64[N_LINE_STATE])
L_REST, L_ACTIVE, L_TENSION, L_WORK, L_DRUM, L_PEAK = 0, 1, 2, 3, 4, 5
N_LINE_STATE = 6
# closing line params layout
LP_EA, LP_DAMPING, LP_MU, LP_WINCHES, LP_SPEED, LP_STALL, LP_MIN = 0, 1, 2, 3, 4, 5, 6
N_LINE_PARAMS = 7


@dataclass(frozen=True)
class ClosingLine:
    """The closing line's path, winches, parameters and initial state."""

    path: np.ndarray       # (m,) int64 node indices of the closed loop
    is_winch: np.ndarray   # (m,) bool: a winch block at this path position
    params: np.ndarray     # (N_LINE_PARAMS,)
    state0: np.ndarray     # (N_LINE_STATE,)
    omega_sq: float        # its bound on the squared highest frequency (rad^2/s^2)


@dataclass(frozen=True)
class Tether:
    """A main tether's bridle, spool point, parameters and initial state."""

    bridle: np.ndarray      # (k,) int64 net nodes sharing the pull
    attach_body: np.ndarray  # (3,) its spool point in the chaser frame
    params: np.ndarray      # (N_TETHER_PARAMS,)
    state0: np.ndarray      # (N_TETHER_STATE,)
    omega_sq: float


@dataclass(frozen=True)
class Chaser:
    """The chaser's rigid-body parameters, initial state and spool point."""

    params: np.ndarray      # (6,) mass, Ix, Iy, Iz, unused, bound: the target's layout
    state0: np.ndarray      # (13,) centre, velocity, attitude, angular momentum
    attach_body: np.ndarray  # (3,) the launcher / spool point in the chaser frame


def tether_ends(x: np.ndarray, chaser_state: np.ndarray, attach_body: np.ndarray,
                bridle: np.ndarray) -> np.ndarray:
    """(2, 3): the chaser's spool point and the bridle centroid, launcher frame (m)."""
    return np.stack(_ends(x, chaser_state, attach_body, bridle))


def _ends(x: np.ndarray, chaser_state: np.ndarray, attach_body: np.ndarray,
          bridle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    body = target_state(chaser_state)
    spool = body.position + rotation(np.ascontiguousarray(body.quaternion)) @ attach_body
    return spool, np.add.reduce(x[bridle], axis=0) / len(bridle)  # = mean(axis=0), faster


def axial_stiffness_n(modulus_pa: float, diameter_m: float) -> float:
    """EA of a round line (N): the modulus times its cross-section."""
    return modulus_pa * (math.pi / 4 * diameter_m ** 2)


def _ring_nodes(model: NetModel, every: int, corners: set[int]) -> np.ndarray:
    perimeter = model.perimeter_nodes
    keep = [n for k, n in enumerate(perimeter) if k % every == 0 or int(n) in corners]
    return np.array(keep, dtype=np.int64)


def build_closing_line(cfg: Config, model: NetModel) -> ClosingLine:
    """A loop through the ring nodes in perimeter order; at the grid node where a winch
    block's towing tether starts, the line runs out to the block and back."""
    c = cfg.closing
    attach = model.block_attach_nodes
    nu, nv = model.grid_shape
    corner_nodes = {0, nv - 1, (nu - 1) * nv, nu * nv - 1}
    winch_blocks = [k for k, a in enumerate(attach)
                    if c.winch_blocks != CORNER_BLOCKS or int(a) in corner_nodes]
    winch_at = {int(attach[k]): int(model.block_nodes[k]) for k in winch_blocks}
    rings = _ring_nodes(model, c.ring_every, corner_nodes | set(winch_at))
    path, winch = [], []
    for node in rings:
        path.append(int(node))
        winch.append(False)
        if int(node) in winch_at:
            path += [winch_at[int(node)], int(node)]
            winch += [True, False]
    path = np.array(path, dtype=np.int64)
    is_winch = np.array(winch, dtype=np.bool_)
    ea = axial_stiffness_n(c.modulus_pa, c.diameter_m)
    length = _loop_length(model.x_ref[path])
    # the rest length starts at the flat, deployed loop: slack until the net is open and closing
    visits = np.bincount(path, minlength=model.n_nodes)
    m_red = float(np.mean(model.mass[path]))
    omega_sq = ea / c.min_length_m * float(np.sum(4.0 * visits[visits > 0] ** 2
                                                  / model.mass[visits > 0]))
    damping = 2.0 * cfg.solver.damping_ratio * math.sqrt(ea / length * m_red)
    params = np.zeros(N_LINE_PARAMS)
    params[[LP_EA, LP_DAMPING, LP_MU, LP_WINCHES, LP_SPEED, LP_STALL, LP_MIN]] = (
        ea, damping, c.ring_friction, len(winch_blocks), c.reel_speed_mps, c.stall_tension_n,
        c.min_length_m)
    state = np.zeros(N_LINE_STATE)
    state[L_REST] = length
    return ClosingLine(path=path, is_winch=is_winch, params=params, state0=state,
                       omega_sq=omega_sq)


def build_chaser(cfg: Config, model: NetModel) -> Chaser:
    """A uniform cube whose front face carries the launcher at the origin of the frame; with
    recoil on it starts with the momentum opposite to the launched net's."""
    c = cfg.chaser
    inertia = c.mass_kg * c.size_m ** 2 / 6.0
    params = np.array([c.mass_kg, inertia, inertia, inertia, 0.0, math.sqrt(3) * c.size_m / 2])
    state = np.zeros(13)
    state[0:3] = -0.5 * c.size_m * model.launch_axis
    state[6] = 1.0
    if c.recoil:
        state[3:6] = -(model.mass @ model.v0) / c.mass_kg
    return Chaser(params=params, state0=state, attach_body=0.5 * c.size_m * model.launch_axis)


def build_tethers(cfg: Config, model: NetModel, chaser: Chaser) -> list[Tether]:
    """The main tethers: with tether.attachments 1, one from the launcher point to a bridle
    about the net centre; with 2, one from each spool (tether.spool_spacing_m apart along the
    chaser's z axis, on its front face) to a bridle about the point of the net's flat layout
    tether.attachment_spacing_m / 2 from the centre along its width (z) axis, on the same
    side; each spool brakes at half tether.brake_force_n (the pair holds the net in flight
    as the one tether does)."""
    t = cfg.tether
    centre = model.x_ref[model.centre_node]
    if t.attachments == 1:
        return [build_tether(cfg, model, chaser, centre, chaser.attach_body)]
    z = np.array([0.0, 0.0, 1.0])
    tethers = [build_tether(cfg, model, chaser, centre + side * 0.5 * t.attachment_spacing_m * z,
                            chaser.attach_body + side * 0.5 * t.spool_spacing_m * z)
               for side in (1.0, -1.0)]
    for tether in tethers:
        tether.params[P_BRAKE] = 0.5 * t.brake_force_n
    return tethers


def build_tether(cfg: Config, model: NetModel, chaser: Chaser, centre: np.ndarray,
                 attach_body: np.ndarray) -> Tether:
    """The bridle is every grid node within tether.bridle_radius_m of `centre` in the flat
    layout; the tether from `attach_body` (chaser frame) starts paid out to the bridle
    centroid's stowed distance."""
    t = cfg.tether
    nu, nv = model.grid_shape
    grid = np.arange(nu * nv)
    near = np.linalg.norm(model.x_ref[grid] - centre, axis=1) <= t.bridle_radius_m + 1e-9
    bridle = grid[near].astype(np.int64)
    ea = axial_stiffness_n(t.modulus_pa, t.diameter_m)
    start = chaser.state0[0:3] + attach_body
    paid = max(float(np.linalg.norm(model.x0[bridle].mean(axis=0) - start)), 1e-3)
    shortest = min(paid, t.min_length_m)
    bridle_mass = float(model.mass[bridle].sum())
    omega_sq = ea / shortest * (1.0 / bridle_mass + 1.0 / cfg.chaser.mass_kg)
    params = np.zeros(N_TETHER_PARAMS)
    params[[P_EA, P_BRAKE, P_LIMIT, P_SPEED, P_MIN]] = (
        ea, t.brake_force_n, t.tension_limit_n, t.winch_speed_mps, t.min_length_m)
    params[P_SETPOINT] = t.tension_setpoint_n
    params[P_DAMPING] = 2.0 * cfg.solver.damping_ratio * math.sqrt(ea / shortest * bridle_mass)
    state = np.zeros(N_TETHER_STATE)
    state[S_PAID], state[S_MODE] = paid, BRAKE
    return Tether(bridle=bridle, attach_body=attach_body, params=params, state0=state,
                  omega_sq=omega_sq)


class Rigging:
    """The closing line, main tether and chaser of one run: their arrays and the kernels'
    `Rig` container (an idle one, both parts off, when the config has neither)."""

    def __init__(self, cfg: Config, model: NetModel):
        self.model = model
        self.line = build_closing_line(cfg, model) if cfg.closing.enabled else None
        self.chaser_model = build_chaser(cfg, model) if cfg.tether.enabled else None
        tethers = build_tethers(cfg, model, self.chaser_model) if cfg.tether.enabled else []
        self.tether = tethers[0] if tethers else None
        self.tether2 = tethers[1] if len(tethers) > 1 else None  # tether.attachments 2
        self.omega_sq = ((self.line.omega_sq if self.line else 0.0)
                         + sum(t.omega_sq for t in tethers))
        line, tether, chaser = self.line, self.tether, self.chaser_model
        self.path = line.path if line else np.zeros(1, np.int64)
        self._path_next = np.roll(self.path, -1)  # each path node's successor on the loop
        n_path = self.path.size
        self.line_params = line.params.copy() if line else np.ones(N_LINE_PARAMS)
        self.line_state = line.state0.copy() if line else np.zeros(N_LINE_STATE)
        self.bridle = tether.bridle if tether else np.zeros(1, np.int64)
        self.chaser = chaser.state0.copy() if chaser else _at_rest()
        self._chaser = target_state(self.chaser)  # its named views (the kernels write them)
        self.chaser_params = chaser.params if chaser else np.ones(N_TPARAMS)
        self.attach_body = tether.attach_body if tether else np.zeros(3)
        self.tether_state = tether.state0.copy() if tether else np.zeros(N_TETHER_STATE)
        # the run's own copy: the winch's setpoint changes at run time (set_winch_setpoint)
        self.tether_params = tether.params.copy() if tether else np.ones(N_TETHER_PARAMS)
        second = self.tether2
        self.bridle2 = second.bridle if second else None
        self.attach_body2 = second.attach_body if second else None
        self.tether2_state = second.state0.copy() if second else None
        self.tether2_params = second.params.copy() if second else None
        self.wrench = np.zeros(N_WRENCH)  # the chaser's force and torque (tether.W_*)
        self.force_work_j = 0.0
        self._ratio = np.ones(n_path)
        body = Target(*self._chaser, self.chaser_params, np.zeros((0, N_BOX)),
                      np.zeros(N_EVENTS))
        self.container = Rig(
            line is not None, self.path, line.is_winch if line else np.zeros(1, np.bool_),
            self.line_params, self.line_state, np.zeros(n_path), np.zeros((n_path, 3)),
            self._ratio, np.zeros(n_path), tether is not None, self.bridle, body,
            self.attach_body, self.tether_state, self.tether_params, self.wrench,
            second is not None, self.bridle2, self.attach_body2, self.tether2_state,
            self.tether2_params)

    @property
    def present(self) -> bool:
        """A closing line or a main tether is modelled."""
        return self.line is not None or self.tether is not None

    def start_closing(self, x: np.ndarray) -> None:
        """Activate the line: its rest length becomes the current path length."""
        self.line_state[L_REST] = _loop_length(x[self.path])
        self.line_state[L_ACTIVE] = 1.0

    def start_tether_winch(self) -> None:
        """The spools' brakes hand over to the winches' tension control."""
        self.tether_state[S_MODE] = WINCH
        if self.tether2 is not None:
            self.tether2_state[S_MODE] = WINCH

    def set_wrench(self, force_n: np.ndarray, torque_nm: np.ndarray) -> None:
        """The chaser's external force (N) through its centre and torque (N m), launcher
        frame, held until the next call."""
        self.wrench[W_FORCE:W_FORCE + 3] = force_n
        self.wrench[W_TORQUE:W_TORQUE + 3] = torque_nm

    def set_winch_setpoint(self, tension_n: float) -> None:
        """The main tether winch's tension setpoint (N; it acts in WINCH mode)."""
        self.tether_params[P_SETPOINT] = tension_n

    def set_winch2_setpoint(self, tension_n: float) -> None:
        """The second tether winch's tension setpoint (N; tether.attachments 2)."""
        self.tether2_params[P_SETPOINT] = tension_n

    def note_thrust_work(self, chaser_before: np.ndarray) -> None:
        """Add the force's work over the last advance (J), from the chaser's displacement."""
        force = self.wrench[W_FORCE:W_FORCE + 3]
        if force.any():
            self.force_work_j += float(force @ (self.chaser[0:3] - chaser_before))

    @property
    def force_n(self) -> np.ndarray:
        """The chaser's external force now (N, launcher frame; a copy)."""
        return self.wrench[W_FORCE:W_FORCE + 3].copy()

    @property
    def torque_nm(self) -> np.ndarray:
        """The chaser's external torque now (N m, launcher frame; a copy)."""
        return self.wrench[W_TORQUE:W_TORQUE + 3].copy()

    @property
    def thrust_n(self) -> float:
        """The magnitude of the chaser's thrust now (N)."""
        return norm3(self.wrench[W_FORCE:W_FORCE + 3])

    @property
    def winch_mode(self) -> str:
        """'brake' (deployment) or 'winch' (tension control, once the line has closed)."""
        return 'winch' if self.tether_state[S_MODE] == WINCH else 'brake'

    @property
    def winch_setpoint_n(self) -> float:
        """The winch's tension setpoint now (N)."""
        return float(self.tether_params[P_SETPOINT])

    @property
    def tether_paid_out_m(self) -> float:
        """The main tether's paid-out (rest) length (m)."""
        return float(self.tether_state[S_PAID])

    @property
    def tether_paid_out_rate_mps(self) -> float:
        """The paid-out length's rate over the last step (m/s; negative: reeling in)."""
        return float(self.tether_state[S_RATE])

    @property
    def line_rest_m(self) -> float:
        """The closing line's rest length (m)."""
        return float(self.line_state[L_REST])

    @property
    def line_tension_n(self) -> float:
        """The winch tension of the closing line (the largest along it), N."""
        return float(self.line_state[L_TENSION]) if self.line_state[L_ACTIVE] > 0 else 0.0

    @property
    def line_peak_n(self) -> float:
        """The closing line's largest winch tension so far (N)."""
        return float(self.line_state[L_PEAK])

    @property
    def tether_tension_n(self) -> float:
        """The main tether's tension now (N)."""
        return float(self.tether_state[S_TENSION])

    @property
    def tether_peak_n(self) -> float:
        """The main tether's largest tension so far (N; with two, the larger of both)."""
        if self.tether2 is not None:
            return float(max(self.tether_state[S_PEAK], self.tether2_state[S_PEAK]))
        return float(self.tether_state[S_PEAK])

    @property
    def tether_max_tension_n(self) -> float:
        """The main tether's tension now (N; with two, the larger)."""
        if self.tether2 is not None:
            return float(max(self.tether_state[S_TENSION], self.tether2_state[S_TENSION]))
        return float(self.tether_state[S_TENSION])

    def tether2_state_now(self) -> dict | None:
        """The second tether now (None with one): tension_n, paid_out_m, paid_out_rate_mps,
        setpoint_n, peak_n."""
        if self.tether2 is None:
            return None
        st = self.tether2_state
        return {'tension_n': float(st[S_TENSION]), 'paid_out_m': float(st[S_PAID]),
                'paid_out_rate_mps': float(st[S_RATE]),
                'setpoint_n': float(self.tether2_params[P_SETPOINT]),
                'peak_n': float(st[S_PEAK])}

    def tether2_end_points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The second tether's spool point and bridle centroid (attachments 2)."""
        return _ends(x, self.chaser, self.attach_body2, self.bridle2)

    def line_points(self, x: np.ndarray) -> np.ndarray | None:
        """The closing line's path (m, 3), None without a line."""
        return x[self.path] if self.line is not None else None

    def tether_end_points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`tether_ends` as two arrays (tether on)."""
        return _ends(x, self.chaser, self.attach_body, self.bridle)

    def tether_ends(self, x: np.ndarray) -> np.ndarray | None:
        """(2, 3): the chaser's spool point and the bridle centroid; None without a tether."""
        if self.tether is None:
            return None
        return tether_ends(x, self.chaser, self.attach_body, self.bridle)

    def chaser_target_distance(self, tstate: np.ndarray | None) -> float:
        """Centre-to-centre distance of chaser and target (m; inf without either)."""
        if self.tether is None or tstate is None:
            return math.inf
        return norm3(tstate[0:3] - self.chaser[0:3])

    def metrics(self, x: np.ndarray, tstate: np.ndarray | None, *,
                closed: bool) -> dict[str, float]:
        """The closing line and tether values of `~/metrics` (only the parts present)."""
        out: dict[str, float] = {}
        if self.line is not None:
            out.update(closed=float(closed), closing_tension_n=self.line_tension_n)
        if self.tether is not None:
            out.update(tether_tension_n=self.tether_tension_n,
                       tether_paid_out_m=float(self.tether_state[S_PAID]),
                       chaser_distance_m=self.chaser_target_distance(tstate))
        if self.tether2 is not None:
            out.update(tether2_tension_n=float(self.tether2_state[S_TENSION]),
                       tether2_paid_out_m=float(self.tether2_state[S_PAID]))
        return out

    def chaser_kinetic_energy(self) -> float:
        """The chaser's kinetic energy, translation and rotation (J)."""
        if self.tether is None:
            return 0.0
        body, p = self._chaser, self.chaser_params
        inv_i = inverse_inertia_world(rotation(np.ascontiguousarray(body.quaternion)), p)
        omega = angular_velocity(inv_i, np.ascontiguousarray(body.angular_momentum))
        return float(0.5 * p[T_MASS] * body.velocity @ body.velocity
                     + 0.5 * omega @ body.angular_momentum)

    def elastic_energy(self, x: np.ndarray) -> float:
        """Strain energy of the closing line (free and on the drums) and the tether (J)."""
        total = 0.0
        if self.line is not None and self.line_state[L_ACTIVE] > 0:
            d = x[self._path_next] - x[self.path]
            seg = np.sqrt(np.add.reduce(d * d, axis=1))  # = norm(d, axis=1), faster
            total += free_line_energy(seg, self._ratio, self.line_state[L_REST],
                                      self.line_params[LP_EA]) + self.line_state[L_DRUM]
        if self.tether is not None:
            spool, bridle = _ends(x, self.chaser, self.attach_body, self.bridle)
            span = bridle - spool
            total += elastic_energy(math.sqrt(span.dot(span)),  # = norm(span), faster
                                    self.tether_state[S_PAID], self.tether_params[P_EA])
        if self.tether2 is not None:
            spool, bridle = self.tether2_end_points(x)
            total += elastic_energy(float(np.linalg.norm(bridle - spool)),
                                    self.tether2_state[S_PAID], self.tether2_params[P_EA])
        return total

    def work_in(self) -> float:
        """Work done on the system by the winches and the thrust so far (J)."""
        second = self.tether2_state[S_WINCH_WORK] if self.tether2 is not None else 0.0
        return float(self.line_state[L_WORK] + self.tether_state[S_WINCH_WORK]
                     + self.force_work_j + self.wrench[W_TORQUE_WORK] + second)

    def momentum(self) -> np.ndarray:
        """The chaser's linear momentum (kg m/s; zero without a tether)."""
        if self.tether is None:
            return np.zeros(3)
        return self.chaser_params[T_MASS] * self.chaser[3:6]

    def angular_momentum(self) -> np.ndarray:
        """The chaser's, about the launcher origin (kg m^2/s; zero without a tether)."""
        if self.tether is None:
            return np.zeros(3)
        body = target_state(self.chaser)
        return (np.cross(body.position, self.chaser_params[T_MASS] * body.velocity)
                + body.angular_momentum)


def idle_rig() -> Rig:
    """A Rig with both parts off, of the types the Solver builds (kernels.warm_up)."""
    body = Target(*target_state(_at_rest()), np.ones(N_TPARAMS), np.zeros((0, N_BOX)),
                  np.zeros(N_EVENTS))
    return Rig(False, np.zeros(1, np.int64), np.zeros(1, np.bool_), np.ones(N_LINE_PARAMS),
               np.zeros(N_LINE_STATE), np.zeros(1), np.zeros((1, 3)), np.ones(1), np.zeros(1),
               False, np.zeros(1, np.int64), body, np.zeros(3), np.zeros(N_TETHER_STATE),
               np.ones(N_TETHER_PARAMS), np.zeros(N_WRENCH))


def _at_rest() -> np.ndarray:
    state = np.zeros(STATE_SIZE)
    target_state(state).quaternion[0] = 1.0
    return state


def _loop_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1).sum())

