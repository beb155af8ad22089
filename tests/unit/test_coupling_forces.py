"""Fluid forces on particles (eqs. 6-8, Saffman, Magnus): limits, symmetries, Stokes relaxation."""
import numpy as np
import pytest

from turbagg.coupling import forces as fo

MU = 0.001


def _random_state(m=200, seed=0):
    rng = np.random.default_rng(seed)
    u, w, v, om = (rng.standard_normal((m, 3)) for _ in range(4))
    d = rng.uniform(0.01, 0.08, m)
    phi = rng.uniform(0.0, 0.5, m)
    return u, w, v, om, d, phi


def _only(**on):
    sw = dict(drag=False, crowding=False, torque=False, saffman=False, magnus=False)
    sw.update(on)
    return fo.FluidForceParams(MU, 1.0, **sw)


def test_di_felice_exponent():
    assert fo.di_felice_zeta(10 ** 1.5) == pytest.approx(3.05, abs=1e-15)  # minimum
    assert fo.di_felice_zeta(0.0) == 3.7  # limit used at zero slip
    assert fo.di_felice_zeta(1e-12) == pytest.approx(3.7, abs=1e-12)
    assert fo.di_felice_zeta(1e12) == pytest.approx(3.7, abs=1e-12)
    # log10, not ln (physics.md [fix]): one decade from the minimum
    assert fo.di_felice_zeta(10 ** 2.5) == pytest.approx(3.7 - 0.65 * np.exp(-0.5), rel=1e-14)
    re = np.logspace(-3, 5, 200)
    z = np.array([fo.di_felice_zeta(r) for r in re])
    assert np.all((z >= 3.05 - 1e-15) & (z <= 3.7))


def test_crowding_factor_limits():
    for re in (0.0, 1e-3, 10 ** 1.5, 1e4):
        assert fo.crowding_factor(0.0, re) == 1.0  # Stokes limit exactly
    assert fo.crowding_factor(0.2, 0.0) == pytest.approx(0.8 ** -2.7, rel=1e-14)
    assert fo.crowding_factor(0.2, 10 ** 1.5) == pytest.approx(0.8 ** -2.05, rel=1e-14)


def test_stokes_drag_value():
    p = _only(drag=True, crowding=True)
    u = np.array([[0.3, -0.2, 0.1]])
    f, m = fo.fluid_forces(p, u, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), 0.04)
    np.testing.assert_allclose(f, 3 * np.pi * MU * 0.04 * u, rtol=1e-15)
    assert not m.any()


def test_drag_opposes_slip_and_crowding_increases_it():
    u, w, v, om, d, phi = _random_state()
    f, _ = fo.fluid_forces(_only(drag=True, crowding=True), u, w, v, om, d, phi)
    f1, _ = fo.fluid_forces(_only(drag=True), u, w, v, om, d, phi)
    slip = u - v
    # force along the slip, i.e. against the particle's motion relative to the fluid
    assert np.all((f * slip).sum(axis=1) > 0)
    np.testing.assert_allclose(np.cross(f, slip), 0.0, atol=1e-15)
    ratio = np.linalg.norm(f, axis=1) / np.linalg.norm(f1, axis=1)
    assert np.all(ratio >= 1.0)
    re = np.linalg.norm(slip, axis=1) * d / MU
    np.testing.assert_allclose(ratio, (1 - phi) ** (1 - np.array(
        [fo.di_felice_zeta(r) for r in re])), rtol=1e-13)


@pytest.mark.parametrize("lift", ["saffman", "magnus"])
def test_lift_perpendicular_to_slip(lift):
    u, w, v, om, d, phi = _random_state(seed=1)
    f, _ = fo.fluid_forces(_only(**{lift: True}), u, w, v, om, d, phi)
    slip = u - v
    cos = (f * slip).sum(axis=1) / (np.linalg.norm(f, axis=1) * np.linalg.norm(slip, axis=1))
    np.testing.assert_allclose(cos, 0.0, atol=1e-14)
    axis = w if lift == "saffman" else om - 0.5 * w
    np.testing.assert_allclose((f * axis).sum(axis=1), 0.0, atol=1e-14)


