"""Sliding, rolling and twisting: stiffness below yield, yield limits, Newton's third law,
torque balance, objectivity, periodic images, composed law vs NumPy reference."""
import math

import numpy as np
import pytest

from turbagg.particles import reference as ref
from turbagg.particles.contact import compose
from turbagg.particles.contact.damping import tsuji
from turbagg.particles.contact import sliding, twisting
from turbagg.particles.contact.normal import jkr_scales
from turbagg.particles.material import Material
from turbagg.particles.records import Bodies, PairArrays, PairList

RAD = 0.02
SIGMA = 0.3
MAT = Material(young_modulus=2 * (1 - SIGMA ** 2) * 1e6, poisson=SIGMA, surface_energy=0.2,
               friction=0.3, restitution=0.5, rolling_angle_crit=0.01)
R_EFF = RAD / 2
F_C, A0, D_C = jkr_scales(R_EFF, MAT.e_eff, MAT.surface_energy)
D_EQ = 6 ** (1 / 3) * (2 - 4 / 3) * D_C
MASS = 4 / 3 * math.pi * 10 * RAD ** 3
Z = (0.0, 0.0, 0.0)


def law(**models):
    base = dict(normal="jkr", damping="none", sliding="none", rolling="none", twisting="none")
    base.update(models)
    return compose.build_contact_law(MAT, **base)


def drive(lw, vi=Z, vj=Z, wi=Z, wj=Z, steps=100, dt=1e-5, delta=D_EQ):
    """Hold the pair at overlap ``delta`` along x and integrate the springs; returns the list
    of (force on i, torque on i, torque on j, history)."""
    h = (0.0,) * 8 + (1.0,)
    out = []
    for _ in range(steps):
        f, ti, tj, h = lw.pair((2 * RAD - delta, 0.0, 0.0), vi, vj, wi, wj, RAD, RAD, MASS, MASS,
                               lw.params, h, dt)
        out.append((np.array(f), np.array(ti), np.array(tj), np.array(h)))
    return out


def test_sliding_stiffness_and_yield():
    lw = law(sliding="marshall")
    u, dt = 3e-3, 1e-5
    out = drive(lw, vi=(0.0, u, 0.0), steps=400, dt=dt)
    k_t = 8 * MAT.g_eff * A0
    f_lim = MAT.friction * 2 * F_C
    fy = np.array([o[0][1] for o in out])
    t = dt * np.arange(1, 401)
    elastic = k_t * u * t < 0.95 * f_lim
    np.testing.assert_allclose(-fy[elastic], k_t * u * t[elastic], rtol=1e-6)
    assert -fy[-1] == pytest.approx(f_lim, rel=1e-6)
    assert (-fy <= f_lim * (1 + 1e-12)).all()
    # spring rescaled at yield: |xi| k_t == limit
    assert np.linalg.norm(out[-1][3][:3]) * k_t == pytest.approx(f_lim, rel=1e-6)


def test_rolling_stiffness_and_yield():
    lw = law(rolling="marshall")
    w, dt = 5.0, 1e-5
    out = drive(lw, wi=(0, 0, w), wj=(0, 0, -w), steps=300, dt=dt)
    k_r = 4 * F_C
    m_lim = 4 * F_C * MAT.rolling_angle_crit * R_EFF
    mz = np.array([o[1][2] for o in out])
    t = dt * np.arange(1, 301)
    xi = 2 * R_EFF * w * t
    elastic = k_r * xi < 0.95 * m_lim
    assert elastic.sum() > 10
    np.testing.assert_allclose(-mz[elastic], k_r * xi[elastic], rtol=1e-6)
    assert -mz[-1] == pytest.approx(m_lim, rel=1e-6)
    np.testing.assert_allclose(out[-1][2], -out[-1][1], rtol=1e-12)  # equal and opposite
    assert np.abs(out[-1][0]).max() < 1e-12 * F_C  # pure rolling: no slip, no force


@pytest.mark.parametrize("name, factor", [("marshall", 2 / 3), ("marshall_mindlin",
                                                                3 * math.pi / 16)])
