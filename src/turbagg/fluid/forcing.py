"""Linear low-wavenumber forcing (Dizaji & Marshall eq. 18, with physics.md's [fix]).

    f_F_hat(k) = C u_hat(k)   for 0 < |k| < k_f (strict), 0 otherwise,   C = P / (2 E_low),

with E_low the true kinetic energy of the forced modes (both halves of the real FFT counted).
The power injected, ``<u.f_F> = sum_k Re(u_hat* . f_F_hat) = 2 C E_low``, is then exactly P.
The paper's literal ``C = 0.0045 / E_low`` injects 0.009, inconsistent with its Table 1;
``P = 0.015`` reproduces Table 1 (physics.md section 1).  ``P = 0`` disables the forcing.
Because u_hat is solenoidal, ``C u_hat`` is too: the projection leaves the forcing unchanged.
"""
from __future__ import annotations


def forcing_coefficient(power: float, e_low: float) -> float:
    """C = P / (2 E_low); 0 when P = 0.  Raises ValueError if P > 0 but E_low <= 0."""
    if power == 0.0:
        return 0.0
    if not e_low > 0.0:
        raise ValueError(
            f"linear forcing with power {power} needs kinetic energy in the forced band "
            f"0 < |k| < k_f, but E_low = {e_low}; start from a field with low-mode energy")
    return power / (2.0 * e_low)
