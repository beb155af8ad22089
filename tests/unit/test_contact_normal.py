"""Normal contact laws: JKR statics, Hertz limit, Newton inversion, numba vs NumPy reference."""
import math

import numpy as np
import pytest

from turbagg.particles import reference as ref
from turbagg.particles.contact import normal as nm

R, E, GAMMA = 0.01, 1.0e6, 0.2
F_C, A0, D_C = nm.jkr_scales(R, E, GAMMA)


def jkr(delta, bonded=1.0, a_prev=0.0, brk=1.0):
    return nm.jkr(delta, R, E, F_C, A0, D_C, a_prev, bonded, brk)


def test_scales_formulas():
    assert F_C == pytest.approx(3 * math.pi * GAMMA * R, rel=1e-14)
    assert A0 == pytest.approx((9 * math.pi * GAMMA * R ** 2 / E) ** (1 / 3), rel=1e-14)
    assert D_C == pytest.approx(A0 ** 2 / (2 * 6 ** (1 / 3) * R), rel=1e-14)


def test_equilibrium_overlap_1211_delta_c():
    d_eq = 6 ** (1 / 3) * (2 - 4 / 3)  # eq. 10 at x = 1
    assert d_eq == pytest.approx(1.211, abs=1e-3)
    f, a, b = jkr(d_eq * D_C)
    assert abs(f) < 1e-12 * F_C
    assert a == pytest.approx(A0, rel=1e-12)
    assert b == 1.0


def test_max_tension_at_0p4807_delta_c():
    d = np.linspace(-0.99, 0.0, 20001) * D_C
    f = np.array([jkr(x)[0] for x in d])
    k = int(np.argmin(f))
    assert f[k] == pytest.approx(-F_C, rel=1e-7)
    assert d[k] / D_C == pytest.approx(-0.4807, abs=2e-4)


@pytest.mark.parametrize("criterion, ratio", [("delta_c", 1.0), ("max_tension", 0.4807)])
def test_separation_at_configured_criterion(criterion, ratio):
    brk = nm.BREAK_RATIOS[criterion]
    inside = jkr(-(ratio - 1e-4) * D_C, brk=brk)
    outside = jkr(-(ratio + 1e-4) * D_C, brk=brk)
    assert inside[2] == 1.0 and inside[0] < 0
    assert outside == (0.0, 0.0, 0.0)
    if criterion == "delta_c":
        # the branch is vertical at -delta_c (d delta/ds = 0): F approaches -5/9 F_c like a root
        assert inside[0] == pytest.approx(-5 / 9 * F_C, rel=0.03)
        assert jkr(-D_C * (1 - 1e-12))[0] == pytest.approx(-5 / 9 * F_C, rel=1e-4)
    else:
        assert inside[0] == pytest.approx(-F_C, rel=1e-6)


def test_snap_in_at_zero_overlap():
    assert jkr(-1e-9 * D_C, bonded=0.0) == (0.0, 0.0, 0.0)  # approaching: no long-range force
    f, a, b = jkr(0.0, bonded=0.0)
    assert b == 1.0
    assert f == pytest.approx(-8 / 9 * F_C, rel=1e-12)
    assert a / A0 == pytest.approx(0.763, abs=5e-4)


def test_newton_warm_and_cold_start_agree():
    rng = np.random.default_rng(0)
    for d in rng.uniform(-0.999, 50.0, 200):
        s_cold = nm.jkr_contact_radius(d * D_C, D_C, 0.0)
        for s_prev in (0.55, 0.8, 1.0, 3.0):
            s_warm = nm.jkr_contact_radius(d * D_C, D_C, s_prev)
            assert s_warm == pytest.approx(s_cold, rel=1e-13, abs=1e-13)
        g = 2 * s_cold ** 4 - 4 / 3 * s_cold - d / 6 ** (1 / 3)
        assert abs(g) < 1e-12 * max(1.0, abs(d))


def test_hertz_force_exponent_three_halves():
    d = np.logspace(-7, -4, 20)
    f = np.array([nm.hertz(x, R, E, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)[0] for x in d])
    slope = np.polyfit(np.log(d), np.log(f), 1)[0]
    assert slope == pytest.approx(1.5, abs=1e-10)
    assert f[0] == pytest.approx(4 / 3 * E * math.sqrt(R) * d[0] ** 1.5, rel=1e-12)
    assert nm.hertz(-1e-9, R, E, 0, 0, 0, 0, 1.0, 1.0) == (0.0, 0.0, 0.0)


def test_jkr_large_overlap_tends_to_hertz():
    d = 1e4 * D_C  # a >> a0: adhesion negligible
    f = jkr(d)[0]
    fh = nm.hertz(d, R, E, 0, 0, 0, 0, 0, 1.0)[0]
    assert f == pytest.approx(fh, rel=0.03)


@pytest.mark.parametrize("name", sorted(nm.NORMAL))
def test_normal_numba_matches_reference(name):
    rng = np.random.default_rng(1)
    for _ in range(300):
        d = rng.uniform(-1.2, 20.0) * D_C
        bonded = float(rng.integers(0, 2))
        a_prev = rng.uniform(0, 2) * A0 * bonded
        args = (d, R, E, F_C, A0, D_C, a_prev, bonded, 1.0)
        got = nm.NORMAL[name].fn(*args)
        exp = ref.NORMAL[name](*args)
        np.testing.assert_allclose(got, exp, rtol=1e-13, atol=1e-300)


def test_newton_stop_leaves_root_to_round_off():
    """The early stop of the JKR inversion (predicted error < NEWTON_TOL s) returns the root of
    2 s^4 - (4/3) s - D to ~1e-14 relative, from cold and warm starts, as the reference does."""
    rng = np.random.default_rng(21)
    for _ in range(400):
        d = rng.uniform(-0.99, 30.0) * 6 ** (1 / 3)  # delta / delta_c in (-1, 30)
        dd = d / 6 ** (1 / 3)
        # root by bisection on the stable branch (g increasing for s >= 6^(-1/3))
        lo, hi = nm.S_MIN, max(1.0, (1.5 * max(dd, 0.0)) ** 0.25) + 1.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if 2 * mid ** 4 - 4 / 3 * mid - dd > 0:
                hi = mid
            else:
                lo = mid
        for s_prev in (0.0, lo * (1 + rng.normal(0, 1e-3)), lo * (1 + rng.normal(0, 1e-6))):
            s = nm.jkr_contact_radius(d, 1.0, s_prev)
            assert s == pytest.approx(lo, rel=2e-14)
            assert s == pytest.approx(ref.jkr_contact_radius(d, 1.0, s_prev), rel=1e-15)
