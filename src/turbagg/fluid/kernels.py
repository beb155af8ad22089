"""Fused numba kernels for the hot path of one fluid step (one memory pass each): the CPU
lowering of the point functions of :mod:`turbagg.fluid.points` (the CUDA lowering of the same
functions is :mod:`turbagg.backends.cuda_fluid`).

Each kernel has a plain NumPy twin of the same expressions in :mod:`turbagg.fluid.reference`
(tests/unit/test_fluid_kernels.py checks they agree for both dtypes).  All kernels are
``parallel=True`` with ``prange`` over the outermost spatial axis only; every iteration writes
its own slab, so there are no races, and no kernel reduces across threads (results do not depend
on the thread count).  No ``fastmath``: operation order is fixed, so a step is bit-reproducible.

Conventions: spectral arrays ``(c, N, N, N//2+1)`` in the normalisation ``u_hat = FFT(u)/N^3``;
the records ``md`` (:class:`~turbagg.fluid.records.Modes`) and ``fac``
(:class:`~turbagg.fluid.records.StepFactors`) hold the grid's and the step's constants:
``kx, ky, kz`` 1-D integer-valued wavenumbers of the real dtype; the dealias mask is separable,
``keep_x[i] & keep_y[j] & (l < nz_keep)`` (both rules keep a prefix of kz, see grid.py);
the viscous integrating factor is separable too:
``exp(-nu k^2 dt) = ex[i] * ey[j] * ez[l]`` with ``ex = exp(-nu kx^2 dt)`` etc., so no 3-D
factor array is read (memory traffic is what limits these kernels).  Scalars arrive already
cast to the real dtype so float32 runs stay in float32 arithmetic.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .points import (abs_sum_point, advance_mode, curl_mode, lamb_point, mode_energy2,
                     particle_force_mode, project_mode, rhs_mode)


@njit(parallel=True, cache=True)
def build_inverse_inputs(u_hat, md, nz_end, iu, out):
    """Dealiased velocity and vorticity spectra, the six c2r inputs, in one pass.

    out[0:3] = mask * u_hat;  out[3:6] = mask * (i k x u_hat)   (omega_hat = i k x u_hat),
    written for ``l < nz_end`` only (``nz_end >= nz_keep``); ``iu`` is the imaginary unit in the
    complex dtype.  Discarded modes with ``l < nz_end`` are written as 0 because the inverse
    transforms overwrite them; entries ``l >= nz_end`` are left alone (the pruned transforms
    preserve them, so they stay zero from one step to the next, see fft.py).
    """
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    n0, n1 = u_hat.shape[1], u_hat.shape[2]
    for i in prange(n0):
        kxi = kx[i]
        for j in range(n1):
            kyj = ky[j]
            if keep_x[i] and keep_y[j]:
                for l in range(nz_keep):
                    kzl = kz[l]
                    ux = u_hat[0, i, j, l]
                    uy = u_hat[1, i, j, l]
                    uz = u_hat[2, i, j, l]
                    out[0, i, j, l] = ux
                    out[1, i, j, l] = uy
                    out[2, i, j, l] = uz
                    wx, wy, wz = curl_mode(kxi, kyj, kzl, iu, ux, uy, uz)
                    out[3, i, j, l] = wx
                    out[4, i, j, l] = wy
                    out[5, i, j, l] = wz
                for c in range(6):
                    for l in range(nz_keep, nz_end):
                        out[c, i, j, l] = 0
            else:
                for c in range(6):
                    for l in range(nz_end):
                        out[c, i, j, l] = 0


@njit(parallel=True, cache=True)
def cross_product(uw, out):
    """Physical-space Lamb vector u x omega, one pass.

    uw : (6, N, N, N) real, ``uw[0:3] = u``, ``uw[3:6] = omega``;  out : (3, N, N, N), distinct
    from ``uw``.
    """
    n0, n1, n2 = uw.shape[1], uw.shape[2], uw.shape[3]
    for i in prange(n0):
        for j in range(n1):
            for l in range(n2):
                lx, ly, lz = lamb_point(uw[0, i, j, l], uw[1, i, j, l], uw[2, i, j, l], uw[3, i, j, l],
                                        uw[4, i, j, l], uw[5, i, j, l])
                out[0, i, j, l] = lx
                out[1, i, j, l] = ly
                out[2, i, j, l] = lz


@njit(cache=True, inline="always")
def update_mode(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, i, j, l, kxi, kyj, kzl, e, fac, c_force, kf2):
    """The update of one retained mode (i, j, l) of :func:`spectral_update`, in place: the body
    of that loop on every backend.  ``kxi, kyj, kzl`` its wavenumbers, ``e`` its viscous factor
    exp(-nu k^2 dt)."""
    scale, dt, dt_ab1, dt_ab2 = fac[3], fac[4], fac[5], fac[6]
    k2 = kxi * kxi + kyj * kyj + kzl * kzl
    ux = u_hat[0, i, j, l]
    uy = u_hat[1, i, j, l]
    uz = u_hat[2, i, j, l]
    fx, fy, fz = rhs_mode(kxi, kyj, kzl, k2, scale * f_raw[0, i, j, l], scale * f_raw[1, i, j, l],
                          scale * f_raw[2, i, j, l], ux, uy, uz, c_force, kf2)
    nx = advance_mode(e, ux, fx, rhs_prev[0, i, j, l], first, dt, dt_ab1, dt_ab2)
    ny = advance_mode(e, uy, fy, rhs_prev[1, i, j, l], first, dt, dt_ab1, dt_ab2)
    nz = advance_mode(e, uz, fz, rhs_prev[2, i, j, l], first, dt, dt_ab1, dt_ab2)
    if has_fp:
        px, py, pz = project_mode(kxi, kyj, kzl, k2, fp_hat[0, i, j, l], fp_hat[1, i, j, l],
                                  fp_hat[2, i, j, l])
        nx = particle_force_mode(e, dt, nx, px)
        ny = particle_force_mode(e, dt, ny, py)
        nz = particle_force_mode(e, dt, nz, pz)
    u_hat[0, i, j, l] = nx
    u_hat[1, i, j, l] = ny
    u_hat[2, i, j, l] = nz
    rhs_prev[0, i, j, l] = fx
    rhs_prev[1, i, j, l] = fy
    rhs_prev[2, i, j, l] = fz


@njit(parallel=True, cache=True)
def spectral_update(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, md, fac, c_force, kf2):
    """The whole spectral update of eq. 15 (Dizaji & Marshall), in place, one pass.

    Per retained mode k (discarded modes only decay: u_hat <- e u_hat, rhs_prev untouched):

        F   = scale * f_raw                      (forward FFT of u x omega, scale = 1/N^3)
        F   = 0                                  at k = 0 (<u x omega> = 0 in a periodic box)
        F  += c_force * u_hat^n                  for 0 < k^2 < kf2 (linear forcing, eq. 18)
        F   = P F,  P = I - k k / k^2             (physics.md [fix]; P = I at k = 0)
        e   = exp(-nu k^2 dt)
        first step:  u_hat = e u_hat + (dt e) F                                 (Euler + IF)
        otherwise:   u_hat = e u_hat + (dt_ab1 e) F - (dt_ab2 e e) rhs_prev      (AB2 + IF)
        if has_fp:   u_hat += (dt e) P fp_hat    (own Euler weight, not AB2-extrapolated)
        rhs_prev = F

    with dt_ab1 = 3/2 dt, dt_ab2 = 1/2 dt.  ``fp_hat`` is only read when ``has_fp``.
    """
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    ex, ey, ez = fac[0], fac[1], fac[2]
    n0, n1, n2 = u_hat.shape[1], u_hat.shape[2], u_hat.shape[3]
    for i in prange(n0):
        kxi = kx[i]
        for j in range(n1):
            kyj = ky[j]
            exy = ex[i] * ey[j]
            if keep_x[i] and keep_y[j]:
                lo = nz_keep
                for l in range(nz_keep):
                    update_mode(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, i, j, l, kxi, kyj, kz[l],
                                exy * ez[l], fac, c_force, kf2)
            else:
                lo = 0
            for c in range(3):
                for l in range(lo, n2):
                    v = u_hat[c, i, j, l]
                    if v != 0:  # skip the write where the discarded mode is already zero
                        u_hat[c, i, j, l] = (exy * ez[l]) * v


@njit(cache=True)
def low_mode_energy(u_hat, md, weight_z, kf2):
    """E_low = 1/2 sum_{retained, 0 < k^2 < kf2} w |u_hat|^2  (eq. 18 with physics.md's fix).

    Serial (fixed summation order, float64 accumulator) so the forcing coefficient, which feeds
    the state, is independent of the thread count.  Visits only the low-k corners.
    """
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    n0, n1 = u_hat.shape[1], u_hat.shape[2]
    acc = 0.0
    for i in range(n0):
        kxi = kx[i]
        if not keep_x[i] or kxi * kxi >= kf2:
            continue
        for j in range(n1):
            kyj = ky[j]
            if not keep_y[j] or kxi * kxi + kyj * kyj >= kf2:
                continue
            for l in range(nz_keep):
                kzl = kz[l]
                k2 = kxi * kxi + kyj * kyj + kzl * kzl
                if k2 >= kf2:
                    break
                if k2 > 0:
                    acc += np.float64(weight_z[l]) * mode_energy2(u_hat[0, i, j, l], u_hat[1, i, j, l],
                                                                  u_hat[2, i, j, l])
    return 0.5 * acc


@njit(parallel=True, cache=True)
def max_abs_sum(u):
    """max over the grid of |u_x| + |u_y| + |u_z| (for the CFL number), float64."""
    n0, n1, n2 = u.shape[1], u.shape[2], u.shape[3]
    best = np.zeros(n0)
    for i in prange(n0):
        m = 0.0
        for j in range(n1):
            for l in range(n2):
                s = abs_sum_point(u[0, i, j, l], u[1, i, j, l], u[2, i, j, l])
                if s > m:
                    m = s
        best[i] = m
    return best.max()

