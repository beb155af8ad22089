"""Engine: neighbour list, history merge, kernels vs NumPy reference, conservation laws, thread
independence, checkpoints, subset advance."""
import copy
import math

import numba
import numpy as np
import pytest

from turbagg.particles import reference as ref
from turbagg.particles.contacts import (cover_flight, evaluate, evaluated, get_history, listed_pairs, rebuild,
                                       set_history)
from turbagg.particles.history import merge_history
from turbagg.particles.integrator import active_mask, advance, free_flight
from turbagg.particles.records import Bodies, Loads, bodies, pair_arrays, pair_list
from turbagg.particles.material import Material, contact_scales
from turbagg.particles.neighbors import build_neighbor_list
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

RAD, RHO = 0.02, 10.0
YOUNG = 2 * (1 - 0.3 ** 2) * 1e6
ADHESIVE = Material(young_modulus=YOUNG, surface_energy=0.2, restitution=0.3)
FULL = dict(normal="jkr", damping="tsuji", sliding="marshall", rolling="marshall",
            twisting="marshall")
DT = 1.25e-5


def cluster(n=10, keep=0.7, vstd=0.1, wstd=5.0, seed=0, margin=1.5):
    """Diluted simple cubic lattice touching at the JKR equilibrium overlap, in a box ``margin``
    times larger than the cluster (no contact crosses the periodic boundary)."""
    mass = 4 / 3 * math.pi * RHO * RAD ** 3
    d_c = contact_scales(ADHESIVE, RAD, RAD, mass, mass).delta_c
    h = 2 * RAD - 1.2114 * d_c
    box = margin * n * h
    g = (np.arange(n) + 0.5) * h + 0.5 * (box - n * h)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    x = x[rng.random(len(x)) < keep]
    v = rng.normal(0, vstd, x.shape)
    w = rng.normal(0, wstd, x.shape)
    return ParticleState(x, v, w, RAD, RHO, box)


def test_cell_list_matches_brute_force():
    rng = np.random.default_rng(1)
    for box, n in ((1.0, 3000), (0.1, 100)):  # cell path and the all-pairs path
        x = rng.random((n, 3)) * box
        r = rng.uniform(0.01, 0.02, n)
        nl = build_neighbor_list(x, r, box, 0.001, 0.004)
        assert (nl.n_cells >= 3) == (box == 1.0)
        pi, pj = ref.neighbor_pairs(x, r, box, 0.005)
        np.testing.assert_array_equal(nl.pi, pi)
        np.testing.assert_array_equal(nl.pj, pj)
        np.testing.assert_array_equal(nl.keys, pi * n + pj)
        # CSR transpose lists every pair of p as j
        for p in rng.integers(0, n, 20):
            ks = nl.col_pair[nl.col_ptr[p]:nl.col_ptr[p + 1]]
            np.testing.assert_array_equal(ks, np.flatnonzero(nl.pj == p))


def test_history_merge_carries_rows_and_refuses_lost_bonds():
    old_keys = np.array([3, 7, 12, 20])
    old = np.arange(4 * 9, dtype=float).reshape(4, 9)
    old[:, 8] = [1, 0, 1, 1]
    new = merge_history(old_keys, old, np.array([1, 3, 7, 12, 20, 25]))
    np.testing.assert_array_equal(new[1:5], old)
    assert not new[[0, 5]].any()
    merge_history(old_keys, old, np.array([3, 12, 20]))  # unbonded key 7 may go
    with pytest.raises(ValueError, match="bonded pair key 12"):
        merge_history(old_keys, old, np.array([3, 7, 20]))


def test_pair_loop_and_gather_match_reference():
    st = cluster(n=6, keep=0.8)
    s = DEMSystem(st, ADHESIVE, models=FULL)
    s.step(DT, 20)  # non-trivial history
    cs = s.contacts
    active = np.ones(st.n, np.uint8)
    active[::3] = 0
    b = bodies(st, st.mass, 1 / st.mass, 1 / st.inertia)
    f_ref, t_ref, h_ref = ref.contact_forces(s.law, b, st.box, pair_list(cs.nlist), active, cs.hist, DT)
    evaluate(cs, st, active, DT)
    scale_f = np.abs(f_ref).max()
    np.testing.assert_allclose(cs.force, f_ref, rtol=0, atol=1e-11 * scale_f)
    np.testing.assert_allclose(cs.torque, t_ref, rtol=0, atol=1e-11 * np.abs(t_ref).max())
    np.testing.assert_allclose(cs.hist, h_ref, rtol=1e-10, atol=1e-18)


