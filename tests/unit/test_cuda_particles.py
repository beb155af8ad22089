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
    """:func:`agglomerated_dem`."""
    return agglomerated_dem()


def agglomerated_dem():
    """512 particles in 8 random-tree agglomerates of case 2's material, advanced 3 sub-steps
    on the CPU with random velocities and spins so that every pair has a live history:
    (DEMSystem, the collision step)."""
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
    cuda_particles.pairs(law, b_gpu, box, pl_gpu, dev(active), pa_gpu, dt, True)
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


def _split_steps(be, ps, dem, f_ext, handover, via):
    """Two split particle steps of 40 sub-steps of the cradles on the backend ``be``, through
    its ``advance_split`` (``via="call"``) or one held set (``"held"``, as the coupled stepper
    takes a fluid step: held once, settled once); their (counts, sub-stepped mask)."""
    from test_coupling_handover import _first_two

    pk, events = be.particles, []
    held = pk.hold(ps, dem.contacts, pk.mass_terms(ps)) if via == "held" else None
    up = be.to_device
    for step in range(2):
        sub = _first_two(ps.n)
        if held is None:
            res = pk.advance_split(ps, sub, 40, 5e-4, f_ext, None, dem.contacts, reuse_forces=step > 0,
                                   handover=handover)
        else:
            mask = up(sub.view(np.uint8))
            res = held.advance_split(mask, 40, 5e-4, up(f_ext), up(np.zeros_like(f_ext)), reuse_forces=step > 0,
                                     handover=handover)
            sub = be.to_host(mask).view(np.bool_)
            assert res.pop("substepped") == np.count_nonzero(sub)
        events.append((res, sub.copy()))
    if held is not None:
        held.settle()
    return events


@pytest.mark.parametrize("via", ["call", "held"])
@pytest.mark.parametrize("handover", ["join", "count"])
@pytest.mark.parametrize("skin", [0.5, 0.002], ids=["no-rebuild", "rebuilds"])
def test_split_particle_step_matches_the_cpu(cuda_backend, handover, skin, via):
    """Two split particle steps of the Newton's-cradle triples of test_coupling_handover (A and
    B sub-stepped, C outside; in the second step every B is pushed into its C) on both
    backends: the watch, the joins in flight (or, with "count", the events counted against
    obstacles), the list rebuilds inside the sub-steps with the small skin, and the free flight;
    through ``advance_split`` and through the held set, whose list check at each call's start
    runs on the device. The events and the bonds must be the same; the states agree to the pair
    law's round-off (PAIR_RTOL of the largest entry, grown over 80 sub-steps: 1e-9)."""
    from test_coupling_handover import RAD, _dem_cradles

    from turbagg.backends import get_backend

    runs = {}
    for name, be in (("cpu", get_backend("cpu")), ("cuda", cuda_backend)):
        ps, dem = _dem_cradles(skin * RAD)
        f_ext = np.zeros((ps.n, 3))
        f_ext[:, 2] = 1e-3 * ps.mass
        runs[name] = (ps, dem, _split_steps(be, ps, dem, f_ext, handover, via))
    (a, da, ea), (b, db, eb) = runs["cpu"], runs["cuda"]
    for (ra, sa), (rb, sb) in zip(ea, eb):
        assert ra == rb
        np.testing.assert_array_equal(sa, sb)
    key = "added" if handover == "join" else "missed_contacts"
    assert ea[1][0][key] > 0 and ea[0][0][key] == 0  # the cradles fired in the second step only
    if skin < 0.01:
        assert ea[0][0]["rebuilds"] + ea[1][0]["rebuilds"] > 0
    np.testing.assert_array_equal(da.bonded_pairs(), db.bonded_pairs())
    np.testing.assert_array_equal(a.image, b.image)
    for name in ("x", "v", "omega"):
        want, got = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * max(np.abs(want).max(), 1e-300), err_msg=name)


