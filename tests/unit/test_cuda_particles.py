"""The CUDA lowering of a DEM collision sub-step against the CPU kernels, on an agglomerated
state with every contact sub-model active (JKR, Tsuji damping, sliding, rolling, twisting).

In numba's CUDA simulator the contact law runs in plain IEEE arithmetic while the CPU compiles
it with a fast-math subset (fused multiply-adds, reciprocals), so pair results agree to
round-off, measured against the largest force; the particle pass has no fast-math and, from
the same pair results, gives the CPU's bits in the simulator (round-off on a device).
"""
import numpy as np
import pytest

from turbagg.particles.contact.compose import H_BONDED
from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list

#: Round-off of the pair law between fast-math and IEEE evaluation, relative to the largest entry.
PAIR_RTOL = 1e-11


@pytest.fixture(scope="module")
def agglomerated():
    """512 particles in 8 random-tree agglomerates of case 2's material, advanced 3 sub-steps
    on the CPU with random velocities and spins so that every pair has a live history."""
    from turbagg.bench.coupled import tree_agglomerates_state
    from turbagg.config import load_config
    from turbagg.fluid.grid import BOX_LENGTH
    from turbagg.particles.integrator import advance
    from turbagg.particles.material import stiffest_pair_scales
    from turbagg.particles.system import DEMSystem
    from turbagg.run.particles import contact_models, material_from_config

    cfg = load_config("case2", ["fluid.init=random"])
    p = cfg.particles
    mat = material_from_config(cfg)
    sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
    state = tree_agglomerates_state(4 ** 3 * 8, p.radius, p.density, sc.delta_c, BOX_LENGTH)
    rng = np.random.default_rng(1)
    state.v[:] = 0.05 * rng.standard_normal(state.v.shape)
    state.omega[:] = 2.0 * rng.standard_normal(state.omega.shape)
    dem = DEMSystem(state, mat, models=contact_models(cfg), overlap_tol=None)
    dt = cfg.fluid.dt / (cfg.time.particle_substeps * cfg.time.collision_substeps)
    advance(state, None, 3, dt, None, None, dem.contacts)
    assert dem.n_bonded() > 400  # trees of 64: 63 bonds each
    return dem, dt


def _records(dem):
    s, cs = dem.state, dem.contacts
    b = bodies(s, s.mass, 1.0 / s.mass, 1.0 / s.inertia)
    return b, pair_list(cs.nlist), pair_arrays(cs)


def _copy(rec, to):
    return type(rec)(*(to(np.array(a)) if isinstance(a, np.ndarray) else a for a in rec))


def test_pair_kernel_and_particle_pass_match_the_cpu(cuda_backend, on_simulator, agglomerated):
    from turbagg.backends import cuda_particles
    from turbagg.particles.integrator import gather_kick_drift

    dem, dt = agglomerated
    b, pl, pa = _records(dem)
    law, box = dem.contacts.law, dem.state.box
    dev, host = cuda_backend.to_device, cuda_backend.to_host
    active = np.ones(dem.state.n, np.uint8)
    active[::7] = 0  # held particles: obstacles for their active partners
    no_loads = Loads(np.zeros((0, 3)), np.zeros((0, 3)), False)

    b_cpu, pa_cpu = _copy(b, np.array), _copy(pa, np.array)
    law.pair_loop_cached(b_cpu, box, pl, active, pa_cpu, dt, True)
    b_gpu, pl_gpu, pa_gpu = _copy(b, dev), _copy(pl, dev), _copy(pa, dev)
    cuda_particles.pair_kernel(law)[cuda_particles._blocks(pl.pi.shape[0]), cuda_particles.THREADS](
        b_gpu, box, pl_gpu, dev(active), pa_gpu, dt, True)
    for name in ("f_pair", "ti_pair", "tj_pair", "hist"):
        want, got = getattr(pa_cpu, name), host(getattr(pa_gpu, name))
        np.testing.assert_allclose(got, want, rtol=0, atol=PAIR_RTOL * np.abs(want).max(), err_msg=name)
    evaluated = np.abs(pa_cpu.f_pair).sum(axis=1) > 0
    assert evaluated.sum() > 400 and (~evaluated).sum() > 0  # live bonds, and skipped or far pairs

    # the particle pass from the same pair results: gather, closing and opening kicks, drift
    pa_same = _copy(pa_cpu, dev)
    m2_cpu = gather_kick_drift(pl, pa_cpu, b_cpu, no_loads, active, dt, box, True, True)
    disp2 = dev(np.empty(dem.state.n))
    m2_gpu = cuda_particles.gather_kick_drift(pl_gpu, pa_same, b_gpu, _copy(no_loads, dev), dev(active), dt, box,
                                              True, True, disp2)
    for name in ("x", "v", "omega", "image"):
        want, got = getattr(b_cpu, name), host(getattr(b_gpu, name))
        if on_simulator:
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=0, err_msg=name)
    np.testing.assert_array_equal(host(pa_same.force), pa_cpu.force)
    assert m2_gpu == pytest.approx(m2_cpu, rel=1e-14) and m2_cpu > 0


