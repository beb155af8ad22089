"""Two-way reaction: the fluid receives exactly minus the particles' impulse over a step."""
import numpy as np
import pytest

from turbagg.coupling import momentum as mo
from turbagg.coupling import spreading as sp
from turbagg.fluid.grid import BOX_LENGTH as L
from turbagg.fluid.solver import FluidSolver


def _substep_impulse(rng, m, k_steps, dt_f):
    impulse = np.zeros((m, 3))
    dts = np.full(k_steps, dt_f / k_steps)
    forces = [rng.standard_normal((m, 3)) * 1e-3 for _ in range(k_steps)]
    for dt, f in zip(dts, forces):
        impulse += dt * f
    return impulse, dts, forces


def _solver(n, dt_f, dealias="2/3", dtype="float64"):
    return FluidSolver(n, 0.01, dt_f, fft="numpy", threads=1, dealias=dealias, dtype=dtype)


@pytest.mark.parametrize("kernel", sorted(sp.SPREADING_KERNELS))
@pytest.mark.parametrize("rho_f", [1.0, 1.7])
@pytest.mark.parametrize("dealias", ["2/3", "none"])
def test_fluid_receives_minus_particle_impulse(kernel, rho_f, dealias):
    rng = np.random.default_rng(0)
    n, m, dt_f = 16, 2000, 0.005
    impulse, dts, forces = _substep_impulse(rng, m, 10, dt_f)
    x = rng.uniform(0.0, L, (m, 3))
    f_p_hat = mo.Reaction(_solver(n, dt_f, dealias), kernel, dt_f, rho_f).force_hat(x, impulse)
    assert f_p_hat.shape == (3, n, n, n // 2 + 1)
    received = -sum(dt * f for dt, f in zip(dts, forces)).sum(axis=0)
    scale = np.linalg.norm(received)  # relative to the exchanged momentum itself
    np.testing.assert_allclose(mo.fluid_impulse(f_p_hat, dt_f, rho_f), received,
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(dt_f * f_p_hat[:, 0, 0, 0].real * L**3 * rho_f, received,
                               rtol=0, atol=1e-12 * scale)


def test_per_substep_spreading_gives_the_same_identity():
    """Spreading each particle step's force at its own position (spread_add with scale
    -dt_k/dt_f) conserves the exchange just as well."""
    rng = np.random.default_rng(1)
    n, m, dt_f = 16, 500, 0.005
    impulse, dts, forces = _substep_impulse(rng, m, 10, dt_f)
    grid = np.zeros((3, n, n, n))
    x = rng.uniform(0.0, L, (m, 3))
    for dt, f in zip(dts, forces):
        x = x + rng.normal(0.0, 0.01, x.shape)  # particles move between sub-steps
        sp.spread_add(grid, x, f, "roma", scale=-dt / dt_f)
    f_p_hat = np.stack([np.fft.rfftn(grid[c]) / n**3 for c in range(3)])
    np.testing.assert_allclose(mo.fluid_impulse(f_p_hat, dt_f), -impulse.sum(axis=0),
                               rtol=0, atol=1e-12 * np.linalg.norm(impulse.sum(axis=0)))


def test_solver_mean_momentum_changes_by_the_impulse():
    """End to end with the fluid solver: the k = 0 mode moves by exactly -sum J / (rho_f L^3)."""
    rng = np.random.default_rng(2)
    n, m, dt_f = 16, 300, 0.005
    solver = _solver(n, dt_f)
    state = solver.make_state(np.zeros((3, n, n, n // 2 + 1), dtype=complex))
    impulse, _, _ = _substep_impulse(rng, m, 10, dt_f)
    x = rng.uniform(0.0, L, (m, 3))
    f_p_hat = mo.Reaction(solver, "roma", dt_f).force_hat(x, impulse)
    before = mo.fluid_momentum(state.u_hat)
    solver.step(state, f_p_hat)
    gained = mo.fluid_momentum(state.u_hat) - before
    np.testing.assert_allclose(gained, -impulse.sum(axis=0), rtol=0,
                               atol=1e-12 * np.linalg.norm(impulse.sum(axis=0)))


def test_bad_dt():
    with pytest.raises(ValueError, match="dt_fluid"):
        mo.Reaction(_solver(8, 0.005), "roma", 0.0)
