"""Agglomerates as connected components of bonded contacts (paper §3.2, eq. 26; physics.md §4).

An agglomerate is a connected component, of at least ``min_size`` (= 2) particles, of the graph whose
edges are the bonded contacts. Geometric measures are taken on positions *unwrapped* across the
periodic box along the contacts: a spanning tree of each component is walked from its root and every
step is the minimum-image vector of a contact, so an agglomerate straddling the boundary is measured
as one compact object.

Shapes: ``x`` (N, 3) particle centres, ``radius`` (N,) or scalar, ``contacts`` (M, 2) integer pairs of
particle indices (order and duplicates do not matter), ``box_length`` L the side of the periodic cube.
Units are whatever ``x`` is in (the paper's dimensionless units).

Agglomerate ids are ordered by decreasing size (ties broken by smallest member index), so id 0 is
the largest agglomerate and ``ids < 5`` are the five largest; single particles have id -1.

A *box-spanning* agglomerate closes on itself through the periodic boundary (a nonzero winding
number, :func:`spanning_flags`): it percolates, its periodic images form one infinite object, and it
has no centre and no R_gyr. The population measures leave such agglomerates out by default
(:mod:`.snapshot`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

#: R_gyr = SPHERE_GYRATION_FACTOR * R_eff. The paper (§3.2, below eq. 28) takes (2/5)^½, the value for
#: the moment of inertia of a solid sphere about an axis through its centre, I = (2/5) m R². The
#: gyration radius about the centre point of a uniform solid sphere, which is what eq. 26 measures,
#: is (3/5)^½ R. We follow the paper so that φ_i is comparable with its Figure 7.
SPHERE_GYRATION_FACTOR = np.sqrt(2.0 / 5.0)
#: The geometrically consistent alternative (uniform solid sphere, gyration about its centre point).
SPHERE_GYRATION_FACTOR_3D = np.sqrt(3.0 / 5.0)


def minimum_image(d: np.ndarray, box_length: float) -> np.ndarray:
    """Minimum-image form of separation vectors ``d`` (..., 3) in a periodic cube of side L."""
    return d - box_length * np.round(d / box_length)


def wrap_positions(x: np.ndarray, box_length: float) -> np.ndarray:
    """Wrap positions into [0, L). ``np.mod`` can return exactly L for tiny negative inputs
    (``np.mod(-1e-17, L) == L``); those are clamped to 0 so that every coordinate is < L."""
    w = np.mod(np.asarray(x, dtype=float), box_length)
    w[w >= box_length] = 0.0
    return w


def _check_contacts(n_particles: int, contacts) -> np.ndarray:
    c = np.asarray(contacts)
    if c.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(f"contacts must have shape (M, 2), got {c.shape}")
    if not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"contacts must be integer particle indices, got dtype {c.dtype}")
    c = c.astype(np.int64, copy=False)
    if c.min() < 0 or c.max() >= n_particles:
        raise ValueError(
            f"contact indices must lie in [0, {n_particles}), got range [{c.min()}, {c.max()}]"
        )
    return c


def _contact_graph(n_particles: int, contacts: np.ndarray):
    data = np.ones(len(contacts), dtype=np.int8)
    g = coo_matrix((data, (contacts[:, 0], contacts[:, 1])), shape=(n_particles, n_particles))
    return g.tocsr()


def agglomerate_labels(n_particles: int, contacts, min_size: int = 2) -> np.ndarray:
    """Agglomerate id (N,) of every particle; -1 for particles in components smaller than ``min_size``.

    Components come from ``scipy.sparse.csgraph.connected_components`` on the undirected contact
    graph. Ids are renumbered by decreasing size (ties: smallest member index first).
    """
    if min_size < 1:
        raise ValueError(f"min_size must be >= 1, got {min_size}")
    c = _check_contacts(n_particles, contacts)
    if n_particles == 0:
        return np.zeros(0, dtype=np.int64)
    _, comp = connected_components(_contact_graph(n_particles, c), directed=False)
    sizes = np.bincount(comp)
    first = np.full(len(sizes), n_particles, dtype=np.int64)
    np.minimum.at(first, comp, np.arange(n_particles))
    keep = np.flatnonzero(sizes >= min_size)
    order = keep[np.lexsort((first[keep], -sizes[keep]))]
    new_id = np.full(len(sizes), -1, dtype=np.int64)
    new_id[order] = np.arange(len(order))
    return new_id[comp]


def unwrap_positions(x: np.ndarray, contacts, box_length: float) -> np.ndarray:
    """Positions unwrapped along the contacts (N, 3).

    Each connected component is walked breadth-first from its lowest-index particle; a particle's
    unwrapped position is its tree parent's plus the minimum-image contact vector. Roots and single
    particles keep their input positions. Implemented with one BFS from a virtual node joined to every
    root, then pointer jumping to sum the steps along each tree path (O(N log depth), no Python loop
    over particles). For an agglomerate smaller than L/2 in every direction the result does not depend
    on the spanning tree chosen; see :func:`spanning_flags` for the other case.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    c = _check_contacts(n, contacts)
    if n == 0 or len(c) == 0:
        return x.copy()
    _, comp = connected_components(_contact_graph(n, c), directed=False)
    roots = np.full(comp.max() + 1, n, dtype=np.int64)
    np.minimum.at(roots, comp, np.arange(n))
    # virtual node n joined to every component root
    rows = np.concatenate([c[:, 0], np.full(len(roots), n)])
    cols = np.concatenate([c[:, 1], roots])
    g = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, pred = breadth_first_order(g, n, directed=False, return_predecessors=True)
    parent = pred[:n].astype(np.int64)
    parent[roots] = roots  # roots point at themselves
    step = minimum_image(x - x[parent], box_length)
    step[roots] = 0.0
    offset = step
    p = parent
    while True:
        pp = p[p]
        if np.array_equal(pp, p):
            break
        offset = offset + offset[p]
        p = pp
    return x[p] + offset


