"""Multiple time stepping vs uniform collision stepping for agglomerating clusters.

Reference ("all"): every particle takes the n_c collision sub-steps of dt_c in every particle
step, with the fluid forces recomputed once per particle step in the same way.  MTS
("adaptive"): only the particles in contact, or about to be, and their clusters do.

Why the two must agree to round-off, and the tolerance: with the fluid force held fixed over a
particle step, a particle without contacts has constant acceleration, which velocity Verlet
integrates exactly, x + v dt_p + a dt_p^2 / 2, in one step of dt_p as in n_c steps of dt_c.
Particles with contacts are advanced identically in both runs (same subset closure, same
sub-steps, and the exact hand-over of turbagg.particles.handover for contacts the look-ahead
could not foresee; a neighbour-list rebuild, which only the adaptive run's look-ahead forces,
carries the pair results and changes nothing).  So the runs differ only by round-off: the
uniform run adds 400 small increments per fluid step to each free particle's position (~1e-14
after the first fluid step, measured), amplified by the collisions.  A contact that the
selection missed would instead start with a free particle flying a whole dt_p into its partner:
an overlap up to v_rel dt_p ~ 3e-4 (~15 delta_c, ~1e-2 r), eight orders of magnitude above the
tolerance 1e-10 r used below (observed: 8.3e-12 r one-way and 9.1e-12 r two-way after 80 fluid
steps; 1.2e-9 r before rebuilds carried the pair results, when each forced rebuild re-evaluated
the dashpot forces at full-step velocities).  The last test shows that this is not automatic.
"""
import functools
import math
import time

import numpy as np
import pytest

from turbagg.coupling.settings import CouplingSettings
from turbagg.coupling.stepper import CoupledStepper
from turbagg.fluid import initial
from turbagg.fluid.solver import FluidSolver
from turbagg.particles.material import Material, contact_scales
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

pytestmark = pytest.mark.slow

L = 2.0 * math.pi
RAD, RHO = 0.02, 10.0
MASS = 4.0 / 3.0 * math.pi * RHO * RAD ** 3
ADHESIVE = Material(young_modulus=1.82e6, surface_energy=0.2)  # case 2 adhesion, E_eff ~ 1e6
DELTA_C = contact_scales(ADHESIVE, RAD, RAD, MASS, MASS).delta_c
BOND = 2 * RAD - 1.2114 * DELTA_C
TOL = 1e-10 * RAD
STEPS = 80


def _clusters(seed=0):
    """Four bonded 2x2x2 cubes converging on the box centre at 0.4, 16 single particles
    scattered among them with random velocities, and ~1000 free particles on a lattice."""
    rng = np.random.default_rng(seed)
    c = np.full(3, math.pi)
    g = np.arange(2) * BOND
    cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) - 0.5 * BOND
    xs, vs = [], []
    for d in ([1, 0, 0], [-1, 0, 0], [0, 1, 0.3], [0, -1, -0.3]):
        d = np.asarray(d, float) / np.linalg.norm(d)
        xs.append(c + 0.12 * d + cube)
        vs.append(np.tile(-0.4 * d, (8, 1)))
    x = np.concatenate(xs)
    singles = []
    while len(singles) < 16:
        p = c + rng.uniform(-0.12, 0.12, 3)
        others = np.concatenate([x] + [np.array(singles)] if singles else [x])
        if np.min(np.linalg.norm(others - p, axis=1)) > 3 * RAD:
            singles.append(p)
    # a dilute lattice of free particles elsewhere (what MTS saves work on)
    h = L / 10
    g = (np.arange(10) + 0.5) * h
    far = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    far = far[np.linalg.norm(far - c, axis=1) > 0.6]
    x = np.concatenate([x, np.array(singles), far])
    v = np.concatenate(vs + [rng.normal(0.0, 0.3, (16, 3)), rng.normal(0.0, 0.3, far.shape)])
    return ParticleState(x, v, np.zeros_like(x), RAD, RHO, L)


