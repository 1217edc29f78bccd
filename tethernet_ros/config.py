"""One configuration source: schema, validation and loading.

The schema is a set of frozen dataclasses whose fields carry their range, unit and
description. The same `validate_value` serves the YAML loader, `--set` overrides and
(later) the ROS parameter callbacks, so every entry point refuses the same values with
the same message. Files use the ROS 2 params-file layout::

    tethernet_capture:
      ros__parameters:
        net: {length_m: 16.0, ...}
"""
from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tethernet_ros.errors import ConfigError, ConfigWarning
from tethernet_ros.interface import ESTIMATE_ERROR, ESTIMATE_ODOM, NODE_NAME, NODE_NAMESPACE

ROS_BUILTIN = ('use_sim_time', 'start_type_description_service')


def spec(default, lo=None, hi=None, doc='', *, choices=None):
    """A schema field: default, inclusive range [lo, hi] (or choices) and description."""
    return field(default=default, metadata={'lo': lo, 'hi': hi, 'doc': doc, 'choices': choices})


@dataclass(frozen=True)
class NetConfig:
    """The rectangular net: size, mesh, fidelity and tether materials."""

    length_m: float = spec(16.0, 1.0, 200.0, 'long side of the rectangular net')
    width_m: float = spec(8.0, 0.5, 200.0, 'short side of the net')
    mesh_m: float = spec(0.8, 0.05, 10.0, 'square mesh size; must divide length and width')
    subdivisions: int = spec(1, 1, 16, 'truss elements per tether segment: 1 is calibrated '
                             'to the paper and real time in the node, 4 and up mesh-converged')
    density_kg_m3: float = spec(1440.0, 100.0, 20000.0, 'tether material density (Aramid III)')
    main_diameter_m: float = spec(0.5e-3, 1e-5, 0.05, 'interior (main) tether diameter')
    main_modulus_pa: float = spec(748.7e6, 1e5, 1e12, 'main tether Young modulus')
    side_diameter_m: float = spec(2.0e-3, 1e-5, 0.05, 'perimeter (side) tether diameter')
    side_modulus_pa: float = spec(46.2e6, 1e5, 1e12, 'side tether Young modulus')
    towing_diameter_m: float = spec(2.0e-3, 1e-5, 0.05, 'towing tether diameter')
    towing_modulus_pa: float = spec(59.5e6, 1e5, 1e12, 'towing tether Young modulus')
    block_circle_diameter_m: float = spec(
        21.2, 1.0, 1000.0, 'diameter of the circle the blocks reach when the net is flat and taut '
        '(sets the towing tether lengths)')


@dataclass(frozen=True)
class LaunchConfig:
    """The launch: block mass and speed, and the stowed state in the cabin."""

    block_mass_kg: float = spec(0.17, 1e-3, 100.0, 'mass of each of the ten towing blocks')
    speed_mps: float = spec(30.0, 0.0, 500.0, 'muzzle speed of each block')
    angle_deg: float = spec(16.0, 0.0, 89.0, 'angle between each block axis and the launch axis')
    stowed_scale: float = spec(0.05, 1e-3, 0.5, 'stowed state: the flat deployed layout scaled '
                               'by this factor about the net centre')
    stowed_jitter_m: float = spec(5e-3, 0.0, 0.1, 'stowed state: sd of the seeded Gaussian '
                                  'perturbation of every grid node (subdivision nodes lie on '
                                  'the chords between: the same stowed net at every mesh)')
    cabin_depth_m: float = spec(0.4, 0.0, 10.0, 'depth of the net cabin: the stowed net is a '
                                'cone, its perimeter at the mouth, its centre this deep')
    unfold_resistance_n: float = spec(0.25, 0.0, 100.0, 'Coulomb tension with which a folded '
                                      'tether segment resists unfolding, until first pulled '
                                      'out')


@dataclass(frozen=True)
class LauncherConfig:
    """Interior ballistics of the ten-barrel launcher (eq. 20); defaults sized so that ten
    170 g blocks leave at 30 m/s with a peak chamber pressure near 2.9 MPa."""

    bore_diameter_m: float = spec(0.02, 0.002, 0.5, 'bore of each of the ten barrels')
    barrel_travel_m: float = spec(0.25, 0.01, 10.0, 'travel of the blocks in the barrels')
    chamber_length_m: float = spec(0.05, 0.001, 10.0, 'free chamber volume / total bore area '
                                   '(l_psi)')
    propellant_force_j_kg: float = spec(9.5e5, 1e4, 5e6, 'propellant force f')
    heat_ratio: float = spec(1.25, 1.05, 1.67, 'specific heat ratio k of the gas')
    secondary_work: float = spec(1.05, 1.0, 2.0, 'secondary-work coefficient phi')
    shape_chi: float = spec(1.0, 0.1, 3.0, 'grain shape number chi')
    shape_lambda: float = spec(0.0, -1.0, 1.0, 'grain shape number lambda')
    shape_mu: float = spec(0.0, -1.0, 1.0, 'grain shape number mu')
    burn_rate_per_s_pa: float = spec(2e-4, 1e-9, 1.0, 'u1 / e1: dZ/dt = (u1/e1) p^n')
    pressure_exponent: float = spec(1.0, 0.1, 1.5, 'burn-rate pressure exponent n')
    shot_start_pressure_pa: float = spec(2e5, 0.0, 1e8, 'pressure at which the blocks start')
    ignition_z: float = spec(0.01, 1e-6, 0.5, 'relative thickness burnt by the igniter')


