"""Numbers derived from a config before anything runs (printed by ``turbagg show``).

Fluid: grid spacing, the largest resolved wavenumber k_max (N/3 with the 2/3 rule, N/2
without), the Kolmogorov scale expected in the forced stationary state (ε ≈ P, so
η ≈ (ν³/P)^¼; physics.md §1) and k_max·η, a CFL estimate, and the forced modes.
"""
from __future__ import annotations

import math

import numpy as np

from turbagg.config import RunConfig

__all__ = ["fluid_derived", "forced_modes"]


def forced_modes(k_f: float) -> tuple[int, list[int]]:
    """Number of integer wavevectors with 0 < |k| < k_f, and the integer shells they occupy."""
    m = int(math.ceil(k_f))
    r = np.arange(-m, m + 1)
    kx, ky, kz = np.meshgrid(r, r, r, indexing="ij")
    k2 = kx**2 + ky**2 + kz**2
    sel = (k2 > 0) & (k2 < k_f**2)
    shells = sorted({int(s) for s in np.rint(np.sqrt(k2[sel]))})
    return int(sel.sum()), shells


def fluid_derived(cfg: RunConfig) -> dict[str, float | int | list[int] | None]:
    """Resolution and stability estimates of the fluid part of ``cfg``.

    The CFL estimate takes each velocity component's extreme as 3 u0 (u0 from the initial
    energy, or the amplitude for analytic fields), i.e. CFL ≈ 9 u0 Δt/Δx for the definition
    CFL = max(|u|+|v|+|w|) Δt/Δx used by the solver.
    """
    fc, fo = cfg.fluid, cfg.forcing
    dx = 2 * math.pi / fc.n
    k_max = fc.n / 3 if fc.dealias == "2/3" else fc.n / 2
    if fc.init == "random":
        u0 = math.sqrt(2 * fc.init_energy / 3)
    elif fc.init in ("taylor-green", "taylor-green-2d", "abc"):
        u0 = fc.amplitude
    else:
        u0 = None
    eta = (fc.nu**3 / fo.power) ** 0.25 if fo.power > 0 else None
    n_modes, shells = forced_modes(fo.k_f) if fo.power > 0 else (0, [])
    return {
        "dx": dx,
        "k_max": k_max,
        "eta_estimate": eta,
        "kmax_eta_estimate": k_max * eta if eta else None,
        "u0_initial": u0,
        "cfl_estimate": 9 * u0 * fc.dt / dx if u0 is not None else None,
        "forced_modes": n_modes,
        "forced_shells": shells,
        "steps": max(1, round(cfg.time.t_end / fc.dt)),
    }
