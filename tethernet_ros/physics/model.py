"""The net model: frozen topology, materials and the seeded stowed initial state.

Frame (`launcher`): x is the launch axis, the net's long side (u) maps to y and its short
side (v) to z. All quantities SI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tethernet_ros.config import Config

MAIN, SIDE, TOWING = 0, 1, 2
TETHER_TYPES = ('main', 'side', 'towing')
N_BLOCKS = 10


@dataclass(frozen=True)
class NetModel:
    """Contiguous float64/int arrays describing the truss; `x0`, `v0` are the stowed state.

    Shapes: n nodes, e elements. Nodes 0..nu*nv-1 are the grid nodes (index i*nv + j),
    then the subdivision nodes of the grid, then each block (`block_nodes`) followed by the
    subdivision nodes of its towing tether.
    """

    x0: np.ndarray          # (n, 3) m, stowed positions
    v0: np.ndarray          # (n, 3) m/s, initial velocities (blocks at muzzle speed)
    x_ref: np.ndarray       # (n, 3) m, flat deployed reference layout
    mass: np.ndarray        # (n,) kg, lumped
    inv_mass: np.ndarray    # (n,) 1/kg
    elem_i: np.ndarray      # (e,) int64
    elem_j: np.ndarray      # (e,) int64
    rest_length: np.ndarray  # (e,) m
    stiffness: np.ndarray   # (e,) N/m, EA / l0
    damping: np.ndarray     # (e,) N s/m, axial dashpot
    element_damping_ratio: float  # the largest c / (2 sqrt(k m_red)) of an element
    segment_reduced_mass: np.ndarray  # (e,) kg, that of the ends of the element's segment,
    #                                   with the lumped masses of subdivisions 1
    segment_elements: int   # elements per tether segment (consecutive): net.subdivisions
    mass_per_element: np.ndarray  # (e,) kg, the tether mass of each element
    elem_type: np.ndarray   # (e,) int8: MAIN, SIDE, TOWING
    block_nodes: np.ndarray  # (N_BLOCKS,) int64, blocks 1..10 in the paper's numbering
    block_attach_nodes: np.ndarray  # (N_BLOCKS,) int64, the grid node each towing tether starts at
    block_mass: np.ndarray   # (N_BLOCKS,) kg
    block_azimuth_rad: np.ndarray  # (N_BLOCKS,)
    grid_shape: tuple[int, int]    # (nu, nv)
    centre_node: int
    index_nodes: dict[str, int]    # A, B (short-edge midpoints), C, D (long-edge midpoints)
    perimeter_nodes: np.ndarray    # grid nodes around the edge, in order
    gravity: np.ndarray     # (3,) m/s^2
    launch_axis: np.ndarray  # (3,) unit
    seed: int = 0            # the run's seed: the stowed jitter, the asleep bridle's wander

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return self.x0.shape[0]

    @property
    def n_elements(self) -> int:
        """Number of truss elements."""
        return self.elem_i.shape[0]


def block_azimuths(length_m: float, width_m: float) -> np.ndarray:
    """Reconstructed layout (docs/model.md section 1.3): 45, corner, 0, -corner, -45, mirrored."""
    corner = math.degrees(math.atan2(width_m / 2, length_m / 2))
    right = [45.0, corner, 0.0, -corner, -45.0]
    left = [180.0 - a for a in right]
    return np.radians(np.array(right + left))


def _ray_to_edge(az: float, half_l: float, half_w: float) -> tuple[float, float]:
    """Where the ray from the centre at azimuth `az` meets the rectangle's edge."""
    c, s = math.cos(az), math.sin(az)
    t = min(half_l / abs(c) if abs(c) > 1e-12 else math.inf,
            half_w / abs(s) if abs(s) > 1e-12 else math.inf)
    return t * c, t * s


