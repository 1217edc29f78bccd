"""Shared fixtures: config paths and small helpers."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = ROOT / 'config'


@pytest.fixture(scope='session')
def paper_config_path() -> Path:
    return CONFIG_DIR / 'paper_deployment.yaml'


def make_model(x0, v0, elems, kinds, node_mass, *, gravity=(0.0, 0.0, 0.0), cfg=None):
    """A hand-built NetModel (a few tethers) for contact tests; indices refer to `x0` rows."""
    import numpy as np

    from tethernet_ros.config import Config
    from tethernet_ros.physics.model import NetModel, tether_properties

    cfg = cfg or Config()
    x0 = np.asarray(x0, float)
    elems = np.asarray(elems, np.int64)
    ei, ej = elems[:, 0].copy(), elems[:, 1].copy()
    kind = np.asarray(kinds, np.int8)
    l0 = np.linalg.norm(x0[ej] - x0[ei], axis=1)
    net = cfg.net
    diam, modulus = (a[kind] for a in tether_properties(cfg))
    stiffness = modulus * np.pi / 4 * diam ** 2 / l0
    mass = np.asarray(node_mass, float) * np.ones(len(x0))
    reduced = mass[ei] * mass[ej] / (mass[ei] + mass[ej])
    return NetModel(
        x0=x0, v0=np.asarray(v0, float), x_ref=x0.copy(), mass=mass, inv_mass=1 / mass,
        elem_i=ei, elem_j=ej, rest_length=l0, stiffness=stiffness,
        damping=2 * cfg.solver.damping_ratio * np.sqrt(stiffness * reduced),
        element_damping_ratio=cfg.solver.damping_ratio,
        segment_reduced_mass=reduced, segment_elements=1,
        mass_per_element=net.density_kg_m3 * np.pi / 4 * diam ** 2 * l0,
        elem_type=kind, block_nodes=np.zeros(0, np.int64),
        block_attach_nodes=np.zeros(0, np.int64), block_mass=np.zeros(0),
        block_azimuth_rad=np.zeros(0),
        grid_shape=(0, 0), centre_node=0, index_nodes={}, perimeter_nodes=np.zeros(0, np.int64),
        gravity=np.asarray(gravity, float), launch_axis=np.array([1.0, 0.0, 0.0]))


def chain(start, end, n):
    """Nodes and elements of a straight tether of n elements."""
    import numpy as np
    pts = np.linspace(start, end, n + 1)
    return pts, [(k, k + 1) for k in range(n)]


@pytest.fixture
def drawn(monkeypatch):
    """The matplotlib figures the plotting code saves in this process, by file name: the
    real Figure objects (still whole after pyplot closed them), so a test reads what was
    drawn (panels, series, axes' ranges), not the size of a PNG."""
    from tethernet_ros.plots import figures
    saved = {}
    save = figures._save

    def keep(fig, path, dpi):
        saved[Path(path).name] = fig
        return save(fig, path, dpi)

    monkeypatch.setattr(figures, '_save', keep)
    return saved


def visible_axes(fig):
    """The figure's panels that show something (twin axes included)."""
    return [ax for ax in fig.axes if ax.get_visible()]


def series(ax):
    """(x, y) arrays of the data lines of a panel: reference lines (axhline, axvline: two
    points in axes coordinates) left out."""
    import numpy as np
    out = []
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        if line.get_transform() == ax.transData:
            out.append((x, y))
    return out