@dataclass(frozen=True)
class SolverConfig:
    """Time stepping, damping and recording."""

    dt_s: float = spec(0.0, 0.0, 0.1, 'time step; 0 = cfl_fraction x the computed stable step')
    cfl_fraction: float = spec(0.9, 0.01, 1.0, 'fraction of the stable step used when dt_s is 0')
    damping_ratio: float = spec(0.03, 0.0, 1.0, 'axial dashpot of each tether segment while '
                                'taut, as a fraction of critical damping of its own mode')
    duration_s: float = spec(180.0, 0.01, 7200.0, 'simulated time of a run (up to a two-hour '
                             'tow)')
    record_interval_s: float = spec(0.01, 1e-4, 1.0, 'sampling interval of the time series')


@dataclass(frozen=True)
class ContactConfig:
    """Tether-tether contact and its candidate list."""

    self_enabled: bool = spec(True, doc='tether-tether contact (eq. 3-9)')
    friction: float = spec(0.2, 0.0, 2.0, 'Coulomb coefficient between tethers (eq. 8)')
    skin_m: float = spec(0.01, 1e-4, 1.0, 'Verlet skin of the candidate list')
    horizon_s: float = spec(0.01, 0.0, 1.0, 'candidate boxes also grow by each node\'s speed '
                            'relative to the net times this; longer: fewer rebuilds, more pairs')
    scheme: str = spec('reference', doc='narrow phase and relaxation: reference (twice the '
                       'nodes\' relative speed as contact reach, 4 passes) or fast (the pair\'s '
                       'normal approach plus a slop, passes to a tolerance; docs/model.md)',
                       choices=('reference', 'fast'))


@dataclass(frozen=True)
class TargetConfig:
    """The spinning target: body, solar wings, pose, spin and friction."""

    enabled: bool = spec(True, doc='the rotating target body (and its contact with the net)')
    distance_m: float = spec(40.0, 1.0, 1000.0, 'target centre down range along the launch axis')
    offset_y_m: float = spec(0.0, -100.0, 100.0, 'target centre offset along y (miss distance)')
    offset_z_m: float = spec(0.0, -100.0, 100.0, 'target centre offset along z')
    body_x_m: float = spec(2.0, 0.1, 50.0, 'main body size along x (launch axis) at t = 0')
    body_y_m: float = spec(2.0, 0.1, 50.0, 'main body size along y (net long side)')
    body_z_m: float = spec(3.0, 0.1, 50.0, 'main body size along z; the wings extend along z')
    mass_kg: float = spec(1500.0, 1.0, 1e6, 'target mass (inertia: a uniform solid body box)')
    wings_enabled: bool = spec(True, doc='two solar wings, one beyond each z face')
    wing_gap_m: float = spec(3.0, 0.0, 50.0, 'yoke: from the body face to the wing root')
    wing_span_m: float = spec(6.0, 0.1, 100.0, 'length of each wing along z')
    wing_width_m: float = spec(2.0, 0.1, 50.0, 'width of each wing along y')
    wing_thickness_m: float = spec(0.05, 0.001, 5.0, 'thickness of each wing along x')
    spin_axis_x: float = spec(0.0, -1.0, 1.0, 'initial spin axis, x component (normalised)')
    spin_axis_y: float = spec(0.0, -1.0, 1.0, 'initial spin axis, y component')
    spin_axis_z: float = spec(1.0, -1.0, 1.0, 'initial spin axis, z component')
    spin_rate_deg_s: float = spec(15.0, 0.0, 360.0, 'initial spin rate')
    friction: float = spec(0.3, 0.0, 2.0, 'Coulomb coefficient tether-target (eq. 8)')


@dataclass(frozen=True)
class CaptureConfig:
    """When a capture counts as wrapped."""

    wrap_blocks: int = spec(8, 1, 10, 'wrapped: at least this many blocks behind the body\'s far '
                            'face ...')
    wrap_contact_s: float = spec(0.5, 0.0, 60.0, '... while net-body contact has lasted this long')
    release_s: float = spec(1.0, 0.05, 60.0, 'released: a wrapped or closed net out of contact '
                            'with the body this long has slid off')


@dataclass(frozen=True)
class ClosingConfig:
    """The closing line: a drawstring through rings on the net's perimeter, reeled in by
    winches in chosen blocks (docs/model.md, section 10)."""

    enabled: bool = spec(True, doc='thread a closing line through the perimeter rings')
    ring_every: int = spec(2, 1, 20, 'a ring on every k-th perimeter grid node (corners always)')
    winch_blocks: str = spec('all', doc='blocks carrying a winch: the four corner blocks '
                             'or all ten', choices=('corners', 'all'))
    diameter_m: float = spec(1.0e-3, 1e-5, 0.05, 'line diameter')
    modulus_pa: float = spec(59.5e6, 1e5, 1e12, 'line Young modulus')
    ring_friction: float = spec(0.0, 0.0, 2.0, 'capstan coefficient at each ring: tension falls '
                                'by exp(-mu theta) away from the winches')
    reel_speed_mps: float = spec(5.0, 0.0, 20.0, 'reel-in speed of each winch at no load')
    stall_tension_n: float = spec(15.0, 0.01, 1e4, 'line tension at which the winches stall')
    min_length_m: float = spec(3.0, 0.1, 1000.0, 'the winches stop at this rest length of the '
                               'whole line (fully closed)')
    trigger: str = spec('blocks', doc='start closing: a delay after first contact, a count of '
                        'blocks behind the body\'s far face, or the ~/close command',
                        choices=('delay', 'blocks', 'command'))
    delay_s: float = spec(0.5, 0.0, 60.0, 'trigger delay: seconds after first contact')
    trigger_blocks: int = spec(8, 1, 10, 'trigger blocks: this many behind the far face')
    closed_speed_fraction: float = spec(0.05, 0.0, 1.0, 'closed: the winches reel slower than '
                                        'this fraction of reel_speed_mps (stalled), or reached '
                                        'min_length_m')


