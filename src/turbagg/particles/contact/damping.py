"""Normal damping models: table ``DAMPING = {name: Model}`` (:mod:`.model`).

Signature: ``damping(a, e_eff, m_eff, alpha) -> eta_n`` (normal damping coefficient, mass/time).
The damping force on i is -eta_n (v_rel . n) n; the sliding and twisting dashpots reuse eta_n
(eta_T = eta_N, physics.md 2.2).
"""
import math

import numba

from ._vec import FASTMATH
from .model import Model


def tsuji_alpha(restitution):
    """Tsuji et al. (1992) fit alpha(e) = 1.2728 - 4.2783e + 11.087e^2 - 22.348e^3 + 27.467e^4
    - 18.022e^5 + 4.8218e^6 (physics.md 2.2), valid for 0 <= e <= 1."""
    e = float(restitution)
    if not 0.0 <= e <= 1.0:
        raise ValueError(f"restitution must lie in [0, 1], got {e}")
    return (1.2728 - 4.2783 * e + 11.087 * e ** 2 - 22.348 * e ** 3 + 27.467 * e ** 4
            - 18.022 * e ** 5 + 4.8218 * e ** 6)


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def none(a, e_eff, m_eff, alpha):
    """No dissipation in the normal direction (and no tangential dashpots)."""
    return 0.0


@numba.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def tsuji(a, e_eff, m_eff, alpha):
    """Tsuji: eta_N = alpha(e) (m* k_N)^(1/2), k_N = (4/3) E a.

    [fix] physics.md 2.2: the alpha(e) fit reproduces the restitution coefficient only with
    m* = 2 m_eff (with m_eff, e = 0 gives e = 0.11), so m* = 2 m_eff here.
    """
    return alpha * math.sqrt(2.0 * m_eff * (4.0 / 3.0) * e_eff * a)


#: History slots of the damping axis (none: it is instantaneous).
HISTORY = ()
DAMPING = {"none": Model(none), "tsuji": Model(tsuji, params=("e_eff", "alpha"))}
