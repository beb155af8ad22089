"""Coupled multiple-time-step stepper: exact momentum exchange (with and without forcing),
one-way bit-for-bit, Stokes relaxation through the full loop, initial particle velocities,
sub-step selection, particle fields, bit-for-bit restart, kernels vs NumPy twins, and no grid
allocation per step."""
import math
import time
import tracemalloc

import numpy as np
import pytest

from turbagg.coupling import mts
from turbagg.coupling.interpolation import interpolate, velocity_vorticity_fields
from turbagg.coupling.settings import CouplingSettings
from turbagg.coupling.stepper import TIMING_KEYS, CoupledStepper, check_particle_size
from turbagg.fluid import initial
from turbagg.fluid.solver import FluidSolver, FluidState
from turbagg.particles import neighbors
from turbagg.particles.material import Material, contact_scales
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

L = 2.0 * math.pi
VOL = L ** 3
N = 16
RAD, RHO = 0.02, 10.0
MASS = 4.0 / 3.0 * math.pi * RHO * RAD ** 3
ADHESIVE = Material(young_modulus=1.82e6, surface_energy=0.2)  # effective modulus ~1e6
DELTA_C = contact_scales(ADHESIVE, RAD, RAD, MASS, MASS).delta_c
BOND = 2 * RAD - 1.2114 * DELTA_C  # centre distance of a pair at JKR equilibrium


def _solver(nu=0.01, dt=0.005, power=0.0, dtype="float64"):
    return FluidSolver(N, nu, dt, forcing_power=power, k_f=3.0, dtype=dtype, threads=1)


def _fluid(solver, seed=3, energy=0.1):
    return solver.make_state(initial.random_field(solver.grid, seed, energy, 3.0))


def _cube(corner, k=2):
    g = np.arange(k) * BOND
    return np.asarray(corner) + np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def _particles(n_side=5, clusters=3, seed=0, vstd=0.0, vmean=(0.0, 0.0, 0.0)):
    """Jittered lattice of single particles plus ``clusters`` bonded 2x2x2 cubes."""
    rng = np.random.default_rng(seed)
    h = L / n_side
    g = (np.arange(n_side) + 0.5) * h
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x += rng.uniform(-0.25 * h, 0.25 * h, x.shape)
    cubes = [_cube(x[i] + 0.5 * h * np.array([1, 0, 0])) for i in range(clusters)]
    x = np.concatenate([x] + cubes) % L
    v = rng.normal(0.0, vstd, x.shape) + np.asarray(vmean)
    return ParticleState(x, v, np.zeros_like(x), RAD, RHO, L)


def _dem(state, **kw):
    return DEMSystem(state, ADHESIVE, **kw)


def _momentum(fluid_state, pstate, rho_f=1.0):
    pf = VOL * rho_f * fluid_state.u_hat[:, 0, 0, 0].real.astype(np.float64)
    pp = (pstate.mass[:, None] * pstate.v).sum(axis=0)
    return pf, pp


# --- exact momentum exchange -------------------------------------------------------------------
@pytest.mark.parametrize("power", [0.0, 0.05], ids=["unforced", "forced"])
def test_two_way_momentum_conserved(power):
    solver = _solver(power=power)
    fs = _fluid(solver)
    ps = _particles(vstd=0.3, vmean=(0.2, -0.1, 0.05))
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="two-way", particle_substeps=4,
                                                           collision_substeps=10))
    pf0, pp0 = _momentum(fs, ps)
    total0 = pf0 + pp0
    scale = float((ps.mass * np.linalg.norm(ps.v, axis=1)).sum())  # stricter than |total0|
    exchanged = np.zeros(3)
    sub = []
    for _ in range(100):
        pf_a, pp_a = _momentum(fs, ps)
        stats = st.step(fs)
        pf_b, pp_b = _momentum(fs, ps)
        # per step: the fluid got exactly minus what the particles received
        assert np.abs((pf_b - pf_a) + stats["impulse"]).max() <= 1e-13 * scale
        # contacts conserve momentum: the particles' change is their fluid impulse
        assert np.abs((pp_b - pp_a) - stats["impulse"]).max() <= 1e-13 * scale
        exchanged += np.abs(stats["impulse"])
        sub.append(stats["substepped_fraction"])
    pf1, pp1 = _momentum(fs, ps)
    assert np.abs((pf1 + pp1) - total0).max() <= 1e-12 * min(scale, np.abs(total0).max())
    assert exchanged.max() > 0.1 * scale  # the test exchanged a real amount of momentum
    assert 0.0 < np.mean(sub) < 1.0  # clusters were sub-stepped, singles were not


