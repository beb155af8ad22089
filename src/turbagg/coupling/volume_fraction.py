"""Local particle volume fraction phi at each particle, for the crowding factor of eq. 7.

**physics.md [choice]** - the paper does not say how phi is measured.  Default: the volume of the
*other* particles whose centres lie in the closed ball of radius ``R_phi`` (default 4 r_p, the
particle's own radius) around the particle's centre, divided by the ball's volume::

    phi_i = sum_{j != i, |x_j - x_i| <= R_phi,i} (4/3) pi r_j^3  /  ((4/3) pi R_phi,i^3)
          = sum_{j ...} r_j^3 / R_phi,i^3

with the periodic minimum-image distance.  A neighbour counts with its whole volume even if it
straddles the ball's surface, and the particle itself is excluded, so an isolated particle has
phi = 0 exactly and hence f = 1 (pure Stokes drag).  Both the ball radius and this counting are a
reproduction uncertainty of the paper's results: the crowding factor (1 - phi)^(-2.7) at low Re_p
is sensitive to them inside dense agglomerates (e.g. phi = 0.3 gives f = 2.6).  The counting is
not capped: phi can exceed 1 only for strongly overlapping particles (then
:func:`turbagg.coupling.forces.fluid_forces` refuses it).

Neighbours are found with a periodic cell list (cells at least ``max R_phi`` wide, 27-cell
search; numba, parallel over particles, each writes only its own phi - a gather, no races).
The twin :func:`turbagg.coupling.reference.local_volume_fraction` uses
``scipy.spatial.cKDTree(boxsize=2*pi)``, much slower at 46,656 particles than the cell list
(docs/performance.md).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from turbagg.fluid.grid import BOX_LENGTH

from turbagg.particles.neighbors import cell_of, wrap_cell

R_PHI_FACTOR = 4.0  # default R_phi / r_p


def wrap_positions(x: np.ndarray, box: float = BOX_LENGTH, xp=np) -> np.ndarray:
    """Positions wrapped into [0, box) (a copy, in the array library ``xp``).  ``np.mod`` alone
    can return ``box`` for tiny negative inputs (np.mod(-1e-17, L) == L), which
    cKDTree(boxsize=L) rejects: such values are the periodic image of 0 and are set to 0."""
    x = xp.mod(xp.asarray(x, dtype=xp.float64), box)
    x[x >= box] = 0.0
    return x


def local_volume_fraction(x: np.ndarray, radius, r_phi_factor: float = R_PHI_FACTOR,
                          box: float = BOX_LENGTH, share: tuple[int, int] = (0, 1), cells: int | None = None) -> np.ndarray:
    """phi (M,) at each particle (module docstring).

    x : (M, 3) centres (wrapped here).   radius : (M,) or scalar particle radii.
    r_phi_factor : R_phi / r_i.   box : periodic cube side.
    share : (k, K): phi of the k-th of K equal runs of the particles in cell order only, 0 for
        the others (the MPI ranks' shares, summed over the ranks; each value is the one the
        whole computation gives, bit for bit).
    cells : the cell list's cells per side (default :func:`cells_per_side` of these particles).
        The sum of each phi runs over the cells around it in a fixed order and over each cell's
        particles in index order, so particles given in the order of a larger set, with every
        neighbour within R_phi of those read among them, get that set's bits when ``cells`` is
        that set's count (the MPI ranks' owned particles among their ghosts).
    The ball must be smaller than half the box (a unique minimum image): ValueError otherwise.
    """
    x, radius, r_phi = check_inputs(x, radius, r_phi_factor, box)
    m = x.shape[0]
    phi = np.zeros(m)
    if m < 2:
        return phi
    nc = cells_per_side(float(r_phi.max()), m, box) if cells is None else int(cells)
    if not (nc == 1 or (nc >= 3 and box / nc >= float(r_phi.max()))):
        raise ValueError(f"cells = {nc}: one cell, or at least 3 per side of at least R_phi = "
                         f"{float(r_phi.max()):g} each")
    start, order, cell = _cell_sort(x, box, nc)
    k, n_shares = share
    _phi_kernel(x, radius, r_phi, box, nc, cell, start, order, phi, m * k // n_shares, m * (k + 1) // n_shares,
                cell_images(nc))
    return phi


def cell_images(nc: int) -> bool:
    """Whether :func:`phi_one` may take each neighbour cell's periodic image instead of each
    pair's minimum image. With nc >= 4 cells per side, each at least R_phi wide, the cell's
    image puts a pair less than two cells (<= box/2) apart along each axis, and a pair within
    R_phi (one cell) is then at its minimum image: the same bits either way. A pair whose two
    images differ is more than two cells apart in both, so counted by neither.
    With 3 cells the margin is gone (a pair exactly one cell width apart could be counted by
    one way only), and one cell has no neighbour cells to take the image of."""
    return nc >= 4


def cells_per_side(r_max: float, m: int, box: float) -> int:
    """Cells per side of the cell list: at least ``r_max`` wide, at most about 2 m^(1/3) per
    side (bounded memory for tiny balls), and 1 when fewer than 3 would fit (the 27 neighbour
    cells would repeat)."""
    nc = int(box // r_max)
    nc = min(nc, max(3, 2 * int(np.ceil(m ** (1.0 / 3.0)))))
    return 1 if nc < 3 else nc


def check_inputs(x, radius, r_phi_factor, box, xp=np):
    """Wrapped positions (M, 3), radii (M,) and ball radii R_phi (M,) as C-contiguous float64
    arrays of the library ``xp``; ValueError on a bad shape, radius or ball."""
    x = wrap_positions(x, box, xp)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape (M, 3), got {x.shape}")
    m = x.shape[0]
    radius = xp.ascontiguousarray(xp.broadcast_to(xp.asarray(radius, dtype=xp.float64), (m,)))
    if m and not float(radius.min()) > 0.0:
        raise ValueError("particle radii must be > 0")
    if not r_phi_factor > 0.0:
        raise ValueError(f"r_phi_factor must be > 0, got {r_phi_factor}")
    r_phi = r_phi_factor * radius
    if m and not float(r_phi.max()) < 0.5 * box:
        raise ValueError(f"R_phi = {float(r_phi.max())} must be smaller than half the box "
                         f"({0.5 * box})")
    return xp.ascontiguousarray(x), radius, r_phi


@njit(cache=True)
def _cell_sort(x, box, nc):
    """Counting sort of particles into nc^3 cells: (start (nc^3+1,), order (M,), cell (M,))."""
    m = x.shape[0]
    cell = np.empty(m, dtype=np.int64)
    start = np.zeros(nc * nc * nc + 1, dtype=np.int64)
    for p in range(m):
        cell[p] = cell_of(x[p, 0], x[p, 1], x[p, 2], box, nc)
        start[cell[p] + 1] += 1
    for c in range(nc * nc * nc):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for p in range(m):
        order[fill[cell[p]]] = p
        fill[cell[p]] += 1
    return start, order, cell


@njit(cache=True, parallel=True)
def _phi_kernel(x, radius, r_phi, box, nc, cell, start, order, phi, q0, q1, by_cell):
    """phi[i] = sum_{j != i, |x_j - x_i|_min <= r_phi[i]} radius[j]^3 / r_phi[i]^3, for the
    particles at sorted positions q0 <= q < q1.

    Neighbours are read from copies of x and r^3 sorted by cell (contiguous runs per cell),
    and particles are visited cell by cell; the sum still runs over the 27 cells in the fixed
    (ox, oy, oz) order and over each cell's particles in ascending index, so phi does not
    depend on the thread count (and is the value of the unsorted loop, bit for bit)."""
    m = x.shape[0]
    xs = np.empty((m, 3))
    r3 = np.empty(m)
    for q in prange(m):
        j = order[q]
        xs[q, 0] = x[j, 0]
        xs[q, 1] = x[j, 1]
        xs[q, 2] = x[j, 2]
        rj = radius[j]
        r3[q] = rj * rj * rj
    for qi in prange(q0, q1):
        i = order[qi]
        phi[i] = phi_one(qi, i, xs, r3, r_phi, box, nc, cell, start, by_cell)


@njit(cache=True, inline="always")
def image_shift(c, nc, box):
    """The shift of a neighbour cell's positions to its image next to the cell it neighbours:
    +box past the top (c >= nc), -box below 0, else 0 (c unwrapped, in [-1, nc])."""
    if c < 0:
        return -box
    if c >= nc:
        return box
    return 0.0


@njit(cache=True, inline="always")
def separation(d, shift, box, by_cell):
    """One component of a pair's separation: d + shift, the neighbour cell's image
    (:func:`image_shift`), with ``by_cell``; else the minimum image d - box floor(d/box + 1/2)."""
    if by_cell:
        return d + shift
    return d - box * math.floor(d / box + 0.5)


@njit(cache=True, inline="always")
def phi_one(qi, i, xs, r3, r_phi, box, nc, cell, start, by_cell):
    """phi of particle i (sorted position qi): the sum over the 27 cells around its cell in
    the fixed (ox, oy, oz) order and over each cell's particles in sorted order of r_j^3 for
    the others within R_phi, over R_phi^3 (module docstring). ``xs``, ``r3``: positions and
    cubed radii in cell order; ``cell`` (M,) each particle's cell, ``start`` (nc^3 + 1,) each
    cell's first sorted index. The body of every lowering of :func:`_phi_kernel`.

    The separation is the minimum image d - box floor(d/box + 1/2) of each pair, or, with
    ``by_cell`` (:func:`cell_images`), d plus the neighbour cell's :func:`image_shift`: for
    every pair within R_phi the two are the same image (d + box and d - box (-1) are the same
    bits), and the divisions and floors leave the innermost loop."""
    reach = 1 if nc >= 3 else 0
    c = cell[i]
    ix = c // (nc * nc)
    iy = (c // nc) % nc
    iz = c % nc
    xi0 = xs[qi, 0]
    xi1 = xs[qi, 1]
    xi2 = xs[qi, 2]
    r2 = r_phi[i] * r_phi[i]
    acc = 0.0
    for ox in range(-reach, reach + 1):
        cx = wrap_cell(ix + ox, nc)
        s0 = image_shift(ix + ox, nc, box)
        for oy in range(-reach, reach + 1):
            cy = wrap_cell(iy + oy, nc)
            s1 = image_shift(iy + oy, nc, box)
            for oz in range(-reach, reach + 1):
                cz = wrap_cell(iz + oz, nc)
                s2 = image_shift(iz + oz, nc, box)
                cc = (cx * nc + cy) * nc + cz
                for q in range(start[cc], start[cc + 1]):
                    if q == qi:
                        continue
                    d0 = separation(xs[q, 0] - xi0, s0, box, by_cell)
                    d1 = separation(xs[q, 1] - xi1, s1, box, by_cell)
                    d2 = separation(xs[q, 2] - xi2, s2, box, by_cell)
                    if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                        acc += r3[q]
    return acc / (r2 * r_phi[i])


def minimum_image_distance2(a: np.ndarray, b: np.ndarray, box: float = BOX_LENGTH) -> np.ndarray:
    """Squared periodic minimum-image distance between rows of a and b (..., 3)."""
    d = b - a
    d -= box * np.floor(d / box + 0.5)
    return (d * d).sum(axis=-1)
