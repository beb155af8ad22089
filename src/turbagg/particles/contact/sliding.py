"""Sliding resistance models: table ``SLIDING = {name: function}``.

Signature::

    sliding(xi, v_s, n, k_t, eta_t, f_crit, dt) -> (f_s, xi_new)

xi      incoming spring displacement xi_s (3-tuple, length), kept in the tangent plane
v_s     slip velocity: tangential part of v_rel = (v_i - v_j) + (l_i Omega_i + l_j Omega_j) x n
n       unit normal from i to j
k_t     tangential stiffness 8 G a;  eta_t tangential dashpot (= eta_N)
f_crit  Coulomb limit mu_f |F_ne + 2 F_c|
f_s     sliding force on particle i (3-tuple); particle j receives -f_s
"""
import numba

from ._vec import FASTMATH, norm, scale, to_tangent_plane

ZERO3 = (0.0, 0.0, 0.0)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(xi, v_s, n, k_t, eta_t, f_crit, dt):
    """Frictionless contact."""
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def marshall(xi, v_s, n, k_t, eta_t, f_crit, dt):
    """Marshall (2009, eqs. 26-30): F_s = -k_T xi_s - eta_T v_S, xi_s = int v_S dt.

    The stored xi_s is first carried onto the current tangent plane (magnitude kept), then
    incremented. Yield: if the spring force exceeds f_crit the spring is rescaled to the limit
    (slip), and the total force is capped at f_crit.
    """
    p = to_tangent_plane(xi, n)
    x = (p[0] + v_s[0] * dt, p[1] + v_s[1] * dt, p[2] + v_s[2] * dt)
    fs = k_t * norm(x)
    if fs > f_crit:
        x = scale(f_crit / fs, x) if fs > 0.0 else x
    f = (-k_t * x[0] - eta_t * v_s[0], -k_t * x[1] - eta_t * v_s[1], -k_t * x[2] - eta_t * v_s[2])
    fm = norm(f)
    if fm > f_crit:
        f = scale(f_crit / fm, f)
    return f, x


SLIDING = {"none": none, "marshall": marshall}