def test_twisting_stiffness_and_yield(name, factor):
    lw = law(twisting=name, sliding="marshall")
    w, dt = 8.0, 1e-5
    out = drive(lw, wi=(w, 0, 0), steps=300, dt=dt)
    k_q = 4 * MAT.g_eff * A0 ** 3
    m_lim = factor * A0 * MAT.friction * 2 * F_C
    mx = np.array([o[1][0] for o in out])
    t = dt * np.arange(1, 301)
    elastic = k_q * w * t < 0.95 * m_lim
    assert elastic.sum() > 10
    np.testing.assert_allclose(-mx[elastic], k_q * w * t[elastic], rtol=1e-6)
    assert -mx[-1] == pytest.approx(m_lim, rel=1e-6)


DELTA_LOAD = 3 * D_EQ  # compressed past equilibrium: F_ne > 0, so the limit carries a load


def _loaded_axis(lw, axis):
    """The pair held at DELTA_LOAD (constant normal load): returns (stiffness, dashpot, limit)
    of the sliding (k_T, eta_T, mu_f |F_ne + 2 F_c|) or twisting (k_Q, eta_Q, (2/3) a F_s,crit)
    axis, with F_ne read from the law's normal force."""
    f, _, _, h = lw.pair((2 * RAD - DELTA_LOAD, 0.0, 0.0), Z, Z, Z, Z, RAD, RAD, MASS, MASS,
                         lw.params, (0.0,) * 8 + (1.0,), 1e-5)
    f_ne, a = -f[0], h[7]
    assert f_ne > 0.5 * F_C
    k_t = 8 * MAT.g_eff * a
    eta_t = tsuji(a, MAT.e_eff, MASS / 2, lw.params[4])
    f_crit = MAT.friction * abs(f_ne + 2 * F_C)
    if axis == "sliding":
        return k_t, eta_t, f_crit
    return 0.5 * k_t * a * a, 0.5 * eta_t * a * a, (2 / 3) * a * f_crit


def _slide_then_stop(axis, beta, travel=4.0, steps_per_xc=1000, stop_steps=5):
    """Drive the loaded pair at a constant rate (slip velocity v_S along y, or twist rate
    Omega_T about n = x) with eta rate = beta * limit, over ``travel`` elastic ranges
    x_c = limit / k, then hold it still. Returns (q, rate, dt, steps, k, eta, limit): q is the
    resisting force (torque) component against the motion at every step."""
    lw = law(damping="tsuji", sliding="marshall", twisting="marshall")
    k, eta, limit = _loaded_axis(lw, axis)
    rate = beta * limit / eta
    dt = limit / k / (rate * steps_per_xc)
    steps = int(travel * steps_per_xc)
    h = (0.0,) * 8 + (1.0,)
    q = []
    for step in range(steps + stop_steps):
        r = rate if step < steps else 0.0
        vi, wi = ((0.0, r, 0.0), Z) if axis == "sliding" else (Z, (r, 0.0, 0.0))
        f, ti, _, h = lw.pair((2 * RAD - DELTA_LOAD, 0.0, 0.0), vi, Z, wi, Z, RAD, RAD, MASS,
                              MASS, lw.params, h, dt)
        q.append(-f[1] if axis == "sliding" else -ti[0])
    return np.array(q), rate, dt, steps, k, eta, limit


