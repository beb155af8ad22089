"""Spectral diagnostics from mode sums (Dizaji & Marshall eq. 20; physics.md section 1).

Pure functions of ``(grid, u_hat, nu)``; every sum runs over the stored half-spectrum with the
counting weight of :class:`~turbagg.fluid.grid.Grid` (``kz = 0`` and ``kz = N/2`` once, the rest
twice), so they equal sums over the full spectrum.  Sums use each mode's exact ``|k|^2``; only
the shell spectrum ``e(k)`` bins modes into integer shells ``k = round(|k|)``.  Accumulation is
in float64 for both dtypes.

Definitions (dimensionless, rho_f = 1, box side 2*pi):
    q        = sum_k e_k = <u.u>/2               kinetic energy per unit mass (mean flow included)
    epsilon  = 2 nu sum_k |k|^2 e_k              dissipation rate
    u0       = (2q/3)^(1/2)                      rms velocity per component
    l0       = 0.5 u0^3 / epsilon                integral length
    lambda   = (15 nu / epsilon)^(1/2) u0        Taylor microscale
    eta      = (nu^3 / epsilon)^(1/4)            Kolmogorov length
    re_lambda   = u0 lambda / nu                 (physics.md [fix]: gives 81 for Table 1)
    re_lambda_q = q^(1/2) lambda / nu            (reproduces the paper's 99)
    t_l = l0 / u0,  tau_eta = (nu/epsilon)^(1/2),  u_eta = (nu epsilon)^(1/4)
with ``e_k = |u_hat(k)|^2 / 2`` the energy of one full-spectrum mode.
"""
from __future__ import annotations

import numpy as np

from .grid import Grid


def mode_energy(grid: Grid, u_hat: np.ndarray, weights=None) -> np.ndarray:
    """Weighted modal energy ``w |u_hat|^2 / 2`` (float64, spectral shape); sums to q.

    ``weights``: the grid's counting weights (float64) in the array library of ``u_hat`` (the
    NumPy ones of ``grid`` when None); the sum runs in that library (on the GPU for a device
    array)."""
    a = u_hat.astype(np.complex128, copy=False)
    e = 0.5 * (a.real ** 2 + a.imag ** 2).sum(axis=0)
    e *= grid.weights().astype(np.float64) if weights is None else weights
    return e


def kinetic_energy(grid: Grid, u_hat: np.ndarray) -> float:
    """q = <u.u>/2 by Parseval."""
    return float(mode_energy(grid, u_hat).sum())


def shell_spectrum(grid: Grid, u_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shell-summed spectrum of the NumPy spectrum ``u_hat``: ``k = 0, 1, .., k_max`` (float)
    and ``e(k)`` with sum e = q.

    Shell k holds the modes with ``round(|k|) == k``; k = 0 is the mean flow
    (``FluidSolver.spectrum`` sums a backend's modal energies with :func:`shell_sums`).
    """
    return shell_sums(mode_energy(grid, u_hat), grid.shell_index())


def shell_sums(e: np.ndarray, shell: np.ndarray, n_shells: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``k`` and the sums ``e(k)`` of the modal energies ``e`` (NumPy) over the shell indices
    ``shell`` (the same shape; :func:`shell_spectrum`), at least ``n_shells`` of them (a block
    of the spectrum, whose shells a distributed run adds up over its ranks)."""
    spec = np.bincount(shell.ravel(), weights=e.ravel(), minlength=n_shells)
    return np.arange(spec.shape[0], dtype=np.float64), spec


def dissipation(grid: Grid, u_hat: np.ndarray, nu: float) -> float:
    """epsilon = 2 nu sum |k|^2 e_k (exact |k|^2 per mode)."""
    e = mode_energy(grid, u_hat)
    return float(2.0 * nu * (grid.k2().astype(np.float64) * e).sum())


def low_mode_energy(grid: Grid, u_hat: np.ndarray, k_f: float) -> float:
    """E_low: energy of the retained modes with 0 < |k| < k_f (strict), both halves counted."""
    k2 = grid.k2().astype(np.float64)
    sel = (k2 > 0) & (k2 < float(k_f) ** 2) & grid.dealias_mask()
    return float(mode_energy(grid, u_hat)[sel].sum())


def turbulence_scales(q: float, epsilon: float, nu: float) -> dict:
    """Derived scales of physics.md section 1 from q, epsilon and nu (see module docstring)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.float64(q)
        eps = np.float64(epsilon)
        u0 = np.sqrt(2.0 * q / 3.0)
        l0 = 0.5 * u0 ** 3 / eps
        lam = np.sqrt(15.0 * nu / eps) * u0
        out = {
            "q": float(q),
            "epsilon": float(eps),
            "u0": float(u0),
            "l0": float(l0),
            "lambda": float(lam),
            "eta": float((nu ** 3 / eps) ** 0.25),
            "re_lambda": float(u0 * lam / nu),
            "re_lambda_q": float(np.sqrt(q) * lam / nu),
            "t_l": float(l0 / u0),
            "tau_eta": float(np.sqrt(nu / eps)),
            "u_eta": float((nu * eps) ** 0.25),
        }
    return out