PTX_CHECK = r"""
import numba
import numpy as np
from numba.cuda import compile_ptx

from turbagg.backends import cuda_particles
from turbagg.particles.contact.compose import build_contact_law
from turbagg.particles.material import Material
from turbagg.particles.records import Bodies, Loads, PairArrays, PairList

law = build_contact_law(Material(young_modulus=1e6, surface_energy=0.2))
f3, i3, f1, i1 = np.zeros((4, 3)), np.zeros((4, 3), np.int64), np.zeros(4), np.zeros(5, np.int64)
b = Bodies(f3, f3, f3, i3, f1, f1, f1, f1)
pl = PairList(i1[:4], i1[:4], i1, i1, i1[:4], f3)
pa = PairArrays(law.params, np.zeros((4, 9)), np.zeros((4, 4)), f3, f3, f3, f3, f3)
ld = Loads(np.zeros((0, 3)), np.zeros((0, 3)), False)
act = np.ones(4, np.uint8)
t = numba.typeof
compile_ptx(cuda_particles._pair_body(law.pair_one), tuple(map(t, (b, 1.0, pl, act, pa, 1.0, True))), cc=(9, 0))
ld_ext = Loads(f3, f3, True)
args = {"gather_kick_drift": (pl, pa, b, ld, act, 1.0, 1.0, True, True, f1),
        "free_flight": (b, ld_ext, act, 1.0, 1.0),
        "partner_hits": (i1, pl, act, b, ld_ext, 1.0, 1.0, False, act, i1),
        "join": (i1, b, ld_ext, 1.0, 1.0, 1.0),
        "displacement": ((f3, f3), act, 1.0, f1),
        "lookahead": ((f3, f3, f3, f3), 1.0, 1.0, 1.0, np.zeros((4, 2)))}
for name, kernel in cuda_particles.KERNELS.items():
    compile_ptx(kernel, tuple(map(t, args[name])), cc=(9, 0))
print("compiled", 1 + len(cuda_particles.KERNELS), "kernels")
"""


def test_kernels_compile_for_a_device():
    """Types and compiles every particle kernel, with the record types the engine passes, to
    PTX for compute capability 9.0 (the simulator runs them as Python and would not notice what
    the CUDA target cannot compile)."""
    from conftest import compile_for_device

    assert "compiled 7 kernels" in compile_for_device(PTX_CHECK)


def test_the_held_set_looks_ahead_and_relists_as_the_cpu(cuda_backend, agglomerated):
    """The look-ahead of the multiple-time-step loop (``cover_flight``) and the list check at a
    DEM call's start on the device (the cuda backend's held set) against the CPU's, from the
    agglomerated state: the same decisions (no rebuild for a short flight; for a long one a
    rebuild with the skin widened; a rebuild once a particle moved past half the skin) and,
    settled, the same list, skin, history and state. The maxima are of the same squares and
    roots, so the decisions are the CPU's also at the threshold."""
    import copy

    from turbagg.backends import get_backend
    from turbagg.particles.contacts import update_list

    dem, _ = agglomerated
    n, box = dem.state.n, dem.state.box
    accel = np.random.default_rng(2).standard_normal((n, 3))
    margin = dem.contacts.law.separation_gap(dem.state.radius)
    runs = {}
    for name, be in (("cpu", get_backend("cpu")), ("cuda", cuda_backend)):
        state, cs = copy.deepcopy(dem.state), copy.deepcopy(dem.contacts)
        pk, up = be.particles, be.to_device
        held = pk.hold(state, cs, pk.mass_terms(state))
        out = [held.cover_flight(up(accel), 1e-6, 1.0, margin), held.cover_flight(up(accel), 0.2, 1.0, margin)]
        moved = held.x[:5] + up(np.array([0.6 * cs.skin, 0.0, 0.0]))
        held.x[:5] = moved % box
        act = np.ones(n, np.uint8)
        out.append(update_list(cs, state, act) if name == "cpu" else held.update_list(up(act)))
        held.settle()
        runs[name] = (state, cs, out)
    (sa, ca, oa), (sb, cb, ob) = runs["cpu"], runs["cuda"]
    assert oa == [(False, False), (True, True), True] and ob == oa
    assert cb.skin == ca.skin and cb.n_rebuilds == ca.n_rebuilds
    np.testing.assert_array_equal(cb.nlist.keys, ca.nlist.keys)
    np.testing.assert_array_equal(cb.nlist.x_ref, ca.nlist.x_ref)
    for name in ("hist", "scales", "f_pair"):
        np.testing.assert_array_equal(getattr(cb, name), getattr(ca, name), err_msg=name)
    np.testing.assert_array_equal(sb.x, sa.x)