@dataclass(frozen=True)
class TetherConfig:
    """The main tether from the chaser to a bridle on the net (docs/model.md, section 11)."""

    enabled: bool = spec(True, doc='connect the net to the chaser')
    diameter_m: float = spec(2.0e-3, 1e-5, 0.05, 'tether diameter')
    modulus_pa: float = spec(59.5e6, 1e5, 1e12, 'tether Young modulus')
    bridle_radius_m: float = spec(1.6, 0.0, 10.0, 'bridle: the net grid nodes within this '
                                  'distance of the net centre share the pull')
    brake_force_n: float = spec(0.5, 0.0, 1e4, 'spool brake during deployment: the tether pays '
                                'out whenever its tension would exceed this (attachments 2: '
                                'each spool half of it)')
    tension_limit_n: float = spec(30.0, 0.01, 1e5, 'winch tension limit: above it the winch '
                                  'pays out (slips), dissipating the excess')
    tension_setpoint_n: float = spec(10.0, 0.01, 1e5, 'winch tension control: reel in below '
                                     'this tension, pay out above it')
    winch_speed_mps: float = spec(3.0, 0.0, 20.0, 'winch speed at full error (T = 0 or 2 T_set); '
                                  'the largest speed it reels at')
    min_length_m: float = spec(20.0, 0.1, 10000.0, 'the winch stops reeling at this length')
    setpoint_min_n: float = spec(1.0, 0.01, 1e5, 'lowest tension setpoint a command or the '
                                 'detumble controller may give the winch (the highest: '
                                 'tension_limit_n)')
    attachments: int = spec(1, 1, 2, 'main tethers: 1, one to the bridle at the net centre; 2, '
                            'two, each with its own spool and winch, to bridles '
                            'attachment_spacing_m apart (docs/model.md, section 11)')
    attachment_spacing_m: float = spec(2.0, 0.1, 20.0, 'attachments 2: the bridles\' centres '
                                       'this far apart, either side of the net centre along '
                                       'its width (8 m) axis, in the flat layout')
    spool_spacing_m: float = spec(1.5, 0.0, 50.0, 'attachments 2: the two spools this far '
                                  'apart on the chaser\'s front face, along its z axis')


@dataclass(frozen=True)
class ChaserConfig:
    """The chaser spacecraft: a free rigid body carrying the launcher and the tether spool."""

    mass_kg: float = spec(500.0, 1.0, 1e6, 'chaser mass')
    size_m: float = spec(1.5, 0.1, 50.0, 'edge of the chaser cube (inertia: uniform solid)')
    recoil: bool = spec(True, doc='the chaser starts with the launch recoil: total momentum 0')
    max_force_n: float = spec(40.0, 0.0, 1e4, 'thrust limit: a commanded force (any direction) '
                              'is scaled down to this magnitude')
    max_torque_nm: float = spec(10.0, 0.0, 1e4, 'torque limit: a commanded torque is scaled '
                                'down to this magnitude')
    safe_distance_m: float = spec(20.0, 0.0, 1e4, 'chaser and target centres closer than this '
                                  'flag the run (outcome closest_approach_unsafe)')


@dataclass(frozen=True)
class TowingConfig:
    """Towing once secured: the chaser thrusts away from the target (docs/model.md, section 12)."""

    delay_s: float = spec(2.0, 0.0, 600.0, 'thrust starts this long after the line closed')
    ramp_s: float = spec(2.0, 0.0, 600.0, 'linear ramp of the thrust to force_n')
    force_n: float = spec(10.0, 0.0, 1e4, 'chaser thrust away from the target; 0 = no towing')
    net_model: str = spec('full', doc='the net once the line has closed: full (every node '
                          'integrated, the reference) or rigid (the settled net rides the '
                          'target as one rigid body until the load on it changes; '
                          'docs/model.md section 13)', choices=('full', 'rigid'))
    sleep_speed_mps: float = spec(0.05, 0.0, 10.0, 'rigid: the net falls asleep when its '
                                  'nodes\' median displacement on the target over a hold is '
                                  'below this x the hold')
    sleep_hold_s: float = spec(0.5, 0.01, 600.0, 'rigid: the hold (s): the net is judged at '
                               'record instants this far apart')
    sleep_tension_margin: float = spec(0.1, 0.0, 0.99, 'rigid: the net falls asleep only '
                                       'while the tether\'s tension is below the largest it '
                                       'carried awake since the line closed by this fraction '
                                       '(0: at any tension)')
    wake_tension_fraction: float = spec(0.25, 0.0, 100.0, 'rigid: wake when the tether\'s '
                                        'tension exceeds the largest it carried awake since '
                                        'the line closed by this fraction plus '
                                        'wake_tension_n')
    wake_tension_n: float = spec(2.0, 0.0, 1e5, 'rigid: the absolute part of that tolerance; '
                                 'also the tension below which the pull\'s direction is not '
                                 'judged')
    wake_angle_deg: float = spec(45.0, 0.0, 180.0, 'rigid: wake when the pull\'s direction in '
                                 'the target\'s frame turns this far from its direction at '
                                 'sleep')
    bridle_wander_m: float = spec(0.0, 0.0, 5.0, 'rigid: the asleep tether\'s bridle point '
                                  'wanders on the body perpendicular to the pull, as the '
                                  'awake net\'s does: its standard deviation per direction '
                                  '(0: fixed on the body; the fit to the full model: 0.107)')
    bridle_wander_period_s: float = spec(51.7, 1.0, 1e4, 'rigid: the wander\'s natural '
                                         'period 2 pi / omega_0 (the fit)')
    bridle_wander_damping: float = spec(0.05, 0.01, 20.0, 'rigid: the wander\'s damping '
                                        'ratio (the fit)')
    bridle_give_m_per_n: float = spec(0.0, 0.0, 1.0, 'rigid: the asleep tether\'s bridle '
                                      'point gives under the pull\'s part tangential to the '
                                      'body, as the awake net\'s does: metres per newton of '
                                      'its change since sleep (0: no give; the fit to the full '
                                      'model: 0.032)')
    bridle_give_lag_s: float = spec(1.0, 0.01, 100.0, 'rigid: the give\'s first-order lag '
                                    '(the fit)')
    bridle_give_below_deg_s: float = spec(6.0, 0.0, 1e3, 'rigid: the give is held while '
                                          'the target turns faster than this (above it the '
                                          'full model\'s bridle does not give so)')
    bridle_give_limit_m: float = spec(0.146, 0.0, 5.0, 'rigid: the give\'s largest length '
                                      '(the full model\'s bridle gives hardly further)')


