"""Taylor-Green vortex at Re = 100 (nu = 0.01, A = 1) against Brachet et al. (1983, J. Fluid Mech.
130, 411) and the discrete energy balance dE/dt = -epsilon.

Reference values (physics.md section 5): epsilon(0) = 3 nu A^2 / 4 = 0.0075 exactly (q = A^2/8,
all energy at |k|^2 = 3, epsilon = 2 nu * 3 * q); dissipation peak ~ 0.0130 near t ~ 4.9.
"""
import numpy as np
import pytest

from turbagg.fluid import initial
from turbagg.fluid.diagnostics import dissipation, kinetic_energy
from turbagg.fluid.solver import FluidSolver, FluidState

NU = 0.01


def _run(n, dt, t_end, every=1):
    s = FluidSolver(n, NU, dt, threads=1)  # tiny grids: one thread is fastest on a busy machine
    st = FluidState(u_hat=initial.taylor_green(s.grid, amplitude=1.0))
    t, e, eps = [0.0], [kinetic_energy(s.grid, st.u_hat)], [dissipation(s.grid, st.u_hat, NU)]
    for i in range(int(round(t_end / dt))):
        s.step(st)
        if (i + 1) % every == 0:
            s.check_finite(st)
            t.append((i + 1) * dt)
            e.append(kinetic_energy(s.grid, st.u_hat))
            eps.append(dissipation(s.grid, st.u_hat, NU))
    return np.array(t), np.array(e), np.array(eps)


def _balance_error(dt, t_end=1.0, n=32):
    """Relative error of the centred energy balance at the midpoints t_1 .. t_{M-1}."""
    t, e, eps = _run(n, dt, t_end)
    dedt = (e[2:] - e[:-2]) / (2 * dt)
    return np.abs(dedt + eps[1:-1]) / eps[1:-1]


def test_initial_dissipation_exact():
    s = FluidSolver(32, NU, 0.01, threads=2)
    u = initial.taylor_green(s.grid)
    assert dissipation(s.grid, u, NU) == pytest.approx(3 * NU / 4, rel=1e-14)
    assert kinetic_energy(s.grid, u) == pytest.approx(1 / 8, rel=1e-15)


def test_energy_balance_second_order():
    """dE/dt = -epsilon exactly for the semi-discrete system (the dealiased Lamb vector does no
    work: sum u_hat* . P(u x omega) = <u . (u x omega)> = 0).  The centred difference of E and
    the AB2 + integrating-factor step each add O(dt^2): we measured |dE/dt + eps| / eps ~ 1.4e-5
    at dt = 0.01, so 2e-4 leaves a factor > 10; halving dt must divide the error by ~4 (>3).
    The first midpoint involves the explicit-Euler starter step, which is first order: its
    error is O(dt) (~5e-3 at dt = 0.01, halving with dt), checked separately."""
    err1 = _balance_error(0.01)
    err2 = _balance_error(0.005)
    assert err1[1:].max() < 2e-4
    assert err1[1:].max() / err2[1:].max() > 3.0
    assert err1[0] < 1e-2 and 1.8 < err1[0] / err2[0] < 2.2


def _peak(n, dt):
    # the maximum is broad (epsilon changes by < 0.5 % over 4.6 < t < 5.2): sample every step
    t, e, eps = _run(n, dt, 6.0)
    i = int(np.argmax(eps))
    return eps[i], t[i], eps


def test_dissipation_peak_32():
    """32^3 (k_max eta ~ 0.9 at the peak): measured peak 0.012945 at t = 4.86, 0.25 % below
    the 64^3 value (0.012975 at t = 4.89); Brachet's 0.0130 is quoted to 3 figures (+-0.4 %).
    Tolerances: 1.5 % on the value, +-0.25 on the time of the broad maximum."""
    eps_max, t_max, eps = _peak(32, 0.01)
    assert eps_max == pytest.approx(0.0130, rel=0.015)
    assert abs(t_max - 4.9) < 0.25
    assert eps[0] == pytest.approx(0.0075, rel=1e-14)
    # viscous decay dominates at first (epsilon dips by ~0.5 % until t ~ 0.3), then vortex
    # stretching makes it rise monotonically to the peak
    assert eps[int(0.2 / 0.01)] < eps[0]
    assert np.all(np.diff(eps[int(1.0 / 0.01): int(4.5 / 0.01)]) > 0)


@pytest.mark.slow
def test_dissipation_peak_64():
    """64^3, resolved (k_max eta ~ 1.9): 1 % on the value, +-0.15 on the time."""
    eps_max, t_max, _ = _peak(64, 0.01)
    assert eps_max == pytest.approx(0.0130, rel=0.01)
    assert abs(t_max - 4.9) < 0.15