def test_momentum_conserved_in_adhesive_run():
    """1000-site adhesive cluster (~700 particles, JKR + Tsuji + sliding + rolling + twisting):
    linear and angular momentum (unwrapped positions, contact torques included) to round-off."""
    st = cluster(n=10, keep=0.7)
    s = DEMSystem(st, ADHESIVE, models=FULL, dt=DT, v_impact=0.5)
    p0, l0 = s.linear_momentum(), s.angular_momentum()
    pscale = np.sum(st.mass * np.linalg.norm(st.v, axis=1))
    lscale = np.sum(st.inertia * np.linalg.norm(st.omega, axis=1)) + np.sum(
        np.linalg.norm(np.cross(st.unwrapped(), st.mass[:, None] * st.v), axis=1))
    s.step(DT, 200)
    assert s.n_bonded() > st.n  # the run exercised many contacts
    np.testing.assert_allclose(s.linear_momentum() - p0, 0, atol=1e-13 * pscale)
    np.testing.assert_allclose(s.angular_momentum() - l0, 0, atol=1e-13 * lscale)


def _hertz_energy(s):
    st, nl = s.state, s.contacts.nlist
    d = st.x[nl.pj] - st.x[nl.pi]
    d -= st.box * np.floor(d / st.box + 0.5)
    r_i, r_j = st.radius[nl.pi], st.radius[nl.pj]
    delta = np.maximum(r_i + r_j - np.linalg.norm(d, axis=1), 0)
    r_eff = r_i * r_j / (r_i + r_j)
    pe = np.sum(8 / 15 * s.law.material.e_eff * np.sqrt(r_eff) * delta ** 2.5)
    return sum(s.kinetic_energy()) + pe


def test_energy_conserved_hertz_only():
    mat = Material(young_modulus=YOUNG)
    rng = np.random.default_rng(3)
    n = 6
    box = n * 2.05 * RAD
    g = (np.arange(n) + 0.5) * box / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    st = ParticleState(x, rng.normal(0, 0.3, x.shape), np.zeros_like(x), RAD, RHO, box)
    models = dict(normal="hertz", damping="none", sliding="none", rolling="none",
                  twisting="none")
    s = DEMSystem(st, mat, models=models)
    mass = st.mass[0]
    dt = contact_scales(mat, RAD, RAD, mass, mass).t_hertz(1.0) / 800
    e0 = _hertz_energy(s)
    err = 0.0
    n_coll = 0
    for _ in range(30):
        s.step(dt, 80)
        err = max(err, abs(_hertz_energy(s) - e0) / e0)
        n_coll += s.n_contacts()
    assert n_coll > 20  # collisions happened
    assert err < 1e-6


def test_thread_count_independent():
    def run():
        st = cluster(n=8, keep=0.7, seed=4)
        s = DEMSystem(st, ADHESIVE, models=FULL)
        s.step(DT, 100)
        return st, s.contacts.hist
    nt = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a, ha = run()
        numba.set_num_threads(max(2, nt))
        b, hb = run()
    finally:
        numba.set_num_threads(nt)
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(ha, hb)


def test_checkpoint_restart_bit_for_bit():
    st = cluster(n=6, keep=0.8, seed=5)
    a = DEMSystem(st.copy(), ADHESIVE, models=FULL)
    a.step(DT, 30)
    a.step(DT, 30)
    b = DEMSystem(st.copy(), ADHESIVE, models=FULL)
    b.step(DT, 30)
    saved_state, saved_hist = b.state.copy(), b.get_history()
    c = DEMSystem(saved_state, ADHESIVE, models=FULL, overlap_tol=None)
    c.set_history(saved_hist)
    c.step(DT, 30)
    for name in ("x", "v", "omega", "image"):
        np.testing.assert_array_equal(getattr(a.state, name), getattr(c.state, name))
    np.testing.assert_array_equal(a.bonded_pairs(), c.bonded_pairs())


def test_advance_subset_freezes_the_rest():
    st = cluster(n=6, keep=0.8, seed=6)
    s = DEMSystem(st, ADHESIVE, models=FULL)
    frozen = np.arange(st.n) % 2 == 0
    x0, v0, w0 = st.x.copy(), st.v.copy(), st.omega.copy()
    f_ext = np.zeros((st.n, 3))
    f_ext[:, 2] = -1e-3
    advance(st, ~frozen, 10, DT, f_ext, None, s.contacts)
    np.testing.assert_array_equal(st.x[frozen], x0[frozen])
    np.testing.assert_array_equal(st.v[frozen], v0[frozen])
    np.testing.assert_array_equal(st.omega[frozen], w0[frozen])
    assert (st.x[~frozen] != x0[~frozen]).any(axis=1).all()
    mask = active_mask(st.n, np.flatnonzero(~frozen))
    np.testing.assert_array_equal(mask.astype(bool), ~frozen)