@dataclass(frozen=True)
class DetumbleConfig:
    """The built-in detumble controller once the line has closed (docs/gnc.md)."""

    enabled: bool = spec(True, doc='fly the chaser and the winch to bring the target to rest '
                         '(needs closing.enabled and tether.enabled); false: the towing '
                         'schedule')
    law: str = spec('damping', doc='damping: the winch damps the swing, the chaser holds the '
                    'line in the plane normal to the angular momentum H; lever: the same, the '
                    'chaser also moved off the line so the pull has a lever arm against H '
                    '(docs/gnc.md)', choices=('damping', 'lever'))
    done_rate_deg_s: float = spec(0.0, 0.0, 360.0, 'detumbled: the largest rate over 10 s '
                                  'stays below this; 0 = 10 % of target.spin_rate_deg_s')
    mean_tension_n: float = spec(15.5, 0.01, 1e5, 'winch setpoint about which the tension '
                                 'swings; the thrust along the line matches it')
    tension_swing_n: float = spec(14.0, 0.0, 1e5, 'setpoint swing: mean_tension_n -/+ this as '
                                  'the body swings the bridle toward / away from the chaser')
    swing_speed_mps: float = spec(0.02, 1e-4, 10.0, 'bridle speed along the line at which the '
                                  'swing is full (below it: proportional)')
    pair_swing_speed_mps: float = spec(0.0005, 1e-5, 10.0, 'two attachments: each bridle\'s '
                                       'speed along its line at which its winch\'s swing is '
                                       'full (below it: proportional)')
    hold_gain_per_s2: float = spec(0.01, 0.0, 10.0, 'PD stiffness of the chaser\'s position: '
                                   'separation along the line, offset along the target\'s '
                                   'angular momentum across it')
    hold_damping_per_s: float = spec(0.15, 0.0, 10.0, 'PD damping of the chaser\'s position')
    attitude_gain_per_s2: float = spec(0.05, 0.0, 10.0, 'PD stiffness holding the chaser\'s '
                                       'spool face toward the bridle')
    attitude_damping_per_s: float = spec(0.5, 0.0, 10.0, 'PD damping of the chaser\'s '
                                         'rotation')
    lever_offset_m: float = spec(10.0, 0.0, 30.0, 'lever: the chaser\'s largest offset across '
                                 'the line, along -(H x r) (r: centre to bridle)')
    lever_rate_deg_s: float = spec(2.0, 0.0, 360.0, 'lever: the target\'s rate from which the '
                                   'offset is full (below it: proportional); 0: always full')


@dataclass(frozen=True)
class EnvironmentConfig:
    """Space, or the ground test with gravity."""

    gravity_mps2: float = spec(0.0, 0.0, 30.0, 'gravity; 0 in space, 9.81 for the ground test')
    elevation_deg: float = spec(90.0, -90.0, 90.0, 'launch axis elevation above the horizon '
                                '(used only when gravity is on)')


@dataclass(frozen=True)
class SensorsConfig:
    """The relative navigation sensor of capture_node (`~/sensors/target_relative`,
    docs/gnc.md): the target's pose and rate seen from the chaser, noisy, biased and late."""

    enabled: bool = spec(False, doc='publish the measurement topic')
    rate_hz: float = spec(10.0, 0.1, 1000.0, 'measurement rate')
    latency_s: float = spec(0.1, 0.0, 60.0, 'a measurement is published this long after '
                            'the instant it describes (its stamp)')
    seed: int = spec(0, 0, 2**31 - 1, 'seed of the noise and the biases (with run.seed)')
    position_noise_m: float = spec(0.05, 0.0, 100.0, 'white noise std of the relative '
                                   'position, per axis')
    position_bias_m: float = spec(0.02, 0.0, 100.0, 'std of the constant position bias, '
                                  'drawn once per run, per axis')
    attitude_noise_rad: float = spec(0.01, 0.0, 3.0, 'white noise std of the relative '
                                     'attitude (rotation vector), per axis')
    attitude_bias_rad: float = spec(0.005, 0.0, 3.0, 'std of the constant attitude bias')
    velocity_noise_mps: float = spec(0.01, 0.0, 100.0, 'white noise std of the relative '
                                     'velocity, per axis')
    velocity_bias_mps: float = spec(0.0, 0.0, 100.0, 'std of the constant velocity bias')
    rate_noise_rad_s: float = spec(0.002, 0.0, 10.0, 'white noise std of the target\'s '
                                   'body rate, per axis')
    rate_bias_rad_s: float = spec(0.001, 0.0, 10.0, 'std of the constant rate bias')


