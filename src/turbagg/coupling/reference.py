"""Plain NumPy twins of the numba kernels of :mod:`turbagg.coupling` (design rule 6).

Same arguments, same expressions and, where it matters for round-off, the same summation
order; vectorised over particles.  Used by the tests and as readable documentation; not used
in the time loop.
"""
from __future__ import annotations

import numpy as np

from turbagg.fluid.grid import BOX_LENGTH



# --- stencils (twins of stencil.locate_* and their 1-D weights) -------------------------------
def weights_linear(t):
    return np.stack([1.0 - t, t], axis=-1)


def weights_lagrange4(t):
    tm1, tm2, tp1 = t - 1.0, t - 2.0, t + 1.0
    return np.stack([-(t * tm1 * tm2) / 6.0, (tp1 * tm1 * tm2) / 2.0,
                     -(tp1 * t * tm2) / 2.0, (tp1 * t * tm1) / 6.0], axis=-1)


def roma_phi(r):
    a = np.abs(r)
    inner = (1.0 + np.sqrt(np.maximum(1.0 - 3.0 * a * a, 0.0))) / 3.0
    q = 1.0 - a
    outer = (5.0 - 3.0 * a - np.sqrt(np.maximum(1.0 - 3.0 * q * q, 0.0))) / 6.0
    return np.where(a <= 0.5, inner, np.where(a <= 1.5, outer, 0.0))


def weights_roma3(t):
    return np.stack([roma_phi(-1.0 - t), roma_phi(-t), roma_phi(1.0 - t)], axis=-1)


def weights_uniform3(t):
    return np.full(np.shape(t) + (3,), 1.0 / 3.0)


# name -> (shift, half, weights); keys as the tables in interpolation.py / spreading.py
STENCILS = {
    "trilinear": (0.0, 0, weights_linear),
    "lagrange4": (0.0, 1, weights_lagrange4),
    "roma": (0.5, 1, weights_roma3),
    "uniform": (0.5, 1, weights_uniform3),
}


def locate(x, n, name):
    """(base (M, 3) int64, w (M, 3, P)) as stencil.locate for the stencil ``name``."""
    shift, half, weights = STENCILS[name]
    s = x * (n / BOX_LENGTH)
    i_c = np.floor(s + shift)
    t = s - i_c
    base = np.mod(i_c.astype(np.int64) - half, n)
    return base, weights(t)


# --- stencil gather / scatter (twins of kernels.gather, kernels.scatter_serial) ---------------
def _nodes(base, width, n):
    """Per-axis node indices (M, 3, P) = (base + a) mod N."""
    return np.mod(base[:, :, None] + np.arange(width)[None, None, :], n)


def gather(fields, base, w, out):
    """out[p, c] = sum_{a,b,g} ((w[p,0,a] w[p,1,b]) w[p,2,g]) fields[c, node(a,b,g)]."""
    nc, n = fields.shape[0], fields.shape[1]
    width = w.shape[2]
    idx = _nodes(base, width, n)
    acc = np.zeros((nc, base.shape[0]))
    for a in range(width):
        wa = w[:, 0, a]
        for b in range(width):
            wab = wa * w[:, 1, b]
            for g in range(width):
                acc += (wab * w[:, 2, g]) * fields[:, idx[:, 0, a], idx[:, 1, b], idx[:, 2, g]]
    out[...] = acc.T


def scatter_serial(grid, base, w, force, scale):
    """grid[c, node] += (scale force[p, c]) ((w_x w_y) w_z), accumulated in particle order."""
    if not grid.flags.c_contiguous:
        raise ValueError("grid must be C-contiguous")
    nc, n = grid.shape[0], grid.shape[1]
    width = w.shape[2]
    m = base.shape[0]
    idx = _nodes(base, width, n)
    # weights and flat node indices ordered (p, a, b, g), as the serial loop visits them
    w3 = (w[:, 0, :, None, None] * w[:, 1, None, :, None]) * w[:, 2, None, None, :]
    flat = ((idx[:, 0, :, None, None] * n + idx[:, 1, None, :, None]) * n
            + idx[:, 2, None, None, :]).reshape(m, -1)
    for c in range(nc):
        fc = scale * force[:, c]
        vals = (fc[:, None] * w3.reshape(m, -1)).ravel()
        np.add.at(grid[c].reshape(-1), flat.ravel(), vals)


# --- fluid forces (twin of forces.fluid_forces_kernel) -----------------------------------------
def di_felice_zeta(re_p):
    re_p = np.asarray(re_p, dtype=np.float64)
    with np.errstate(divide="ignore"):
        q = 1.5 - np.log10(np.where(re_p > 0.0, re_p, 1.0))
    return np.where(re_p > 0.0, 3.7 - 0.65 * np.exp(-0.5 * q * q), 3.7)


def crowding_factor(phi, re_p):
    return (1.0 - phi) ** (1.0 - di_felice_zeta(re_p))


def fluid_forces(u, vorticity, v, omega, diameter, phi, model, force, moment):
    """Same arguments and outputs as forces.fluid_forces_kernel, vectorised."""
    mu, rho_f, drag, crowding, torque, saffman, magnus = model
    nu = mu / rho_f
    d = diameter[:, None]
    s = u - v
    rel = omega - 0.5 * vorticity
    f_tot = np.zeros_like(u)
    if drag:
        f = np.ones(u.shape[0])
        if crowding:
            re_p = np.sqrt((s * s).sum(axis=1)) * diameter / nu
            f = crowding_factor(phi, re_p)
        f_tot += (3.0 * np.pi * mu * d * f[:, None]) * s
    if saffman:
        wmag = np.sqrt((vorticity * vorticity).sum(axis=1))
        safe = np.where(wmag > 0.0, wmag, 1.0)
        cs = np.where(wmag > 0.0, 1.615 * np.sqrt(mu * rho_f) * diameter ** 2 / np.sqrt(safe),
                      0.0)
        f_tot += cs[:, None] * np.cross(s, vorticity)
    if magnus:
        f_tot += (np.pi / 8.0 * rho_f * d ** 3) * np.cross(s, rel)
    force[...] = f_tot
    moment[...] = (-np.pi * mu * d ** 3) * rel if torque else 0.0


# --- local volume fraction (twin of volume_fraction.local_volume_fraction) ---------------------
def local_volume_fraction(x, radius, r_phi_factor=4.0, box=BOX_LENGTH):
    """Same result with scipy's periodic k-d tree and NumPy: one query_pairs with the largest
    ball, then each side of each pair kept by the exact minimum-image distance."""
    from scipy.spatial import cKDTree

    from .volume_fraction import check_inputs

    x, radius, r_phi = check_inputs(x, radius, r_phi_factor, box)
    m = x.shape[0]
    phi = np.zeros(m)
    if m < 2:
        return phi
    tree = cKDTree(x, boxsize=box)
    # a hair wider than needed so the tree's own round-off cannot drop a boundary pair
    pairs = tree.query_pairs(r=float(r_phi.max()) * (1.0 + 1e-12), output_type="ndarray")
    if pairs.shape[0] == 0:
        return phi
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    d -= box * np.floor(d / box + 0.5)
    dist2 = (d * d).sum(axis=1)
    r3 = radius**3
    in_i = dist2 <= r_phi[i] ** 2
    in_j = dist2 <= r_phi[j] ** 2
    acc = (np.bincount(i[in_i], weights=r3[j[in_i]], minlength=m)
           + np.bincount(j[in_j], weights=r3[i[in_j]], minlength=m))
    return acc / r_phi**3
