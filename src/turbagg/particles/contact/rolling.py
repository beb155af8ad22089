"""Rolling resistance models: table ``ROLLING = {name: Model}`` (:mod:`.model`).

Signature::

    rolling(xi, v_l, n, k_r, xi_crit, dt) -> (m_r, xi_new)

xi      incoming rolling displacement xi_R (3-tuple, length), kept in the tangent plane
v_l     rolling velocity -R (Omega_i - Omega_j) x n (paper eq. 12), R effective radius
k_r     rolling stiffness 4 F_c (a/a0)^(3/2) (paper eq. 14)
xi_crit critical rolling displacement theta_crit R
m_r     rolling torque on particle i (3-tuple); particle j receives -m_r
"""
import math

import numba

from ._vec import FASTMATH, cross, dot, scale, to_tangent_plane
from .model import Model


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(xi, v_l, n, k_r, xi_crit, dt):
    """No rolling resistance."""
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def marshall(xi, v_l, n, k_r, xi_crit, dt):
    """Paper eqs. 9, 12-14: torque M_r (t_R x n) with M_r = -k_R |xi_R|, i.e. -k_R xi_R x n.

    xi_R = int v_L dt is carried onto the current tangent plane (magnitude kept); beyond
    |xi_R| = xi_crit the contact rolls freely and xi_R is rescaled to xi_crit (maximum torque
    k_R xi_crit = 4 F_c theta_crit R at a = a0).

    The rolling law has no dashpot, so this rescale already is the reset used for sliding and
    twisting (Luding 2008, Granular Matter 10:235): with eta = 0 the rule
    xi = -(M_crit t + eta v_L) / k_R reduces to xi_R = xi_crit xi_R / |xi_R|, the spring holding
    exactly the limiting torque. Testing the displacement rather than the torque also covers
    k_R = 0 (a = 0) without a division.
    """
    p = to_tangent_plane(xi, n)
    x = (p[0] + v_l[0] * dt, p[1] + v_l[1] * dt, p[2] + v_l[2] * dt)
    xm2 = dot(x, x)  # the limit is tested on squares: a root only when it is hit
    if xm2 > xi_crit * xi_crit:
        x = scale(xi_crit / math.sqrt(xm2), x)
    return scale(-k_r, cross(x, n)), x


#: History slots of the rolling axis: the rolling displacement xi_R.
HISTORY = ("xi_r_x", "xi_r_y", "xi_r_z")
ROLLING = {"none": Model(none),
           "marshall": Model(marshall, params=("rolling_angle_crit",), needs_force=True, needs_adhesion=True,
                             reason="rolling resistance k_R = 4 F_c (a/a0)^(3/2)")}