@pytest.mark.parametrize("axis", ["sliding", "twisting"])
def test_friction_work_with_dashpot(axis):
    """Steady sliding (twisting) under a constant normal load with the dashpot carrying half
    the limit, eta v_S = f_crit / 2, so the spring alone stays below the limit; then an abrupt
    stop. The driver's work W splits into the spring energy left at rest, E = q_rest^2 / (2 k)
    (at rest the force is the spring's), the dashpot's eta v^2 dt over the steps that stick
    (force below the cap) and the work against friction, which must be f_crit per unit slip
    (slip = travel over the steps at the cap; twisting: limit (2/3) a f_crit, slip an angle):
    W - E - W_stick = f_crit s. With the spring reset to xi = -(f_crit t + eta v_S) / k the
    balance holds to the discretisation, below v dt / s ~ 3e-4 (the step that reaches the cap is
    counted as slip); 1 % is the tolerance. A spring rescaled only when it alone exceeds the
    limit keeps loading at the cap and ends at f_crit / k instead of (f_crit - eta v) / k: the
    balance is then off by (beta - beta^2 / 2) x_c / s = 0.375 / 3.5, about -11 %.
    Once stopped, the force is the reset spring, f_crit - eta v, within the limit."""
    beta = 0.5
    q, rate, dt, steps, k, eta, limit = _slide_then_stop(axis, beta)
    slide, rest = q[:steps], q[steps:]
    at_cap = slide >= limit * (1 - 1e-9)
    assert 0 < (~at_cap).sum() < steps  # both phases present
    assert (slide <= limit * (1 + 1e-12)).all()
    w = slide.sum() * rate * dt
    e = rest[-1] ** 2 / (2 * k)
    w_stick = (~at_cap).sum() * eta * rate ** 2 * dt
    s = at_cap.sum() * rate * dt
    assert (w - e - w_stick) / (limit * s) == pytest.approx(1.0, rel=1e-2)
    assert (np.abs(rest) <= limit * (1 + 1e-12)).all()
    np.testing.assert_allclose(rest, (1 - beta) * limit, rtol=1e-6)


@pytest.mark.parametrize("axis", ["sliding", "twisting"])
def test_spring_within_limit_after_stop(axis):
    """With a dashpot above twice the limit (eta v = 2.5 f_crit) the reset spring holds
    |f_crit - eta v| = 1.5 f_crit while sliding; at the first step at rest the trial force is
    that spring alone, so it is capped and reset to the limit: no force above f_crit remains
    once sliding stops (bound to round-off, 1e-12)."""
    q, rate, dt, steps, k, eta, limit = _slide_then_stop(axis, 2.5, travel=2.0, steps_per_xc=50)
    assert (np.abs(q) <= limit * (1 + 1e-12)).all()
    np.testing.assert_allclose(np.abs(q[steps:]), limit, rtol=1e-9)


def test_yield_without_stiffness():
    """At a = 0 (k_T = k_Q = 0) a dashpot above the limit is capped without dividing by the
    stiffness: the force is the limit along -v_S, the spring is emptied (no NaN), compiled and
    NumPy point functions agree."""
    n, v_s = (1.0, 0.0, 0.0), (0.0, 2.0, -1.0)
    for fn, nn in ((sliding.marshall, n), (ref.sliding_marshall, np.array(n))):
        f, x = fn((0.0, 1e-6, 0.0), v_s, nn, 0.0, 1.0, 0.5, 1e-5)
        np.testing.assert_allclose(f, -0.5 * np.array(v_s) / math.sqrt(5.0), rtol=1e-12)
        assert tuple(x) == (0.0, 0.0, 0.0)
    for fn in (twisting._spring_dashpot, ref._twist):
        assert fn(1e-3, 3.0, 0.0, 1.0, 0.5, 1e-5) == (-0.5, 0.0)


def _random_pair(rng, overlap_scale=1.0):
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    ri, rj = rng.uniform(0.015, 0.025, 2)
    delta = rng.uniform(-0.5, 3.0) * D_C * overlap_scale
    dx = n * (ri + rj - delta)
    vi, vj, wi, wj = (tuple(rng.normal(scale=s, size=3)) for s in (0.05, 0.05, 3.0, 3.0))
    xs = rng.normal(size=3) * 1e-6
    xr = rng.normal(size=3) * 1e-6
    h = (*xs, *xr, rng.normal() * 1e-3, A0 * rng.uniform(0.5, 1.5), 1.0)
    mi, mj = 4 / 3 * math.pi * 10 * np.array([ri, rj]) ** 3
    return tuple(dx), vi, vj, wi, wj, ri, rj, mi, mj, h


FULL = dict(normal="jkr", damping="tsuji", sliding="marshall", rolling="marshall",
            twisting="marshall")