def spanning_flags(x_unwrapped, labels, contacts, box_length: float, n_agglomerates: int):
    """Flag (n_agg,) box-spanning agglomerates: those with a contact whose vector on the unwrapped
    positions differs from its minimum image by a box period.

    The unwrapping follows a spanning tree, so every tree contact agrees with its minimum image; a
    contact that closes a loop disagrees by k·L with k the loop's winding number through the periodic
    boundary. k ≠ 0 means the agglomerate wraps around the box onto itself (it percolates): its
    periodic images are one infinite connected object, and the centroid and R_gyr computed on the
    tree-unwrapped positions depend on the tree, i.e. are not meaningful. A contact is far shorter
    than L/2 (contacts join touching spheres), so the difference is 0 or at least L in some component;
    the test at L/4 separates the two with a wide margin.

    Decision (docs/analysis.md): an agglomerate that is longer than L along some axis without closing
    on itself is *not* flagged. Its unwrapped shape is unique (a tree, or loops of zero winding) and
    its R_gyr well defined; it is large for the box, but it is a finite object, and the fits and means
    keep it.
    """
    flags = np.zeros(n_agglomerates, dtype=bool)
    c = _check_contacts(len(x_unwrapped), contacts)
    if len(c) == 0 or n_agglomerates == 0:
        return flags
    du = x_unwrapped[c[:, 1]] - x_unwrapped[c[:, 0]]
    bad = np.any(np.abs(du - minimum_image(du, box_length)) > 0.25 * box_length, axis=1)
    lab = labels[c[:, 0]]
    flags[np.unique(lab[bad & (lab >= 0)])] = True
    return flags