def tether_properties(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """(diameter m, Young's modulus Pa) of each tether kind, indexed by MAIN, SIDE, TOWING."""
    net = cfg.net
    diameter = np.array([net.main_diameter_m, net.side_diameter_m, net.towing_diameter_m])
    modulus = np.array([net.main_modulus_pa, net.side_modulus_pa, net.towing_modulus_pa])
    return diameter, modulus


class _Builder:
    def __init__(self):
        self.pos: list[np.ndarray] = []
        self.elems: list[tuple[int, int, int]] = []
        self.between: list[tuple[int, int, int, float]] = []  # (node, a, b, fraction a to b)

    def node(self, p) -> int:
        self.pos.append(np.asarray(p, float))
        return len(self.pos) - 1

    def tether(self, a: int, b: int, kind: int, n: int) -> None:
        """N elements from node a to node b, interior nodes on the straight line."""
        prev = a
        pa, pb = self.pos[a], self.pos[b]
        for k in range(1, n):
            cur = self.node(pa + (pb - pa) * k / n)
            self.between.append((cur, a, b, k / n))
            self.elems.append((prev, cur, kind))
            prev = cur
        self.elems.append((prev, b, kind))


def _stowed(x_ref: np.ndarray, n_grid: int, between: list[tuple[int, int, int, float]],
            cfg: Config, seed: int) -> np.ndarray:
    """The stowed positions (docs/model.md section 1.4), drawn on the grid nodes and blocks;
    subdivision nodes lie on the chords between their segment's ends, so every resolution
    starts from the same folded net (the jitter of a seed does not depend on the mesh)."""
    launch = cfg.launch
    half_l, half_w = cfg.net.length_m / 2, cfg.net.width_m / 2
    x0 = x_ref * launch.stowed_scale
    # Cone fold: the perimeter at the cabin mouth (x = 0), the centre at the bottom.
    ring = np.maximum(np.abs(x_ref[:, 1]) / half_l, np.abs(x_ref[:, 2]) / half_w)
    x0[:, 0] = -launch.cabin_depth_m * np.clip(1.0 - ring, 0.0, 1.0)
    jitter = np.zeros_like(x0)
    jitter[:n_grid] = np.random.default_rng(seed).normal(0.0, launch.stowed_jitter_m,
                                                          size=(n_grid, 3))
    x0 = x0 + jitter
    for node, a, b, f in between:
        x0[node] = (1.0 - f) * x0[a] + f * x0[b]
    return x0


def build_model(cfg: Config, seed: int, *, block_mass_kg: np.ndarray | None = None,
                block_speed_mps: np.ndarray | None = None) -> NetModel:
    """The model of `cfg`, its stowed state perturbed with `seed`. Per-block masses and muzzle
    speeds (blocks 1..10) override launch.block_mass_kg and launch.speed_mps (campaigns)."""
    net, launch = cfg.net, cfg.launch
    masses = np.full(N_BLOCKS, launch.block_mass_kg) if block_mass_kg is None else np.asarray(
        block_mass_kg, float)
    speeds = np.full(N_BLOCKS, launch.speed_mps) if block_speed_mps is None else np.asarray(
        block_speed_mps, float)
    nu = round(net.length_m / net.mesh_m) + 1
    nv = round(net.width_m / net.mesh_m) + 1
    half_l, half_w = net.length_m / 2, net.width_m / 2
    b = _Builder()
    for i in range(nu):
        for j in range(nv):
            b.node((0.0, -half_l + i * net.mesh_m, -half_w + j * net.mesh_m))
    grid = lambda i, j: i * nv + j  # noqa: E731
    n_sub = net.subdivisions
    for i in range(nu):
        for j in range(nv):
            if i + 1 < nu:
                b.tether(grid(i, j), grid(i + 1, j), SIDE if j in (0, nv - 1) else MAIN, n_sub)
            if j + 1 < nv:
                b.tether(grid(i, j), grid(i, j + 1), SIDE if i in (0, nu - 1) else MAIN, n_sub)

    azimuths = block_azimuths(net.length_m, net.width_m)
    radius = net.block_circle_diameter_m / 2
    blocks, attached = [], []
    for az in azimuths:
        eu, ev = _ray_to_edge(az, half_l, half_w)
        attach = grid(round((eu + half_l) / net.mesh_m), round((ev + half_w) / net.mesh_m))
        blk = b.node((0.0, radius * math.cos(az), radius * math.sin(az)))
        b.tether(attach, blk, TOWING, n_sub)
        blocks.append(blk)
        attached.append(attach)
    block_nodes = np.array(blocks, dtype=np.int64)

    x_ref = np.array(b.pos)
    elems = np.array(b.elems, dtype=np.int64)
    ei, ej, kind = elems[:, 0].copy(), elems[:, 1].copy(), elems[:, 2].astype(np.int8)
    l0 = np.linalg.norm(x_ref[ej] - x_ref[ei], axis=1)

    diam, modulus = tether_properties(cfg)
    area = math.pi / 4 * diam ** 2
    stiffness = modulus[kind] * area[kind] / l0
    elem_mass = net.density_kg_m3 * area[kind] * l0

    n = len(x_ref)
    mass = np.zeros(n)
    np.add.at(mass, ei, elem_mass / 2)
    np.add.at(mass, ej, elem_mass / 2)
    mass[block_nodes] += masses

    reduced = mass[ei] * mass[ej] / (mass[ei] + mass[ej])
    # Each tether segment (grid node to grid node, or to a block) is n_sub consecutive
    # elements, whose dashpot and unfolding resistance are the one element's of subdivisions
    # 1 at every resolution: each of its n_sub dashpots in series takes n_sub times it
    # (a Kelvin-Voigt segment); docs/model.md sections 2.1, 2.2.
    seg_a, seg_b = ei[::n_sub], ej[n_sub - 1::n_sub]
    seg_mass = elem_mass.reshape(-1, n_sub).sum(axis=1)
    coarse_mass = np.zeros(n)  # the lumped masses of the same net at subdivisions 1
    np.add.at(coarse_mass, seg_a, seg_mass / 2)
    np.add.at(coarse_mass, seg_b, seg_mass / 2)
    coarse_mass[block_nodes] += masses
    coarse_reduced = coarse_mass[seg_a] * coarse_mass[seg_b] / (coarse_mass[seg_a]
                                                                 + coarse_mass[seg_b])
    seg_stiffness = stiffness[::n_sub] / n_sub
    zeta = cfg.solver.damping_ratio
    damping = (n_sub * 2.0 * zeta * np.sqrt(seg_stiffness * coarse_reduced)).repeat(n_sub)
    # c / (2 sqrt(k m_red)) of each element: zeta at subdivisions 1, about n_sub zeta at n_sub
    element_zeta = n_sub * zeta * np.sqrt(coarse_reduced.repeat(n_sub) / (n_sub * reduced))

    x0 = _stowed(x_ref, nu * nv, b.between, cfg, seed)

    v0 = np.zeros((n, 3))
    ang = math.radians(launch.angle_deg)
    for blk, az, speed in zip(block_nodes, azimuths, speeds):
        v0[blk] = speed * np.array(
            [math.cos(ang), math.sin(ang) * math.cos(az), math.sin(ang) * math.sin(az)])

    elev = math.radians(cfg.environment.elevation_deg)
    up = np.array([math.sin(elev), 0.0, math.cos(elev)])  # world 'up' in the launcher frame
    gravity = -cfg.environment.gravity_mps2 * up

    perimeter = ([grid(i, 0) for i in range(nu)] + [grid(nu - 1, j) for j in range(1, nv)]
                 + [grid(i, nv - 1) for i in range(nu - 2, -1, -1)]
                 + [grid(0, j) for j in range(nv - 2, 0, -1)])
    return NetModel(
        x0=np.ascontiguousarray(x0), v0=v0, x_ref=x_ref, mass=mass, inv_mass=1.0 / mass,
        elem_i=ei, elem_j=ej, rest_length=l0,
        stiffness=stiffness, damping=damping,
        element_damping_ratio=float(np.max(element_zeta)),
        segment_reduced_mass=coarse_reduced.repeat(n_sub), segment_elements=n_sub,
        mass_per_element=elem_mass,
        elem_type=kind, block_nodes=block_nodes,
        block_attach_nodes=np.array(attached, dtype=np.int64), block_mass=masses,
        block_azimuth_rad=azimuths, grid_shape=(nu, nv), centre_node=grid(nu // 2, nv // 2),
        index_nodes={'A': grid(0, nv // 2), 'B': grid(nu - 1, nv // 2),
                     'C': grid(nu // 2, 0), 'D': grid(nu // 2, nv - 1)},
        perimeter_nodes=np.array(perimeter, dtype=np.int64), gravity=gravity,
        launch_axis=np.array([1.0, 0.0, 0.0]), seed=seed,
    )
