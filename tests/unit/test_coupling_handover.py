"""Exact hand-over between the sub-stepped and the free particles of a particle step
(turbagg.particles.handover, boundary; physics.md section 3 [fix]).

The case: Newton's-cradle triples.  A flies at speed 1 into B, which rests 0.005 r from C.  The
look-ahead takes A and B (their gap closes within the step) and leaves C free (B and C are at
rest: their gap, above the JKR separation gap 0.00094 r, cannot close on their own motion); the
hit drives B into C within the same particle step.  Tolerances: the two-way momentum identity
holds to round-off, ~1e-16 of the momentum scale per operation over a few hundred sub-steps,
so 1e-12 leaves three orders of margin while the scheme before the fix loses about 5 % (checked
below); positions against the uniform-dt_c run use the MTS validation's 1e-10 r
(tests/validation/test_coupling_mts.py explains it; observed here 8e-13 r), while a contact
taken against a frozen partner moves them by 1e-1 r.
"""
import math

import numpy as np
import pytest

from turbagg.coupling.stepper import CoupledStepper
from turbagg.fluid import initial
from turbagg.fluid.solver import FluidSolver
from turbagg.particles import boundary
from turbagg.particles.handover import advance_split
from turbagg.particles.integrator import advance
from turbagg.particles.material import Material
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

L = 2.0 * math.pi
RAD, RHO = 0.02, 10.0
ADHESIVE = Material(young_modulus=1.82e6, surface_energy=0.2)  # case 2 adhesion
N_CRADLES = 8
TOL = 1e-10 * RAD


def _cradles(gap_ab=0.1 * RAD, gap_bc=0.005 * RAD, speed=1.0, n=N_CRADLES, seed=0):
    rng = np.random.default_rng(seed)
    x, v = [], []
    for _ in range(n):
        b = rng.uniform(1.0, L - 1.0, 3)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        x += [b - d * (2 * RAD + gap_ab), b, b + d * (2 * RAD + gap_bc)]
        v += [speed * d, 0 * d, 0 * d]
    x = np.asarray(x) % L
    return ParticleState(x, np.asarray(v), np.zeros_like(x), RAD, RHO, L)


def _momentum(fs, ps):
    return (L ** 3 * fs.u_hat[:, 0, 0, 0].real.astype(np.float64)
            + (ps.mass[:, None] * ps.v).sum(axis=0))


def _coupled(substepping="adaptive", handover="redo", steps=20):
    solver = FluidSolver(16, 0.01, 0.005, threads=1)
    fs = solver.make_state(initial.random_field(solver.grid, 3, 0.02, 3.0))
    ps = _cradles()
    st = CoupledStepper(solver, DEMSystem(ps, ADHESIVE), mode="two-way", particle_substeps=10,
                        collision_substeps=40, substepping=substepping, handover=handover)
    scale = float((ps.mass * np.linalg.norm(ps.v, axis=1)).sum())
    p0 = _momentum(fs, ps)
    totals = {}
    for _ in range(steps):
        for k, val in st.step(fs).items():
            if k.startswith(("handover", "frozen", "missed", "late")):
                totals[k] = totals.get(k, 0) + val
    return ps, float(np.abs(_momentum(fs, ps) - p0).max()) / scale, totals


def test_cradle_conserves_momentum_and_matches_uniform_stepping():
    ref, drift_ref, _ = _coupled("all")
    ps, drift, counts = _coupled()
    assert drift_ref < 1e-12
    assert drift < 1e-12, drift
    # the hit drove every B into its C inside one particle step: the redos took all eight C
    assert counts["handover_redos"] >= 1 and counts["handover_added"] == N_CRADLES
    assert counts["late_contacts"] == 0
    err = float(np.abs(ps.unwrapped() - ref.unwrapped()).max())
    assert err < TOL, err


def test_cradle_breaks_momentum_without_the_redo():
    """The scheme before the fix (held particles as obstacles, nothing redone) on the same case:
    B is pushed into a frozen C, C never feels it.  This is what the redo repairs."""
    ref, _, _ = _coupled("all")
    ps, drift, counts = _coupled(handover="count")
    assert drift > 1e-3, drift
    assert counts["frozen_contacts"] > 0 and counts["missed_contacts"] > 0
    assert counts["handover_redos"] == 0
    assert float(np.abs(ps.unwrapped() - ref.unwrapped()).max()) > 1e4 * TOL


def _dem_cradles(skin):
    """Cradles whose A closes 0.03 r in two particle steps: the hit and the push into C fall in
    the second."""
    ps = _cradles(gap_ab=0.03 * RAD)
    return ps, DEMSystem(ps, ADHESIVE, skin=skin)


def _first_two(n):
    """Mask of A and B of every cradle (what the look-ahead selects)."""
    sub = np.zeros(n, dtype=bool)
    sub[0::3] = sub[1::3] = True
    return sub