@dataclass(frozen=True)
class NodeConfig:
    """The capture node's timing and publishing (applied at once; the CLI ignores them)."""

    real_time_factor: float = spec(2.0, 0.0, 100.0, 'simulated seconds per wall second; '
                                   '0 = as fast as possible')
    step_rate_hz: float = spec(100.0, 1.0, 1000.0, 'timer rate of the stepping loop')
    markers_rate_hz: float = spec(30.0, 0.1, 200.0, 'rate of ~/net_markers')
    asleep_markers_rate_hz: float = spec(2.0, 0.0, 200.0, 'rate of ~/net_markers and the '
                                         'live scene while the net is asleep on the target '
                                         '(towing.net_model rigid), at most markers_rate_hz; '
                                         'they also go out when it falls asleep and when it '
                                         'wakes; 0 = only then')
    blocks_rate_hz: float = spec(100.0, 0.1, 1000.0, 'rate of the block state topics')
    asleep_blocks_rate_hz: float = spec(10.0, 0.0, 1000.0, 'rate of the block state topics '
                                        'while the net is asleep on the target, at most '
                                        'blocks_rate_hz; they also go out when it falls '
                                        'asleep and when it wakes; 0 = only then')
    metrics_rate_hz: float = spec(100.0, 0.1, 1000.0, 'rate of ~/metrics')
    diagnostics_rate_hz: float = spec(2.0, 0.1, 50.0, 'rate of /diagnostics')
    tension_scale_n: float = spec(10.0, 0.01, 1e4, 'tension drawn fully red in the markers')
    state_rate_hz: float = spec(100.0, 0.1, 1000.0, 'rate of the target, chaser, tether and '
                                'closing-line state topics and frame transforms')
    lockstep: bool = spec(False, doc='advance only when stepped by ~/step (docs/gnc.md, '
                          '"Lockstep"); the topics then follow simulated time')
    step_periods: int = spec(1, 1, 1_000_000, 'control periods (solver.record_interval_s '
                             'each) one ~/step call advances')
    command_timeout_s: float = spec(0.5, 0.001, 3600.0, 'a wrench or winch command older than '
                                    'this (simulated s since it arrived) falls back')
    command_fallback: str = spec('builtin', doc='what a timed-out command falls back to: '
                                 'builtin (the built-in controller or the mission schedule) or '
                                 'zero (no thrust or torque; winch at tether.tension_setpoint_n)',
                                 choices=('builtin', 'zero'))


@dataclass(frozen=True)
class LogConfig:
    """Run logs of the capture node (one bag per launch, split into files if asked)."""

    enabled: bool = spec(True, doc='record every published topic to MCAP')
    directory: str = spec('runs', doc='where the node writes its logs (relative: to its cwd)')
    flush_s: float = spec(1.0, 0.05, 60.0, 'close a chunk at least this often: at most this '
                          'much is lost on a SIGKILL')
    chunk_kib: int = spec(256, 16, 65536, 'close a chunk when it reaches this size')
    max_bag_duration_s: float = spec(0.0, 0.0, 1e6, 'split the bag into a new file once a '
                                     'file spans more than this much simulated time; 0 = '
                                     'no split (docs/logs.md, "Split bags")')
    max_bag_size_mb: float = spec(0.0, 0.0, 1e6, 'split the bag into a new file once a file\'s '
                                  'finished chunks reach this size (10^6 bytes); 0 = no split')
    extra_topics: str = spec(
        f'{ESTIMATE_ODOM}:nav_msgs/msg/Odometry,{ESTIMATE_ERROR}:sensor_msgs/msg/JointState',
        doc='other nodes\' topics recorded in the bag as `topic:package/msg/Type`, comma '
        'separated (absolute names, not the node\'s own); `none` records none. Each message at '
        'the simulated time it is taken (in lockstep: the state it answers). Default: the '
        'example GNC node\'s estimate and its error (docs/gnc.md)')

    def __post_init__(self):
        recorded_topics(self.extra_topics)