def _one_pair(lw, x, v, w, radius, mass, box, hist):
    """The law's pair loop and gather on the one pair (0, 1) of two particles, with a 1e-5
    step; returns its PairArrays (pair results, gathered force and torque, updated hist)."""
    b = Bodies(x, v, w, np.zeros((2, 3), np.int64), radius, mass, 1.0 / mass, 1.0 / mass)
    pl = PairList(np.array([0]), np.array([1]), np.array([0, 1, 1]), np.array([0, 0, 1]), np.array([0]), x.copy())
    pa = PairArrays(lw.params, hist, np.empty((0, 4)), *(np.zeros((1, 3)) for _ in range(3)),
                    np.zeros((2, 3)), np.zeros((2, 3)))
    both = np.ones(2, np.uint8)
    lw.pair_loop(b, box, pl, both, pa, 1e-5)
    compose.gather(pl, pa, both)
    return pa


@pytest.mark.parametrize("lever", compose.LEVER_ARMS)
def test_third_law_and_torque_balance(lever):
    """Force: F_j = -F_i (by construction of the gather). Torque: about the contact point
    c = x_i + l_i n the pair torques balance, T_i + T_j + (x_i - c) x F_i + (x_j - c) x F_j = 0,
    which with l_i + l_j = d is exact angular-momentum conservation; with lever_arm 'radius'
    (l = r) the defect is exactly delta n x F_s."""
    lw = compose.build_contact_law(MAT, lever_arm=lever, **FULL)
    rng = np.random.default_rng(3)
    for _ in range(50):
        dx, vi, vj, wi, wj, ri, rj, mi, mj, h = _random_pair(rng)
        x = np.array([[0.5, 0.5, 0.5], np.add((0.5, 0.5, 0.5), dx)])
        st = dict(v=np.array([vi, vj]), w=np.array([wi, wj]))
        pa = _one_pair(lw, x, st["v"], st["w"], np.array([ri, rj]), np.array([mi, mj]), 1.0, np.array([h]))
        force, torque = pa.force, pa.torque
        np.testing.assert_array_equal(force[0], -force[1])
        lz = np.cross(x[0], force[0]) + np.cross(x[1], force[1]) + torque[0] + torque[1]
        scale = np.abs(np.cross(x[0], force[0])).max() + np.abs(torque).max()
        d = np.linalg.norm(dx)
        n = np.asarray(dx) / d
        if lever == "contact_point":
            assert np.abs(lz).max() <= 1e-13 * scale
        else:
            f_s = force[0] - np.dot(force[0], n) * n
            np.testing.assert_allclose(lz, (ri + rj - d) * np.cross(n, f_s), rtol=1e-6,
                                       atol=1e-13 * scale)


