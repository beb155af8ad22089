"""The neighbour list and its rebuild on the cuda backend: the cell search of
:mod:`turbagg.particles.neighbors` on the device, one thread per particle.

* :func:`cell_sort`: each particle's cell (:func:`turbagg.particles.neighbors.cell_of`), a
  stable sort by cell in the array library (CuPy sorts integer keys with a radix sort, which is
  stable) and the cells' start offsets: each cell lists its particles in ascending index, as
  the CPU's serial sort does. The local volume fraction (:mod:`.cuda_coupling`) uses it too.
* :func:`build_neighbor_list`: the list of :func:`turbagg.particles.neighbors.build_neighbor_list`
  on device arrays. Two passes of one thread per particle (the CPU's
  :func:`~turbagg.particles.neighbors.scan_row`, or
  :func:`~turbagg.particles.neighbors.scan_all_row` in a box too small for three cells per
  side) count and then write each particle's partners, sorted; the row offsets are a cumulative
  sum, and the transpose (each particle's pairs as j) a stable sort of the pairs by j. The
  pairs are those of the CPU and in its order: the same list, bit for bit.
* :func:`rebuild_pairs`: :func:`turbagg.particles.contacts.rebuild` for the device arrays of a
  sub-step loop. The new list and the history and pair results carried by key
  (:func:`turbagg.particles.history.merge_history`, :func:`carry_rows` in the array library)
  stay on the device. The pairs' radius-only constants are computed on the host
  (:func:`scales_on_host`): the JKR contact radius a0 takes a cube root, and libdevice's
  ``cbrt`` is not libm's, so device constants would differ from the CPU's in the last bit.
"""
from __future__ import annotations

import numpy as np
from numba import cuda

from turbagg.particles.contact.compose import pair_scales
from turbagg.particles.history import carry_rows, match_keys, merge_history
from turbagg.particles.neighbors import NeighborList, cell_of, list_geometry, scan_all_row, scan_row
from turbagg.particles.records import PairArrays, pair_list

from .cuda_launch import THREADS, blocks as _blocks, device_function

__all__ = ["cell_sort", "build_neighbor_list", "scales_on_host", "rebuild_pairs", "KERNELS"]

_scan_row, _scan_all_row = device_function(scan_row), device_function(scan_all_row)


def _cells(x, box, nc, cell):
    p = cuda.grid(1)
    if p < x.shape[0]:
        cell[p] = cell_of(x[p, 0], x[p, 1], x[p, 2], box, nc)


def _scan_cells(lists, box, reach, nc, fill, counts):
    x, radius, cell, start, order, row_ptr, pj = lists
    i = cuda.grid(1)
    if i < x.shape[0]:
        cnt = _scan_row(i, x, radius, box, reach, nc, cell, start, order, row_ptr, pj, fill)
        if not fill:
            counts[i] = cnt


def _scan_all(lists, box, reach, fill, counts):
    x, radius, row_ptr, pj = lists
    i = cuda.grid(1)
    if i < x.shape[0]:
        cnt = _scan_all_row(i, x, radius, box, reach, row_ptr, pj, fill)
        if not fill:
            counts[i] = cnt


#: The Python functions of the kernels (the tests compile each to PTX).
KERNELS = {"cells": _cells, "scan_cells": _scan_cells, "scan_all": _scan_all}
_CELLS, _SCAN_CELLS, _SCAN_ALL = (cuda.jit(KERNELS[k]) for k in KERNELS)


def cell_sort(xp, x, box: float, nc: int):
    """(cell, order, start) of the points ``x`` (M, 3) in [0, box)^3 on the nc^3 cell grid:
    each point's cell (M,), the points sorted by cell, ascending within a cell (M,), and the
    offset of each cell's points in ``order`` (nc^3 + 1,)."""
    m = x.shape[0]
    cell = xp.empty(m, dtype=xp.int64)
    _CELLS[_blocks(m), THREADS](x, box, nc, cell)
    order = xp.argsort(cell, kind="stable")
    start = xp.zeros(nc ** 3 + 1, dtype=xp.int64)
    start[1:] = xp.cumsum(xp.bincount(cell, minlength=nc ** 3))
    return cell, order, start


