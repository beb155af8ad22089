"""Particle input that did not come from a turbagg run: contacts inferred from touching, and readers.

A turbagg snapshot stores the bonded contacts the DEM tracked. Positions from elsewhere (another code,
an experiment, a generated test configuration) have no contact list; two particles are then taken to
be bonded when their surfaces touch or overlap:

    |x_i − x_j|_min-image ≤ (r_i + r_j)(1 + rel_tolerance) + tolerance.

This is a geometric proxy. A JKR contact survives to a separation of δ_c (physics.md §2.2), so
particles a little apart may still be bonded in the source code; choose ``tolerance`` accordingly.
The default relative tolerance :data:`TOUCH_RTOL` makes spheres written at exactly r_i + r_j count
as touching whatever the last bit of their coordinates.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .agglomerates import minimum_image, wrap_positions


#: Default relative contact tolerance of :func:`infer_contacts`: a pair is touching when
#: |x_i − x_j| ≤ (r_i + r_j)(1 + TOUCH_RTOL).
#:
#: Why 1e-9. Far above round-off: a coordinate written with ``repr`` reads back as the same double,
#: so the only error left in a separation of spheres placed at exactly r_i + r_j is that of the
#: arithmetic that placed them and of the difference itself, a few units in the last place of the
#: coordinates, |δd| ≲ 4 ε L (ε = 2.2e-16, coordinates of magnitude up to the box side L). Relative
#: to the contact distance that is 4 ε L/(r_i + r_j) = 1.4e-13 for the paper's box (L/d = 157) and
#: stays below 1e-10 up to L/d = 1e5. Far below any physical gap that matters: a JKR bond breaks at a
#: separation δ_c = a0²/(2·6^(1/3) R) (physics.md §2.2), at least 3e-4 of r_i + r_j in every adhesive
#: case of the paper's Table 2 (E = 1e6; 4.7e-4 in case 2, 3.0e-4 in case 9, more at larger γ), and
#: the equilibrium overlap 1.21 δ_c is of the same size, so a gap of 1e-9 (r_i + r_j) lies five
#: orders of magnitude inside either.
TOUCH_RTOL = 1e-9


def infer_contacts(x, radius, box_length: float, tolerance: float = 0.0,
                   rel_tolerance: float = TOUCH_RTOL) -> np.ndarray:
    """Pairs (M, 2), i < j, sorted, of particles whose centres are within
    (r_i + r_j)(1 + rel_tolerance) + tolerance under the periodic minimum image of a cube of side
    ``box_length``. ``tolerance`` is absolute (length units); ``rel_tolerance`` is relative to the
    pair's contact distance, default :data:`TOUCH_RTOL` (exactly touching spheres count as touching).

    Uses ``scipy.spatial.cKDTree(boxsize=L)`` on positions wrapped into [0, L) (clamped: ``np.mod`` of
    a tiny negative number returns L, which the tree rejects), queried at the largest possible contact
    distance and then filtered pair by pair with the exact radii.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x must have shape (N, 3), got {x.shape}")
    n = len(x)
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    if tolerance < 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    if not 0 <= rel_tolerance < 1:
        raise ValueError(f"rel_tolerance must lie in [0, 1), got {rel_tolerance}")
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    cutoff = 2.0 * float(rad.max()) * (1 + rel_tolerance) + tolerance
    if cutoff >= 0.5 * box_length:
        raise ValueError(f"contact distance {cutoff} must be below half the box side {box_length}")
    tree = cKDTree(wrap_positions(x, box_length), boxsize=box_length)
    pairs = tree.query_pairs(cutoff * (1 + 1e-12), output_type="ndarray").astype(np.int64)
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = np.linalg.norm(minimum_image(x[pairs[:, 1]] - x[pairs[:, 0]], box_length), axis=1)
    pairs = pairs[d <= (rad[pairs[:, 0]] + rad[pairs[:, 1]]) * (1 + rel_tolerance) + tolerance]
    pairs = np.sort(pairs, axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


@dataclass(frozen=True)
class ParticleData:
    """Particles read from a file: x (N, 3); radius (N,), v (N, 3), u (N, 3) fluid velocity at the
    particles, strain_rate (N,) — each None when the file lacks it."""

    x: np.ndarray
    radius: np.ndarray | None = None
    v: np.ndarray | None = None
    u: np.ndarray | None = None
    strain_rate: np.ndarray | None = None


_VECTORS = {"x": ("x", "y", "z"), "v": ("vx", "vy", "vz"), "u": ("ux", "uy", "uz")}


def read_particles_csv(path) -> ParticleData:
    """Read a CSV with a header row naming columns x, y, z and optionally radius, vx, vy, vz,
    ux, uy, uz, strain_rate (any order, other columns ignored)."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = [h.strip().lower() for h in next(reader)]
        rows = [r for r in reader if r and any(c.strip() for c in r)]
    col = {h: i for i, h in enumerate(header)}
    missing = [c for c in _VECTORS["x"] if c not in col]
    if missing:
        raise ValueError(f"{path}: CSV header lacks column(s) {missing}; found {header}")
    data = np.array([[float(c) for c in r] for r in rows], dtype=float).reshape(len(rows), len(header))

    def vec(key):
        names = _VECTORS[key]
        present = [n in col for n in names]
        if not any(present):
            return None
        if not all(present):
            raise ValueError(f"{path}: partial vector columns {names}")
        return data[:, [col[n] for n in names]]

    def scal(name):
        return data[:, col[name]] if name in col else None

    return ParticleData(x=vec("x"), radius=scal("radius"), v=vec("v"), u=vec("u"), strain_rate=scal("strain_rate"))


def read_particles_hdf5(path, group: str = "/") -> ParticleData:
    """Read datasets ``x`` (N, 3) and optionally ``radius``, ``v``, ``u_fluid`` (or ``u``),
    ``strain_rate`` from ``group`` of an HDF5 file (a turbagg snapshot group has this layout)."""
    import h5py

    with h5py.File(Path(path), "r") as f:
        g = f[group]
        if "x" not in g:
            raise ValueError(f"{path}:{group} has no dataset 'x'")

        def get(*names):
            for nm in names:
                if nm in g:
                    return np.asarray(g[nm][()])
            return None

        return ParticleData(
            x=np.asarray(g["x"][()], dtype=float),
            radius=get("radius"),
            v=get("v"),
            u=get("u_fluid", "u"),
            strain_rate=get("strain_rate"),
        )
