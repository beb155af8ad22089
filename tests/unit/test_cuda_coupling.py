"""The CUDA lowering of the coupling's per-particle kernels against the CPU ones: the stencil
location and weights of every interpolation and spreading stencil, the interpolation sums, and
the fluid force and torque with every model switch (including particles in still fluid, zero
vorticity, and without slip, Re_p = 0). The arithmetic is the same, so in the simulator the
results are the same bits (round-off on a device)."""
import copy

import numpy as np
import pytest

from turbagg.coupling.forces import FluidForceParams, fluid_forces_kernel

N = 16


def _points(m, rng):
    x = rng.random((m, 3)) * 2 * np.pi
    x[:4] = [[0.0, 0.0, 0.0], [2 * np.pi - 1e-12, 0.5, 1.0], [np.pi, np.pi, np.pi], [1e-300, 3.0, 6.0]]  # edges
    return x


def _same(got, want, on_simulator):
    if on_simulator:
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * max(np.abs(want).max(), 1.0))


@pytest.mark.parametrize("name", ["trilinear", "lagrange4", "roma", "uniform"])
def test_locate_and_gather_match_the_cpu(cuda_backend, on_simulator, name):
    from turbagg.backends import cuda_coupling
    from turbagg.coupling import kernels
    from turbagg.coupling.interpolation import INTERPOLATION_SCHEMES
    from turbagg.coupling.spreading import SPREADING_KERNELS
    from turbagg.coupling.stencil import locate

    stencil = {**INTERPOLATION_SCHEMES, **SPREADING_KERNELS}[name]
    rng = np.random.default_rng(1)
    x = _points(200, rng)
    base, w = locate(x, N, stencil)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    base_d, w_d = dev(np.full_like(base, -1)), dev(np.full_like(w, np.nan))
    cuda_coupling.locate(dev(x), N, stencil, base_d, w_d)
    np.testing.assert_array_equal(host(base_d), base)
    _same(host(w_d), w, on_simulator)
    if stencil.order is None:
        return  # a spreading stencil: its scatter is not on the GPU yet
    fields = rng.standard_normal((6, N, N, N))
    order = np.arange(len(x))
    out, out6 = np.empty((len(x), 6)), np.empty((len(x), 6))
    kernels.gather(fields, base, w, order, out)
    nm = np.ascontiguousarray(np.moveaxis(fields, 0, 3))
    kernels.gather6_node_major(nm, base, w, order, out6)
    got, got6 = dev(np.full_like(out, np.nan)), dev(np.full_like(out, np.nan))
    cuda_coupling.gather(dev(fields), dev(base), dev(w), got)
    cuda_coupling.gather6_node_major(dev(nm), dev(base), dev(w), got6)
    _same(host(got), out, on_simulator)
    _same(host(got6), out6, on_simulator)


SWITCHES = [{}, {"crowding": False}, {"saffman": False, "magnus": False}, {"torque": False}, {"drag": False}]


@pytest.mark.parametrize("switches", SWITCHES)
def test_fluid_forces_match_the_cpu(cuda_backend, on_simulator, switches):
    from turbagg.backends import cuda_coupling

    rng = np.random.default_rng(0)
    m = 300
    u, vort, v, omega = (rng.standard_normal((m, 3)) for _ in range(4))
    vort[:10] = 0.0
    v[10:20] = u[10:20]
    d, phi = 0.01 + 0.05 * rng.random(m), 0.3 * rng.random(m)
    model = FluidForceParams(mu=0.001, **switches).model()
    f_cpu, m_cpu = np.empty((m, 3)), np.empty((m, 3))
    fluid_forces_kernel(u, vort, v, omega, d, phi, model, f_cpu, m_cpu)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    f_gpu, m_gpu = dev(np.full((m, 3), np.nan)), dev(np.full((m, 3), np.nan))
    cuda_coupling.fluid_forces_kernel(dev(u), dev(vort), dev(v), dev(omega), dev(d), dev(phi), model, f_gpu, m_gpu)
    for got, want in ((host(f_gpu), f_cpu), (host(m_gpu), m_cpu)):
        np.testing.assert_allclose(got, want, rtol=1e-15 if on_simulator else 1e-13, atol=1e-300)
    assert np.abs(f_cpu).max() > 0


