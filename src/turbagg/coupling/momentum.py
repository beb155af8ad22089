"""Two-way momentum exchange over one fluid step (paper eq. 19, physics.md section 3).

Over a fluid step of length ``dt_f`` each particle p receives from the fluid the impulse
``J_p = sum_k dt_k F_F,p^k`` (the fluid force is evaluated once per particle step k and held
fixed over it, physics.md section 3).  The fluid must receive exactly ``-sum_p J_p``.  It gets
the time-averaged reaction ``-<F_F,p> = -J_p / dt_f`` spread to the grid with a conservative
kernel (:mod:`.spreading`), as a force per unit fluid mass::

    f_P(x_node) = -(1 / rho_f) sum_p (J_p / dt_f) delta_h(x_node - X_p)

and the solver applies ``f_P_hat`` with weight ``dt_f`` at k = 0 (``FluidSolver.step``: the
coupling force is not AB2-extrapolated).  Since every kernel has a discrete partition of unity
and the forward transform maps the mean to k = 0 (``f_hat = FFT(f)/N^3``)::

    rho_f dt_f f_P_hat[:, 0, 0, 0] (2 pi)^3 = -sum_p J_p          (to round-off)

which :func:`fluid_impulse` evaluates.  The positions ``X_p`` at which the averaged force is
spread are the caller's choice (e.g. those at the end of the fluid step); the identity holds for
any.  To spread each particle step's force at its own position instead, accumulate
``spreading.spread_add(grid, x_k, F_k, kernel, scale=-dt_k / dt_f)`` into one grid and pass
it to :func:`density_to_hat` - the same identity holds.

``accumulate_impulse`` must be called with the same ``dt_k`` (and force) with which the particle
integrator applies the fluid force, otherwise the exchange is not exact.

The forward transform is passed in as ``forward(x) -> x_hat`` mapping one (N, N, N) real field
to its (N, N, N//2+1) spectrum ``FFT(x)/N^3`` (e.g. the fluid backend's normalised transform).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .spreading import spread_forces

BOX = 2.0 * np.pi

Forward = Callable[[np.ndarray], np.ndarray]


def accumulate_impulse(impulse: np.ndarray, force: np.ndarray, dt: float) -> np.ndarray:
    """``impulse += dt * force`` in place ((M, 3) float64 each); returns ``impulse``."""
    if impulse.shape != force.shape:
        raise ValueError(f"impulse {impulse.shape} and force {force.shape} must match")
    impulse += dt * force
    return impulse


def reaction_density(x: np.ndarray, impulse: np.ndarray, dt_fluid: float, n: int,
                     kernel: str = "roma", out: np.ndarray | None = None) -> np.ndarray:
    """Body-force density (3, N, N, N) of the reaction ``-impulse / dt_fluid`` spread at x
    (force per unit volume)."""
    if not dt_fluid > 0.0:
        raise ValueError(f"dt_fluid must be > 0, got {dt_fluid}")
    return spread_forces(x, -np.asarray(impulse, dtype=np.float64) / dt_fluid, n, kernel,
                         out=out)


def density_to_hat(density: np.ndarray, forward: Forward, rho_f: float = 1.0) -> np.ndarray:
    """f_P_hat (3, N, N, N//2+1) complex, force per unit mass, from a force density
    (3, N, N, N): ``forward(density[c]) / rho_f`` (3 forward FFTs)."""
    n = density.shape[1]
    first = forward(density[0])
    out = np.empty((3, n, n, n // 2 + 1), dtype=first.dtype)
    out[0] = first
    out[1] = forward(density[1])
    out[2] = forward(density[2])
    if rho_f != 1.0:
        out /= rho_f
    return out


def reaction_force_hat(x: np.ndarray, impulse: np.ndarray, dt_fluid: float, n: int,
                       forward: Forward, kernel: str = "roma", rho_f: float = 1.0,
                       work: np.ndarray | None = None) -> np.ndarray:
    """``f_p_hat`` for ``FluidSolver.step`` from the particles' impulse over the fluid step.

    x (M, 3) spreading positions;  impulse (M, 3) = sum_k dt_k F_F^k;  work : optional
    (3, N, N, N) float64 buffer for the density.
    """
    return density_to_hat(reaction_density(x, impulse, dt_fluid, n, kernel, out=work),
                          forward, rho_f)


def fluid_impulse(f_p_hat: np.ndarray, dt_fluid: float, rho_f: float = 1.0) -> np.ndarray:
    """Momentum (3,) the fluid receives from ``f_p_hat`` over one step:
    ``rho_f dt_f Re f_p_hat[:, 0, 0, 0] (2 pi)^3`` (mean force per unit mass x mass x time)."""
    return rho_f * dt_fluid * f_p_hat[:, 0, 0, 0].real * BOX**3
