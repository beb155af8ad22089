"""The CUDA lowering of the coupling's per-particle work, the first pieces of the coupled step
on the GPU, one thread per particle:

* :func:`locate`: the stencil's base nodes and 1-D weights (the point functions of
  :mod:`turbagg.coupling.stencil`: :func:`~turbagg.coupling.stencil.locate_axis` and the
  stencil's ``weights``), for the interpolation and the spreading stencils alike;
* :func:`gather`, :func:`gather6_node_major`: the interpolation sums
  (:func:`turbagg.coupling.kernels.gather_one`, :func:`~turbagg.coupling.kernels.gather6_one`),
  the same terms in the same order as on the CPU (no visiting order is needed on the GPU);
* :func:`fluid_forces_kernel`: the fluid force and torque
  (:func:`turbagg.coupling.forces.fluid_load`, eqs. 6-8 with Saffman and Magnus lift);
* :func:`substep_mask`: the multiple-time-step selection, one thread per listed pair
  (:func:`turbagg.coupling.mts.pair_selection`); both endpoints of an active pair write 1 to
  the mask (equal writes, so no race matters) and the two counts are integer atomic additions
  (exact, so the result does not depend on their order);
* :func:`make_local_volume_fraction`: the local volume fraction phi: each particle's cell
  (:func:`turbagg.coupling.volume_fraction.cell_of`), a stable sort by cell in the array
  library (CuPy sorts integer keys with a radix sort, which is stable), and one thread per
  particle summing its 27 cells (:func:`~turbagg.coupling.volume_fraction.phi_one`) in the
  CPU's order: the same bits.

Not yet here (the next step of the GPU work, so the cuda entry still refuses a coupled run):
the hand-over, the spreading of the reaction onto the grid, and the stepper that calls them.
"""
from __future__ import annotations

import numpy as np
from numba import config, cuda

from turbagg.coupling.forces import fluid_load
from turbagg.coupling.kernels import gather6_one, gather_one
from turbagg.coupling.mts import pair_selection
from turbagg.coupling.stencil import locate_axis
from turbagg.coupling.volume_fraction import R_PHI_FACTOR, cell_of, cells_per_side, check_inputs, phi_one
from turbagg.fluid.grid import BOX_LENGTH

__all__ = ["locate", "gather", "gather6_node_major", "fluid_forces_kernel", "substep_mask",
           "make_local_volume_fraction", "THREADS"]

#: Threads per block.
THREADS = 128


def _device(fn):
    """A point function that takes arrays, for a kernel: the ``njit`` function itself on a
    device (numba-cuda compiles it for the device), its Python function in numba's CUDA
    simulator, which hands a kernel its own array wrappers that compiled CPU code cannot take."""
    return fn.py_func if config.ENABLE_CUDASIM else fn


_gather_one, _gather6_one = _device(gather_one), _device(gather6_one)


def _fluid_forces(u, vorticity, v, omega, diameter, phi, model, force, moment):
    p = cuda.grid(1)
    if p >= u.shape[0]:
        return
    f0, f1, f2, m0, m1, m2 = fluid_load((u[p, 0] - v[p, 0], u[p, 1] - v[p, 1], u[p, 2] - v[p, 2]),
                                        (vorticity[p, 0], vorticity[p, 1], vorticity[p, 2]),
                                        (omega[p, 0], omega[p, 1], omega[p, 2]), diameter[p], phi[p], model)
    force[p, 0] = f0
    force[p, 1] = f1
    force[p, 2] = f2
    moment[p, 0] = m0
    moment[p, 1] = m1
    moment[p, 2] = m2


def _locate_body(weights, shift, half):
    def kernel(x, n, base, w):
        p = cuda.grid(1)
        if p >= x.shape[0]:
            return
        inv_dx = n / BOX_LENGTH
        for d in range(3):
            b, t = locate_axis(x[p, d], inv_dx, n, shift, half)
            base[p, d] = b
            weights(t, w, p, d)

    weights = _device(weights)
    return kernel


def _gather(fields, base, w, out):
    p = cuda.grid(1)
    if p < base.shape[0]:
        _gather_one(fields, base, w, p, out)


def _gather6(fields_nm, base, w, out):
    p = cuda.grid(1)
    if p < base.shape[0]:
        _gather6_one(fields_nm, base, w, p, out)


def _substep_mask(pairs, motion, box, dt_p, delta_sep, safety, mask, counts):
    pi, pj, bonded = pairs
    x, v, accel, radius = motion
    k = cuda.grid(1)
    if k >= pi.shape[0]:
        return
    i = pi[k]
    j = pj[k]
    active, late = pair_selection(i, j, bonded[k], x, v, accel, radius, box, dt_p, delta_sep, safety)
    if late:
        cuda.atomic.add(counts, 1, 1)
    if active:
        mask[i] = 1
        mask[j] = 1
        cuda.atomic.add(counts, 0, 1)