def build_neighbor_list(xp, x, radius, box: float, gap: float, skin: float) -> NeighborList:
    """:func:`turbagg.particles.neighbors.build_neighbor_list` on the device arrays ``x`` (N, 3)
    and ``radius`` (N,) of the library ``xp``: a NeighborList of ``xp`` arrays."""
    n = x.shape[0]
    reach, nc = list_geometry(n, float(radius.max()) if n else 0.0, box, gap, skin)
    counts = xp.zeros(n, dtype=xp.int64)
    row_ptr = xp.zeros(n + 1, dtype=xp.int64)
    if nc >= 3:
        cell, order, start = cell_sort(xp, x, box, nc)

        def scan(pj, fill):
            _SCAN_CELLS[_blocks(n), THREADS]((x, radius, cell, start, order, row_ptr, pj), box, reach, nc, fill,
                                             counts)
    else:
        def scan(pj, fill):
            _SCAN_ALL[_blocks(n), THREADS]((x, radius, row_ptr, pj), box, reach, fill, counts)
    scan(xp.empty(0, dtype=xp.int64), False)
    row_ptr[1:] = xp.cumsum(counts)
    pj = xp.empty(int(row_ptr[-1]), dtype=xp.int64)
    scan(pj, True)
    pi = xp.searchsorted(row_ptr[1:], xp.arange(pj.shape[0], dtype=xp.int64), side="right")  # the row of each pair
    col_pair = xp.argsort(pj, kind="stable")
    col_ptr = xp.zeros(n + 1, dtype=xp.int64)
    if pj.shape[0]:  # CuPy's bincount refuses an empty input
        col_ptr[1:] = xp.cumsum(xp.bincount(pj, minlength=n))
    return NeighborList(pi, pj, pi * n + pj, row_ptr, col_ptr, col_pair, x.copy(), float(gap), float(skin), nc)


def scales_on_host(radius, params, to_host, to_device):
    """``scales_of(pi, pj)``: the (P, 4) radius-only constants of the device pairs (pi, pj),
    computed on the host by :func:`~turbagg.particles.contact.compose.pair_scales` from the host
    radii ``radius`` and the law's ``params``, and copied to the device (module docstring)."""

    def scales_of(pi, pj):
        out = np.empty((pi.shape[0], 4))
        pair_scales(radius, to_host(pi), to_host(pj), params, out)
        return to_device(out)

    return scales_of


def rebuild_pairs(xp, x, radius, box: float, gap: float, skin: float, nlist: NeighborList, pa: PairArrays,
                  scales_of):
    """The rebuild of :func:`turbagg.particles.contacts.rebuild` on the device: the list for the
    positions ``x`` and radii ``radius`` (device arrays) with the contact set's ``gap`` and
    ``skin``, replacing ``nlist``, and the PairArrays on it. The history, f_pair, ti_pair and
    tj_pair of the pairs in both lists are carried by key (new pairs start at zero), the
    scales come from ``scales_of`` (:func:`scales_on_host`), and force and torque are
    ``pa``'s. Returns (new list, its PairList, the new PairArrays); raises ValueError if a
    bonded pair left the list (as on the CPU)."""
    new = build_neighbor_list(xp, x, radius, box, gap, skin)
    hist = merge_history(nlist.keys, pa.hist, new.keys, xp)
    pos, found = match_keys(nlist.keys, new.keys, xp)
    f_pair, ti_pair, tj_pair = (carry_rows(a, pos, found, new.n_pairs, xp)
                                for a in (pa.f_pair, pa.ti_pair, pa.tj_pair))
    arrays = PairArrays(pa.params, hist, scales_of(new.pi, new.pj), f_pair, ti_pair, tj_pair, pa.force, pa.torque)
    return new, pair_list(new), arrays
