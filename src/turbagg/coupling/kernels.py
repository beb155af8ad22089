"""numba kernels of the coupling: stencil gather (interpolation) and scatter (spreading).

Each kernel has a NumPy twin of the same expressions, in the same summation order, in
:mod:`turbagg.coupling.reference` (tests/unit/test_coupling_kernels.py checks they agree).

Inputs come from :func:`turbagg.coupling.stencil.locate`: ``base`` (M, 3) int64 in [0, N) and
``w`` (M, 3, P) 1-D weights; node ``(a, b, g)`` of particle p is
``((base[p,0]+a) mod N, (base[p,1]+b) mod N, (base[p,2]+g) mod N)`` with weight
``(w[p,0,a] w[p,1,b]) w[p,2,g]``.  Grids are indexed ``[c, i, j, l]``.  No ``fastmath``: the
operation order is fixed, so results do not depend on the thread count.

Memory locality decides the speed of both (random access into 50-200 MB of grid): particles
are visited in the order of their stencil's (x, y) grid column (:func:`column_order`, an O(M +
N^2) counting sort), and the gather reads all components of a node together, so it is fastest on
fields whose memory is node-major (``(N, N, N, c)`` viewed as ``(c, N, N, N)``).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def column_order(base, n, n_slabs, slab_width):
    """Stable counting sort of particles by (x-slab, y-column) of their base node.

    x-slab ``k = min(base_x // slab_width, n_slabs - 1)``; key ``k * n + base_y``.
    Returns ``order`` (M,) and ``slab_start`` (n_slabs + 1,): slab k holds
    ``order[slab_start[k]:slab_start[k+1]]``, ascending particle index within equal keys.
    ``n_slabs = n, slab_width = 1`` sorts by the (x, y) column itself.
    """
    m = base.shape[0]
    key = np.empty(m, dtype=np.int64)
    start = np.zeros(n_slabs * n + 1, dtype=np.int64)
    for p in range(m):
        k = base[p, 0] // slab_width
        if k >= n_slabs:
            k = n_slabs - 1
        key[p] = k * n + base[p, 1]
        start[key[p] + 1] += 1
    for k in range(n_slabs * n):
        start[k + 1] += start[k]
    slab_start = np.empty(n_slabs + 1, dtype=np.int64)
    for k in range(n_slabs + 1):
        slab_start[k] = start[k * n]
    order = np.empty(m, dtype=np.int64)
    for p in range(m):  # serial, in index order: stable
        order[start[key[p]]] = p
        start[key[p]] += 1
    return order, slab_start


@njit(cache=True, inline="always")
def gather_one(fields, base, w, p, out):
    """out[p, c] = sum_{a,b,g} ((w[p,0,a] w[p,1,b]) w[p,2,g]) fields[c, node(a,b,g)] for one
    particle p (the body of :func:`gather` on every backend)."""
    nc, n0, n1, n2 = fields.shape
    width = w.shape[2]
    bx, by, bz = base[p, 0], base[p, 1], base[p, 2]
    for c in range(nc):
        out[p, c] = 0.0
    for a in range(width):
        ix = bx + a
        if ix >= n0:
            ix -= n0
        wa = w[p, 0, a]
        for b in range(width):
            iy = by + b
            if iy >= n1:
                iy -= n1
            wab = wa * w[p, 1, b]
            for g in range(width):
                iz = bz + g
                if iz >= n2:
                    iz -= n2
                wt = wab * w[p, 2, g]
                for c in range(nc):
                    out[p, c] += wt * fields[c, ix, iy, iz]


@njit(cache=True, parallel=True)
def gather(fields, base, w, order, out):
    """out[p, c] = sum_{a,b,g} ((w[p,0,a] w[p,1,b]) w[p,2,g]) fields[c, node(a,b,g)].

    fields (c, N, N, N) float32/float64, any strides;  out (M, c) float64 (overwritten);
    order (M,) a permutation of the particles (visiting order only; results do not depend
    on it).  Parallel over particles: each iteration reads the grid and writes its own row.
    """
    for q in prange(base.shape[0]):
        gather_one(fields, base, w, order[q], out)


@njit(cache=True, inline="always")
def gather6_one(fields_nm, base, w, p, out):
    """:func:`gather_one` for 6 node-major fields (the body of :func:`gather6_node_major`)."""
    n0, n1, n2 = fields_nm.shape[0], fields_nm.shape[1], fields_nm.shape[2]
    width = w.shape[2]
    bx, by, bz = base[p, 0], base[p, 1], base[p, 2]
    s0 = s1 = s2 = s3 = s4 = s5 = 0.0
    for a in range(width):
        ix = bx + a
        if ix >= n0:
            ix -= n0
        wa = w[p, 0, a]
        for b in range(width):
            iy = by + b
            if iy >= n1:
                iy -= n1
            wab = wa * w[p, 1, b]
            for g in range(width):
                iz = bz + g
                if iz >= n2:
                    iz -= n2
                wt = wab * w[p, 2, g]
                s0 += wt * fields_nm[ix, iy, iz, 0]
                s1 += wt * fields_nm[ix, iy, iz, 1]
                s2 += wt * fields_nm[ix, iy, iz, 2]
                s3 += wt * fields_nm[ix, iy, iz, 3]
                s4 += wt * fields_nm[ix, iy, iz, 4]
                s5 += wt * fields_nm[ix, iy, iz, 5]
    out[p, 0] = s0
    out[p, 1] = s1
    out[p, 2] = s2
    out[p, 3] = s3
    out[p, 4] = s4
    out[p, 5] = s5


@njit(cache=True, parallel=True)
def gather6_node_major(fields_nm, base, w, order, out):
    """:func:`gather` for exactly 6 fields stored node-major, ``fields_nm`` (N, N, N, 6)
    C-contiguous (the stepper's ``[u; omega]``): the same terms in the same order, so the same
    bits, with the six sums held in registers and the node's components read as one contiguous
    run (docs/performance.md has the measured gain over :func:`gather` on the strided view)."""
    for q in prange(base.shape[0]):
        gather6_one(fields_nm, base, w, order[q], out)


@njit(cache=True, parallel=True)
def fill_zero(grid):
    """grid[...] = 0 for a (c, N, N, N) array, parallel over the x planes."""
    nc, n0, n1, n2 = grid.shape
    for i in prange(n0):
        for c in range(nc):
            for j in range(n1):
                for l in range(n2):
                    grid[c, i, j, l] = 0.0


@njit(cache=True, inline="always")
def spread_term(fc, wab, wg):
    """One particle's share of one node, fc ((w_a w_b) w_g) with fc = scale F_c and
    wab = w_a w_b (eq. 19's delta_h as a product of 1-D weights): the term every lowering of
    the spreading adds."""
    return fc * (wab * wg)


@njit(cache=True, inline="always")
def _scatter_one(grid, base, w, force, scale, p, nc, n0, n1, n2, width):
    bx, by, bz = base[p, 0], base[p, 1], base[p, 2]
    for c in range(nc):
        fc = scale * force[p, c]
        for a in range(width):
            ix = bx + a
            if ix >= n0:
                ix -= n0
            wa = w[p, 0, a]
            for b in range(width):
                iy = by + b
                if iy >= n1:
                    iy -= n1
                wab = wa * w[p, 1, b]
                for g in range(width):
                    iz = bz + g
                    if iz >= n2:
                        iz -= n2
                    grid[c, ix, iy, iz] += spread_term(fc, wab, w[p, 2, g])


@njit(cache=True)
def scatter_serial(grid, base, w, force, scale):
    """grid[c, node(a,b,g)] += (scale force[p, c]) ((w[p,0,a] w[p,1,b]) w[p,2,g]).

    Serial over particles in index order (deterministic, no races); the reference order.
    """
    nc, n0, n1, n2 = grid.shape
    width = w.shape[2]
    for p in range(base.shape[0]):
        _scatter_one(grid, base, w, force, scale, p, nc, n0, n1, n2, width)


@njit(cache=True, parallel=True)
def scatter_slabs(grid, base, w, force, scale, order, slab_start):
    """Race-free parallel form of :func:`scatter_serial` (same terms, another addition order).

    ``order, slab_start`` from :func:`column_order` with slabs at least P-1 planes wide and an
    even number of slabs: a particle of slab k then writes only planes of slabs k and k+1
    (mod n_slabs), so all even slabs run concurrently, then all odd ones - no two threads
    ever write the same node.  Within a slab the visiting order is fixed, so the result does
    not depend on the thread count.
    """
    nc, n0, n1, n2 = grid.shape
    width = w.shape[2]
    n_slabs = slab_start.shape[0] - 1
    for parity in range(2):
        for h in prange(n_slabs // 2):
            k = 2 * h + parity
            for q in range(slab_start[k], slab_start[k + 1]):
                _scatter_one(grid, base, w, force, scale, order[q], nc, n0, n1, n2, width)

