"""Plain NumPy references of every numba kernel (design rule 6), same expressions, no numba.

Used only by the tests: slow, loop-based where the kernels loop, vectorised elsewhere.
"""
import math

import numpy as np

from .contact.compose import (H_A, H_BONDED, H_XI_R, H_XI_S, H_XI_T, HIST_SIZE, P_E_EFF, P_SURFACE_ENERGY,
                              PARAM_FIELDS)

SIXTH_ROOT = 6.0 ** (1.0 / 3.0)
S_MIN = 6.0 ** (-1.0 / 3.0)
NEWTON_TOL = 1e-14


# -- vector helpers -------------------------------------------------------------------------
def to_tangent_plane(xi, n):
    xi = np.asarray(xi, float)
    mag2 = np.dot(xi, xi)
    if mag2 == 0.0:
        return np.zeros(3)
    p = xi - np.dot(xi, n) * n
    pm2 = np.dot(p, p)
    if pm2 == 0.0:
        return np.zeros(3)
    return p * np.sqrt(mag2 / pm2)


# -- normal ---------------------------------------------------------------------------------
def jkr_scales(r_eff, e_eff, gamma):
    if gamma <= 0.0:
        return 0.0, 0.0, 0.0
    f_c = 3.0 * np.pi * gamma * r_eff
    a0 = np.cbrt(9.0 * np.pi * gamma * r_eff ** 2 / e_eff)
    return f_c, a0, a0 ** 2 / (2.0 * SIXTH_ROOT * r_eff)


def jkr_contact_radius(delta, delta_c, s_prev):
    d = delta / (SIXTH_ROOT * delta_c)
    s_hi = max(1.0, np.sqrt(np.sqrt(1.5 * max(d, 0.0))))
    s = s_prev
    if s > 1.05 * S_MIN:
        g = 2.0 * s ** 4 - (4.0 / 3.0) * s - d
        if g < 0.0:
            s = min(s - g / (8.0 * s ** 3 - 4.0 / 3.0), s_hi)
    else:
        s = s_hi
    for _ in range(60):
        g = 2.0 * s ** 4 - (4.0 / 3.0) * s - d
        if g <= 0.0:
            break
        dg = 8.0 * s ** 3 - 4.0 / 3.0
        if dg <= 0.0:
            break
        h = g / dg
        s_new = max(s - h, S_MIN)
        if s - s_new <= 1e-15 * s or 12.0 * s * s * h * h <= NEWTON_TOL * s * dg:
            s = s_new
            break
        s = s_new
    return s