def test_one_way_fluid_bit_for_bit():
    solver = _solver(power=0.05)
    fs = _fluid(solver)
    ref = fs.copy()
    settings = CouplingSettings(mode="one-way", particle_substeps=4, collision_substeps=10)
    st = CoupledStepper(solver, _dem(_particles(vstd=0.3)), settings)
    for _ in range(10):
        st.step(fs)
        solver.step(ref)
    assert np.array_equal(fs.u_hat, ref.u_hat)
    assert np.array_equal(fs.rhs_prev, ref.rhs_prev)
    assert fs.t == ref.t and fs.step == ref.step


# --- single-particle response ------------------------------------------------------------------
def test_stokes_relaxation_time_constant():
    """Particle released at rest in a uniform stream: v = U (1 - exp(-t / tau_p))."""
    solver = FluidSolver(N, 0.001, 0.05, threads=1)  # dt_p = 5e-3 = tau_p / 180
    u_hat = np.zeros((3,) + solver.grid.spectral_shape, dtype=complex)
    stream = np.array([0.3, -0.1, 0.2])
    u_hat[:, 0, 0, 0] = stream
    fs = solver.make_state(u_hat)
    ps = ParticleState(np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 3)), np.zeros((1, 3)),
                       RAD, RHO, L)
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="one-way", lift=False, drag_crowding=False))
    tau_p = RHO * (2 * RAD) ** 2 / (18 * 0.001)
    checked = 0
    for k in range(1, 81):
        stats = st.step(fs)
        assert stats["substepped_fraction"] == 0.0
        t = k * solver.dt
        if k % 10 == 0:
            ratio = 1.0 - ps.v[0] / stream
            tau_fit = -t / np.log(ratio)
            np.testing.assert_allclose(tau_fit, tau_p, rtol=0.01)
            checked += 1
    assert checked == 8 and 80 * solver.dt > 4 * tau_p
    np.testing.assert_array_equal(fs.u_hat[:, 0, 0, 0], stream)  # one-way: stream untouched


def test_initial_velocity_and_spin_from_fluid():
    solver = _solver()
    fs = solver.make_state(initial.abc(solver.grid, A=0.5, B=0.3, C=0.2))
    ps = _particles(vstd=1.0)
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="one-way"))
    st.init_particles_from_fluid(fs)
    fields = velocity_vorticity_fields(fs.u_hat, solver.fft.backward)
    ref = interpolate(fields, ps.x, "lagrange4")
    np.testing.assert_allclose(ps.v, ref[:, :3], rtol=0, atol=1e-14)
    np.testing.assert_allclose(ps.omega, 0.5 * ref[:, 3:], rtol=0, atol=1e-14)
    x, y, z = ps.x.T
    u = np.stack([0.5 * np.sin(z) + 0.2 * np.cos(y), 0.3 * np.sin(x) + 0.5 * np.cos(z),
                  0.2 * np.sin(y) + 0.3 * np.cos(x)], 1)
    np.testing.assert_allclose(ps.v, u, atol=2e-3)  # 4th-order interpolation at N = 16
    np.testing.assert_allclose(ps.omega, 0.5 * u, atol=2e-3)  # Beltrami: omega = u


# --- selection ---------------------------------------------------------------------------------
def _fraction(ps, steps=3):
    solver = _solver()
    fs = _fluid(solver, energy=0.01)
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="one-way", particle_substeps=4,
                                                           collision_substeps=10))
    st.init_particles_from_fluid(fs)
    return [st.step(fs)["substepped_fraction"] for _ in range(steps)]


