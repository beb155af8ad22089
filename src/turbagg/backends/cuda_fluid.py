"""The CUDA lowering of the spectral step: the point functions of :mod:`turbagg.fluid.points`
in numba-cuda kernels, one thread per Fourier mode or grid point.

Each function here has the signature of its CPU namesake in :mod:`turbagg.fluid.kernels` and
launches one kernel on the arrays it is given (device arrays, e.g. CuPy's, through the CUDA
array interface; NumPy arrays in numba's CUDA simulator). The point functions are ``njit``
functions that numba-cuda compiles for the device when a kernel calls them, so the formulas
exist once; the spectral update calls the CPU kernel's body for one mode
(:func:`turbagg.fluid.kernels.update_mode`). Per mode the arithmetic is that of the CPU
kernel: in the simulator the results are the same bits; on a device they agree to round-off
(the CUDA compiler may contract a multiply and an add into one fused multiply-add).

Thread layout: ``cuda.grid(3)`` gives (l, j, i), l (the contiguous axis) fastest, so a warp
reads consecutive memory. The two reductions run one thread per row and finish on the host:
``low_mode_energy`` sums the row partials in a fixed order (deterministic; it groups the sum
by row where the CPU kernel runs one accumulator, so the two agree to round-off), and
``max_abs_sum`` takes the largest row maximum (exact).
"""
from __future__ import annotations

import numpy as np
from numba import cuda

from turbagg.fluid.kernels import update_mode
from turbagg.fluid.points import abs_sum_point, curl_mode, lamb_point, mode_energy2

from .cuda_launch import BLOCK, blocks3 as _blocks, device_function as _device

__all__ = ["build_inverse_inputs", "cross_product", "spectral_update", "low_mode_energy", "max_abs_sum",
           "KERNELS"]


_update_mode = _device(update_mode)


def _inverse_inputs_kernel(u_hat, md, nz_end, iu, out):
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    l, j, i = cuda.grid(3)
    if i >= u_hat.shape[1] or j >= u_hat.shape[2] or l >= nz_end:
        return
    if keep_x[i] and keep_y[j] and l < nz_keep:
        ux = u_hat[0, i, j, l]
        uy = u_hat[1, i, j, l]
        uz = u_hat[2, i, j, l]
        out[0, i, j, l] = ux
        out[1, i, j, l] = uy
        out[2, i, j, l] = uz
        wx, wy, wz = curl_mode(kx[i], ky[j], kz[l], iu, ux, uy, uz)
        out[3, i, j, l] = wx
        out[4, i, j, l] = wy
        out[5, i, j, l] = wz
    else:
        for c in range(6):
            out[c, i, j, l] = 0


def _cross_product_kernel(uw, out):
    l, j, i = cuda.grid(3)
    if i >= uw.shape[1] or j >= uw.shape[2] or l >= uw.shape[3]:
        return
    lx, ly, lz = lamb_point(uw[0, i, j, l], uw[1, i, j, l], uw[2, i, j, l], uw[3, i, j, l], uw[4, i, j, l],
                            uw[5, i, j, l])
    out[0, i, j, l] = lx
    out[1, i, j, l] = ly
    out[2, i, j, l] = lz


def _spectral_update_kernel(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, md, fac, c_force, kf2):
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    ex, ey, ez = fac[0], fac[1], fac[2]
    l, j, i = cuda.grid(3)
    if i >= u_hat.shape[1] or j >= u_hat.shape[2] or l >= u_hat.shape[3]:
        return
    exy = ex[i] * ey[j]
    if keep_x[i] and keep_y[j] and l < nz_keep:
        _update_mode(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, i, j, l, kx[i], ky[j], kz[l], exy * ez[l], fac,
                     c_force, kf2)
    else:
        for c in range(3):
            v = u_hat[c, i, j, l]
            if v != 0:  # as on the CPU: no write where the discarded mode is already zero
                u_hat[c, i, j, l] = (exy * ez[l]) * v


def _low_mode_energy_kernel(u_hat, md, weight_z, kf2, partial):
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    i = cuda.grid(1)
    if i >= u_hat.shape[1]:
        return
    acc = 0.0
    kxi = kx[i]
    if keep_x[i] and kxi * kxi < kf2:
        for j in range(u_hat.shape[2]):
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
    partial[i] = acc


def _max_abs_sum_kernel(u, partial):
    j, i = cuda.grid(2)
    n0, n1 = u.shape[1], u.shape[2]
    if i >= n0 or j >= n1:
        return
    m = 0.0
    for l in range(u.shape[3]):
        s = abs_sum_point(u[0, i, j, l], u[1, i, j, l], u[2, i, j, l])
        if s > m:
            m = s
    partial[i * n1 + j] = m


#: Kernel name → its Python function (compiled by :func:`cuda.jit` below; the tests compile
#: each to PTX for a real device too).
KERNELS = {"build_inverse_inputs": _inverse_inputs_kernel, "cross_product": _cross_product_kernel,
           "spectral_update": _spectral_update_kernel, "low_mode_energy": _low_mode_energy_kernel,
           "max_abs_sum": _max_abs_sum_kernel}
_JIT = {name: cuda.jit(fn) for name, fn in KERNELS.items()}


def build_inverse_inputs(u_hat, md, nz_end, iu, out):
    """See :func:`turbagg.fluid.kernels.build_inverse_inputs`."""
    _JIT["build_inverse_inputs"][_blocks(nz_end, u_hat.shape[2], u_hat.shape[1]), BLOCK](u_hat, md, nz_end, iu, out)


def cross_product(uw, out):
    """See :func:`turbagg.fluid.kernels.cross_product`."""
    _JIT["cross_product"][_blocks(uw.shape[3], uw.shape[2], uw.shape[1]), BLOCK](uw, out)


def spectral_update(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, md, fac, c_force, kf2):
    """See :func:`turbagg.fluid.kernels.spectral_update`."""
    _JIT["spectral_update"][_blocks(u_hat.shape[3], u_hat.shape[2], u_hat.shape[1]), BLOCK](
        u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, md, fac, c_force, kf2)


def low_mode_energy(u_hat, md, weight_z, kf2):
    """See :func:`turbagg.fluid.kernels.low_mode_energy` (row partials summed on the host in
    row order: float64, deterministic, equal to the CPU value to round-off)."""
    n0 = u_hat.shape[1]
    partial = cuda.device_array(n0, dtype=np.float64)
    _JIT["low_mode_energy"][-(-n0 // 64), 64](u_hat, md, weight_z, kf2, partial)
    acc = 0.0
    for v in partial.copy_to_host():
        acc += float(v)
    return 0.5 * acc


def max_abs_sum(u):
    """See :func:`turbagg.fluid.kernels.max_abs_sum` (exact: a maximum of row maxima)."""
    n0, n1 = u.shape[1], u.shape[2]
    partial = cuda.device_array(n0 * n1, dtype=np.float64)
    _JIT["max_abs_sum"][(-(-n1 // 32), n0), (32, 1)](u, partial)
    return float(partial.copy_to_host().max())
