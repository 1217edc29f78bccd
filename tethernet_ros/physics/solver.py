"""The stepper: owns the state, calls the kernels, detects divergence. No I/O."""
from __future__ import annotations

import math

import numpy as np

from tethernet_ros.config import Config
from tethernet_ros.errors import DivergenceError, ModelError
from tethernet_ros.physics import kernels
from tethernet_ros.physics.contact import (
    N_STATS,
    S_ACTIVE,
    S_CANDIDATES,
    S_MAX_PENETRATION,
    S_REBUILDS,
    S_STEPS,
    element_radius,
)
from tethernet_ros.physics.contact_fast import SCHEMES
from tethernet_ros.physics.contact_list import N_BOUNDS, N_FRAME
from tethernet_ros.physics.model import NetModel, build_model, tether_properties
from tethernet_ros.physics.rigging import Rigging
from tethernet_ros.physics.sleep import NetSleep, advance_asleep, merge, split
from tethernet_ros.physics.stability import StableStep, stable_step
from tethernet_ros.physics.state import ContactState, Net, NetState, Target
from tethernet_ros.physics.target import (
    E_BODY_STEPS,
    E_LAST_BODY,
    E_LONGEST_STREAK,
    E_STREAK_START,
    N_BOX,
    N_EVENTS,
    N_TPARAMS,
    STATE_SIZE,
    STREAK_GAP_S,
    T_MASS,
    TargetModel,
    angular_velocity,
    build_target,
    inverse_inertia_world,
    new_events,
    rotation,
    target_state,
)

ENERGY_RUNAWAY_FACTOR = 2.0  # total energy above this x (initial + work of gravity) diverged


def element_wave_speed(cfg: Config, model: NetModel) -> np.ndarray:
    """(e,) m/s, sqrt(E / rho) of each element's tether."""
    _, modulus = tether_properties(cfg)
    return np.sqrt(modulus[model.elem_type] / cfg.net.density_kg_m3)


def coarse_step_s(model: NetModel, cfg: Config, rig_omega_sq: float) -> float:
    """The automatic step of the same net at subdivisions 1 (s): the time scale of the
    unfolding resistance's rate-limited branch, which then depends on neither the resolution
    nor the step (docs/model.md section 2.2). At subdivisions 1 it is the automatic step."""
    coarse = model if cfg.net.subdivisions == 1 else build_model(
        cfg.replace(**{'net.subdivisions': 1}), 0, block_mass_kg=model.block_mass)
    stable = stable_step(coarse, coarse.element_damping_ratio, element_wave_speed(cfg, coarse),
                         rig_omega_sq)
    return cfg.solver.cfl_fraction * stable.dt_s