def test_saffman_value_and_zero_vorticity():
    p = _only(saffman=True)
    u = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    w = np.array([[0.0, 0.0, 4.0], [0.0, 0.0, 0.0]])
    f, _ = fo.fluid_forces(p, u, w, np.zeros((2, 3)), np.zeros((2, 3)), 0.02)
    # (u - v) x omega = (1,0,0) x (0,0,4) = (0,-4,0); |omega|^-1/2 = 1/2; (mu rho)^1/2
    np.testing.assert_allclose(f[0], [0.0, -1.615 * 0.02**2 * np.sqrt(MU) * 2.0, 0.0],
                               rtol=1e-15)
    assert not f[1].any() and np.isfinite(f).all()


def test_magnus_value():
    p = _only(magnus=True)
    f, _ = fo.fluid_forces(p, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 2.0]]),
                           np.zeros((1, 3)), np.array([[0.0, 0.0, 3.0]]), 0.02)
    # (1,0,0) x (0,0,3-1) = (0,-2,0)
    np.testing.assert_allclose(f[0], [0.0, -np.pi / 8 * 0.02**3 * 2.0, 0.0], rtol=1e-15)


def test_torque_zero_at_half_vorticity_and_opposes_relative_spin():
    u, w, v, om, d, phi = _random_state(seed=2)
    p = fo.FluidForceParams(MU)
    _, m0 = fo.fluid_forces(p, u, w, v, 0.5 * w, d, phi)
    assert not m0.any()
    _, m = fo.fluid_forces(p, u, w, v, om, d, phi)
    rel = om - 0.5 * w
    np.testing.assert_allclose(m, -np.pi * MU * d[:, None] ** 3 * rel, rtol=1e-15)
    # Magnus also vanishes at Omega = omega/2
    f_m, _ = fo.fluid_forces(_only(magnus=True), u, w, v, 0.5 * w, d, phi)
    assert not f_m.any()


def test_all_off_gives_zero_and_phi_checked():
    u, w, v, om, d, phi = _random_state(seed=3)
    f, m = fo.fluid_forces(_only(), u, w, v, om, d, phi)
    assert not f.any() and not m.any()
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        fo.fluid_forces(fo.FluidForceParams(MU), u, w, v, om, d, np.full(len(d), 1.0))
    with pytest.raises(ValueError, match="mu"):
        fo.FluidForceParams(0.0)


def test_response_time():
    assert fo.particle_response_time(10.0, 0.04, MU) == pytest.approx(10 * 0.04**2 / 0.018)


def test_stokes_relaxation_time_constant():
    """A particle released at rest in a uniform stream U relaxes as U (1 - exp(-t/tau_p))
    (drag only, phi = 0), integrated with small explicit steps of the force kernel."""
    rho_p, d = 10.0, 0.04
    tau = fo.particle_response_time(rho_p, d, MU)
    mass = rho_p * np.pi * d**3 / 6.0
    U = np.array([[0.5, -0.2, 0.1]])  # Re_p = 11: f = 1 only because phi = 0
    p = fo.FluidForceParams(MU, drag=True, crowding=True, torque=False, saffman=False,
                            magnus=False)
    steps = 2000
    dt = tau / steps
    v = np.zeros((1, 3))
    z3 = np.zeros((1, 3))
    force, moment = np.empty((1, 3)), np.empty((1, 3))
    for _ in range(steps):  # midpoint rule (2nd order)
        fo.fluid_forces(p, U, z3, v, z3, d, 0.0, force, moment)
        vh = v + 0.5 * dt * force / mass
        fo.fluid_forces(p, U, z3, vh, z3, d, 0.0, force, moment)
        v = v + dt * force / mass
    expected = U * (1.0 - np.exp(-1.0))
    np.testing.assert_allclose(v, expected, rtol=1e-2)
    np.testing.assert_allclose(v, expected, rtol=1e-6)  # in fact far tighter than 1 %