def test_substepped_fraction_dilute_lattice_and_bonded_cluster():
    g = (np.arange(4) + 0.5) * (L / 4)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    lattice = ParticleState(x, np.zeros_like(x), np.zeros_like(x), RAD, RHO, L)
    assert _fraction(lattice) == [0.0, 0.0, 0.0]
    xc = _cube((3.0, 3.0, 3.0), k=3)
    cluster = ParticleState(xc, np.zeros_like(xc), np.zeros_like(xc), RAD, RHO, L)
    assert _fraction(cluster) == [1.0, 1.0, 1.0]


def test_selection_takes_approaching_pair_with_its_cluster():
    """i approaches j fast, j is bonded to k, l is far: exactly {i, j, k} are sub-stepped."""
    dt_p = 5e-4
    x = np.array([[1.0, 1.0, 1.0], [1.0 + 2 * RAD + 2e-4, 1.0, 1.0],
                  [1.0 + 2 * RAD + 2e-4 + BOND, 1.0, 1.0], [4.0, 4.0, 4.0]])
    v = np.zeros((4, 3))
    v[0, 0] = 0.5  # closes 2.5e-4 > gap 2e-4 within dt_p
    accel = np.zeros((4, 3))
    radius = np.full(4, RAD)
    pi, pj = np.array([0, 0, 1, 2]), np.array([1, 3, 2, 3])
    bonded = np.array([0.0, 0.0, 1.0, 0.0])
    mask = np.empty(4, np.uint8)
    n, late = mts.substep_mask(pi, pj, bonded, x, v, accel, radius, L, dt_p, DELTA_C, 1.0, mask)
    assert (n, late) == (2, 0) and mask.tolist() == [1, 1, 1, 0]
    v[0, 0] = 0.1  # now closes only 5e-5: no longer active; the bonded pair stays
    mts.substep_mask(pi, pj, bonded, x, v, accel, radius, L, dt_p, DELTA_C, 2.0, mask)
    assert mask.tolist() == [0, 1, 1, 0]
    x[1, 0] = 1.0 + 2 * RAD - 1e-5  # overlapping, yet not bonded: a late contact, taken now
    _, late = mts.substep_mask(pi, pj, bonded, x, v, accel, radius, L, dt_p, DELTA_C, 2.0, mask)
    assert late == 1 and mask.tolist() == [1, 1, 1, 0]


def test_selection_kernels_match_numpy_twins():
    rng = np.random.default_rng(4)
    m, p = 300, 2000
    x = rng.uniform(0, L, (m, 3))
    v, a = rng.normal(0, 1, (m, 3)), rng.normal(0, 50, (m, 3))
    radius = rng.uniform(0.01, 0.03, m)
    pi = rng.integers(0, m, p)
    pj = (pi + rng.integers(1, m, p)) % m
    x[pj[:500]] = x[pi[:500]] + rng.normal(0, 0.03, (500, 3))  # some close pairs
    x %= L
    bonded = (rng.random(p) < 0.05).astype(float)
    mask = np.empty(m, np.uint8)
    n, late = mts.substep_mask(pi, pj, bonded, x, v, a, radius, L, 1e-3, 1e-4, 2.0, mask)
    mask_ref, n_ref, late_ref = mts.substep_mask_reference(pi, pj, bonded, x, v, a, radius, L,
                                                           1e-3, 1e-4, 2.0)
    assert (n, late) == (n_ref, late_ref) and 0 < n < p and late > 0
    np.testing.assert_array_equal(mask, mask_ref)
    x_ref = (x + rng.normal(0, 1e-3, x.shape)) % L
    got = neighbors.lookahead(x, x_ref, v, a, L, 1e-3, 2.0)
    np.testing.assert_allclose(got, neighbors.lookahead_reference(x, x_ref, v, a, L, 1e-3, 2.0),
                               rtol=1e-14)


@pytest.mark.parametrize("dtype, threads, dealias", [
    ("float64", 1, "2/3"), ("float32", 1, "2/3"), ("float64", 2, "2/3"),
    ("float64", 1, "none")])
