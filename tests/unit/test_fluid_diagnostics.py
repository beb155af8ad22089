"""Diagnostics: formulas of physics.md section 1 and the Taylor-Green values at t = 0."""
import numpy as np
import pytest

from turbagg.fluid import initial
from turbagg.fluid.diagnostics import shell_spectrum, turbulence_scales
from turbagg.fluid.solver import FluidSolver, FluidState


def test_scales_formulas():
    q, eps, nu = 0.111, 0.0135, 0.001
    d = turbulence_scales(q, eps, nu)
    u0 = np.sqrt(2 * q / 3)
    lam = np.sqrt(15 * nu / eps) * u0
    assert d["u0"] == pytest.approx(u0)
    assert d["lambda"] == pytest.approx(lam)
    assert d["l0"] == pytest.approx(0.5 * u0 ** 3 / eps)
    assert d["eta"] == pytest.approx((nu ** 3 / eps) ** 0.25)
    assert d["re_lambda"] == pytest.approx(u0 * lam / nu)
    assert d["re_lambda_q"] == pytest.approx(np.sqrt(q) * lam / nu)
    assert d["t_l"] == pytest.approx(d["l0"] / u0)
    assert d["tau_eta"] == pytest.approx(np.sqrt(nu / eps))
    assert d["u_eta"] == pytest.approx((nu * eps) ** 0.25)
    # physics.md: Table 1 values give Re_lambda ~ 81 (u0 lambda / nu) and ~ 99 (q^1/2 lambda/nu)
    assert 75 < d["re_lambda"] < 85 and 95 < d["re_lambda_q"] < 105


def test_taylor_green_t0_diagnostics():
    s = FluidSolver(16, 0.01, 0.01, threads=2)
    st = FluidState(u_hat=initial.taylor_green(s.grid))
    d = s.diagnostics(st)
    assert d["q"] == pytest.approx(1 / 8, rel=1e-15)
    assert d["epsilon"] == pytest.approx(0.0075, rel=1e-14)   # 3 nu A^2 / 4
    k, e = s.spectrum(st)
    assert k[2] == 2 and e[2] == pytest.approx(1 / 8, rel=1e-15)  # |k| = sqrt(3) -> shell 2
    assert e.sum() == pytest.approx(d["q"], rel=1e-15)
    assert d["power_in"] == 0.0 and d["e_mean"] == 0.0
    np.testing.assert_array_equal(d["mean_velocity"], 0)
    # CFL: max(|u|+|v|+|w|) = 2 at x = y = pi/4 style points -> cfl <= 2 dt / dx
    assert 0 < s.cfl(st) <= 2 * s.dt / s.grid.dx + 1e-12


def test_spectrum_counts_both_halves():
    s = FluidSolver(16, 0.01, 0.01, threads=2)
    u = np.zeros((3,) + s.grid.spectral_shape, complex)
    u[0, 0, 1, 2] = 0.1  # a kz > 0 mode stands for itself and its conjugate
    k, e = shell_spectrum(s.grid, u)
    assert e[2] == pytest.approx(2 * 0.5 * 0.01)
