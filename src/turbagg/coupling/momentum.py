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
spread are the caller's choice (the coupled stepper takes the mid-step positions); the identity
holds for any.  The impulse must be summed with the same ``dt_k`` (and force) with which the
particle integrator applies the fluid force, otherwise the exchange is not exact.

The total momentum of the fluid is ``rho_f L^3 Re u_hat[:, 0, 0, 0]`` (:func:`fluid_momentum`).
"""
from __future__ import annotations

import numpy as np

from turbagg.fluid.executor import ComponentExecutor, split
from turbagg.fluid.grid import BOX_LENGTH

__all__ = ["Reaction", "fluid_impulse", "fluid_momentum"]


class Reaction:
    """``f_P_hat`` of the reaction to the particles' impulse over a fluid step, with the
    solver's FFT backend, its dtype and its 2/3-rule pruning (valid on the retained modes, the
    only ones the solver reads; the pruned forward transform leaves partial sums elsewhere).

    solver : the :class:`turbagg.fluid.solver.FluidSolver` that will apply it;  kernel : the
    spreading kernel (:data:`turbagg.coupling.spreading.SPREADING_KERNELS`);  workers : threads
    running the three component transforms concurrently;  spread_add : the spreading, with the
    signature of :func:`turbagg.coupling.spreading.spread_add` (default: the backend's); one
    given is called also when there are no points (on MPI ranks every rank takes part).
    """

    def __init__(self, solver, kernel: str, dt_fluid: float, rho_f: float = 1.0, workers: int = 1,
                 spread_add=None):
        if not dt_fluid > 0.0:
            raise ValueError(f"dt_fluid must be > 0, got {dt_fluid}")
        fft, grid = solver.fft, solver.grid
        n = solver.n
        self.kernel, self.dt_fluid, self.rho_f = kernel, float(dt_fluid), float(rho_f)
        self._ck = solver.backend.coupling  # spreading on the fluid's backend
        self._spread = spread_add
        self._executor = ComponentExecutor(workers)
        self._fp_hat = fft.empty_spectral(3)
        if fft.real_dtype == np.float64:
            self._density = fft.empty_real(3)
            self._fft_in = self._density
        else:  # spreading accumulates in float64; the transform runs in the solver's dtype
            self._density = solver.xp.empty((3,) + fft.real_shape, dtype=np.float64)
            self._fft_in = fft.empty_real(3)
        k_max = grid.k_keep_max
        plan = ((lambda a, b: fft.plan_forward_truncated(a, b, k_max)) if solver.dealias == "2/3"
                else fft.plan_forward)
        self._fwd_groups = split([plan(self._fft_in[c], self._fp_hat[c]) for c in range(3)], workers)
        self._fp_scale = fft.real_dtype.type(fft.scale / self.rho_f)

    def force_hat(self, x: np.ndarray, impulse: np.ndarray) -> np.ndarray:
        """f_P_hat (3, N, N, N//2+1), force per unit mass, of the reaction ``-impulse / dt_f``
        spread at ``x`` ((M, 3) each; impulse = sum_k dt_k F_F^k).  Returns the object's buffer,
        valid until the next call."""
        self._ck.fill_zero(self._density)
        if self._spread is not None:
            self._spread(self._density, x, impulse, self.kernel, scale=-1.0 / self.dt_fluid)
        elif len(x):
            self._ck.spread_add(self._density, x, impulse, self.kernel, scale=-1.0 / self.dt_fluid)
        if self._fft_in is not self._density:
            self._fft_in[...] = self._density
        self._executor.run(self._fwd_groups)
        self._fp_hat *= self._fp_scale
        return self._fp_hat


def fluid_impulse(f_p_hat: np.ndarray, dt_fluid: float, rho_f: float = 1.0) -> np.ndarray:
    """Momentum (3,) the fluid receives from ``f_p_hat`` over one step:
    ``rho_f dt_f Re f_p_hat[:, 0, 0, 0] L^3`` (mean force per unit mass x mass x time)."""
    return rho_f * dt_fluid * f_p_hat[:, 0, 0, 0].real * BOX_LENGTH**3


def fluid_momentum(u_hat: np.ndarray, rho_f: float = 1.0) -> np.ndarray:
    """Total momentum (3,) of the fluid, ``rho_f L^3 Re u_hat[:, 0, 0, 0]`` (float64)."""
    return rho_f * BOX_LENGTH**3 * u_hat[:, 0, 0, 0].real.astype(np.float64)