def test_fields_match_velocity_vorticity_fields(dtype, threads, dealias):
    """The hot-path [u; omega] (pruned transforms with the 2/3 rule, two FFT workers with 2
    threads) equal the primitive's fields of the retained modes."""
    solver = FluidSolver(N, 0.01, 0.005, dtype=dtype, threads=threads, dealias=dealias)
    fs = _fluid(solver)
    st = CoupledStepper(solver, _dem(_particles()), CouplingSettings(mode="two-way"))
    ref = velocity_vorticity_fields(fs.u_hat, solver.fft.backward)
    tol = (1e-14 if dtype == "float64" else 1e-5) * np.abs(ref).max()
    st._build_fields(fs)
    np.testing.assert_allclose(st._fields, ref, rtol=0, atol=tol)
    # a spectrum with energy outside the retained modes: the fields of its retained part
    # (what the solver itself evolves)
    raw = initial.random_field(solver.grid, 9, 0.1, 6.0)
    st._build_fields(FluidState(raw.astype(solver.grid.complex_dtype), None, 0.0, 0))
    ref = velocity_vorticity_fields(raw * solver.grid.dealias_mask(), solver.fft.backward)
    np.testing.assert_allclose(st._fields, ref, rtol=0, atol=tol)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_solver_step_reuses_the_physical_fields(dtype):
    """step(fields_ready=True) after physical_fields() is step() bit for bit, and it refuses
    fields of another state or of an earlier step."""
    solver = _solver(power=0.01, dtype=dtype)
    a, b = _fluid(solver), _fluid(solver)
    for _ in range(3):
        solver.step(a)
        phys = solver.physical_fields(b)
        assert not phys.flags.writeable and phys.shape == (6, N, N, N)
        solver.step(b, fields_ready=True)
        np.testing.assert_array_equal(b.u_hat, a.u_hat)
    with pytest.raises(ValueError, match="physical_fields"):
        solver.step(b, fields_ready=True)  # the fields belong to the previous step
    solver.physical_fields(a)
    with pytest.raises(ValueError, match="physical_fields"):
        solver.step(b, fields_ready=True)  # another state


# --- snapshot fields ---------------------------------------------------------------------------
def test_particle_fields_of_a_shear_flow():
    """u = (A sin y, 0, 0): omega_z = -A cos y, D_xy = A cos(y)/2, S = |A cos y|."""
    solver = _solver()
    amp = 0.4
    g = np.arange(N) * (L / N)
    u = np.zeros((3, N, N, N))
    u[0] = amp * np.sin(g)[None, :, None]
    fs = solver.make_state(np.stack([solver.fft.forward(c) for c in u]))
    ps = _particles(vstd=0.1)
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="one-way"))
    out = st.particle_fields(fs)
    m = ps.n
    assert out["u_fluid"].shape == (m, 3) and out["vorticity_fluid"].shape == (m, 3)
    assert out["strain_rate"].shape == (m,) and out["slip"].shape == (m, 3)
    y = ps.x[:, 1]
    tol = 2e-3 * amp
    np.testing.assert_allclose(out["u_fluid"][:, 0], amp * np.sin(y), atol=tol)
    np.testing.assert_allclose(out["u_fluid"][:, 1:], 0.0, atol=1e-14)
    np.testing.assert_allclose(out["vorticity_fluid"][:, 2], -amp * np.cos(y), atol=tol)
    np.testing.assert_allclose(out["vorticity_fluid"][:, :2], 0.0, atol=1e-14)
    np.testing.assert_allclose(out["strain_rate"], np.abs(amp * np.cos(y)), atol=tol)
    np.testing.assert_array_equal(out["slip"], ps.v - out["u_fluid"])