@pytest.mark.parametrize("skin", [0.5 * RAD, 0.002 * RAD], ids=["no-rebuild", "rebuilds"])
def test_redo_is_the_step_with_the_grown_set_chosen_at_the_start(skin):
    """A redone particle step equals bit for bit the step whose sub-stepped set held the added
    particles from the start: the mark restores positions, velocities, spins, image counters,
    contact history, reused pair results and the pair list (rebuilt inside the advance when the
    skin is small)."""
    dt_p, n_c = 5e-4, 40
    runs = []
    for grown_at_start in (False, True):
        ps, dem = _dem_cradles(skin)
        cs = dem.contacts
        f_ext = np.zeros((ps.n, 3))
        f_ext[:, 2] = 1e-3 * ps.mass  # a fixed load: the free flight is not a straight line
        sub0 = _first_two(ps.n)
        advance(ps, sub0, n_c, dt_p / n_c, f_ext, None, cs)  # a first step: forces to reuse
        sub = sub0.copy()
        if grown_at_start:
            sub[2::3] = True
        rebuilds0 = cs.n_rebuilds
        res = advance_split(ps, sub, n_c, dt_p, f_ext, None, cs, reuse_forces=True)
        runs.append((ps, cs, res, sub, cs.n_rebuilds - rebuilds0))
    (a, ca, ra, sa, na), (b, cb, rb, sb, nb) = runs
    assert ra["redos"] == 1 and ra["added"] == N_CRADLES and rb["redos"] == 0
    np.testing.assert_array_equal(sa, sb)
    if skin < 0.01 * RAD:
        assert na > 0 and nb > 0  # the advance rebuilt its list
    for name in ("x", "v", "omega", "image"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(ca.nlist.keys, cb.nlist.keys)
    for name in ("hist", "f_pair", "ti_pair", "tj_pair", "force", "torque"):
        np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name), err_msg=name)
    assert ca.current and cb.current


def test_absent_held_particles_are_not_evaluated():
    """advance(obstacles=False) gives the subset the forces of obstacles=True with the pairs to
    held particles removed: a held particle overlapping an advanced one pushes it only as an
    obstacle, and its pair keeps its history."""
    ps = ParticleState(np.array([[1.0, 1.0, 1.0], [1.0 + 1.99 * RAD, 1.0, 1.0],
                                 [1.0 - 2.1 * RAD, 1.0, 1.0]]),
                       np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]),
                       np.zeros((3, 3)), RAD, RHO, L)
    sub = np.array([True, False, True])
    out = {}
    for obstacles in (True, False):
        s = ps.copy()
        dem = DEMSystem(s, ADHESIVE, overlap_tol=None)
        hist0 = dem.contacts.hist.copy()
        advance(s, sub, 20, 1e-6, None, None, dem.contacts, obstacles=obstacles)
        out[obstacles] = (s, dem.contacts, hist0)
    (s_ob, c_ob, _), (s_ab, c_ab, h0) = out[True], out[False]
    k01 = int(np.flatnonzero((c_ab.nlist.pi == 0) & (c_ab.nlist.pj == 1))[0])
    assert c_ob.hist[k01, 8] != 0.0  # as obstacle, the overlapping held particle bonded
    np.testing.assert_array_equal(c_ab.hist[k01], h0[k01])  # absent: the pair is untouched
    np.testing.assert_array_equal(c_ab.f_pair[k01], 0.0)
    # the advanced particles 0 and 2 collide with each other the same way in both runs only
    # when particle 1 is absent: with it as obstacle particle 0 is pushed back
    assert s_ob.v[0, 0] < s_ab.v[0, 0]
    # without particle 1, the 0-2 collision conserves their momentum exactly
    p = (s_ab.mass[[0, 2], None] * s_ab.v[[0, 2]]).sum(axis=0)
    np.testing.assert_allclose(p, ps.mass[2] * ps.v[2], rtol=0, atol=1e-15 * ps.mass[2] * 0.3)


def test_boundary_kernels_match_numpy_twins():
    rng = np.random.default_rng(4)
    n = 300
    x = rng.uniform(0.0, 1.0, (n, 3))
    v = rng.normal(0.0, 2.0, (n, 3))
    radius = rng.uniform(0.02, 0.04, n)
    f_ext, inv_m = rng.normal(0.0, 1.0, (n, 3)), rng.uniform(1.0, 3.0, n)
    pi, pj = np.triu_indices(n, 1)
    pi, pj = pi.astype(np.int64), pj.astype(np.int64)
    active = (rng.uniform(size=n) < 0.3).astype(np.uint8)
    inner, bnd = np.empty(pi.size, np.int64), np.empty(pi.size, np.int64)
    ni = boundary.select_pairs(pi, pj, active, 2, inner)
    nb = boundary.select_pairs(pi, pj, active, 1, bnd)
    a, b = active[pi] != 0, active[pj] != 0
    np.testing.assert_array_equal(inner[:ni], np.flatnonzero(a & b))
    np.testing.assert_array_equal(bnd[:nb], np.flatnonzero(a != b))
    for obstacles in (True, False):
        for t in (0.0, 0.01, 0.03):
            touched = np.zeros(n, np.uint8)
            got = boundary.held_partner_hits(bnd[:nb], pi, pj, active, x, v, f_ext, inv_m, True,
                                             radius, 1.0, t, obstacles, touched)
            ref_touched, held, flight = boundary.held_partner_hits_reference(
                bnd[:nb], pi, pj, active, x, v, f_ext, inv_m, radius, 1.0, t, obstacles)
            assert got == (held, flight) and held > 0
            np.testing.assert_array_equal(touched, ref_touched)
            if t > 0.0:
                assert flight != held  # the free flight moved the partners