def test_external_force_free_flight():
    st = ParticleState(np.array([[0.5, 0.5, 0.5]]), np.array([[0.1, 0.0, 0.0]]),
                       np.zeros((1, 3)), RAD, RHO, 1.0)
    s = DEMSystem(st, ADHESIVE, models=FULL)
    m = st.mass[0]
    f = np.array([[0.0, 0.0, 2.0 * m]])  # acceleration 2
    s.step(1e-3, 1000, f_ext=f)
    np.testing.assert_allclose(st.unwrapped()[0], [0.6, 0.5, 1.5], rtol=1e-12)
    np.testing.assert_allclose(st.v[0], [0.1, 0.0, 2.0], rtol=1e-12)
    assert st.image[0, 2] == 1 and 0 <= st.x[0, 2] < 1.0


@pytest.mark.parametrize("loads", ["both", "force", "none"])
def test_free_flight_is_advance_without_contacts(loads):
    """free_flight gives advance(k=1)'s bits for particles without contacts (a bonded cluster
    beside them stays frozen in both), including box crossings."""
    st = cluster(n=6, keep=0.8, seed=7, margin=3.0)  # the cluster fills the middle third
    rng = np.random.default_rng(8)
    far = np.arange(st.n) >= st.n - 10  # 10 particles moved off the cluster, 3.6 d apart
    st.x[far] = 0.1 * st.box
    st.x[far, 0] = (np.arange(10) + 0.5) * st.box / 10
    s = DEMSystem(st, ADHESIVE, models=FULL)
    assert s.contacts.nlist.n_pairs > 0
    f_ext = rng.normal(0.0, 1e-3, (st.n, 3)) if loads != "none" else None
    m_ext = rng.normal(0.0, 1e-6, (st.n, 3)) if loads == "both" else None
    st.v[far] = rng.normal(0.0, 1.0, (10, 3)) - [0.0, 0.0, 150.0]  # cross z = 0, together
    a, b = st.copy(), st.copy()
    dt = 1e-3
    advance(a, far, 1, dt, f_ext, m_ext, s.contacts)
    free_flight(b, far, dt, f_ext, m_ext)
    for name in ("x", "v", "omega", "image"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert (b.image[far] != 0).any()
    np.testing.assert_array_equal(b.x[~far], st.x[~far])
    # the NumPy twin: kick-drift and kick with zero contact force
    c = st.copy()
    zero = np.zeros((st.n, 3))
    ld = Loads(zero if f_ext is None else f_ext, zero if m_ext is None else m_ext, True)
    act = far.astype(np.uint8)
    bc = bodies(c, c.mass, 1.0 / c.mass, 1.0 / c.inertia)
    ref.kick_drift(bc, zero, zero, ld, act, dt, c.box)
    ref.kick(bc, zero, zero, ld, act, dt)
    for name in ("x", "v", "omega", "image"):
        np.testing.assert_allclose(getattr(b, name), getattr(c, name), rtol=1e-15, atol=1e-17)


def test_reused_forces_join_calls_as_sub_steps():
    """With reuse_forces=True, k calls of one sub-step give one call of k sub-steps bit for bit
    (the opening re-evaluation is what made them differ); without it, they differ in the
    dashpot forces.  A list rebuild between calls carries the pair results, so it changes
    nothing: the reuse goes on and gives the same bits as without the rebuild; a history
    restored from a checkpoint re-evaluates."""
    runs = {}
    for mode in ("one call", "reuse", "re-evaluate"):
        st = cluster(n=5, keep=0.8, seed=9)
        s = DEMSystem(st, ADHESIVE, models=FULL, skin=0.5 * RAD)
        f_ext = np.zeros((st.n, 3))
        f_ext[:, 0] = 1e-4
        advance(st, None, 3, DT, f_ext, None, s.contacts)
        rebuilds0 = s.contacts.n_rebuilds
        if mode == "one call":
            advance(st, None, 12, DT, f_ext, None, s.contacts, reuse_forces=True)
        else:
            for _ in range(12):
                advance(st, None, 1, DT, f_ext, None, s.contacts, reuse_forces=mode == "reuse")
        assert s.contacts.n_rebuilds == rebuilds0 and s.contacts.current
        runs[mode] = (st, s)
    a, b, c = (runs[m][0] for m in ("one call", "reuse", "re-evaluate"))
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert not np.array_equal(c.v, a.v)
    st, s = runs["reuse"]
    cs = s.contacts
    twin, twin_cs = st.copy(), copy.deepcopy(cs)
    evals, pairs = cs.n_evaluations, cs.nlist.n_pairs
    cs.skin *= 3.0  # the new list holds more pairs: the carried results must land on their keys
    rebuild(cs, st)
    assert cs.current and cs.nlist.n_pairs > pairs
    advance(st, None, 5, DT, None, None, cs, reuse_forces=True)
    advance(twin, None, 5, DT, None, None, twin_cs, reuse_forces=True)
    assert cs.n_evaluations == evals + 5  # no opening evaluation
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(st, name), getattr(twin, name))
    set_history(cs, st, get_history(cs))  # a restored history: the pair results are gone
    assert not cs.current