# --- restart -----------------------------------------------------------------------------------
def test_restart_bit_for_bit():
    """Copying (fluid state, particle state, contact history) after k steps and continuing in a
    fresh solver, DEM system and stepper gives bit-for-bit the original continuation."""
    kw = dict(mode="two-way", particle_substeps=4, collision_substeps=10)
    solver = _solver(power=0.05)
    fs = _fluid(solver)
    ps = _particles(vstd=0.3, clusters=4)
    dem = _dem(ps)
    st = CoupledStepper(solver, dem, CouplingSettings(**kw))
    st.init_particles_from_fluid(fs)
    for _ in range(4):
        st.step(fs)
    fs2, ps2, hist = fs.copy(), ps.copy(), dem.get_history()
    solver2 = _solver(power=0.05)
    dem2 = _dem(ps2, overlap_tol=None)
    dem2.set_history(hist)
    st2 = CoupledStepper(solver2, dem2, CouplingSettings(**kw))
    for _ in range(4):
        a, b = st.step(fs), st2.step(fs2)
        assert a["substepped_fraction"] == b["substepped_fraction"] > 0
        assert a["drag_dissipation"] == b["drag_dissipation"]
    for name in ("u_hat", "rhs_prev"):
        assert np.array_equal(getattr(fs, name), getattr(fs2, name))
    for name in ("x", "v", "omega", "image"):
        assert np.array_equal(getattr(ps, name), getattr(ps2, name))
    h1, h2 = dem.get_history(), dem2.get_history()
    bonded1 = h1["hist"][:, -1] != 0
    bonded2 = h2["hist"][:, -1] != 0
    assert bonded1.sum() > 0
    np.testing.assert_array_equal(h1["keys"][bonded1], h2["keys"][bonded2])
    np.testing.assert_array_equal(h1["hist"][bonded1], h2["hist"][bonded2])


# --- hot path and configuration ---------------------------------------------------------------
def test_step_allocates_no_grid_sized_array():
    solver = FluidSolver(32, 0.01, 0.005, threads=1)
    fs = solver.make_state(initial.random_field(solver.grid, 3, 0.1, 3.0))
    settings = CouplingSettings(mode="two-way", particle_substeps=2, collision_substeps=4)
    st = CoupledStepper(solver, _dem(_particles(n_side=4, clusters=1)), settings)
    st.step(fs)  # warm-up: compilation, the solver's AB2 history
    grid_bytes = 32 ** 3 * 8
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        st.step(fs)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak < 0.5 * grid_bytes, peak


def test_step_statistics_against_their_definitions():
    """One particle step (n_p = 1) of particles at rest, drag only: the statistics are the
    module docstring's sums, computed here from the fluid at the particle centres with the
    Stokes drag 3 pi mu d (u - v) (lift and crowding off, so the force is that alone):
    drag_dissipation = sum F.(u - v)/V = 3 pi mu d sum |u|^2 / V, power_to_particles = 0
    (v = 0), impulse = dt_p sum F; the three bonded cubes of 8 and nothing else sub-stepped;
    no particle joins them; and the wall-time split has every phase, each counted once (their
    sum cannot exceed the call's wall time)."""
    solver = _solver()
    fs = _fluid(solver)
    ps = _particles()
    st = CoupledStepper(solver, _dem(ps), CouplingSettings(mode="two-way", particle_substeps=1,
                                                           collision_substeps=4, lift=False, drag_crowding=False))
    fields = velocity_vorticity_fields(fs.u_hat, solver.fft.backward)
    u = interpolate(fields, ps.x, "lagrange4")[:, :3]
    drag = 3.0 * math.pi * solver.nu * 2.0 * RAD * u  # rho_f = 1: mu = nu
    t0 = time.perf_counter()
    out = st.step(fs)
    wall = time.perf_counter() - t0
    np.testing.assert_allclose(out["drag_dissipation"], (drag * u).sum() / VOL, rtol=1e-12)
    assert out["power_to_particles"] == 0.0
    np.testing.assert_allclose(out["impulse"], st.dt_p * drag.sum(axis=0), rtol=1e-12,
                               atol=1e-15 * np.abs(drag).sum() * st.dt_p)
    assert out["substepped_fraction"] == 24 / ps.n
    assert out["late_contacts"] == out["handover_added"] == 0
    assert tuple(out["timing"]) == TIMING_KEYS
    assert all(t > 0 for t in out["timing"].values())
    assert sum(out["timing"].values()) <= wall


def test_check_particle_size_warns_naming_the_key():
    dx = L / 128
    assert check_particle_size(0.04, 128) == pytest.approx(0.08 / dx)  # paper case 4: silent
    with pytest.warns(UserWarning, match=r"particles\.radius"):
        check_particle_size(1.5 * dx, 128)


