"""The CUDA lowering of the coupling's per-particle work, the first pieces of the coupled step
on the GPU, one thread per particle:

* :func:`locate`: the stencil's base nodes and 1-D weights (the point functions of
  :mod:`turbagg.coupling.stencil`: :func:`~turbagg.coupling.stencil.locate_axis` and the
  stencil's ``weights``), for the interpolation and the spreading stencils alike;
* :func:`gather`, :func:`gather6_node_major`: the interpolation sums
  (:func:`turbagg.coupling.kernels.gather_one`, :func:`~turbagg.coupling.kernels.gather6_one`),
  the same terms in the same order as on the CPU (no visiting order is needed on the GPU);
* :func:`fluid_forces_kernel`: the fluid force and torque
  (:func:`turbagg.coupling.forces.fluid_load_one`, the CPU kernel's body:
  :func:`~turbagg.coupling.forces.fluid_load`, eqs. 6-8 with Saffman and Magnus lift);
* :func:`substep_mask`: the multiple-time-step selection, one thread per listed pair
  (:func:`turbagg.coupling.mts.pair_selection`); both endpoints of an active pair write 1 to
  the mask (equal writes, so no race matters) and the two counts are integer atomic additions
  (exact, so the result does not depend on their order);
* :func:`make_local_volume_fraction`: the local volume fraction phi: the particles sorted by
  cell (:func:`turbagg.backends.cuda_neighbors.cell_sort`), and one thread per
  particle summing its 27 cells (:func:`~turbagg.coupling.volume_fraction.phi_one`) in the
  CPU's order: the same bits;
* :func:`make_spread_add`: the spreading of point forces onto the grid (eq. 19), deterministic
  without atomic additions: the particles are sorted (stably) by their stencil's base node, and
  one thread per grid node sums, in a fixed order, the terms
  (:func:`turbagg.coupling.kernels.spread_term`) of the particles whose stencils cover it,
  then adds the sum to the node. The CPU adds the same terms particle by particle, so the two
  agree to round-off (a few units in the last place of each node); the GPU result does not
  depend on the launch (a repeat gives the same bits), and within a node the particles are
  summed in index order, so a run is reproducible.

:func:`coupling_kernels` gives the coupled stepper (:mod:`turbagg.coupling.stepper`) these
kernels with the signatures of the CPU functions on device arrays, grid and particle arrays
alike; they copy nothing. The particle state stays on the host between the DEM's calls for now
(:mod:`turbagg.backends.cuda_dem`): the stepper copies it up once per particle step.
"""
from __future__ import annotations

import numpy as np
from numba import cuda

from turbagg.coupling.forces import fluid_load_one
from turbagg.coupling.kernels import gather6_one, gather_one, spread_term
from turbagg.coupling.mts import pair_selection
from turbagg.coupling.stencil import check_positions, locate_axis
from turbagg.coupling.volume_fraction import R_PHI_FACTOR, cell_images, cells_per_side, check_inputs, phi_one
from turbagg.fluid.grid import BOX_LENGTH

from .cuda_launch import BLOCK, THREADS, blocks as _blocks, blocks3, device_function as _device
from .cuda_neighbors import cell_sort

__all__ = ["locate", "gather", "gather6_node_major", "fluid_forces_kernel", "substep_mask",
           "make_local_volume_fraction", "make_spread_add", "coupling_kernels"]

_gather_one, _gather6_one = _device(gather_one), _device(gather6_one)
_fluid_load_one = _device(fluid_load_one)


def _fluid_forces(u, vorticity, v, omega, diameter, phi, model, force, moment):
    p = cuda.grid(1)
    if p >= u.shape[0]:
        return
    _fluid_load_one(u, vorticity, v, omega, diameter, phi, model, p, force, moment)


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


def _phi(by_cell, box, nc, images, phi):
    xs, r3, r_phi, order, cell, start = by_cell
    qi = cuda.grid(1)
    if qi < order.shape[0]:
        i = order[qi]
        phi[i] = phi_one(qi, i, xs, r3, r_phi, box, nc, cell, start, images)


def _spread_nodes(by_base, force, scale, grid):
    order, start, base, w = by_base
    l, j, i = cuda.grid(3)
    n0, n1, n2 = grid.shape[1], grid.shape[2], grid.shape[3]
    if i >= n0 or j >= n1 or l >= n2:
        return
    width = w.shape[2]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for a in range(width):
        bx = i - a
        if bx < 0:
            bx += n0
        for b in range(width):
            by = j - b
            if by < 0:
                by += n1
            for g in range(width):
                bz = l - g
                if bz < 0:
                    bz += n2
                cell = (bx * n1 + by) * n2 + bz
                for q in range(start[cell], start[cell + 1]):
                    p = order[q]
                    wab = w[p, 0, a] * w[p, 1, b]
                    wg = w[p, 2, g]
                    s0 += spread_term(scale * force[p, 0], wab, wg)
                    s1 += spread_term(scale * force[p, 1], wab, wg)
                    s2 += spread_term(scale * force[p, 2], wab, wg)
    grid[0, i, j, l] += s0
    grid[1, i, j, l] += s1
    grid[2, i, j, l] += s2