def test_gather_kick_drift_matches_reference():
    from turbagg.particles.integrator import gather_kick_drift

    st = cluster(n=6, keep=0.8, seed=9, vstd=0.5)
    s = DEMSystem(st, ADHESIVE, models=FULL)
    s.step(DT, 5)
    cs, nl = s.contacts, s.contacts.nlist
    rng = np.random.default_rng(10)
    active = (rng.random(st.n) < 0.7).astype(np.uint8)
    f_ext, m_ext = rng.normal(size=(st.n, 3)), rng.normal(size=(st.n, 3))
    inv_m, inv_i = 1 / st.mass, 1 / st.inertia
    x_ref = np.mod(st.x + rng.normal(0, 1e-3, st.x.shape), st.box)
    for has_ext in (False, True):
        for close_kick in (False, True):
            for drift in (False, True):
                out = []
                for fn in (gather_kick_drift, ref.gather_kick_drift):
                    a = [st.x.copy(), st.v.copy(), st.omega.copy(), st.image.copy()]
                    f, t = np.full((st.n, 3), np.nan), np.full((st.n, 3), np.nan)
                    b = Bodies(*a, st.radius, st.mass, inv_m, inv_i)
                    pl = pair_list(nl)._replace(x_ref=x_ref)
                    pa = pair_arrays(cs)._replace(force=f, torque=t)
                    ld = Loads(f_ext, m_ext, has_ext)
                    m2 = fn(pl, pa, b, ld, active, 0.37, st.box, close_kick, drift)  # large dt: wraps and images
                    moved = a[0] + (a[3] - st.image) * st.box - st.x  # unwrapped drift
                    out.append((m2, f, t, a[1], a[2], moved, a[3]))
                assert out[0][0] == pytest.approx(out[1][0], rel=1e-10, abs=1e-300)
                for p, q in zip(out[0][1:-1], out[1][1:-1]):  # gather order differs: round-off
                    np.testing.assert_allclose(p, q, rtol=0, atol=1e-12 * np.abs(q).max())
                np.testing.assert_array_equal(out[0][-1], out[1][-1])
                if drift:
                    assert (out[0][-1] != st.image).any()  # the wrap path was exercised


def _advance_by_kernels(state, subset, k, dt, f_ext, cs):
    """The sub-step sequence of advance written with its kernels called one after the other
    from Python (gather_kick_drift, the pair loop, the list check after every drift)."""
    from turbagg.particles.contacts import update_list
    from turbagg.particles.integrator import gather_kick_drift

    n = state.n
    active = active_mask(n, subset)
    ld = Loads(np.zeros((n, 3)) if f_ext is None else f_ext, np.zeros((n, 3)), True)
    b = bodies(state, state.mass, 1 / state.mass, 1 / state.inertia)

    def pair_eval(dt_hist):
        cs.law.pair_loop_cached(b, state.box, pair_list(cs.nlist), active, pair_arrays(cs), dt_hist)
        cs.n_evaluations += 1
        cs._since_rebuild += 1

    update_list(cs, state, active)
    pair_eval(0.0)
    for s in range(k):
        gather_kick_drift(pair_list(cs.nlist), pair_arrays(cs), b, ld, active, dt, state.box, s > 0, True)
        update_list(cs, state, active)
        pair_eval(dt)
    gather_kick_drift(pair_list(cs.nlist), pair_arrays(cs), b, ld, active, dt, state.box, k > 0, False)