def test_substep_selection_matches_the_cpu(cuda_backend):
    """Random listed pairs, some close, some bonded, some already overlapping: the same mask
    and the same counts of active pairs and late contacts (exact integer sums)."""
    from turbagg.backends import cuda_coupling
    from turbagg.coupling import mts

    rng = np.random.default_rng(3)
    m, p, box = 400, 1500, 2 * np.pi
    x = rng.uniform(0, box, (m, 3))
    v, a = rng.normal(0, 1, (m, 3)), rng.normal(0, 50, (m, 3))
    radius = rng.uniform(0.01, 0.03, m)
    pi = rng.integers(0, m, p)
    pj = (pi + rng.integers(1, m, p)) % m
    x[pj[:300]] = x[pi[:300]] + rng.normal(0, 0.03, (300, 3))
    x %= box
    bonded = (rng.random(p) < 0.05).astype(float)
    mask = np.empty(m, np.uint8)
    want = mts.substep_mask(pi, pj, bonded, x, v, a, radius, box, 1e-3, 1e-4, 2.0, mask)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    got_mask = dev(np.full(m, 7, np.uint8))
    got = cuda_coupling.substep_mask(*map(dev, (pi, pj, bonded, x, v, a, radius)), box, 1e-3, 1e-4, 2.0, got_mask)
    assert got == want and 0 < want[0] < p and want[1] > 0
    np.testing.assert_array_equal(host(got_mask), mask)


def test_local_volume_fraction_matches_the_cpu(cuda_backend, on_simulator):
    """Particles in dense clusters and a dilute rest, two radii, positions on the box faces:
    the same phi as the CPU's cell list (the same bits in the simulator)."""
    from turbagg.backends import cuda_coupling
    from turbagg.coupling.volume_fraction import local_volume_fraction

    rng = np.random.default_rng(5)
    m = 600
    x = rng.random((m, 3)) * 2 * np.pi
    x[:300] = 1.0 + 0.15 * rng.random((300, 3))  # a dense cluster
    x[300:310] = [0.0, 2 * np.pi - 1e-15, 3.0]  # on the faces (wrapped), coincident
    radius = np.where(rng.random(m) < 0.5, 0.02, 0.03)
    want = local_volume_fraction(x, radius)
    got = cuda_backend.to_host(cuda_coupling.make_local_volume_fraction(cuda_backend.xp)(cuda_backend.to_device(x),
                                                                                     cuda_backend.to_device(radius)))
    assert want.max() > 0.5 and (want == 0).any()
    _same(got, want, on_simulator)