def normal_none(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    return 0.0, 0.0, 0.0


def normal_hertz(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    if delta <= 0.0:
        return 0.0, 0.0, 0.0
    a = np.sqrt(r_eff * delta)
    return 4.0 / 3.0 * e_eff * a ** 3 / r_eff, a, 1.0


def normal_jkr(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    if bonded_prev < 0.5:
        if delta < 0.0:
            return 0.0, 0.0, 0.0
    elif delta <= -break_ratio * delta_c:
        return 0.0, 0.0, 0.0
    s = jkr_contact_radius(delta, delta_c, np.sqrt(a_prev / a0) if a_prev > 0 else 0.0)
    x = s * s
    return f_c * (4.0 * x ** 3 - 4.0 * x * s), x * a0, 1.0


NORMAL = {"none": normal_none, "hertz": normal_hertz, "jkr": normal_jkr}


# -- damping --------------------------------------------------------------------------------
DAMPING = {"none": lambda a, e, m, alpha: 0.0,
           "tsuji": lambda a, e, m, alpha: alpha * np.sqrt(2.0 * m * 4.0 / 3.0 * e * a)}


# -- sliding --------------------------------------------------------------------------------
def sliding_marshall(xi, v_s, n, k_t, eta_t, f_crit, dt):
    v_s = np.asarray(v_s)
    x = to_tangent_plane(xi, n) + v_s * dt
    f = -k_t * x - eta_t * v_s
    fm2 = np.dot(f, f)
    if fm2 > f_crit * f_crit:
        f = f * (f_crit / np.sqrt(fm2))
        x = (-1.0 / k_t) * (f + eta_t * v_s) if k_t > 0.0 else np.zeros(3)
    return f, x


SLIDING = {"none": lambda xi, v, n, k, e, fc, dt: (np.zeros(3), np.zeros(3)),
           "marshall": sliding_marshall}


# -- rolling --------------------------------------------------------------------------------
def rolling_marshall(xi, v_l, n, k_r, xi_crit, dt):
    x = to_tangent_plane(xi, n) + np.asarray(v_l) * dt
    xm2 = np.dot(x, x)
    if xm2 > xi_crit * xi_crit:
        x = x * (xi_crit / np.sqrt(xm2))
    return -k_r * np.cross(x, n), x


ROLLING = {"none": lambda xi, v, n, k, xc, dt: (np.zeros(3), np.zeros(3)),
           "marshall": rolling_marshall}


# -- twisting -------------------------------------------------------------------------------
def _twist(xi_t, omega_t, k_q, eta_q, m_crit, dt):
    x = xi_t + omega_t * dt
    m = -k_q * x - eta_q * omega_t
    if abs(m) > m_crit:
        m = math.copysign(m_crit, m)
        x = -(m + eta_q * omega_t) / k_q if k_q > 0.0 else 0.0
    return m, x


TWISTING = {
    "none": lambda x, w, k, e, a, fc, dt: (0.0, 0.0),
    "marshall": lambda x, w, k, e, a, fc, dt: _twist(x, w, k, e, 2.0 / 3.0 * a * fc, dt),
    "marshall_mindlin": lambda x, w, k, e, a, fc, dt: _twist(x, w, k, e,
                                                             3.0 * np.pi * a * fc / 16.0, dt),
}


# -- composed pair --------------------------------------------------------------------------
def pair(law, dx, vi, vj, wi, wj, ri, rj, mi, mj, h, dt):
    """Reference of compose.make_pair_function for the ContactLaw ``law`` (its model names,
    lever arm and parameter record)."""
    names, contact_point = law.names, law.lever_arm == "contact_point"
    dx, vi, vj, wi, wj = (np.asarray(a, float) for a in (dx, vi, vj, wi, wj))
    p = dict(zip(PARAM_FIELDS, law.params))
    e_eff, g_eff, gamma = p["e_eff"], p["g_eff"], p["surface_energy"]
    mu, alpha, theta, brk = p["friction"], p["alpha"], p["rolling_angle_crit"], p["break_ratio"]
    d = np.linalg.norm(dx)
    n = dx / d
    delta = ri + rj - d
    r_eff = ri * rj / (ri + rj)
    m_eff = mi * mj / (mi + mj)
    f_c, a0, delta_c = jkr_scales(r_eff, e_eff, gamma)
    f_ne, a, bonded = NORMAL[names["normal"]](delta, r_eff, e_eff, f_c, a0, delta_c, h[H_A], h[H_BONDED],
                                              brk)
    if bonded < 0.5:
        return np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(HIST_SIZE)
    li, lj = (d * ri / (ri + rj), d * rj / (ri + rj)) if contact_point else (ri, rj)
    vrel = vi - vj + np.cross(li * wi + lj * wj, n)
    vn = np.dot(vrel, n)
    vs = vrel - vn * n
    eta_n = DAMPING[names["damping"]](a, e_eff, m_eff, alpha)
    f_crit = mu * abs(f_ne + 2.0 * f_c)
    k_t = 8.0 * g_eff * a
    fs, xs = SLIDING[names["sliding"]](h[H_XI_S:H_XI_S + 3], vs, n, k_t, eta_n, f_crit, dt)
    f = fs - (f_ne + eta_n * vn) * n
    dw = wi - wj
    xa = a / a0 if a0 > 0 else 0.0
    k_r = 4.0 * f_c * xa * np.sqrt(xa)
    mr, xr = ROLLING[names["rolling"]](h[H_XI_R:H_XI_R + 3], -r_eff * np.cross(dw, n), n, k_r, theta * r_eff,
                                       dt)
    mt, xt = TWISTING[names["twisting"]](h[H_XI_T], np.dot(dw, n), 0.5 * k_t * a * a,
                                         0.5 * eta_n * a * a, a, f_crit, dt)
    nf = np.cross(n, fs)
    ti = li * nf + mr + mt * n
    tj = lj * nf - mr - mt * n
    row = np.zeros(HIST_SIZE)
    row[H_XI_S:H_XI_S + 3], row[H_XI_R:H_XI_R + 3] = xs, xr
    row[H_XI_T], row[H_A], row[H_BONDED] = xt, a, bonded
    return f, ti, tj, row


def contact_forces(law, b, box, pl, active, hist, dt):
    """Reference of pair_loop + gather on the Bodies ``b`` and PairList ``pl``: returns
    (force (N,3), torque (N,3), new hist)."""
    x, v, omega, radius, mass = b.x, b.v, b.omega, b.radius, b.mass
    n = x.shape[0]
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    hist = hist.copy()
    for k, (i, j) in enumerate(zip(pl.pi, pl.pj)):
        if not (active[i] or active[j]):
            continue
        dx = x[j] - x[i]
        dx -= box * np.floor(dx / box + 0.5)
        if hist[k, H_BONDED] == 0.0 and np.dot(dx, dx) > (radius[i] + radius[j]) ** 2:
            continue
        f, ti, tj, hn = pair(law, dx, v[i], v[j], omega[i], omega[j], radius[i], radius[j], mass[i], mass[j],
                             hist[k], dt)
        hist[k] = hn
        force[i] += f
        force[j] -= f
        torque[i] += ti
        torque[j] += tj
    force[active == 0] = 0.0
    torque[active == 0] = 0.0
    return force, torque, hist


# -- neighbours -----------------------------------------------------------------------------
def neighbor_pairs(x, radius, box, reach):
    """Brute-force reference of the cell list: sorted (i, j), i < j, with
    |x_j - x_i| < r_i + r_j + reach (minimum image)."""
    n = x.shape[0]
    i, j = np.triu_indices(n, k=1)
    d = x[j] - x[i]
    d -= box * np.floor(d / box + 0.5)
    keep = np.sum(d * d, axis=1) < (radius[i] + radius[j] + reach) ** 2
    return i[keep].astype(np.int64), j[keep].astype(np.int64)


# -- integrator -----------------------------------------------------------------------------
def _wrap(xc, box):
    """Coordinates wrapped into [0, L) as integrator.wrap_coordinate, and the image shifts."""
    sh = np.floor(xc / box)
    xc = xc - sh * box
    return np.where(xc >= box, np.nextafter(box, 0.0), np.where(xc < 0.0, 0.0, xc)), sh.astype(np.int64)


def kick(b, force, torque, ld, active, dt):
    """Half kick h (F + F_ext)/m, h (T + M_ext)/I of the active particles of Bodies ``b``."""
    a = active != 0
    h = 0.5 * dt
    f = force + ld.f_ext if ld.has_ext else force
    t = torque + ld.m_ext if ld.has_ext else torque
    b.v[a] += h * f[a] * b.inv_m[a, None]
    b.omega[a] += h * t[a] * b.inv_i[a, None]


def kick_drift(b, force, torque, ld, active, dt, box):
    """:func:`kick`, then the drift x += dt v (wrapped, crossings counted in ``b.image``)."""
    kick(b, force, torque, ld, active, dt)
    a = active != 0
    xc, sh = _wrap(b.x[a] + dt * b.v[a], box)
    b.x[a] = xc
    b.image[a] += sh


def gather_kick_drift(pl, pa, b, ld, active, dt, box, close_kick, drift):
    """Reference of integrator.gather_kick_drift: gather, closing half kick, opening half kick
    and drift; returns the largest squared displacement from pl.x_ref of an active particle."""
    n = pa.force.shape[0]
    pi = np.repeat(np.arange(n), np.diff(pl.row_ptr))
    pj = np.empty_like(pi)
    for p in range(n):
        pj[pl.col_pair[pl.col_ptr[p]:pl.col_ptr[p + 1]]] = p
    f = np.zeros((n, 3))
    t = np.zeros((n, 3))
    for k in range(pi.shape[0]):
        f[pi[k]] += pa.f_pair[k]
        f[pj[k]] -= pa.f_pair[k]
        t[pi[k]] += pa.ti_pair[k]
        t[pj[k]] += pa.tj_pair[k]
    a = active != 0
    f[~a] = 0.0
    t[~a] = 0.0
    pa.force[:] = f
    pa.torque[:] = t
    for _ in range(int(close_kick) + int(drift)):
        kick(b, f, t, ld, active, dt)
    if not drift:
        return 0.0
    xc, sh = _wrap(b.x[a] + dt * b.v[a], box)
    b.x[a] = xc
    b.image[a] += sh
    d = b.x[a] - pl.x_ref[a]
    d -= box * np.floor(d / box + 0.5)
    return float(np.max(np.sum(d * d, axis=1), initial=0.0))


def pair_scales(radius, pi, pj, params):
    """Reference of compose.pair_scales: (P, 4) = (r_eff, F_c, a0, delta_c) per pair."""
    out = np.zeros((len(pi), 4))
    for k, (i, j) in enumerate(zip(pi, pj)):
        r_eff = radius[i] * radius[j] / (radius[i] + radius[j])
        out[k] = (r_eff, *jkr_scales(r_eff, params[P_E_EFF], params[P_SURFACE_ENERGY]))
    return out