TOPIC_NAME = re.compile(r'/[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
MESSAGE_TYPE = re.compile(r'[A-Za-z][A-Za-z0-9_]*/msg/[A-Z][A-Za-z0-9]*')


def recorded_topics(text: str) -> dict[str, str]:
    """log.extra_topics as topic -> message type, in order; ConfigError on a bad entry."""
    if text == 'none':
        return {}
    out: dict[str, str] = {}
    for entry in (e.strip() for e in text.split(',')):
        topic, _, kind = entry.partition(':')
        why = ('not topic:package/msg/Type' if not (TOPIC_NAME.fullmatch(topic)
                                                    and MESSAGE_TYPE.fullmatch(kind))
               else 'the node\'s own topics are recorded anyway'
               if topic.startswith(NODE_NAMESPACE + '/') or topic in ('/clock', '/diagnostics')
               else 'listed twice' if topic in out else '')
        if why:
            raise ConfigError(f'log.extra_topics: {entry!r}: {why}; allowed `none` or '
                              'comma-separated /absolute/topic:package/msg/Type entries')
        out[topic] = kind
    return out


@dataclass(frozen=True)
class LiveConfig:
    """The Foxglove live view of the capture node (tethernet_ros/live)."""

    foxglove_port: int = spec(0, 0, 65535, 'WebSocket port of the Foxglove live view; 0 = off, '
                              'else 1024-65535')
    foxglove_host: str = spec('127.0.0.1', doc='address the live view binds (loopback: this '
                              'machine only)')

    def __post_init__(self):
        if 0 < self.foxglove_port < 1024:
            raise ConfigError(f'live.foxglove_port = {self.foxglove_port}: out of range, allowed '
                              '0 (off) or [1024, 65535]')


@dataclass(frozen=True)
class RunConfig:
    """Seed and ensemble size of a run."""

    seed: int = spec(0, 0, 2**31 - 1, 'seed of the stowed-state perturbation')
    ensemble: int = spec(1, 1, 1000, 'number of seeded perturbations a run is averaged over')


@dataclass(frozen=True)
class Config:
    """Every section of the configuration (frozen; `replace` makes a checked copy)."""

    net: NetConfig = field(default_factory=NetConfig)
    launch: LaunchConfig = field(default_factory=LaunchConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    closing: ClosingConfig = field(default_factory=ClosingConfig)
    tether: TetherConfig = field(default_factory=TetherConfig)
    chaser: ChaserConfig = field(default_factory=ChaserConfig)
    towing: TowingConfig = field(default_factory=TowingConfig)
    detumble: DetumbleConfig = field(default_factory=DetumbleConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    run: RunConfig = field(default_factory=RunConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    node: NodeConfig = field(default_factory=NodeConfig)
    log: LogConfig = field(default_factory=LogConfig)
    live: LiveConfig = field(default_factory=LiveConfig)

    def flat(self) -> dict[str, Any]:
        """Every key as 'section.name' -> value."""
        return {f'{s}.{f.name}': getattr(getattr(self, s), f.name) for s, f in _fields()}

    def nested(self) -> dict[str, dict[str, Any]]:
        """Every section as a dict of its keys (the params file's layout)."""
        return dataclasses.asdict(self)

    def replace(self, **flat: Any) -> Config:
        """A copy with flat 'section.name' keys overridden (validated)."""
        values = self.flat()
        for key, value in flat.items():
            values[key] = validate_value(key, value)
        return _build(values)


def _fields() -> Iterator[tuple[str, dataclasses.Field]]:
    for section in dataclasses.fields(Config):
        for f in dataclasses.fields(section.default_factory):
            yield section.name, f


FIELDS: dict[str, dataclasses.Field] = {f'{s}.{f.name}': f for s, f in _fields()}
SECTIONS = tuple(f.name for f in dataclasses.fields(Config))


def describe_range(key: str) -> str:
    """The allowed values of `key` as the error messages say them."""
    meta = FIELDS[key].metadata
    if isinstance(FIELDS[key].default, bool):
        return 'true or false'
    if isinstance(FIELDS[key].default, str) and not meta['choices']:
        return 'a non-empty string'
    if meta['choices']:
        return 'one of ' + ', '.join(map(str, meta['choices']))
    if isinstance(FIELDS[key].default, int):
        return f"[{meta['lo']}, {meta['hi']}]"
    return f"[{meta['lo']:g}, {meta['hi']:g}]"


def validate_value(key: str, value: Any) -> Any:
    """Return `value` converted to the key's type, or raise ConfigError naming key and range."""
    if key not in FIELDS:
        raise ConfigError(f'unknown config key {key!r}; {_known_keys(key)}')
    f = FIELDS[key]
    meta = f.metadata
    kind = type(f.default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'{key} = {value!r}: must be true or false')
        return value
    if kind is str:
        if meta['choices'] and value not in meta['choices'] or not meta['choices'] and (
                not isinstance(value, str) or not value):
            raise ConfigError(f'{key} = {value!r}: must be {describe_range(key)}')
        return value
    if isinstance(value, str):  # YAML 1.1 reads '1e6' (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{key} = {value!r}: must be a number in {describe_range(key)}')
    if kind is int:
        if float(value) != int(value):
            raise ConfigError(f'{key} = {value!r}: must be an integer in {describe_range(key)}')
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{key} = {value!r}: must be finite, in {describe_range(key)}')
    if not meta['lo'] <= value <= meta['hi']:
        raise ConfigError(f'{key} = {value!r}: out of range, allowed {describe_range(key)}')
    return value


def _known_keys(key: str) -> str:
    section = key.split('.', 1)[0]
    names = [k.split('.', 1)[1] for k in FIELDS if k.startswith(section + '.')]
    if names:
        return f'{section} keys: {", ".join(names)}'
    return 'sections: ' + ', '.join(SECTIONS)


def _check_consistency(cfg: Config) -> None:
    """Cross-key rules: refuse what cannot be a run, warn about what is probably a slip."""
    net = cfg.net
    for key, side in (('net.length_m', net.length_m), ('net.width_m', net.width_m)):
        cells = side / net.mesh_m
        if abs(cells - round(cells)) > 1e-6 or round(cells) < 2:
            raise ConfigError(f'{key} = {side:g}: must be a whole multiple (>= 2) of '
                              f'net.mesh_m = {net.mesh_m:g}')
    half_diag = math.hypot(net.length_m, net.width_m) / 2
    if net.block_circle_diameter_m / 2 <= half_diag:
        raise ConfigError(f'net.block_circle_diameter_m = {net.block_circle_diameter_m:g}: must '
                          f'exceed the net diagonal {2 * half_diag:.3f} m so every towing tether '
                          'has a positive length')
    t = cfg.target
    if t.spin_axis_x == t.spin_axis_y == t.spin_axis_z == 0.0:
        raise ConfigError('target.spin_axis_x/y/z = 0, 0, 0: the spin axis needs a non-zero '
                          'component, each in [-1, 1]')
    if cfg.solver.record_interval_s > cfg.solver.duration_s:
        raise ConfigError(f'solver.record_interval_s = {cfg.solver.record_interval_s:g}: must not '
                          f'exceed solver.duration_s = {cfg.solver.duration_s:g}')
    if cfg.solver.dt_s > cfg.solver.duration_s:
        raise ConfigError(f'solver.dt_s = {cfg.solver.dt_s:g}: must not exceed '
                          f'solver.duration_s = {cfg.solver.duration_s:g} (not one step)')
    if cfg.launch.speed_mps == 0.0:
        hi = FIELDS['launch.speed_mps'].metadata['hi']
        raise ConfigError(f'launch.speed_mps = 0: the blocks would never leave the cabin; '
                          f'allowed (0, {hi:g}]')
    if cfg.towing.force_n > cfg.chaser.max_force_n:
        raise ConfigError(f'towing.force_n = {cfg.towing.force_n:g}: must not exceed '
                          f'chaser.max_force_n = {cfg.chaser.max_force_n:g} (the thrust limit)')
    if cfg.tether.setpoint_min_n > cfg.tether.tension_limit_n:
        raise ConfigError(f'tether.setpoint_min_n = {cfg.tether.setpoint_min_n:g}: must not '
                          f'exceed tether.tension_limit_n = {cfg.tether.tension_limit_n:g} (the '
                          'setpoint range is [setpoint_min_n, tension_limit_n])')
    d = cfg.detumble
    lo, hi = d.mean_tension_n - d.tension_swing_n, d.mean_tension_n + d.tension_swing_n
    if d.enabled and not cfg.tether.setpoint_min_n <= lo <= hi <= cfg.tether.tension_limit_n:
        raise ConfigError(f'detumble.mean_tension_n -/+ detumble.tension_swing_n = [{lo:g}, '
                          f'{hi:g}] N: must lie in the winch\'s setpoint range '
                          f'[tether.setpoint_min_n, tether.tension_limit_n] = '
                          f'[{cfg.tether.setpoint_min_n:g}, {cfg.tether.tension_limit_n:g}]')
    if t.enabled and _encloses_launcher(t):
        raise ConfigError(f'target.distance_m = {t.distance_m:g}: the target body '
                          f'(body_x_m = {t.body_x_m:g}) would enclose the launcher at t = 0; '
                          f'must exceed {t.body_x_m / 2:g} (or offset the target clear of it)')
    _warn_surprises(cfg)


def _encloses_launcher(t: TargetConfig) -> bool:
    return (t.distance_m < t.body_x_m / 2 and abs(t.offset_y_m) < t.body_y_m / 2
            and abs(t.offset_z_m) < t.body_z_m / 2)


def _warn_surprises(cfg: Config) -> None:
    """Valid but probably unintended: a net that cannot open, a target out of reach (in
    space: gravity could carry the net further)."""
    launch, solver, t = cfg.launch, cfg.solver, cfg.target
    if launch.angle_deg == 0.0:
        warnings.warn('launch.angle_deg = 0: the blocks fly along the launch axis, the net '
                      'will not open', ConfigWarning, stacklevel=2)
    if not t.enabled:
        return
    why = detumble_refusal(cfg)
    if why:
        warnings.warn(why, ConfigWarning, stacklevel=2)
    if cfg.capture.wrap_contact_s >= solver.duration_s:
        warnings.warn(f'capture.wrap_contact_s = {cfg.capture.wrap_contact_s:g} is not shorter '
                      f'than solver.duration_s = {solver.duration_s:g}: no run can be captured',
                      ConfigWarning, stacklevel=2)
    reach = launch.speed_mps * math.cos(math.radians(launch.angle_deg)) * solver.duration_s
    nearest = t.distance_m - _target_radius(t)
    if cfg.environment.gravity_mps2 == 0.0 and reach < nearest:
        warnings.warn(f'target.distance_m = {t.distance_m:g}: the blocks fly at most '
                      f'{reach:.3g} m down range in solver.duration_s = {solver.duration_s:g} s '
                      f'(launch.speed_mps x cos(launch.angle_deg) x duration), short of the '
                      f'target\'s nearest point at {nearest:.3g} m: the net cannot reach it',
                      ConfigWarning, stacklevel=2)


def detumble_refusal(cfg: Config) -> str | None:
    """Why the controller cannot start with this config (None: it can, or it is off)."""
    if not cfg.detumble.enabled:
        return None
    missing = [k for k, on in (('closing.enabled', cfg.closing.enabled),
                               ('tether.enabled', cfg.tether.enabled)) if not on]
    if not missing:
        return None
    return (f'detumble.enabled = true but {" and ".join(missing)} = false: the detumble '
            'controller will not start; it flies the chaser and the main tether\'s winch, '
            'which take the target\'s load only once the closing line has closed the net '
            'on it (set detumble.enabled=false to fly without it)')


def _target_radius(t: TargetConfig) -> float:
    """Radius of the sphere about the target centre that holds the body and wings."""
    radius = math.hypot(t.body_x_m, t.body_y_m, t.body_z_m) / 2
    if t.wings_enabled:
        centre = t.body_z_m / 2 + t.wing_gap_m + t.wing_span_m / 2
        radius = max(radius, centre + math.hypot(t.wing_thickness_m, t.wing_width_m,
                                                 t.wing_span_m) / 2)
    return radius


def _build(flat: dict[str, Any]) -> Config:
    sections: dict[str, dict[str, Any]] = {}
    for key, value in flat.items():
        section, name = key.split('.', 1)
        sections.setdefault(section, {})[name] = value
    cfg = Config(**{s.name: s.default_factory(**sections.get(s.name, {}))
                    for s in dataclasses.fields(Config)})
    _check_consistency(cfg)
    return cfg


def _flatten(tree: Any, where: str) -> dict[str, Any]:
    """'section.name' -> value from nested sections (or from dotted keys, as rcl allows)."""
    if not isinstance(tree, dict):
        raise ConfigError(f'{where}: ros__parameters must be a mapping of sections, '
                          f'got {tree!r}')
    out: dict[str, Any] = {}
    for section, body in tree.items():
        if isinstance(section, str) and '.' in section and not isinstance(body, dict):
            out[section] = body
            continue
        if not isinstance(body, dict) and section not in SECTIONS:
            raise ConfigError(f'{where}: unknown config section {section!r}; sections: '
                              f'{", ".join(SECTIONS)}')
        if not isinstance(body, dict):
            raise ConfigError(f'{where}: {section}: expected a mapping of keys, got {body!r}')
        for name, value in body.items():
            out[f'{section}.{name}'] = value
    return out


def read_text(path: str | Path, what: str = 'config') -> str:
    """The text of an input file, or a ConfigError naming it (missing, a directory, binary)."""
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f'cannot read {what} {path}: {exc.strerror}') from None
    except UnicodeDecodeError:
        raise ConfigError(f'cannot read {what} {path}: not a text (UTF-8) file') from None


def parse_yaml(text: str, where: str) -> Any:
    """YAML text parsed, or a one-line ConfigError with the line and column of the fault."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ConfigError(f'{where} is not valid YAML: {problem}{at}') from None


def params_from_text(text: str, where: str) -> dict[str, Any]:
    """The raw 'section.name' -> value of a params file's tethernet_capture section (the
    parameters every ROS node has, such as use_sim_time, left out)."""
    doc = parse_yaml(text, where)
    body = doc.get(NODE_NAME, doc.get('/**')) if isinstance(doc, dict) else None
    if not isinstance(body, dict) or 'ros__parameters' not in body:
        raise ConfigError(f'{where}: expected "{NODE_NAME}: ros__parameters: ..." '
                          '(ROS 2 params-file layout)')
    params = body['ros__parameters']
    if isinstance(params, dict):
        params = {k: v for k, v in params.items() if not is_ros_builtin(k)}
    return _flatten(params, where)


def is_ros_builtin(name: str) -> bool:
    """A parameter every ROS 2 node has (not a config key)."""
    return name in ROS_BUILTIN or name.split('.', 1)[0] == 'qos_overrides'


def parse_override(text: str, option: str = '--set') -> tuple[str, Any]:
    """'section.key=value' -> (key, YAML-parsed value)."""
    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ConfigError(f'{option} {text!r}: expected KEY=VALUE, e.g. launch.speed_mps=20')
    return key.strip(), parse_yaml(raw, f'{option} {text!r}: the value')


def load_config(path: str | Path | None = None, overrides: Iterable[str] = (), *,
                text: str | None = None) -> Config:
    """Load a params-file (or its `text`, or the defaults), apply 'key=value' overrides,
    validate."""
    values = Config().flat()
    if path is not None and text is None:
        text = read_text(path)
    if text is not None:
        where = f'config {path}' if path is not None else 'config'
        for key, value in params_from_text(text, where).items():
            try:
                values[key] = validate_value(key, value)
            except ConfigError as exc:
                raise ConfigError(f'{where}: {exc}') from None
    for override in overrides:
        key, value = parse_override(override)
        values[key] = validate_value(key, value)
    return _build(values)


def applies_at_once(key: str) -> bool:
    """In the node, node.* keys apply at once; every other key on the next ~/reset."""
    return key.startswith('node.')


def reference_markdown() -> str:
    """The config reference table (docs/config.md), generated from the schema."""
    lines = ['| key | default | allowed | meaning | node: applies |', '|---|---|---|---|---|']
    for key, f in FIELDS.items():
        default = (f'{f.default:g}' if isinstance(f.default, float)
                   else str(f.default).lower() if isinstance(f.default, bool)
                   else f'`{f.default}`' if isinstance(f.default, str) else f'{f.default}')
        applies = 'at once' if applies_at_once(key) else 'on ~/reset'
        lines.append(f"| `{key}` | {default} | {describe_range(key)} | {f.metadata['doc']} "
                     f"| {applies} |")
    return '\n'.join(lines) + '\n'


def dump_params_file(cfg: Config) -> str:
    """The config as a ROS 2 params-file (YAML text)."""
    return yaml.safe_dump({NODE_NAME: {'ros__parameters': cfg.nested()}}, sort_keys=False)