@pytest.mark.parametrize("kernel", ["roma", "uniform"])
def test_spreading_matches_the_cpu(cuda_backend, kernel):
    """Point forces spread onto a grid that already holds a field: the grid agrees with the
    CPU's serial scatter to round-off (the same terms, summed per node rather than per
    particle), the total force is the spread force (moment 0), and a repeat gives the same bits
    (no atomic additions), while a permutation of the particles changes only round-off."""
    from turbagg.backends import cuda_coupling
    from turbagg.coupling.spreading import spread_add

    n, m = 8, 150
    rng = np.random.default_rng(6)
    x = rng.random((m, 3)) * 2 * np.pi
    x[:3] = [[0.0, 0.0, 0.0], [2 * np.pi - 1e-12, 1.0, 2.0], [3.0, 3.0, 3.0]]
    force = rng.standard_normal((m, 3))
    grid0 = rng.standard_normal((3, n, n, n))
    want = spread_add(grid0.copy(), x, force, kernel, scale=-0.5, parallel=False)
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    spread = cuda_coupling.make_spread_add(cuda_backend.xp)
    got = host(spread(dev(grid0.copy()), dev(x), dev(force), kernel, -0.5))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    dv = (2 * np.pi / n) ** 3
    np.testing.assert_allclose((got - grid0).sum(axis=(1, 2, 3)) * dv, -0.5 * force.sum(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(host(spread(dev(grid0.copy()), dev(x), dev(force), kernel, -0.5)), got)
    perm = rng.permutation(m)
    shuffled = host(spread(dev(grid0.copy()), dev(x[perm]), dev(force[perm]), kernel, -0.5))
    np.testing.assert_allclose(shuffled, got, rtol=0, atol=1e-13 * np.abs(want).max())


def _cradle_stepper(backend):
    """Two-way coupled steps of the Newton's-cradle triples of test_coupling_handover in a
    random 8³ flow (lagrange4 interpolation, crowding, lift, Roma spreading; n_p = 4, n_c = 10,
    adaptive sub-stepping with the exact hand-over) on ``backend``: (fluid state, particles,
    stepper)."""
    from test_coupling_handover import ADHESIVE, _cradles

    from turbagg.coupling.settings import CouplingSettings
    from turbagg.coupling.stepper import CoupledStepper
    from turbagg.fluid import initial
    from turbagg.fluid.solver import FluidSolver
    from turbagg.particles.system import DEMSystem

    solver = FluidSolver(8, 0.01, 0.005, threads=1, backend=backend,
                         fft="numpy" if backend.name == "cpu" else "auto")
    fs = solver.make_state(initial.random_field(solver.grid, 3, 0.02, 3.0))
    ps = _cradles()
    stepper = CoupledStepper(solver, DEMSystem(ps, ADHESIVE, backend=backend),
                             CouplingSettings(mode="two-way", particle_substeps=4, collision_substeps=10))
    return fs, ps, stepper


def _cradle_run(backend, steps=4):
    """:func:`_cradle_stepper` run ``steps`` fluid steps: the particles, the fluid's u_hat, the
    hand-over counts and the momentum drift relative to the particles' initial momentum."""
    from types import SimpleNamespace

    from test_coupling_handover import _cradles, _momentum

    fs, ps, stepper = _cradle_stepper(backend)

    def momentum():
        return _momentum(SimpleNamespace(u_hat=backend.to_host(fs.u_hat)), ps)

    p0 = momentum()
    counts = {"handover_added": 0, "late_contacts": 0}
    for _ in range(steps):
        stats = stepper.step(fs)
        for k in counts:
            counts[k] += stats[k]
    stepper.settle()
    scale = float((ps.mass * np.linalg.norm(_cradles().v, axis=1)).sum())
    return ps, backend.to_host(fs.u_hat), counts, float(np.abs(momentum() - p0).max()) / scale


def test_coupled_steps_match_the_cpu(cuda_backend):
    """The whole coupled step on the cuda backend against the CPU: the same hand-over events
    (every C joins), the two-way momentum identity to 1e-12 (test_coupling_handover explains
    the tolerance), and the particle and fluid states to round-off growth: 1e-9 of each
    state's largest entry (the pair law's IEEE against fast-math round-off, 1e-11 per
    evaluation, and the spreading's order of addition, grown over 160 sub-steps)."""
    from turbagg.backends import get_backend

    a, ua, ca, drift_a = _cradle_run(get_backend("cpu"))
    b, ub, cb, drift_b = _cradle_run(cuda_backend)
    assert ca == cb and ca["handover_added"] == 8 and ca["late_contacts"] == 0
    assert drift_a < 1e-12 and drift_b < 1e-12, (drift_a, drift_b)
    np.testing.assert_array_equal(a.image, b.image)
    for want, got in ((a.x, b.x), (a.v, b.v), (a.omega, b.omega), (ua, ub)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_the_particles_cross_once_between_settles(cuda_backend, on_simulator):
    """The particles stay on the device from one fluid step to the next: the DEM's state and
    contact set go up once, when the stepper first holds them (``hold``), and come back once,
    when it settles them (``settle``, before the run's outputs), with the list only if it was
    rebuilt in between; the stepper copies nothing else but each step's impulse sum back, and
    the coupling kernels copy nothing. Counted as the calls of the entry's ``to_device`` and
    ``to_host``, by calling module, against one hold and settle of the same particles counted
    alone."""
    import sys
    from collections import Counter

    from turbagg.backends import Backend
    from turbagg.backends.cuda import CudaEntry

    if not on_simulator:
        pytest.skip("counts the simulator entry's copies")
    calls = Counter()

    class Counting(CudaEntry):
        def to_device(self, a):
            calls["up", sys._getframe(1).f_globals["__name__"]] += 1
            return super().to_device(a)

        def to_host(self, a):
            calls["down", sys._getframe(1).f_globals["__name__"]] += 1
            return super().to_host(a)

    backend = Backend("cuda", Counting(np, np.fft))
    fs, ps, stepper = _cradle_stepper(backend)
    pk, cs, dem = backend.particles, stepper.dem.contacts, "turbagg.backends.cuda_dem"

    def one(relist):
        """The cuda_dem copies (up, down) of one hold and settle, with a rebuild or not."""
        calls.clear()
        held = pk.hold(ps.copy(), copy.copy(cs), pk.mass_terms(ps))
        up = calls["up", dem]
        if relist:
            held.relist()
        calls.clear()
        held.settle()
        return up, calls["down", dem]

    (up1, down1), (_, down_relisted) = one(False), one(True)
    assert down_relisted > down1
    watched = (dem, "turbagg.coupling.stepper", "turbagg.backends.cuda_coupling", "turbagg.coupling.momentum")
    calls.clear()
    before, steps = cs.n_rebuilds, 3
    for _ in range(steps):
        stepper.step(fs)
    assert {k: v for k, v in calls.items() if k[1] in watched} == \
        {("up", dem): up1, ("down", "turbagg.coupling.stepper"): steps}  # the impulse sums
    calls.clear()
    stepper.settle()
    stepper.settle()  # settled: nothing more to copy
    assert {k: v for k, v in calls.items() if k[1] in watched} == \
        {("down", dem): down_relisted if cs.n_rebuilds > before else down1}


#: A coupled run of the demo preset small enough for the simulator: 27 particles in an 8³ flow,
#: 4 fluid steps of 2 particle steps of 20 collision sub-steps, every output every 2 steps.
TINY_COUPLED = {"fluid.n": "8", "fluid.dt": "0.01", "fluid.spinup": "0", "particles.n_per_side": "3",
                "time.t_end": "0.04", "time.particle_substeps": "2", "time.collision_substeps": "20",
                "output.interval": "0.02", "output.checkpoint_interval": "0.02", "output.spectrum_interval": "0.02",
                "output.snapshot_interval": "0.02", "output.progress": "false"}


@pytest.mark.parametrize("first,then", [("cpu", "cuda"), ("cuda", "cpu")])
def test_coupled_checkpoints_move_between_backends(cuda_backend, monkeypatch, tmp_path, first, then):
    """``run.backend = "cuda"`` runs a coupled case end to end (timeseries, spectra, snapshots,
    checkpoints), and a coupled run checkpointed halfway on one backend and resumed on the other
    ends where the CPU run ends: fluid and particles to round-off, 1e-12 of each state's largest
    entry (the FFT libraries differ; test_cuda_fluid), the step count exactly, and so does each
    timeseries sample of the particles (their contact counts exactly)."""
    import turbagg.backends as backends
    from turbagg import Simulation
    from turbagg.io.checkpoint import read_checkpoint

    monkeypatch.setitem(backends._LOADED, "cuda", cuda_backend)
    Simulation.from_case("demo", set=TINY_COUPLED, out=tmp_path / "whole").run()
    Simulation.from_case("demo", set=TINY_COUPLED | {"time.t_end": "0.02", "run.backend": first},
                         out=tmp_path / "moved").run()
    Simulation.resume(tmp_path / "moved", [("time.t_end", 0.04), ("run.backend", then)]).run()
    (whole, wa), (moved, ma) = (read_checkpoint(tmp_path / d / "checkpoint.h5") for d in ("whole", "moved"))
    assert int(ma["step"]) == int(wa["step"]) == 4
    for key in ("fluid/u_hat", "fluid/rhs_prev", "particles/x", "particles/v", "particles/omega"):
        np.testing.assert_allclose(moved[key], whole[key], rtol=0, atol=1e-12 * np.abs(whole[key]).max(), err_msg=key)
    assert np.abs(whole["particles/v"]).max() > 0.1  # particles moving with a live flow
    # every sample of the particles is of the state the steps left (settled before each output)
    from turbagg.io.h5 import read_timeseries
    from turbagg.run.particles import DEM_SERIES

    tw, tm = (read_timeseries(tmp_path / d / "run.h5") for d in ("whole", "moved"))
    np.testing.assert_array_equal(tm["t"], tw["t"])
    for key in DEM_SERIES[:2] + ("momentum_particles", "momentum_fluid"):
        want = np.asarray(tw[key])
        np.testing.assert_allclose(tm[key], want, rtol=0, atol=1e-12 * np.abs(want).max(), err_msg=key)
    for key in DEM_SERIES[2:4]:
        np.testing.assert_array_equal(tm[key], tw[key], err_msg=key)
    assert np.ptp(np.asarray(tw["kinetic_energy"])) > 0  # the samples differ from one another


PTX_CHECK = r"""
import numba
import numpy as np
from numba.cuda import compile_ptx

from turbagg.backends import cuda_coupling
from turbagg.coupling.forces import FluidForceParams

from turbagg.coupling.interpolation import INTERPOLATION_SCHEMES
from turbagg.coupling.spreading import SPREADING_KERNELS

t = numba.typeof
a3, a1 = np.zeros((4, 3)), np.zeros(4)
args = (a3, a3, a3, a3, a1, a1, FluidForceParams(mu=0.001).model(), a3, a3)
compile_ptx(cuda_coupling.KERNELS["fluid_forces"], tuple(map(t, args)), cc=(9, 0))
base, w, out = np.zeros((4, 3), np.int64), np.zeros((4, 3, 2)), np.zeros((4, 6))
compile_ptx(cuda_coupling.KERNELS["gather"], tuple(map(t, (np.zeros((6, 8, 8, 8)), base, w, out))), cc=(9, 0))
compile_ptx(cuda_coupling.KERNELS["gather6_node_major"], tuple(map(t, (np.zeros((8, 8, 8, 6)), base, w, out))), cc=(9, 0))
for s in (*INTERPOLATION_SCHEMES.values(), *SPREADING_KERNELS.values()):
    k = cuda_coupling._locate_body(s.weights, s.shift, s.half)
    compile_ptx(k, tuple(map(t, (a3, 16, base, np.zeros((4, 3, s.width))))), cc=(9, 0))
i1, f1, u8 = np.zeros(4, np.int64), np.zeros(4), np.zeros(4, np.uint8)
compile_ptx(cuda_coupling.KERNELS["substep_mask"], tuple(map(t, ((i1, i1, f1), (a3, a3, a3, f1), 1.0, 1.0, 1.0, 1.0, u8,
                                                                 i1))), cc=(9, 0))
compile_ptx(cuda_coupling.KERNELS["phi"], tuple(map(t, ((a3, f1, f1, i1, i1, np.zeros(65, np.int64)), 1.0, 4, True, f1))),
            cc=(9, 0))
w3 = np.zeros((4, 3, 3))
compile_ptx(cuda_coupling.KERNELS["spread_nodes"], tuple(map(t, ((i1, np.zeros(513, np.int64), base, w3), a3, 1.0,
                                                                 np.zeros((3, 8, 8, 8))))), cc=(9, 0))
print("compiled 10 kernels")
"""


def test_kernels_compile_for_a_device():
    """Types and compiles the kernel to PTX for compute capability 9.0 (no GPU needed)."""
    from conftest import compile_for_device

    assert "compiled 10 kernels" in compile_for_device(PTX_CHECK)