@dataclass(frozen=True)
class AgglomerateTable:
    """Per-agglomerate measures of one snapshot, ids ordered by decreasing size.

    labels (N,): agglomerate id per particle (-1: single). x_unwrapped (N, 3). n (A,) N_i.
    centroid (A, 3) wrapped into [0, L). centroid_unwrapped (A, 3) in the frame of x_unwrapped.
    r_gyr (A,) eq. 26. r_p: normalising particle radius. phi (A,) solid volume fraction. spanning (A,).
    """

    labels: np.ndarray
    x_unwrapped: np.ndarray
    n: np.ndarray
    centroid: np.ndarray
    centroid_unwrapped: np.ndarray
    r_gyr: np.ndarray
    r_p: float
    phi: np.ndarray
    spanning: np.ndarray

    @property
    def n_agglomerates(self) -> int:
        return len(self.n)

    @property
    def r_gyr_over_rp(self) -> np.ndarray:
        return self.r_gyr / self.r_p

    def largest(self, k: int = 5) -> np.ndarray:
        """Ids of the ``k`` largest agglomerates (fewer if there are fewer)."""
        return np.arange(min(k, self.n_agglomerates))


def agglomerate_table(
    x,
    radius,
    contacts,
    box_length: float,
    *,
    r_p: float | None = None,
    min_size: int = 2,
    gyration_factor: float = SPHERE_GYRATION_FACTOR,
) -> AgglomerateTable:
    """Identify agglomerates and measure each one.

    R_gyr,i = [ (1/N_i) Σ_j |x_j − x̄_i|² ]^½ over particle centres (eq. 26; unweighted even for
    polydisperse radii, as printed).
    φ_i = V_p,i / V_eff,i with V_eff = (4π/3) R_eff³ and R_gyr = ``gyration_factor`` · R_eff; the
    default (2/5)^½ is the paper's choice (a uniform solid sphere has (3/5)^½, see module constants).
    V_p,i = (4π/3) Σ_j r_j³, which is N_i r_p³ for equal radii, so φ_i = N_i (r_p/R_eff)³ as printed;
    with polydisperse radii the particles' true volume is used.
    ``r_p`` normalises R_gyr (R_gyr/r_p in eqs. 28–29); default: the mean radius of all particles,
    which is r_p itself for a monodisperse suspension.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x must have shape (N, 3), got {x.shape}")
    n_part = len(x)
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (n_part,))
    if np.any(rad <= 0):
        raise ValueError("particle radii must be positive")
    if r_p is None:
        r_p = float(np.mean(rad)) if n_part else 1.0
    if r_p <= 0:
        raise ValueError(f"r_p must be positive, got {r_p}")
    labels = agglomerate_labels(n_part, contacts, min_size=min_size)
    xu = unwrap_positions(x, contacts, box_length)
    n_agg = int(labels.max() + 1) if n_part and labels.max() >= 0 else 0
    inside = labels >= 0
    lab = labels[inside]
    xin = xu[inside]
    n_i = np.bincount(lab, minlength=n_agg).astype(np.int64)
    cen_u = np.zeros((n_agg, 3))
    for d in range(3):
        cen_u[:, d] = np.bincount(lab, weights=xin[:, d], minlength=n_agg)
    if n_agg:
        cen_u /= n_i[:, None]
    dr2 = np.sum((xin - cen_u[lab]) ** 2, axis=1)
    r_gyr = np.sqrt(np.bincount(lab, weights=dr2, minlength=n_agg) / np.maximum(n_i, 1))
    vol = np.bincount(lab, weights=rad[inside] ** 3, minlength=n_agg)  # Σ r_j³
    r_eff = r_gyr / gyration_factor
    with np.errstate(divide="ignore"):
        phi = np.where(r_eff > 0, vol / np.where(r_eff > 0, r_eff, 1.0) ** 3, np.inf)
    spanning = spanning_flags(xu, labels, contacts, box_length, n_agg)
    return AgglomerateTable(
        labels=labels,
        x_unwrapped=xu,
        n=n_i,
        centroid=wrap_positions(cen_u, box_length),
        centroid_unwrapped=cen_u,
        r_gyr=r_gyr,
        r_p=float(r_p),
        phi=phi,
        spanning=spanning,
    )