def _cells(x, box, nc, cell):
    p = cuda.grid(1)
    if p < x.shape[0]:
        cell[p] = cell_of(x[p, 0], x[p, 1], x[p, 2], box, nc)


def _phi(by_cell, box, nc, phi):
    xs, r3, r_phi, order, cell, start = by_cell
    qi = cuda.grid(1)
    if qi < order.shape[0]:
        i = order[qi]
        phi[i] = phi_one(qi, i, xs, r3, r_phi, box, nc, cell, start)


#: The Python functions of the kernels (the tests compile each to PTX).
KERNELS = {"fluid_forces": _fluid_forces, "gather": _gather, "gather6_node_major": _gather6,
           "substep_mask": _substep_mask, "cells": _cells, "phi": _phi}
_FLUID_FORCES, _GATHER, _GATHER6, _SUBSTEP_MASK, _CELLS, _PHI = (cuda.jit(KERNELS[k]) for k in KERNELS)
_LOCATE: dict = {}


def _blocks(m: int) -> int:
    return max(1, -(-m // THREADS))


def locate(x, n, stencil, base, w):
    """Fill ``base`` (M, 3) int64 and ``w`` (M, 3, P) of the points ``x`` (M, 3) for the
    :class:`~turbagg.coupling.stencil.Stencil` ``stencil`` on the n³ grid (device arrays; see
    :func:`turbagg.coupling.stencil.locate`)."""
    if stencil.name not in _LOCATE:
        _LOCATE[stencil.name] = cuda.jit(_locate_body(stencil.weights, stencil.shift, stencil.half))
    _LOCATE[stencil.name][_blocks(x.shape[0]), THREADS](x, n, base, w)


def gather(fields, base, w, out):
    """See :func:`turbagg.coupling.kernels.gather` (device arrays; no visiting order)."""
    _GATHER[_blocks(base.shape[0]), THREADS](fields, base, w, out)


def gather6_node_major(fields_nm, base, w, out):
    """See :func:`turbagg.coupling.kernels.gather6_node_major` (device arrays)."""
    _GATHER6[_blocks(base.shape[0]), THREADS](fields_nm, base, w, out)


def fluid_forces_kernel(u, vorticity, v, omega, diameter, phi, model, force, moment):
    """See :func:`turbagg.coupling.forces.fluid_forces_kernel` (device arrays)."""
    _FLUID_FORCES[_blocks(u.shape[0]), THREADS](u, vorticity, v, omega, diameter, phi, model, force, moment)


def substep_mask(pi, pj, bonded, x, v, accel, radius, box, dt_p, delta_sep, safety, mask):
    """See :func:`turbagg.coupling.mts.substep_mask` (device arrays; ``mask`` overwritten);
    returns (active pairs, late contacts), read back from the device. The arrays travel to the
    kernel in two tuples (the pairs and the particles' motion), which keeps its argument list
    short and leaves them NumPy arrays in the simulator, where the point function's compiled
    helpers take them."""
    mask[...] = 0
    counts = cuda.to_device(np.zeros(2, dtype=np.int64))
    _SUBSTEP_MASK[_blocks(pi.shape[0]), THREADS]((pi, pj, bonded), (x, v, accel, radius), box, dt_p, delta_sep, safety,
                                                 mask, counts)
    n_active, n_late = counts.copy_to_host()
    return int(n_active), int(n_late)


def make_local_volume_fraction(xp):
    """:func:`turbagg.coupling.volume_fraction.local_volume_fraction` on the arrays of the
    library ``xp`` (module docstring)."""

    def local_volume_fraction(x, radius, r_phi_factor: float = R_PHI_FACTOR, box: float = BOX_LENGTH):
        x, radius, r_phi = check_inputs(x, radius, r_phi_factor, box, xp)
        m = x.shape[0]
        phi = xp.zeros(m)
        if m < 2:
            return phi
        nc = cells_per_side(float(r_phi.max()), m, box)
        cell = xp.empty(m, dtype=xp.int64)
        _CELLS[_blocks(m), THREADS](x, box, nc, cell)
        order = xp.argsort(cell, kind="stable")
        start = xp.zeros(nc ** 3 + 1, dtype=xp.int64)
        start[1:] = xp.cumsum(xp.bincount(cell, minlength=nc ** 3))
        r = radius[order]
        by_cell = (xp.ascontiguousarray(x[order]), r * r * r, r_phi, order, cell, start)
        _PHI[_blocks(m), THREADS](by_cell, box, nc, phi)
        return phi

    return local_volume_fraction