@functools.lru_cache(maxsize=None)  # the one-way reference serves two tests
def _run(substepping, margin_safety=2.0, mode="one-way", handover="join"):
    solver = FluidSolver(16, 0.01, 0.005, threads=1)
    fs = solver.make_state(initial.random_field(solver.grid, 7, 0.02, 2.0))
    ps = _clusters()
    dem = DEMSystem(ps, ADHESIVE)
    st = CoupledStepper(solver, dem, CouplingSettings(mode=mode, particle_substeps=10, collision_substeps=40,
                                                      substepping=substepping, margin_safety=margin_safety,
                                                      handover=handover))
    contacts0 = dem.n_contacts()
    stats = [st.step(fs)]  # the first step also compiles: not timed
    t0 = time.perf_counter()
    for _ in range(STEPS - 1):
        stats.append(st.step(fs))
    wall = time.perf_counter() - t0
    frac = float(np.mean([s["substepped_fraction"] for s in stats]))
    late = sum(s["late_contacts"] for s in stats)
    joined = sum(s["handover_added"] for s in stats)
    return ps, dem, contacts0, frac, wall, fs, late, joined


def _unwrapped_difference(a, b):
    return float(np.abs(a.unwrapped() - b.unwrapped()).max())


@pytest.mark.parametrize("mode", ["one-way", "two-way"])
def test_mts_matches_uniform_collision_stepping(mode):
    ref, dem_ref, bonded0, frac_ref, wall_ref, fs_ref, *_ = _run("all", mode=mode)
    mts, dem_mts, _, frac_mts, wall_mts, fs_mts, late, _ = _run("adaptive", mode=mode)
    assert late == 0  # the closing criterion took every contact in time
    # the run agglomerates: the clusters and singles collide and stick
    assert bonded0 == 4 * 12  # the bonds of the four cubes
    assert dem_ref.n_bonded() >= bonded0 + 3
    np.testing.assert_array_equal(dem_mts.bonded_pairs(), dem_ref.bonded_pairs())
    assert frac_ref == 1.0 and 0.0 < frac_mts < 0.1
    err = _unwrapped_difference(mts, ref)
    assert err < TOL, err
    np.testing.assert_allclose(mts.v, ref.v, rtol=0, atol=1e-6 * np.abs(ref.v).max())
    if mode == "two-way":
        scale = np.abs(fs_ref.u_hat).max()
        np.testing.assert_allclose(fs_mts.u_hat, fs_ref.u_hat, rtol=0, atol=1e-8 * scale)
    print(f"\n[{mode}] {ref.n} particles, {STEPS - 1} timed fluid steps: uniform dt_c "
          f"{wall_ref:.2f} s, "
          f"MTS {wall_mts:.2f} s (speed-up {wall_ref / wall_mts:.2f}x, sub-stepped fraction "
          f"{frac_mts:.2f}); max |x_MTS - x_uniform| = {err:.2e} = {err / RAD:.1e} r; bonds "
          f"{bonded0} -> {dem_ref.n_bonded()}")


def test_without_the_margin_contacts_are_missed():
    """margin = delta_sep only: free particles fly into contact within one dt_p.  Without the
    exact hand-over (``handover="count"``, the scheme before it) the run departs from the
    uniform reference by orders of magnitude more than TOL, and the stepper reports the
    contacts it took late: the agreement above is not automatic.  With the hand-over, each
    free particle that a sub-stepped one reaches joins the sub-steps there; in this case no two
    free particles meet (no late contact), so the run stays within round-off of the reference
    (observed 8e-12 r).  (Two
    free particles that meet within a step are what a margin below the kinematic bound can
    still miss: the selection, not the hand-over, has to foresee those.)"""
    ref = _run("all")[0]
    bad, *_, late, _ = _run("adaptive", margin_safety=0.0, handover="count")
    err = _unwrapped_difference(bad, ref)
    assert err > 1e4 * TOL, err
    assert late > 0
    caught, *_, late, joined = _run("adaptive", margin_safety=0.0)
    assert late == 0 and joined > 0
    assert _unwrapped_difference(caught, ref) < TOL
