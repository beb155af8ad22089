"""Sliding resistance models: table ``SLIDING = {name: Model}`` (:mod:`.model`).

Signature::

    sliding(xi, v_s, n, k_t, eta_t, f_crit, dt) -> (f_s, xi_new)

xi      incoming spring displacement xi_s (3-tuple, length), kept in the tangent plane
v_s     slip velocity: tangential part of v_rel = (v_i - v_j) + (l_i Omega_i + l_j Omega_j) x n
n       unit normal from i to j
k_t     tangential stiffness 8 G a;  eta_t tangential dashpot (= eta_N)
f_crit  Coulomb limit mu_f |F_ne + 2 F_c|
f_s     sliding force on particle i (3-tuple); particle j receives -f_s
"""
import math

import numba

from ._vec import FASTMATH, dot, scale, to_tangent_plane
from .model import Model

ZERO3 = (0.0, 0.0, 0.0)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(xi, v_s, n, k_t, eta_t, f_crit, dt):
    """Frictionless contact."""
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def marshall(xi, v_s, n, k_t, eta_t, f_crit, dt):
    """Marshall (2009, eqs. 26-30): F_s = -k_T xi_s - eta_T v_S, xi_s = int v_S dt.

    The stored xi_s is first carried onto the current tangent plane (magnitude kept), then
    incremented, xi_s = xi_s + v_S dt, and the trial force F_s = -k_T xi_s - eta_T v_S formed.

    Yield (Coulomb slip), as in Luding (2008, "Cohesive, frictional powders: contact models for
    tension", Granular Matter 10:235) and LAMMPS's mindlin/history tangential models: if
    |F_s| > f_crit the force is capped along its own direction t = F_s / |F_s| and the spring is
    reset so that spring plus dashpot equal the limit,

        F_s = f_crit t,    xi_s = -(f_crit t + eta_T v_S) / k_T.

    The limit is checked on the total force, dashpot included: rescaling only a spring that alone
    exceeds f_crit would let it keep loading while the force sits at the cap, and release the
    energy so stored once sliding stops. For k_T = 0 (contact radius a = 0) the spring holds
    nothing and xi_s = 0.
    """
    p = to_tangent_plane(xi, n)
    x = (p[0] + v_s[0] * dt, p[1] + v_s[1] * dt, p[2] + v_s[2] * dt)
    f = (-k_t * x[0] - eta_t * v_s[0], -k_t * x[1] - eta_t * v_s[1], -k_t * x[2] - eta_t * v_s[2])
    fm2 = dot(f, f)  # the limit is tested on squares: a root only when it is hit
    if fm2 > f_crit * f_crit:
        f = scale(f_crit / math.sqrt(fm2), f)
        if k_t > 0.0:
            c = -1.0 / k_t
            x = (c * (f[0] + eta_t * v_s[0]), c * (f[1] + eta_t * v_s[1]),
                 c * (f[2] + eta_t * v_s[2]))
        else:
            x = ZERO3
    return f, x


#: History slots of the sliding axis: the spring displacement xi_s.
HISTORY = ("xi_s_x", "xi_s_y", "xi_s_z")
SLIDING = {"none": Model(none),
           "marshall": Model(marshall, params=("g_eff", "friction"), needs_force=True)}
