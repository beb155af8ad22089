"""Helpers on the shell-summed energy spectrum e(k) (physics.md §1, paper eq. 20).

q = Σ_k e(k) (= ½⟨u·u⟩), ε = 2ν Σ_k k² e(k); derived scales u0 = (2q/3)^½, λ = (15ν/ε)^½ u0,
η = (ν³/ε)^¼, ℓ0 = ½ u0³/ε. Re_λ is reported both as u0 λ/ν and q^½ λ/ν (physics.md §1 [fix]: the
paper's Table 1 value 99 matches the second).
"""
from __future__ import annotations

import numpy as np


def spectrum_diagnostics(k, e, nu: float) -> dict:
    """Turbulence scales from one spectrum: k (K,), e (K,), kinematic viscosity nu."""
    k = np.asarray(k, dtype=float)
    e = np.asarray(e, dtype=float)
    if k.shape != e.shape:
        raise ValueError(f"k and e must have the same shape, got {k.shape} and {e.shape}")
    q = float(np.sum(e))
    eps = float(2.0 * nu * np.sum(k**2 * e))
    if q <= 0 or eps <= 0:
        raise ValueError("spectrum has no energy or no dissipation")
    u0 = np.sqrt(2.0 * q / 3.0)
    lam = np.sqrt(15.0 * nu / eps) * u0
    return {
        "q": q,
        "epsilon": eps,
        "u0": float(u0),
        "lambda": float(lam),
        "eta": float((nu**3 / eps) ** 0.25),
        "l0": float(0.5 * u0**3 / eps),
        "re_lambda": float(u0 * lam / nu),
        "re_lambda_q": float(np.sqrt(q) * lam / nu),
    }


def nearest_time_index(times, t: float, rtol: float = 0.05) -> int | None:
    """Index of the stored time closest to ``t``, or None when none lies within
    rtol·max(|t|, span of times) (so t = 0 is not matched by t = 50)."""
    times = np.asarray(times, dtype=float)
    if len(times) == 0:
        return None
    i = int(np.argmin(np.abs(times - t)))
    span = float(times.max() - times.min()) if len(times) > 1 else 1.0
    tol = rtol * max(abs(t), span, 1e-12)
    return i if abs(times[i] - t) <= tol else None