def _rot(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_objectivity_static():
    """The composed law is frame-indifferent: rotating every input vector rotates the outputs."""
    lw = compose.build_contact_law(MAT, **FULL)
    rng = np.random.default_rng(4)
    for _ in range(30):
        dx, vi, vj, wi, wj, ri, rj, mi, mj, h = _random_pair(rng)
        n = np.asarray(dx) / np.linalg.norm(dx)
        h = np.array(h)
        h[0:3] -= np.dot(h[0:3], n) * n  # stored springs lie in the tangent plane
        h[3:6] -= np.dot(h[3:6], n) * n
        q = _rot(rng)
        out = lw.pair(dx, vi, vj, wi, wj, ri, rj, mi, mj, lw.params, tuple(h), 1e-5)
        rot = lambda a: tuple(q @ np.asarray(a))  # noqa: E731
        hq = (*rot(h[0:3]), *rot(h[3:6]), *h[6:])
        outq = lw.pair(rot(dx), rot(vi), rot(vj), rot(wi), rot(wj), ri, rj, mi, mj, lw.params,
                       hq, 1e-5)
        for a, b in zip(out[:3], outq[:3]):
            np.testing.assert_allclose(q @ np.asarray(a), b, rtol=1e-9,
                                       atol=1e-12 * max(np.abs(a).max(), 1e-30))
        np.testing.assert_allclose(q @ np.array(out[3][0:3]), outq[3][0:3], rtol=1e-9,
                                   atol=1e-18)


def test_objectivity_rigid_rotation_keeps_spring():
    """A loaded pair (stretched sliding spring) rotating rigidly about an axis normal to n keeps
    |xi_s| and its force turns with the pair."""
    lw = law(sliding="marshall")
    w = 5.0  # rad / time unit, axis z; contact normal starts along x
    dt = 1e-5
    d = 2 * RAD - D_EQ
    xi0 = np.array([0.0, 0.0, 2e-7])  # spring along z (the rotation axis) ...
    h = (*xi0, 0, 0, 0, 0, A0, 1.0)
    xi1 = np.array([0.0, 2e-7, 0.0])  # ... and one in the rotation plane
    h1 = (*xi1, 0, 0, 0, 0, A0, 1.0)
    for k in range(1, 2001):
        th = w * k * dt
        n = np.array([math.cos(th), math.sin(th), 0.0])
        t = np.array([-math.sin(th), math.cos(th), 0.0])
        # rigid rotation: v = w x x about the pair centre, Omega = w for both (no slip)
        vi = tuple(np.cross((0, 0, w), -0.5 * d * n))
        vj = tuple(np.cross((0, 0, w), 0.5 * d * n))
        f, _, _, h = lw.pair(tuple(d * n), vi, vj, (0, 0, w), (0, 0, w), RAD, RAD, MASS, MASS,
                             lw.params, h, dt)
        f1, _, _, h1 = lw.pair(tuple(d * n), vi, vj, (0, 0, w), (0, 0, w), RAD, RAD, MASS,
                               MASS, lw.params, h1, dt)
    assert np.linalg.norm(h[:3]) == pytest.approx(2e-7, rel=1e-9)
    assert np.linalg.norm(h1[:3]) == pytest.approx(2e-7, rel=1e-9)
    np.testing.assert_allclose(np.array(h1[:3]) / 2e-7, t, atol=1e-3)  # turned with the pair
    np.testing.assert_allclose(np.array(h[:3]) / 2e-7, (0, 0, 1), atol=1e-9)
    k_t = 8 * MAT.g_eff * A0
    np.testing.assert_allclose(np.array(f1) - np.dot(f1, n) * n, -k_t * 2e-7 * t,
                               rtol=0, atol=1e-3 * k_t * 2e-7)


def test_periodic_image_gives_same_forces():
    lw = compose.build_contact_law(MAT, **FULL)
    rng = np.random.default_rng(5)
    box = 0.3
    dx, vi, vj, wi, wj, ri, rj, mi, mj, h = _random_pair(rng)
    out = []
    for shift in (0.1, box - 0.01):  # second copy straddles the x = L boundary
        xi = np.array([shift, 0.15, 0.15])
        xj = xi + dx
        x = np.mod(np.array([xi, xj]), box)
        pa = _one_pair(lw, x, np.array([vi, vj]), np.array([wi, wj]), np.array([ri, rj]), np.array([mi, mj]),
                       box, np.array([h]))
        out.append((pa.f_pair, pa.ti_pair, pa.tj_pair, pa.hist))
    for a, b in zip(*out):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-15)


def _combos():
    """Every entry of every family once, the other axes at the full default."""
    seen = []
    for axis, table in compose.FAMILIES.items():
        for name in table:
            c = dict(FULL, **{axis: name})
            if c["normal"] != "jkr":
                c.update(rolling="none")
                if c["normal"] == "none":
                    c.update(sliding="none", twisting="none", damping="none")
            if c not in seen:
                seen.append(c)
    return seen


@pytest.mark.parametrize("models", _combos(), ids=lambda c: "-".join(c.values()))
def test_composed_law_matches_reference(models):
    mat = MAT if models["normal"] == "jkr" else Material(young_modulus=MAT.young_modulus,
                                                         restitution=0.5)
    for lever in compose.LEVER_ARMS:
        lw = compose.build_contact_law(mat, lever_arm=lever, **models)
        rng = np.random.default_rng(6)
        for _ in range(40):
            args = _random_pair(rng, overlap_scale=30.0 if models["normal"] != "jkr" else 1.0)
            got = lw.pair(*args[:-1], lw.params, args[-1], 1e-5)
            exp = ref.pair(lw, *args[:-1], np.array(args[-1]), 1e-5)
            for g, e in zip(got, exp):
                np.testing.assert_allclose(g, e, rtol=1e-10, atol=1e-14 * (np.abs(e).max()
                                                                           + 1e-300))
