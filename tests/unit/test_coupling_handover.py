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

from turbagg.coupling.settings import CouplingSettings
from turbagg.coupling.stepper import CoupledStepper
from turbagg.fluid import initial
from turbagg.fluid.solver import FluidSolver
from turbagg.particles import boundary
from turbagg.particles.handover import advance_split
from turbagg.particles.integrator import advance
from turbagg.particles.material import Material
from turbagg.particles.records import Bodies, Loads, PairList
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


def _coupled(substepping="adaptive", handover="join", steps=20):
    solver = FluidSolver(16, 0.01, 0.005, threads=1)
    fs = solver.make_state(initial.random_field(solver.grid, 3, 0.02, 3.0))
    ps = _cradles()
    settings = CouplingSettings(mode="two-way", particle_substeps=10, collision_substeps=40, substepping=substepping,
                                handover=handover)
    st = CoupledStepper(solver, DEMSystem(ps, ADHESIVE), settings)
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
    # the hit drove every B into its C inside one particle step: all eight C joined
    assert counts["handover_added"] == N_CRADLES
    assert counts["late_contacts"] == 0
    err = float(np.abs(ps.unwrapped() - ref.unwrapped()).max())
    assert err < TOL, err


def test_cradle_breaks_momentum_without_the_exact_hand_over():
    """The scheme before the fix (held particles as obstacles) on the same case: B is pushed
    into a frozen C, C never feels it.  This is what the joining repairs."""
    ref, _, _ = _coupled("all")
    ps, drift, counts = _coupled(handover="count")
    assert drift > 1e-3, drift
    assert counts["frozen_contacts"] > 0 and counts["missed_contacts"] > 0
    assert counts["handover_added"] == 0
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
def test_split_step_equals_the_step_of_all_particles(skin):
    """Two particle steps of the cradles: A and B sub-stepped, C outside (what the look-ahead
    selects), against the same two steps with every particle sub-stepped.  In the second step
    the hit pushes every B into its C, which joins the sub-steps in its free-flight state; the
    steps agree to round-off (1e-12 r; observed ~1e-16 r), with pair forces reused between the
    steps, a fixed load (so the free flight is not a straight line), and, with the small skin,
    neighbour-list rebuilds inside the sub-steps (the pairs B-C enter the list only then)."""
    dt_p, n_c = 5e-4, 40
    runs = {}
    for how in ("split", "all"):
        ps, dem = _dem_cradles(skin)
        f_ext = np.zeros((ps.n, 3))
        f_ext[:, 2] = 1e-3 * ps.mass
        added, rebuilds = [], 0
        for step in range(2):
            if how == "split":
                sub = _first_two(ps.n)
                res = advance_split(ps, sub, n_c, dt_p, f_ext, None, dem.contacts,
                                    reuse_forces=step > 0)
                added.append(res["added"])
                rebuilds += res["rebuilds"]
            else:
                advance(ps, None, n_c, dt_p / n_c, f_ext, None, dem.contacts,
                        reuse_forces=step > 0)
        runs[how] = (ps, dem, added, rebuilds)
    (a, da, added, rebuilds), (b, db, _, _) = runs["split"], runs["all"]
    assert added == [0, N_CRADLES]
    if skin < 0.01 * RAD:
        assert rebuilds > 0
    np.testing.assert_allclose(a.unwrapped(), b.unwrapped(), rtol=0, atol=TOL * 1e-2)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(da.bonded_pairs(), db.bonded_pairs())
    assert len(da.bonded_pairs()) == 2 * N_CRADLES  # A-B and B-C of every cradle


def test_held_particles_in_flight_need_a_watch():
    ps, dem = _dem_cradles(0.5 * RAD)
    with pytest.raises(ValueError, match="watch"):
        advance(ps, _first_two(ps.n), 4, 1e-5, None, None, dem.contacts, held="flight")
    with pytest.raises(ValueError, match="held"):
        advance(ps, _first_two(ps.n), 4, 1e-5, None, None, dem.contacts, held="frozen")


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
    none = np.empty(0, np.int64)
    pl = PairList(pi, pj, none, none, none, x)  # the watch reads only the pairs
    b = Bodies(x, v, v, np.zeros((n, 3), np.int64), radius, 1.0 / inv_m, inv_m, inv_m)
    ld = Loads(f_ext, f_ext, True)
    for obstacles in (True, False):
        for t in (0.0, 0.01, 0.03):
            touched = np.zeros(n, np.uint8)
            got = boundary.held_partner_hits(bnd[:nb], pl, active, b, ld, 1.0, t, obstacles, touched)
            ref_touched, held, flight = boundary.held_partner_hits_reference(bnd[:nb], pl, active, b, ld, 1.0, t,
                                                                             obstacles)
            assert got == (held, flight) and flight > 0
            assert (held > 0) == obstacles
            np.testing.assert_array_equal(touched, ref_touched)
            if t > 0.0 and obstacles:
                assert flight != held  # the free flight moved the partners
