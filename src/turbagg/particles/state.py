"""Particle state as a structure of arrays, and its validation.

Shapes: N particles; x, v, omega (N, 3) float64; radius, density (N,) float64; image (N, 3) int64
counts the box crossings so that x + image * L is the unwrapped position. Positions are kept
wrapped into [0, L). Units: any consistent set (the paper's dimensionless units).
"""
import math
from dataclasses import dataclass

import numpy as np

# Overlap tolerance for a valid initial state, as a fraction of the smaller radius. An adhesive
# pair at rest sits at 1.211 delta_c = 1.1e-3 r for the paper's case 2 at E = 1e6 (delta_c/r ~
# 0.94e-3, physics.md 2.2), so bonded initial states (agglomerates, checkpoints) must pass; an
# overlap much beyond that is an input error and would release a large spurious elastic energy
# on the first step. 5e-3 r admits equilibrium bonds down to E ~ 1e5.
OVERLAP_TOL = 5e-3


@dataclass
class ParticleState:
    """Mutable particle arrays (plain data; steps are explicit functions).

    x       (N, 3) centre positions wrapped into [0, L)
    v       (N, 3) velocities;  omega (N, 3) rotation rates
    radius  (N,);  density (N,)
    box     periodic cube side L
    image   (N, 3) int64 box-crossing counts (unwrapped position x + image L)
    """

    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    box: float
    image: np.ndarray = None

    def __post_init__(self):
        self.x = np.ascontiguousarray(self.x, dtype=np.float64)
        n = self.x.shape[0]
        self.v = np.ascontiguousarray(self.v, dtype=np.float64)
        self.omega = np.ascontiguousarray(self.omega, dtype=np.float64)
        self.radius = np.ascontiguousarray(np.broadcast_to(self.radius, (n,)), dtype=np.float64)
        self.density = np.ascontiguousarray(np.broadcast_to(self.density, (n,)),
                                            dtype=np.float64)
        self.box = float(self.box)
        if self.image is None:
            self.image = np.zeros((n, 3), dtype=np.int64)
        self.image = np.ascontiguousarray(self.image, dtype=np.int64)

    @property
    def n(self):
        return self.x.shape[0]

    @property
    def mass(self):
        """m = (4/3) pi rho r^3, shape (N,)."""
        return (4.0 / 3.0) * math.pi * self.density * self.radius ** 3

    @property
    def inertia(self):
        """I = (2/5) m r^2 (solid sphere), shape (N,)."""
        return 0.4 * self.mass * self.radius ** 2

    def unwrapped(self):
        """Unwrapped positions x + image L, shape (N, 3)."""
        return self.x + self.image * self.box

    def copy(self):
        return ParticleState(self.x.copy(), self.v.copy(), self.omega.copy(),
                             self.radius.copy(), self.density.copy(), self.box,
                             self.image.copy())


def wrap_positions(x, box):
    """Wrap into [0, L): returns (wrapped, image shift). np.mod can return L for tiny negative
    inputs (np.mod(-1e-17, L) == L), so the result is clamped below L."""
    shift = np.floor(x / box).astype(np.int64)
    w = x - shift * box
    w = np.where(w >= box, np.nextafter(box, 0.0), w)
    w = np.where(w < 0.0, 0.0, w)
    return w, shift


def validate_state(state, overlap_tol=OVERLAP_TOL, check_overlaps=True):
    """Raise ValueError naming the first offending particle index and field.

    Checks: array shapes; finite x, v, omega, radius, density; radius > 0, density > 0;
    0 <= x < L; and (``check_overlaps``) no pair overlapping by more than
    ``overlap_tol`` times the smaller radius (see OVERLAP_TOL).
    """
    n = state.x.shape[0]
    if not (state.box > 0 and math.isfinite(state.box)):
        raise ValueError(f"box side L must be positive and finite, got {state.box}")
    for name in ("x", "v", "omega"):
        a = getattr(state, name)
        if a.shape != (n, 3):
            raise ValueError(f"{name} must have shape ({n}, 3), got {a.shape}")
    for name in ("radius", "density"):
        a = getattr(state, name)
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    for name in ("x", "v", "omega", "radius", "density"):
        a = getattr(state, name)
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise ValueError(f"particle {i}: {name} is not finite ({a[i]})")
    for name in ("radius", "density"):
        a = getattr(state, name)
        bad = a <= 0
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"particle {i}: {name} must be positive, got {a[i]}")
    bad = (state.x < 0) | (state.x >= state.box)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        raise ValueError(f"particle {i}: position {state.x[i]} outside the box [0, {state.box})")
    if check_overlaps and n > 1:
        from scipy.spatial import cKDTree

        xs = np.clip(state.x, 0.0, np.nextafter(state.box, 0.0))
        tree = cKDTree(xs, boxsize=state.box)
        pairs = tree.query_pairs(2.0 * float(state.radius.max()), output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            d = state.x[j] - state.x[i]
            d -= state.box * np.floor(d / state.box + 0.5)
            dist = np.sqrt((d * d).sum(axis=1))
            ri, rj = state.radius[i], state.radius[j]
            over = (ri + rj - dist) > overlap_tol * np.minimum(ri, rj)
            if over.any():
                k = int(np.argmax(over))
                raise ValueError(
                    f"particles {int(i[k])} and {int(j[k])} overlap by "
                    f"{float(ri[k] + rj[k] - dist[k]):.3g} > {overlap_tol:g} x min radius "
                    f"(field x)")
    return state
