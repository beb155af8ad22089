"""O(N) cell-list neighbour search in the periodic cube (minimum image).

A pair (i, j), i < j, is listed when |x_j - x_i| < r_i + r_j + gap + skin, where ``gap`` covers
the JKR separation distance (a bonded pair stays in contact up to a gap of delta_c) and ``skin``
lets the list stay valid until some particle has moved by more than skin / 2 (then no unlisted
pair can have come into range). The list is sorted by (i, j) and carries a CSR transpose for the
per-particle gather (see compose.gather).
"""
import math
from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(cache=True, inline="always", error_model="numpy")
def cell_of(x0, x1, x2, box, nc):
    """Index (ix nc + iy) nc + iz of the cell of the point (x0, x1, x2) in [0, box)^3 on the
    nc^3 cell grid (the cell lists of the neighbour search and of the volume fraction)."""
    ix = min(int(x0 / box * nc), nc - 1)
    iy = min(int(x1 / box * nc), nc - 1)
    iz = min(int(x2 / box * nc), nc - 1)
    return (ix * nc + iy) * nc + iz


@numba.njit(cache=True, error_model="numpy")
def _cell_sort(x, box, nc):
    n = x.shape[0]
    cell = np.empty(n, dtype=np.int64)
    for p in range(n):
        cell[p] = cell_of(x[p, 0], x[p, 1], x[p, 2], box, nc)
    start = np.zeros(nc * nc * nc + 1, dtype=np.int64)
    for p in range(n):
        start[cell[p] + 1] += 1
    for c in range(nc * nc * nc):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for p in range(n):  # serial and in index order: each cell lists its particles ascending
        order[fill[cell[p]]] = p
        fill[cell[p]] += 1
    return cell, start, order


@numba.njit(cache=True, inline="always", error_model="numpy")
def _close(x, radius, box, reach, i, j):
    d0 = x[j, 0] - x[i, 0]
    d1 = x[j, 1] - x[i, 1]
    d2 = x[j, 2] - x[i, 2]
    # wrapped positions differ by less than L: one conditional shift is the minimum image
    h = 0.5 * box
    d0 = d0 - box if d0 > h else (d0 + box if d0 < -h else d0)
    d1 = d1 - box if d1 > h else (d1 + box if d1 < -h else d1)
    d2 = d2 - box if d2 > h else (d2 + box if d2 < -h else d2)
    rc = radius[i] + radius[j] + reach
    return d0 * d0 + d1 * d1 + d2 * d2 < rc * rc


@numba.njit(cache=True, inline="always", error_model="numpy")
def wrap_cell(c, nc):
    """Periodic cell index c in [-1, nc] mapped into [0, nc) (no modulo in the hot loops)."""
    if c < 0:
        return c + nc
    if c >= nc:
        return c - nc
    return c


