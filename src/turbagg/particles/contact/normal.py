"""Normal elastic(-adhesive) force models: table ``NORMAL = {name: Model}`` (:mod:`.model`).

Every entry has the same signature::

    normal(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio)
        -> (f_ne, a, bonded)

delta        normal overlap r_i + r_j - |x_i - x_j| (length; negative = gap)
r_eff, e_eff effective radius and modulus (physics.md 2.2)
f_c, a0, delta_c   JKR scales from :func:`jkr_scales` (zero for non-adhesive laws)
a_prev, bonded_prev   incoming history: contact radius and bonded flag (1.0 / 0.0)
break_ratio  a bonded JKR contact breaks once delta <= -break_ratio * delta_c
f_ne         elastic normal force, positive = repulsive (force on i is -f_ne n, n from i to j)
a, bonded    outgoing history

Units: any consistent set (the code runs in the paper's dimensionless units).
"""
import math

import numba
import numpy as np

from ._vec import FASTMATH
from .model import Model

SIXTH_ROOT = 6.0 ** (1.0 / 3.0)  # 6^(1/3) of eq. 10
S_MIN = 6.0 ** (-1.0 / 3.0)  # s = (a/a0)^(1/2) at delta = -delta_c: lower end of the stable branch
S_WARM = 1.05 * S_MIN  # warm starts closer to S_MIN (where g' = 0) fall back to the cold start
# Break criteria (physics.md 2.2 [fix]): Marshall separates at delta = -delta_c, LAMMPS at the
# maximum tension F = -F_c, reached at delta = -0.4807 delta_c.
BREAK_RATIOS = {"delta_c": 1.0, "max_tension": 0.48075}
# Newton stops once the error left after a step is below NEWTON_TOL s (see jkr_contact_radius):
# far below anything the force resolves (F_ne is O(1e-14) F_c off at most), and it saves the
# last one or two iterations, which only confirmed convergence to round-off.
NEWTON_TOL = 1e-14


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def jkr_scales(r_eff, e_eff, surface_energy):
    """JKR scales (eq. 11): F_c = 3 pi gamma R, a0 = (9 pi gamma R^2 / E)^(1/3),
    delta_c = a0^2 / (2 6^(1/3) R). ``surface_energy`` is gamma per surface (work of adhesion
    2 gamma). Returns zeros for gamma = 0."""
    if surface_energy <= 0.0:
        return 0.0, 0.0, 0.0
    f_c = 3.0 * math.pi * surface_energy * r_eff
    a0 = np.cbrt(9.0 * math.pi * surface_energy * r_eff * r_eff / e_eff)
    delta_c = a0 * a0 / (2.0 * SIXTH_ROOT * r_eff)
    return f_c, a0, delta_c


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def jkr_contact_radius(delta, delta_c, s_prev):
    """Invert eq. 10 for s = (a/a0)^(1/2): solve g(s) = 2 s^4 - (4/3) s - D = 0,
    D = delta / (6^(1/3) delta_c), on the stable branch s >= 6^(-1/3) by Newton.

    g is increasing and convex there, so Newton started to the right of the root decreases
    monotonically onto it. From the warm start ``s_prev`` (previous sub-step) on the branch, a
    point left of the root is first moved right of it by one Newton step (the tangent of a
    convex function lies below it); the start is capped by the upper bound
    s_hi = max(1, (1.5 max(D, 0))^(1/4)) (for s >= 1, 2 s^4 = D + (4/3) s <= D + (4/3) s^4 gives
    s^4 <= 1.5 D), which is also the cold start. Returns s (dimensionless).

    Stop: after a step h = g/g' from s (right of the root) the error left is at most
    (g''/(2 g')) h^2 = 12 s^2 h^2 / g'(s) (g'' = 24 s^2 grows with s); iterations end once that
    is below NEWTON_TOL s (or the step is at round-off, or g <= 0).
    """
    d = delta / (SIXTH_ROOT * delta_c)
    s = s_prev
    if s > S_WARM:
        g = 2.0 * s * s * s * s - (4.0 / 3.0) * s - d
        if g < 0.0:
            s = min(s - g / (8.0 * s * s * s - 4.0 / 3.0),
                    max(1.0, math.sqrt(math.sqrt(1.5 * max(d, 0.0)))))
    else:
        s = max(1.0, math.sqrt(math.sqrt(1.5 * max(d, 0.0))))
    for _ in range(60):
        g = 2.0 * s * s * s * s - (4.0 / 3.0) * s - d
        if g <= 0.0:  # on the root to round-off (never left of it in exact arithmetic)
            break
        dg = 8.0 * s * s * s - 4.0 / 3.0
        if dg <= 0.0:
            break
        h = g / dg
        s_new = max(s - h, S_MIN)
        if s - s_new <= 1e-15 * s or 12.0 * s * s * h * h <= NEWTON_TOL * s * dg:
            s = s_new
            break
        s = s_new
    return s


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    """No normal force: particles pass through each other (tests, ghost particles)."""
    return 0.0, 0.0, 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def hertz(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    """Hertz: a = (R delta)^(1/2), F_ne = (4/3) E a^3 / R = (4/3) E R^(1/2) delta^(3/2), contact
    while delta > 0 (Johnson 1985; the gamma -> 0 limit of eq. 10)."""
    if delta <= 0.0:
        return 0.0, 0.0, 0.0
    a = math.sqrt(r_eff * delta)
    return (4.0 / 3.0) * e_eff * a * a * a / r_eff, a, 1.0


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=FASTMATH)
def jkr(delta, r_eff, e_eff, f_c, a0, delta_c, a_prev, bonded_prev, break_ratio):
    """JKR (paper eqs. 10-11; Marshall 2009 eqs. 9-10), x = a/a0:
    delta/delta_c = 6^(1/3) (2 x^2 - (4/3) x^(1/2)),  F_ne/F_c = 4 x^3 - 4 x^(3/2).

    Hysteresis: an unbonded pair snaps into contact at delta = 0 (a = 0.763 a0, F = -(8/9) F_c);
    a bonded pair stays in contact (necking) until delta <= -break_ratio delta_c.
    """
    if bonded_prev < 0.5:
        if delta < 0.0:
            return 0.0, 0.0, 0.0
    elif delta <= -break_ratio * delta_c:
        return 0.0, 0.0, 0.0
    s_prev = math.sqrt(a_prev / a0) if a_prev > 0.0 else 0.0
    s = jkr_contact_radius(delta, delta_c, s_prev)
    x = s * s
    f_ne = f_c * (4.0 * x * x * x - 4.0 * x * s)
    return f_ne, x * a0, 1.0


#: History slots of the normal axis: contact radius a and the bonded flag.
HISTORY = ("a", "bonded")
NORMAL = {
    "none": Model(none, force=False),
    "hertz": Model(hertz, params=("e_eff",)),
    "jkr": Model(jkr, params=("e_eff", "surface_energy", "break_ratio"), adhesive=True),
}
