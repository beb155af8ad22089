"""Twisting resistance models: table ``TWISTING = {name: Model}`` (:mod:`.model`).

Signature::

    twisting(xi_t, omega_t, k_q, eta_q, a, f_crit, dt) -> (m_t, xi_t_new)

xi_t     incoming twist angle int Omega_T dt (rad)
omega_t  twist rate (Omega_i - Omega_j) . n
k_q      twisting stiffness k_T a^2 / 2 = 4 G a^3;  eta_q = eta_T a^2 / 2
a        contact radius;  f_crit the sliding limit mu_f |F_ne + 2 F_c|
m_t      twisting torque on i along n (scalar); particle j receives -m_t n
"""
import math

import numba

from ._vec import FASTMATH
from .model import Model


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(xi_t, omega_t, k_q, eta_q, a, f_crit, dt):
    """No twisting resistance."""
    return 0.0, 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def _spring_dashpot(xi_t, omega_t, k_q, eta_q, m_crit, dt):
    """Scalar spring-dashpot with a Coulomb-type limit m_crit on the total torque.

    xi_t = xi_t + Omega_T dt, trial M_t = -k_Q xi_t - eta_Q Omega_T. If |M_t| > m_crit the torque
    is capped, M_t = m_crit sgn(M_t), and the spring reset so that spring plus dashpot equal the
    limit, xi_t = -(M_t + eta_Q Omega_T) / k_Q (the sliding rule of :func:`.sliding.marshall`:
    Luding 2008, Granular Matter 10:235; LAMMPS's twisting models); xi_t = 0 for k_Q = 0.
    """
    x = xi_t + omega_t * dt
    m = -k_q * x - eta_q * omega_t
    if abs(m) > m_crit:
        m = math.copysign(m_crit, m)
        if k_q > 0.0:
            x = -(m + eta_q * omega_t) / k_q
        else:
            x = 0.0
    return m, x


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def marshall(xi_t, omega_t, k_q, eta_q, a, f_crit, dt):
    """Marshall (2009): M_t = -k_Q int Omega_T dt - eta_Q Omega_T, limit (2/3) a F_s,crit
    (uniform shear traction over the contact disc; physics.md 2.2). Beyond the limit the torque
    is capped and the spring reset, xi_t = -(M_t + eta_Q Omega_T) / k_Q (see
    :func:`_spring_dashpot`)."""
    return _spring_dashpot(xi_t, omega_t, k_q, eta_q, (2.0 / 3.0) * a * f_crit, dt)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def marshall_mindlin(xi_t, omega_t, k_q, eta_q, a, f_crit, dt):
    """As :func:`marshall` but with the Mindlin-traction limit 3 pi a F_s,crit / 16 (13 % lower;
    unconfirmed reading of Marshall's eq. 44, kept as an option)."""
    return _spring_dashpot(xi_t, omega_t, k_q, eta_q, 3.0 * math.pi * a * f_crit / 16.0, dt)


#: History slots of the twisting axis: the twist angle xi_t.
HISTORY = ("xi_t",)
TWISTING = {"none": Model(none),
            "marshall": Model(marshall, params=("g_eff", "friction"), needs_force=True),
            "marshall_mindlin": Model(marshall_mindlin, params=("g_eff", "friction"), needs_force=True)}