@pytest.mark.parametrize("rebuild_every", [0, 7])
def test_compiled_substep_loop_matches_kernel_sequence(rebuild_every):
    """advance (one compiled loop, fused particle pass) gives bit for bit the trajectory of the
    separate kernels called one after the other, across rebuilds, with a subset and loads."""
    st = cluster(n=8, keep=0.7, seed=11, vstd=0.5)
    a = DEMSystem(st.copy(), ADHESIVE, models=FULL, skin=0.02 * RAD,
                  rebuild_every=rebuild_every)
    b = DEMSystem(st.copy(), ADHESIVE, models=FULL, skin=0.02 * RAD,
                  rebuild_every=rebuild_every)
    rng = np.random.default_rng(12)
    f_ext = rng.normal(0, 1e-4, (st.n, 3))
    subset = np.arange(st.n) % 3 != 0
    for sub, fe, k in ((None, None, 60), (subset, f_ext, 40), (None, None, 0), (None, None, 1)):
        advance(a.state, sub, k, DT, fe, None, a.contacts)
        _advance_by_kernels(b.state, sub, k, DT, fe, b.contacts)
    assert a.contacts.n_rebuilds == b.contacts.n_rebuilds > 3
    assert a.contacts.n_evaluations == b.contacts.n_evaluations
    for name in ("x", "v", "omega", "image"):
        np.testing.assert_array_equal(getattr(a.state, name), getattr(b.state, name))
    for name in ("hist", "force", "torque"):
        np.testing.assert_array_equal(getattr(a.contacts, name), getattr(b.contacts, name))


def test_pair_scales_cached_match_reference_and_uncached_loop():
    from turbagg.particles.contact.compose import pair_scales

    rng = np.random.default_rng(13)
    st = cluster(n=6, keep=0.8, seed=14)
    st.radius[:] = RAD * rng.uniform(0.9, 1.0, st.n)  # polydisperse: per-pair constants differ
    s = DEMSystem(st, ADHESIVE, models=FULL, overlap_tol=None)
    s.step(DT, 10)
    cs, nl = s.contacts, s.contacts.nlist
    out = np.empty((nl.n_pairs, 4))
    pair_scales(st.radius, nl.pi, nl.pj, s.law.params, out)
    np.testing.assert_allclose(out, ref.pair_scales(st.radius, nl.pi, nl.pj, s.law.params),
                               rtol=1e-14)
    np.testing.assert_array_equal(out, cs.scales)
    act = np.ones(st.n, np.uint8)
    res = []
    for cached in (True, False):
        h = cs.hist.copy()
        f, ti, tj = (np.zeros((nl.n_pairs, 3)) for _ in range(3))
        b = bodies(st, st.mass, 1 / st.mass, 1 / st.inertia)
        pa = pair_arrays(cs)._replace(hist=h, f_pair=f, ti_pair=ti, tj_pair=tj)
        if cached:
            s.law.pair_loop_cached(b, st.box, pair_list(nl), act, pa, DT)
        else:
            s.law.pair_loop(b, st.box, pair_list(nl), act, pa._replace(scales=np.empty((0, 4))), DT)
        res.append((h, f, ti, tj))
    for p, q in zip(*res):
        np.testing.assert_array_equal(p, q)


def test_cover_flight_lists_every_pair_the_flight_can_bring_into_range():
    """Two particles far outside the list close at speed 2 over dt: cover_flight rebuilds (and
    widens the skin, which the flight outgrows) so the pair is listed; a short flight changes
    nothing."""
    r, gap0 = 0.02, 0.05
    x = np.array([[1.0, 1.0, 1.0], [1.0 + 2 * r + gap0, 1.0, 1.0]])
    v = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    st = ParticleState(x, v, np.zeros((2, 3)), np.full(2, r), np.full(2, 10.0), 2 * math.pi)
    s = DEMSystem(st, ADHESIVE, models=FULL)
    cs = s.contacts
    assert cs.nlist.n_pairs == 0
    accel = np.zeros((2, 3))
    delta_sep = cs.law.separation_gap(st.radius)
    assert cover_flight(cs, st, st.v, accel, 1e-4, 1.0, delta_sep) == (False, False)
    assert cs.nlist.n_pairs == 0
    dt = 0.75 * gap0 / 2.0  # closes three quarters of the gap
    skin = cs.skin
    assert cover_flight(cs, st, st.v, accel, dt, 1.0, delta_sep) == (True, True)
    assert cs.skin > skin and cs.nlist.n_pairs == 1
    pi, pj, bonded = listed_pairs(cs)
    assert (int(pi[0]), int(pj[0]), float(bonded[0])) == (0, 1, 0.0)
    assert not evaluated(cs)
    s.step(1e-6)
    assert evaluated(cs)