PTX_CHECK = r"""
from types import SimpleNamespace

import numba
import numpy as np
from numba.cuda import compile_ptx, dispatcher

from turbagg.backends import cuda_particles
from turbagg.particles.contact.compose import build_contact_law
from turbagg.particles.material import Material
from turbagg.particles.records import Bodies, Loads, PairArrays, PairList

# device functions called by a kernel are compiled for the current device's compute capability;
# there is no device here, so name the H100's
dispatcher.get_current_device = lambda: SimpleNamespace(compute_capability=(9, 0))
law = build_contact_law(Material(young_modulus=1e6, surface_energy=0.2))
f3, i3, f1, i1 = np.zeros((4, 3)), np.zeros((4, 3), np.int64), np.zeros(4), np.zeros(5, np.int64)
b = Bodies(f3, f3, f3, i3, f1, f1, f1, f1)
pl = PairList(i1[:4], i1[:4], i1, i1, i1[:4], f3)
pa = PairArrays(law.params, np.zeros((4, 9)), np.zeros((4, 4)), f3, f3, f3, f3, f3)
ld = Loads(np.zeros((0, 3)), np.zeros((0, 3)), False)
act = np.ones(4, np.uint8)
t = numba.typeof
compile_ptx(cuda_particles._pair_body(law.pair_scaled), tuple(map(t, (b, 1.0, pl, act, pa, 1.0, True))), cc=(9, 0))
compile_ptx(cuda_particles._gather_kick_drift_kernel, tuple(map(t, (pl, pa, b, ld, act, 1.0, 1.0, True, True, f1))),
            cc=(9, 0))
print("compiled 2 kernels")
"""