@numba.njit(cache=True, inline="always", error_model="numpy")
def scan_row(i, x, radius, box, reach, nc, cell, start, order, row_ptr, pj, fill):
    """Particle i's partners j > i in range, from the 27 cells around its own: their count
    (fill False), or (fill True) the partners written to ``pj[row_ptr[i]:]``, sorted, and their
    count. The body of the cell search on every backend."""
    c = cell[i]
    ix = c // (nc * nc)
    iy = (c // nc) % nc
    iz = c % nc
    cnt = 0
    base = row_ptr[i] if fill else 0
    for ox in range(-1, 2):
        jx = wrap_cell(ix + ox, nc)
        for oy in range(-1, 2):
            jy = wrap_cell(iy + oy, nc)
            for oz in range(-1, 2):
                cc = (jx * nc + jy) * nc + wrap_cell(iz + oz, nc)
                for q in range(start[cc], start[cc + 1]):
                    j = order[q]
                    if j > i and _close(x, radius, box, reach, i, j):
                        if fill:
                            pj[base + cnt] = j
                        cnt += 1
    if fill:
        for a in range(base + 1, base + cnt):  # insertion sort: rows are short
            v = pj[a]
            b = a - 1
            while b >= base and pj[b] > v:
                pj[b + 1] = pj[b]
                b -= 1
            pj[b + 1] = v
    return cnt


@numba.njit(cache=True, inline="always", error_model="numpy")
def scan_all_row(i, x, radius, box, reach, row_ptr, pj, fill):
    """:func:`scan_row` over all j > i, for boxes too small for a 3x3x3 cell grid."""
    cnt = 0
    base = row_ptr[i] if fill else 0
    for j in range(i + 1, x.shape[0]):
        if _close(x, radius, box, reach, i, j):
            if fill:
                pj[base + cnt] = j
            cnt += 1
    return cnt


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _scan_cells(x, radius, box, reach, nc, cell, start, order, counts, row_ptr, pj, fill):
    """Pass 1 (fill == False) counts each particle's partners j > i; pass 2 writes them, sorted."""
    for i in numba.prange(x.shape[0]):
        cnt = scan_row(i, x, radius, box, reach, nc, cell, start, order, row_ptr, pj, fill)
        if not fill:
            counts[i] = cnt


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _scan_all(x, radius, box, reach, counts, row_ptr, pj, fill):
    """All-pairs version of :func:`_scan_cells`."""
    for i in numba.prange(x.shape[0]):
        cnt = scan_all_row(i, x, radius, box, reach, row_ptr, pj, fill)
        if not fill:
            counts[i] = cnt


@numba.njit(cache=True, error_model="numpy")
def _transpose(n, pi, pj):
    col_ptr = np.zeros(n + 1, dtype=np.int64)
    for k in range(pj.shape[0]):
        col_ptr[pj[k] + 1] += 1
    for p in range(n):
        col_ptr[p + 1] += col_ptr[p]
    fill = col_ptr[:-1].copy()
    col_pair = np.empty(pj.shape[0], dtype=np.int64)
    for k in range(pj.shape[0]):
        col_pair[fill[pj[k]]] = k
        fill[pj[k]] += 1
    return col_ptr, col_pair


@numba.njit(cache=True, inline="always", error_model="numpy")
def separation(a, i, b, j, box):
    """The minimum-image vector b_j - a_i (3-tuple) in the periodic box of side ``box``."""
    d0 = b[j, 0] - a[i, 0]
    d1 = b[j, 1] - a[i, 1]
    d2 = b[j, 2] - a[i, 2]
    d0 -= box * math.floor(d0 / box + 0.5)
    d1 -= box * math.floor(d1 / box + 0.5)
    d2 -= box * math.floor(d2 / box + 0.5)
    return d0, d1, d2


@numba.njit(cache=True, inline="always", error_model="numpy")
def displacement2(x, x_ref, p, box):
    """Squared minimum-image displacement |x_p - x_ref_p|^2 of particle p."""
    d0, d1, d2 = separation(x_ref, p, x, p, box)
    return d0 * d0 + d1 * d1 + d2 * d2


@numba.njit(cache=True, parallel=True, error_model="numpy")
def max_displacement(x, x_ref, box, active):
    """Largest minimum-image displacement |x - x_ref| over active particles."""
    m = 0.0
    for p in numba.prange(x.shape[0]):
        if active[p] != 0:
            m = max(m, displacement2(x, x_ref, p, box))
    return math.sqrt(m)


@numba.njit(cache=True, inline="always")
def flight_reach(x, x_ref, v, accel, p, box, dt_p, safety):
    """(d_p + s_p, s_p) of particle p: its displacement d_p since the list build (``x_ref``)
    and the reach ``s_p = safety (|v_p| + |a_p| dt_p / 2) dt_p`` of its flight
    x + v t + a t^2/2, t <= dt_p (the point function of :func:`lookahead`)."""
    vm = math.sqrt(v[p, 0] * v[p, 0] + v[p, 1] * v[p, 1] + v[p, 2] * v[p, 2])
    am = math.sqrt(accel[p, 0] * accel[p, 0] + accel[p, 1] * accel[p, 1]
                   + accel[p, 2] * accel[p, 2])
    s = safety * (vm + 0.5 * am * dt_p) * dt_p
    return math.sqrt(displacement2(x, x_ref, p, box)) + s, s


@numba.njit(cache=True, parallel=True)
def lookahead(x, x_ref, v, accel, box, dt_p, safety):
    """(max_i (d_i + s_i), max_i s_i) of :func:`flight_reach` over the particles (the list
    check of :func:`turbagg.particles.contacts.cover_flight`)."""
    tot = 0.0
    reach = 0.0
    for p in numba.prange(x.shape[0]):
        t, s = flight_reach(x, x_ref, v, accel, p, box, dt_p, safety)
        reach = max(reach, s)
        tot = max(tot, t)
    return tot, reach


def lookahead_reference(x, x_ref, v, accel, box, dt_p, safety):
    """NumPy twin of :func:`lookahead`."""
    d = x - x_ref
    d -= box * np.floor(d / box + 0.5)
    s = safety * (np.sqrt((v * v).sum(axis=1))
                  + 0.5 * np.sqrt((accel * accel).sum(axis=1)) * dt_p) * dt_p
    if x.shape[0] == 0:
        return 0.0, 0.0
    return float((np.sqrt((d * d).sum(axis=1)) + s).max()), float(s.max())


@dataclass
class NeighborList:
    """Pair list i < j sorted by (i, j), CSR rows and transpose, reference positions.

    pi, pj (P,) int64; keys (P,) int64 = i N + j (sorted); row_ptr (N+1,): pairs of i are
    row_ptr[i]:row_ptr[i+1]; col_ptr (N+1,), col_pair (P,): pairs in which p is j.
    """

    pi: np.ndarray
    pj: np.ndarray
    keys: np.ndarray
    row_ptr: np.ndarray
    col_ptr: np.ndarray
    col_pair: np.ndarray
    x_ref: np.ndarray
    gap: float
    skin: float
    n_cells: int

    @property
    def n_pairs(self):
        return self.pi.shape[0]


def list_geometry(n, r_max, box, gap, skin):
    """(reach, nc) of the list of ``n`` particles of largest radius ``r_max``: the reach
    gap + skin beyond contact, and the cells per side of the search (nc < 3: all pairs).
    Cells are no smaller than the cutoff 2 r_max + reach, and no more than about 2 per
    particle: in a dilute gas finer cells only add empty cells to scan."""
    if gap < 0 or skin <= 0:
        raise ValueError(f"need gap >= 0 and skin > 0, got gap={gap}, skin={skin}")
    reach = float(gap + skin)
    cutoff = 2.0 * r_max + reach
    nc = min(int(box // cutoff), max(3, int(math.ceil((2.0 * n) ** (1.0 / 3.0))))) if n else 0
    return reach, nc


def build_neighbor_list(x, radius, box, gap, skin):
    """Build the pair list for wrapped positions ``x`` (N, 3) and radii (N,).

    gap   separation distance that must stay covered (>= JKR delta_c of the largest pair)
    skin  extra margin; the list is valid until a particle moves more than skin / 2
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    n = x.shape[0]
    reach, nc = list_geometry(n, float(radius.max(initial=0.0)), box, gap, skin)
    counts = np.zeros(n, dtype=np.int64)
    row_ptr = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    if nc >= 3:
        cell, start, order = _cell_sort(x, box, nc)
        _scan_cells(x, radius, box, reach, nc, cell, start, order, counts, row_ptr, dummy, False)
    else:
        _scan_all(x, radius, box, reach, counts, row_ptr, dummy, False)
    np.cumsum(counts, out=row_ptr[1:])
    pj = np.empty(row_ptr[-1], dtype=np.int64)
    if nc >= 3:
        _scan_cells(x, radius, box, reach, nc, cell, start, order, counts, row_ptr, pj, True)
    else:
        _scan_all(x, radius, box, reach, counts, row_ptr, pj, True)
    pi = np.repeat(np.arange(n, dtype=np.int64), counts)
    col_ptr, col_pair = _transpose(n, pi, pj)
    return NeighborList(pi, pj, pi * n + pj, row_ptr, col_ptr, col_pair, x.copy(), float(gap),
                        float(skin), nc)


def needs_rebuild(nlist, x, box, active):
    """True when an active particle moved more than skin / 2 since the list was built."""
    return max_displacement(x, nlist.x_ref, box, active) > 0.5 * nlist.skin