#: The Python functions of the kernels (the tests compile each to PTX).
KERNELS = {"fluid_forces": _fluid_forces, "gather": _gather, "gather6_node_major": _gather6,
           "substep_mask": _substep_mask, "phi": _phi, "spread_nodes": _spread_nodes}
_FLUID_FORCES, _GATHER, _GATHER6, _SUBSTEP_MASK, _PHI, _SPREAD = (cuda.jit(KERNELS[k]) for k in KERNELS)
_LOCATE: dict = {}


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
        cell, order, start = cell_sort(xp, x, box, nc)
        r = radius[order]
        by_cell = (xp.ascontiguousarray(x[order]), r * r * r, r_phi, order, cell, start)
        _PHI[_blocks(m), THREADS](by_cell, box, nc, cell_images(nc), phi)
        return phi

    return local_volume_fraction


def make_spread_add(xp):
    """:func:`turbagg.coupling.spreading.spread_add` on the arrays of the library ``xp``
    (module docstring): ``spread_add(grid, x, force, kernel="roma", scale=1.0)`` adds
    ``scale F_n delta_h(x_node - X_n)`` to ``grid`` (3, N, N, N) float64 and returns it."""
    from turbagg.coupling.spreading import get_kernel

    def spread_add(grid, x, force, kernel: str = "roma", scale: float = 1.0):
        st = get_kernel(kernel)
        n = grid.shape[1]
        m = x.shape[0]
        if m == 0:  # nothing to spread (and CuPy's bincount refuses an empty input)
            return grid
        base = xp.empty((m, 3), dtype=xp.int64)
        w = xp.empty((m, 3, st.width))
        locate(x, n, st, base, w)
        key = (base[:, 0] * n + base[:, 1]) * n + base[:, 2]
        order = xp.argsort(key, kind="stable")
        start = xp.zeros(n ** 3 + 1, dtype=xp.int64)
        start[1:] = xp.cumsum(xp.bincount(key, minlength=n ** 3))
        s = float(scale) / (BOX_LENGTH / n) ** 3
        _SPREAD[blocks3(n, n, n), BLOCK]((order, start, base, w), xp.ascontiguousarray(force), s, grid)
        return grid

    return spread_add


def coupling_kernels(entry):
    """The :class:`~turbagg.backends.CouplingKernels` of the cuda entry ``entry``, with the
    signatures of the CPU functions on the entry's arrays: the grid fields, the particle
    arrays and the results all live on the device, and nothing is copied (the coupled stepper
    copies the particle state up once per particle step, :mod:`turbagg.coupling.stepper`). The
    inputs are checked on the device by the CPU's own checks, given the array library.
    ``flow_at_particles`` (snapshots) returns NumPy arrays, as on the CPU."""
    from functools import partial

    from turbagg.backends import CouplingKernels
    from turbagg.coupling import interpolation
    from turbagg.coupling.forces import check_force_inputs

    xp, down = entry.xp(), entry.to_host
    phi_on_device, spread_on_device = make_local_volume_fraction(xp), make_spread_add(xp)

    def interpolate(fields, x, scheme, out=None):
        st = interpolation.get_scheme(scheme)
        interpolation.check_fields(fields)
        x = check_positions(x, xp)
        n, m, nc = fields.shape[1], x.shape[0], fields.shape[0]
        out = interpolation.check_out(out, m, nc, xp)
        base, w = xp.empty((m, 3), dtype=xp.int64), xp.empty((m, 3, st.width))
        locate(x, n, st, base, w)
        nm = xp.moveaxis(fields, 0, -1)
        if nc == 6 and nm.flags.c_contiguous:  # the stepper's [u; omega]
            gather6_node_major(nm, base, w, out)
        else:  # component-major memory (a copy for other layouts: snapshots, not the step)
            gather(xp.ascontiguousarray(fields), base, w, out)
        return out

    def interpolate_to_host(fields, x, scheme):
        return down(interpolate(fields, x, scheme))

    def fluid_forces(params, u, vorticity, v, omega, diameter, phi=None, force=None, moment=None):
        u, vorticity, v, omega, diameter, phi, force, moment = check_force_inputs(
            params, u, vorticity, v, omega, diameter, phi, force, moment, xp)
        fluid_forces_kernel(u, vorticity, v, omega, diameter, phi, params.model(), force, moment)
        return force, moment

    def spread_add(grid, x, force, kernel="roma", scale=1.0):
        return spread_on_device(grid, check_positions(x, xp), xp.ascontiguousarray(xp.asarray(force), dtype=xp.float64),
                                kernel, scale)

    def store_pair(phys_a, phys_b, fields_nm, comp):
        fields_nm[..., comp] = phys_a
        fields_nm[..., comp + 1] = phys_b

    def fill_zero(grid):
        grid.fill(0.0)

    return CouplingKernels(
        interpolate=interpolate,
        flow_at_particles=partial(interpolation.flow_at_particles, interpolate=interpolate_to_host,
                                  gradient_row=partial(interpolation.velocity_gradient_row, xp=xp)),
        fluid_forces=fluid_forces,
        local_volume_fraction=phi_on_device, substep_mask=substep_mask, store_pair=store_pair,
        spread_add=spread_add, fill_zero=fill_zero,
    )