def test_kernels_compile_for_a_device():
    """Types and compiles both kernels, with the record types the engine passes, to PTX for
    compute capability 9.0 (the simulator runs them as Python and would not notice what the
    CUDA target cannot compile)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="0")
    done = subprocess.run([sys.executable, "-c", PTX_CHECK], env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "compiled 2 kernels" in done.stdout


def test_advance_on_the_device_follows_the_cpu(cuda_backend, agglomerated):
    """12 sub-steps of the agglomerates with a list rebuild every 4 evaluations, a held set of
    obstacles and external loads: the device's advance (sub-steps on the device, rebuilds and
    history merges on the host) ends where the CPU's does, to the round-off of the fast-math
    pair law grown over the sub-steps, with the same rebuilds and evaluations."""
    import copy

    from turbagg.particles.integrator import advance

    dem, dt = agglomerated
    n = dem.state.n
    rng = np.random.default_rng(4)
    f_ext = 1e-4 * rng.standard_normal((n, 3))
    subset = np.flatnonzero(rng.random(n) < 0.9)
    runs = {}
    for name, adv in (("cpu", advance), ("cuda", cuda_backend.particles.advance)):
        state, cs = copy.deepcopy(dem.state), copy.deepcopy(dem.contacts)
        cs.rebuild_every = 4
        before = (cs.n_rebuilds, cs.n_evaluations)
        rebuilds = adv(state, subset, 12, dt, f_ext, None, cs)
        runs[name] = (state, cs, rebuilds, cs.n_rebuilds - before[0], cs.n_evaluations - before[1])
    (s0, c0, r0, nr0, ne0), (s1, c1, r1, nr1, ne1) = runs["cpu"], runs["cuda"]
    assert r0 == r1 == nr0 == nr1 >= 3 and ne0 == ne1 == 13
    scale = {"x": dt * np.abs(s0.v).max() * 12, "v": np.abs(s0.v).max(), "omega": np.abs(s0.omega).max()}
    for name, size in scale.items():
        np.testing.assert_allclose(getattr(s1, name), getattr(s0, name), rtol=0, atol=1e-9 * size, err_msg=name)
    np.testing.assert_array_equal(s1.image, s0.image)
    np.testing.assert_array_equal(c1.nlist.keys, c0.nlist.keys)
    np.testing.assert_allclose(c1.hist, c0.hist, rtol=0, atol=1e-9 * np.abs(c0.hist).max())
    assert c1.current and c0.current
    held = np.setdiff1d(np.arange(n), subset)
    np.testing.assert_array_equal(s1.x[held], dem.state.x[held])  # obstacles stay put


def test_the_device_refuses_the_coupled_hand_over(cuda_backend, agglomerated):
    from turbagg.backends import BackendError
    from turbagg.particles.boundary import BoundaryWatch

    dem, dt = agglomerated
    with pytest.raises(BackendError, match="hand-over are not on the GPU yet"):
        cuda_backend.particles.advance(dem.state, [0, 1], 1, dt, None, None, dem.contacts, held="flight",
                                       watch=BoundaryWatch(dem.state.n))
    with pytest.raises(BackendError, match="has no the split particle step|split particle step"):
        cuda_backend.particles.advance_split()


#: The tiny adhesive gas of tests/conftest.py with larger particles (gaps of 0.16 at speeds
#: about 1.5), so that pairs collide and bond within its 6 fluid steps (300 sub-steps).
TINY_DEM = ["particles.radius=0.55", "time.t_end=0.06", "output.interval=0.01", "output.checkpoint_interval=0.03",
            "output.snapshot_interval=0.03"]


@pytest.mark.parametrize("first,then", [("cpu", "cuda"), ("cuda", "cpu")])
def test_a_dem_run_moves_between_backends(cuda_backend, monkeypatch, tmp_path, dem_case, first, then):
    """A particle run without fluid checkpointed halfway on one backend and resumed on the
    other ends where the CPU run ends, to round-off, with the same bonds."""
    import turbagg.backends as backends
    from turbagg import Simulation
    from turbagg.io.checkpoint import read_checkpoint

    monkeypatch.setitem(backends._LOADED, "cuda", cuda_backend)
    over = dict(s.split("=") for s in TINY_DEM)
    Simulation.from_case(dem_case, set=over, out=tmp_path / "whole").run()
    Simulation.from_case(dem_case, set=over | {"time.t_end": "0.03", "run.backend": first}, out=tmp_path / "moved").run()
    Simulation.resume(tmp_path / "moved", [("time.t_end", 0.06), ("run.backend", then)]).run()
    (a, _), (b, _) = (read_checkpoint(tmp_path / d / "checkpoint.h5") for d in ("whole", "moved"))
    np.testing.assert_allclose(b["particles/x"], a["particles/x"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(b["particles/v"], a["particles/v"], rtol=0, atol=1e-9)
    # a resumed run builds its list afresh (a different superset of the contacts): compare bonds
    bonds = [c["particles/history_keys"][c["particles/history"][:, H_BONDED] != 0] for c in (a, b)]
    np.testing.assert_array_equal(bonds[1], bonds[0])
    assert bonds[0].size >= 10  # pairs collided and bonded
