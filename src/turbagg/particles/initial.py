"""Initial particle sets: a uniform lattice and CSV/HDF5 particle files."""
import math
from pathlib import Path

import numpy as np

from .state import ParticleState, validate_state, wrap_positions

REQUIRED = ("x", "y", "z", "vx", "vy", "vz")
OPTIONAL = ("wx", "wy", "wz", "radius")


def lattice(n_per_side, box, radius, density=1.0, velocity_std=0.0, seed=None, offset=0.5):
    """n^3 particles on a simple cubic lattice of spacing L/n, cell-centred by default
    (``offset`` in lattice units). Velocities: zero, or Gaussian with standard deviation
    ``velocity_std`` per component, mean removed (numpy default_rng(seed)). Omega = 0.
    Raises ValueError if neighbours would overlap (spacing < 2 radius)."""
    n = int(n_per_side)
    if n < 1:
        raise ValueError(f"n_per_side must be >= 1, got {n_per_side}")
    h = box / n
    if h < 2.0 * radius:
        raise ValueError(f"lattice spacing {h:.4g} < particle diameter {2 * radius:.4g}")
    g = (np.arange(n) + offset) * h
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x, _ = wrap_positions(x, box)
    v = np.zeros_like(x)
    if velocity_std > 0:
        rng = np.random.default_rng(seed)
        v = rng.normal(0.0, velocity_std, size=x.shape)
        v -= v.mean(axis=0)
    state = ParticleState(x, v, np.zeros_like(x), np.full(len(x), float(radius)),
                          np.full(len(x), float(density)), box)
    return validate_state(state)


def _columns_csv(path):
    with open(path, newline="") as fh:
        header = fh.readline().strip()
    names = [c.strip() for c in header.split(",")]
    if not names or not all(names):
        raise ValueError(f"{path}: first line must be a comma-separated header, got {header!r}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {data.shape[1]} columns of data for {len(names)} header names")
    return {name: data[:, k] for k, name in enumerate(names)}


def _columns_h5(path, group):
    import h5py

    with h5py.File(path, "r") as f:
        g = f[group] if group else f
        return {name: np.asarray(g[name][...], dtype=np.float64).ravel() for name in g.keys()
                if isinstance(g[name], h5py.Dataset)}


def read_particles(path, box, radius=None, density=1.0, group=None, wrap=False):
    """Read particles from a CSV file (header line with column names) or an HDF5 file (one 1-D
    dataset per column, in ``group`` or the root). Columns: x, y, z, vx, vy, vz; optional
    wx, wy, wz (rotation rate, default 0) and radius (else the ``radius`` argument).
    Positions must lie in [0, L); with ``wrap=True`` they are wrapped into it instead (box
    crossings counted in ``image``). Raises ValueError on missing columns, NaN/inf, unequal
    lengths, a missing radius, or an invalid state (validate_state)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        cols = _columns_h5(path, group)
    else:
        cols = _columns_csv(path)
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; found {sorted(cols)}")
    n = len(cols["x"])
    for name, a in cols.items():
        if name in REQUIRED + OPTIONAL:
            if len(a) != n:
                raise ValueError(f"{path}: column {name} has {len(a)} rows, x has {n}")
            bad = ~np.isfinite(a)
            if bad.any():
                raise ValueError(f"{path}: column {name} row {int(np.argmax(bad))} is not finite")
    x = np.stack([cols["x"], cols["y"], cols["z"]], axis=1)
    v = np.stack([cols["vx"], cols["vy"], cols["vz"]], axis=1)
    if any(c in cols for c in ("wx", "wy", "wz")):
        if not all(c in cols for c in ("wx", "wy", "wz")):
            raise ValueError(f"{path}: give all of wx, wy, wz or none")
        w = np.stack([cols["wx"], cols["wy"], cols["wz"]], axis=1)
    else:
        w = np.zeros_like(x)
    if "radius" in cols:
        r = cols["radius"]
    elif radius is None:
        raise ValueError(f"{path}: no radius column and no radius given")
    else:
        r = np.full(n, float(radius))
    if wrap:
        xw, image = wrap_positions(x, box)
    else:
        xw, image = x, None
    state = ParticleState(xw, v, w, r, np.broadcast_to(float(density), (n,)), box, image)
    return validate_state(state)


def write_particles_csv(path, state):
    """Write a state in the column format read by :func:`read_particles`."""
    data = np.column_stack([state.x, state.v, state.omega, state.radius])
    np.savetxt(path, data, delimiter=",", header="x,y,z,vx,vy,vz,wx,wy,wz,radius", comments="")


def simple_cubic_bonded(n_sites_per_side, radius, overlap, keep, density=1.0, seed=0,
                        velocity_std=0.0):
    """Agglomerated test/benchmark packing: a simple cubic lattice with spacing 2 r - overlap
    (every neighbour pair touching at ``overlap``, e.g. the JKR equilibrium 1.211 delta_c),
    filling a periodic box L = n (2 r - overlap), from which ``keep`` sites are kept at random
    (diluted lattice: volume fraction 0.524 keep/n^3, about 3 keep/n^3 contacts per particle).
    """
    n = int(n_sites_per_side)
    h = 2.0 * radius - overlap
    box = n * h
    g = (np.arange(n) + 0.5) * h
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    if keep < n ** 3:
        x = x[np.sort(rng.choice(n ** 3, size=int(keep), replace=False))]
    v = rng.normal(0.0, velocity_std, size=x.shape) if velocity_std > 0 else np.zeros_like(x)
    if velocity_std > 0:
        v -= v.mean(axis=0)
    m = len(x)
    state = ParticleState(x, v, np.zeros_like(x), np.full(m, float(radius)),
                          np.full(m, float(density)), box)
    return validate_state(state, overlap_tol=max(2.0 * overlap / radius, 1e-3))


def volume_fraction(state):
    """phi = sum (4/3) pi r^3 / L^3."""
    return float((4.0 / 3.0) * math.pi * np.sum(state.radius ** 3) / state.box ** 3)