@pytest.mark.parametrize("kw, match", [
    (dict(mode="both"), "mode"), (dict(mode="one-way", particle_substeps=0), "particle_sub"),
    (dict(mode="one-way", collision_substeps=2.5), "collision_sub"),
    (dict(mode="one-way", kernel="gauss"), "kernel"),
    (dict(mode="one-way", interpolation="cubic"), "interpolation"),
    (dict(mode="one-way", substepping="never"), "substepping"),
    (dict(mode="one-way", rho_f=0.0), "rho_f"),
    (dict(mode="one-way", phi_update="never"), "phi_update"),
    (dict(mode="one-way", handover="never"), "handover"),
])
def test_bad_arguments_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        CoupledStepper(_solver(), _dem(_particles(n_side=2, clusters=0)), CouplingSettings(**kw))


def test_box_must_be_the_fluid_box():
    x = np.array([[0.5, 0.5, 0.5]])
    ps = ParticleState(x, np.zeros((1, 3)), np.zeros((1, 3)), RAD, RHO, 1.0)
    with pytest.raises(ValueError, match="2 pi"):
        CoupledStepper(_solver(), _dem(ps), CouplingSettings(mode="one-way"))


# --- local volume fraction held over a fluid step ----------------------------------------------
def _counting_backend(calls):
    """The CPU backend with a local volume fraction that records the positions it is called
    at (a backend entry of its own: the stepper takes its kernels from the backend)."""
    from dataclasses import replace
    from types import SimpleNamespace

    from turbagg.backends import Backend
    from turbagg.backends import cpu

    real = cpu.coupling().local_volume_fraction
    entry = SimpleNamespace(**{name: getattr(cpu, name) for name in cpu.__all__})
    entry.coupling = lambda: replace(cpu.coupling(), local_volume_fraction=lambda x, *a: calls.append(x.copy())
                                     or real(x, *a))
    return Backend("cpu-counting", entry)


def _run_phi(phi_update, n_p, steps=3):
    calls = []
    backend = _counting_backend(calls)
    solver = FluidSolver(N, 0.01, 0.005, k_f=3.0, threads=1, backend=backend)
    fluid = _fluid(solver)
    ps = _particles(n_side=4, clusters=3, vstd=0.05)
    settings = CouplingSettings(mode="two-way", particle_substeps=n_p, collision_substeps=4, phi_update=phi_update)
    st = CoupledStepper(solver, _dem(ps, backend=backend), settings)
    st.init_particles_from_fluid(fluid)
    for _ in range(steps):
        st.step(fluid)
    return ps, fluid, calls


def test_phi_held_over_the_fluid_step():
    """phi_update = "fluid_step" computes phi once per fluid step, at its start positions; with
    one particle step per fluid step that is the same computation as every particle step, so the
    runs agree bit for bit; with n_p = 4 they differ only where phi changes within a step."""
    ps_a, fl_a, calls_a = _run_phi("particle_step", 1)
    ps_b, fl_b, calls_b = _run_phi("fluid_step", 1)
    assert len(calls_a) == len(calls_b) == 3
    np.testing.assert_array_equal(ps_a.x, ps_b.x)
    np.testing.assert_array_equal(fl_a.u_hat, fl_b.u_hat)
    ps_c, _, calls_c = _run_phi("particle_step", 4)
    ps_d, _, calls_d = _run_phi("fluid_step", 4)
    assert (len(calls_c), len(calls_d)) == (12, 3)
    np.testing.assert_array_equal(calls_d[0], calls_c[0])  # held: the fluid step's start
    # the 2x2x2 clusters feel phi = 7 (r/R_phi)^3 = 0.11 (crowding factor ~1.4), and no centre
    # crosses a ball's surface within these steps: phi is constant over each fluid step, so the
    # held phi is the right one and the runs agree bit for bit (they would not if the held phi
    # were lost after the first particle step: f = 1 for the clusters)
    from turbagg.coupling.volume_fraction import local_volume_fraction as phi_of
    phis = [phi_of(x, RAD, 4.0) for x in calls_c]
    assert max(p.max() for p in phis) > 0.1
    for k in range(3):
        for j in range(1, 4):
            np.testing.assert_array_equal(phis[4 * k + j], phis[4 * k])
    np.testing.assert_array_equal(ps_c.x, ps_d.x)
