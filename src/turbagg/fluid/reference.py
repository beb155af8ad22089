"""Plain NumPy twins of the numba kernels in :mod:`turbagg.fluid.kernels`.

Same arguments, same expressions, vectorised over whole arrays; used by the tests (kernel ==
reference to round-off, both dtypes) and as readable documentation of what the fused kernels
compute.  Not used in the time loop.
"""
from __future__ import annotations

import numpy as np


def _mask(md):
    kx, ky, kz, keep_x, keep_y, nz_keep = md
    keep_z = np.arange(kz.shape[0]) < nz_keep
    return keep_x[:, None, None] & keep_y[None, :, None] & keep_z[None, None, :]


def build_inverse_inputs(u_hat, md, nz_end, iu, out):
    """out[0:3] = mask u_hat, out[3:6] = mask (i k x u_hat), for l < nz_end only."""
    m = _mask(md)
    kx, ky, kz = md.kx, md.ky, md.kz
    KX, KY, KZ = kx[:, None, None], ky[None, :, None], kz[None, None, :]
    ux, uy, uz = u_hat
    full = [ux, uy, uz, iu * (KY * uz - KZ * uy), iu * (KZ * ux - KX * uz),
            iu * (KX * uy - KY * ux)]
    for c in range(6):
        out[c, :, :, :nz_end] = np.where(m, full[c], 0)[:, :, :nz_end]


def cross_product(uw, out):
    """out = u x omega with u = uw[0:3], omega = uw[3:6]."""
    ux, uy, uz, wx, wy, wz = uw
    out[0] = uy * wz - uz * wy
    out[1] = uz * wx - ux * wz
    out[2] = ux * wy - uy * wx


def spectral_update(u_hat, f_raw, rhs_prev, fp_hat, has_fp, first, md, fac, c_force, kf2):
    """Eq. 15 update in place; see kernels.spectral_update for the expressions."""
    m = _mask(md)
    kx, ky, kz = md.kx, md.ky, md.kz
    ex, ey, ez, scale, dt, dt_ab1, dt_ab2 = fac
    KX, KY, KZ = kx[:, None, None], ky[None, :, None], kz[None, None, :]
    k2 = KX * KX + KY * KY + KZ * KZ
    e = (ex[:, None, None] * ey[None, :, None]) * ez[None, None, :]
    f = scale * f_raw
    f[:, 0, 0, 0] = 0 * f[:, 0, 0, 0]
    low = (k2 > 0) & (k2 < kf2)
    f = np.where(low, f + c_force * u_hat, f)
    k2s = np.where(k2 == 0, np.ones_like(k2), k2)
    s = (KX * f[0] + KY * f[1] + KZ * f[2]) / k2s
    s = np.where(k2 == 0, 0 * s, s)
    f = np.stack([f[0] - KX * s, f[1] - KY * s, f[2] - KZ * s])
    if first:
        new = e * u_hat + (dt * e) * f
    else:
        new = e * u_hat + (dt_ab1 * e) * f - (dt_ab2 * e * e) * rhs_prev
    if has_fp:
        p = fp_hat
        sp = (KX * p[0] + KY * p[1] + KZ * p[2]) / k2s
        sp = np.where(k2 == 0, 0 * sp, sp)
        p = np.stack([p[0] - KX * sp, p[1] - KY * sp, p[2] - KZ * sp])
        new = new + (dt * e) * p
    u_hat[...] = np.where(m, new, e * u_hat)
    rhs_prev[...] = np.where(m, f, rhs_prev)


def low_mode_energy(u_hat, md, weight_z, kf2):
    """E_low = 1/2 sum_{retained, 0 < k^2 < kf2} w |u_hat|^2 (float64)."""
    m = _mask(md)
    kx, ky, kz = md.kx, md.ky, md.kz
    KX, KY, KZ = kx[:, None, None], ky[None, :, None], kz[None, None, :]
    k2 = KX * KX + KY * KY + KZ * KZ
    sel = m & (k2 > 0) & (k2 < kf2)
    a = u_hat.astype(np.complex128)
    e2 = (a.real ** 2 + a.imag ** 2).sum(axis=0)
    w = np.broadcast_to(weight_z.astype(np.float64)[None, None, :], e2.shape)
    return 0.5 * float((w * e2)[sel].sum())


def max_abs_sum(u):
    """max over the grid of |u_x| + |u_y| + |u_z| (float64)."""
    return float(np.abs(u.astype(np.float64)).sum(axis=0).max())