class Solver:
    """Explicit truss solver for one model. `advance(n)` steps; the caller owns the loop.

    The arrays (x, v, tension, folded, tstate, events, ...) are the ones the kernels write:
    modify them in place, never rebind them.
    """

    def __init__(self, model: NetModel, cfg: Config, *, dt_s: float | None = None,
                 allow_unstable: bool = False):
        self.model = model
        self.rig = Rigging(cfg, model)
        self.stable: StableStep = stable_step(model, model.element_damping_ratio,
                                              element_wave_speed(cfg, model), self.rig.omega_sq)
        requested = cfg.solver.dt_s if dt_s is None else dt_s
        if requested > self.stable.dt_s and not allow_unstable:
            raise ModelError(
                f'solver.dt_s = {requested:g} s exceeds the stable step {self.stable.dt_s:.4g} s '
                f'computed for this model (omega_max {self.stable.omega_max_rad_s:.4g} rad/s); '
                'use a smaller dt_s or 0 for automatic')
        self.dt_s = requested if requested > 0 else cfg.solver.cfl_fraction * self.stable.dt_s
        self.x = model.x0.copy()
        self.v = model.v0.copy()
        self.folded = np.ones(model.n_elements, dtype=np.bool_)
        self._unfold_force = cfg.launch.unfold_resistance_n
        self.unfold_dt_s = coarse_step_s(model, cfg, self.rig.omega_sq)
        self.tension = np.zeros(model.n_elements)
        self.steps = 0
        self._state = NetState(self.x, self.v, np.zeros_like(self.x), self.tension, self.folded)
        self._net = self._build_net(cfg)
        self._setup_contact(cfg)
        self.net_sleep = (NetSleep(cfg.towing, model.seed, bridle_moves=self.rig.tether2 is None)
                          if cfg.towing.net_model == 'rigid' and self.target is not None
                          and self.rig.tether is not None and not model.gravity.any()
                          else None)
        self._asleep: Target | None = None  # the composite's container while asleep
        self._energy_every = steps_per_interval(self.dt_s, 1.0)  # steps, asleep
        self.initial_energy = self.energy()['total_j']
        self.last_energy: tuple[int, dict[str, float]] = (-1, {})  # (steps, energy()) of
        #                                                 the last advance's runaway check

    def _build_net(self, cfg: Config) -> Net:
        m = self.model
        elem_radius = element_radius(m, cfg)
        node_radius = np.zeros(m.n_nodes)
        np.maximum.at(node_radius, m.elem_i, elem_radius)
        np.maximum.at(node_radius, m.elem_j, elem_radius)
        return Net(m.mass, m.inv_mass, m.elem_i, m.elem_j, m.rest_length, m.stiffness,
                   m.damping, m.segment_reduced_mass, elem_radius, node_radius, m.gravity,
                   self._unfold_force, self.unfold_dt_s, m.segment_elements)

    def _setup_contact(self, cfg: Config) -> None:
        c = cfg.contact
        self.self_contact = c.self_enabled
        self.contact_stats = np.zeros(N_STATS)
        n = self.model.n_nodes
        self._contact = ContactState(
            pairs=np.zeros((0, 2), np.int64), gaps=np.zeros(0), x_build=self.x.copy(),
            x_prev=self.x.copy(), frame=np.zeros(N_FRAME), frame_elapsed_s=0.0,
            budget=np.zeros(n), moved=np.zeros(n), step=np.zeros(n), bounds=np.zeros(N_BOUNDS),
            friction=c.friction, skin_m=c.skin_m, horizon_s=c.horizon_s,
            stats=self.contact_stats, scheme=SCHEMES.index(c.scheme))
        self.target: TargetModel | None = build_target(cfg) if cfg.target.enabled else None
        if self.target is not None:
            self.tstate = self.target.state0.copy()
            self.tparams, self.boxes = self.target.params, self.target.boxes
            self.events = new_events()
        else:
            self.tstate, self.tparams = np.zeros(STATE_SIZE), np.ones(N_TPARAMS)
            self.boxes, self.events = np.zeros((0, N_BOX)), np.zeros(N_EVENTS)
        self._tviews = target_state(self.tstate)  # its named views (the kernels write them)
        self._target = Target(*self._tviews, self.tparams, self.boxes, self.events)

    @property
    def unfold_force(self) -> float:
        """N, the Coulomb resistance of a folded segment (fixed when the solver is built)."""
        return self._unfold_force

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self.steps * self.dt_s

    def advance(self, n_steps: int) -> None:
        """Take n_steps; raise DivergenceError on a non-finite state or runaway energy."""
        rig = self.rig
        if self._asleep is not None:
            chaser_before = rig.chaser[0:3].copy()
            self._advance_asleep(n_steps)
            rig.note_thrust_work(chaser_before)
            self.steps += n_steps
            if not (np.isfinite(self.tstate).all() and np.isfinite(rig.chaser).all()):
                raise DivergenceError(f'solver diverged at t = {self.time_s:.4f} s: non-finite '
                                      'state of the target or the chaser (net asleep)',
                                      time_s=self.time_s)
            if (self.steps - n_steps) // self._energy_every < self.steps // self._energy_every:
                self._check_energy()  # asleep: the net's elements are rigid, once a second
            return
        if self.self_contact or self.target is not None or rig.present:
            chaser_before = rig.chaser[0:3].copy()
            finite = kernels.advance_contact(
                self._net, self._state, self._contact, self._target, rig.container, self.dt_s,
                n_steps, self.time_s, self.self_contact, self.target is not None)
            rig.note_thrust_work(chaser_before)
        else:
            finite = kernels.advance(self._net, self._state, self.dt_s, n_steps)
        self.steps += n_steps
        if not finite:
            raise DivergenceError(f'solver diverged at t = {self.time_s:.4f} s: non-finite '
                                  f'state (dt {self.dt_s:.3g} s, stable {self.stable.dt_s:.3g} s)',
                                  time_s=self.time_s)
        self._check_energy()

    def _check_energy(self) -> None:
        rig = self.rig
        self.last_energy = (self.steps, self.energy())
        energy = self.last_energy[1]['total_j']
        if energy > ENERGY_RUNAWAY_FACTOR * (self.initial_energy + rig.work_in()) + 1e-9:
            raise DivergenceError(
                f'solver diverged at t = {self.time_s:.4f} s: energy {energy:.4g} J is over '
                f'{ENERGY_RUNAWAY_FACTOR:g}x the initial {self.initial_energy:.4g} J',
                time_s=self.time_s)

    @property
    def asleep(self) -> bool:
        """The net rides the target as one rigid body (towing.net_model rigid)."""
        return self._asleep is not None

    def _touching(self, within_s: float) -> bool:
        """The net touched the body within the last `within_s` (a wrapped net's contact
        comes and goes from step to step)."""
        return 0.0 <= self.time_s - self.events[E_LAST_BODY] <= max(within_s, STREAK_GAP_S)

    def observe_sleep(self) -> None:
        """At a record instant once the line has closed: put the settled net to sleep or
        wake it as NetSleep judges (nothing without towing.net_model rigid)."""
        sleep, rig = self.net_sleep, self.rig
        if sleep is None:
            return
        attach = rig.tether_end_points(self.x)[0]
        if sleep.asleep:
            cause = sleep.wake_cause(rig.tether_max_tension_n, attach)
            if cause is not None:
                self.wake_net(cause)
            else:
                sleep.wander_bridle(self.time_s, attach, rig.tether_tension_n)
            return
        nodes_body = ((self.x - self.tstate[0:3]) @ rotation(np.ascontiguousarray(
            self.tstate[6:10])) if sleep.judging(self.time_s) else None)  # once a hold
        if sleep.quiet(self.time_s, nodes_body, self._touching(sleep.hold_s),
                       rig.tether_max_tension_n):
            composite = merge(self.x, self.v, self.model.mass, self.tstate, self.tparams,
                              rig.bridle, rig.bridle2 if rig.tether2 is not None else None)
            sleep.fall_asleep(composite, attach, self.time_s, rig.tether_tension_n)
            self._asleep = Target(*target_state(composite.state), composite.params,
                                  np.zeros((0, N_BOX)), new_events())
            split(composite, self.x, self.v, self.tstate, self.tparams)

    def wake_net(self, cause: str = 'command') -> bool:
        """Wake the sleeping net (its nodes keep the body's velocity field); False if it
        was not asleep."""
        if self._asleep is None:
            return False
        split(self.net_sleep.wake(cause), self.x, self.v, self.tstate, self.tparams)
        self._asleep = None
        return True

    def _advance_asleep(self, n_steps: int) -> None:
        """Step the composite, then write the nodes and the target from it; the body
        contact the net had at sleep lasts."""
        sleep, events = self.net_sleep, self.events
        advance_asleep(self._asleep, sleep.composite.bridle_body,
                       sleep.composite.bridle2_body, self.rig.container,
                       self._contact, self.dt_s, n_steps)
        split(sleep.composite, self.x, self.v, self.tstate, self.tparams)
        sleep.asleep_s += n_steps * self.dt_s
        now = (self.steps + n_steps) * self.dt_s
        events[E_LAST_BODY] = now
        events[E_BODY_STEPS] += n_steps
        events[E_LONGEST_STREAK] = max(events[E_LONGEST_STREAK], now - events[E_STREAK_START])

    def energy(self) -> dict[str, float]:
        """Kinetic (half-step velocities), elastic and gravitational energy in J."""
        kinetic, elastic, potential = kernels.energies(self._net, self._state, self.model.x0)
        out = {'kinetic_j': kinetic, 'elastic_j': elastic, 'potential_j': potential,
               'target_kinetic_j': self.target_kinetic_energy()}
        if self.rig.present:
            out['chaser_kinetic_j'] = self.rig.chaser_kinetic_energy()
            out['rig_elastic_j'] = self.rig.elastic_energy(self.x)
        out['total_j'] = sum(out.values())
        return out

    def contact_summary(self) -> dict | None:
        """Broad-phase candidate pairs per step and the fraction that were real contacts."""
        if not self.self_contact:
            return None
        st = self.contact_stats
        steps = max(st[S_STEPS], 1.0)
        return {'candidate_pairs_per_step': float(st[S_CANDIDATES] / steps),
                'contacts_per_step': float(st[S_ACTIVE] / steps),
                'real_contact_fraction': float(st[S_ACTIVE] / max(st[S_CANDIDATES], 1.0)),
                'rebuilds': int(st[S_REBUILDS]), 'steps': int(st[S_STEPS]),
                'max_penetration_m': float(st[S_MAX_PENETRATION])}

    def target_omega(self) -> np.ndarray:
        """Target angular velocity (rad/s, launcher frame)."""
        t = self._tviews
        inv_i = inverse_inertia_world(rotation(t.quaternion), self.tparams)
        return angular_velocity(inv_i, t.angular_momentum)

    def target_kinetic_energy(self) -> float:
        """The target's kinetic energy, translation and rotation (J)."""
        if self.target is None:
            return 0.0
        t = self._tviews
        return float(0.5 * self.tparams[T_MASS] * t.velocity @ t.velocity
                     + 0.5 * self.target_omega() @ t.angular_momentum)

    def angular_momentum(self) -> np.ndarray:
        """Of net, target and chaser about the launcher origin (kg m^2/s)."""
        total = np.sum(np.cross(self.x, self.model.mass[:, None] * self.v), axis=0)
        total += self.rig.angular_momentum()
        if self.target is not None:
            t = self._tviews
            total += np.cross(t.position, self.tparams[T_MASS] * t.velocity)
            total += t.angular_momentum
        return total

    def momentum(self) -> np.ndarray:
        """Linear momentum of net, target and chaser (kg m/s)."""
        total = self.model.mass @ self.v + self.rig.momentum()
        if self.target is not None:
            total = total + self.tparams[T_MASS] * self._tviews.velocity
        return total


def steps_per_interval(dt_s: float, interval_s: float) -> int:
    """Whole steps of `dt_s` covering `interval_s` (at least one)."""
    return max(1, int(math.ceil(interval_s / dt_s - 1e-9)))
