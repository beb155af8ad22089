"""The DEM kernels of one checkout, each timed alone on one numba thread, with a digest of
their results for a bit-for-bit comparison: the pair loop and the particle pass on the full
case 2's 46,656 particles in the agglomerated-tree state of ``turbagg bench coupled`` (median
of 100 calls), the free flight (median of 100) and the split particle step of the exact
hand-over on 4,096 of them with fixed loads (median of 22 of 25 steps). For A/B comparisons of
two checkouts, alternate runs in separate processes:

    python benchmarks/particle_kernels_ab.py OLD_CHECKOUT/src before
    python benchmarks/particle_kernels_ab.py NEW_CHECKOUT/src after
"""
import hashlib
import sys
import time

import numba
import numpy as np

sys.path.insert(0, sys.argv[1])
import turbagg  # noqa: E402
from turbagg.bench.coupled import tree_agglomerates_state  # noqa: E402
from turbagg.config import load_config  # noqa: E402
from turbagg.fluid.grid import BOX_LENGTH  # noqa: E402
from turbagg.particles.handover import advance_split  # noqa: E402
from turbagg.particles.integrator import free_flight_kernel, gather_kick_drift  # noqa: E402
from turbagg.particles.material import stiffest_pair_scales  # noqa: E402
from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list  # noqa: E402
from turbagg.particles.system import DEMSystem  # noqa: E402
from turbagg.run.particles import contact_models, material_from_config  # noqa: E402

assert turbagg.__file__.startswith(sys.argv[1]), turbagg.__file__
numba.set_num_threads(1)


def median_ms(f, n, skip=5):
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return np.median(t[skip:]) * 1e3


cfg = load_config("case2", ["fluid.init=random"])
p = cfg.particles
mat = material_from_config(cfg)
sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
rng = np.random.default_rng(0)
digest = hashlib.sha256()

state = tree_agglomerates_state(36 ** 3, p.radius, p.density, sc.delta_c, BOX_LENGTH)
state.v[:] = 0.01 * rng.standard_normal(state.v.shape)
dem = DEMSystem(state, mat, models=contact_models(cfg), overlap_tol=None)
cs = dem.contacts
b = bodies(state, state.mass, 1 / state.mass, 1 / state.inertia)
f = 1e-3 * rng.standard_normal(state.v.shape)
ld = Loads(f, f.copy(), True)
act = np.ones(state.n, np.uint8)
pl, pa = pair_list(cs.nlist), pair_arrays(cs)
res = {"pair_loop_ms": median_ms(lambda: cs.law.pair_loop_cached(b, state.box, pl, act, pa, 1e-7, True), 100)}
res["particle_pass_ms"] = median_ms(lambda: gather_kick_drift(pl, pa, b, ld, act, 1e-9, state.box, True, True), 100)
res["free_flight_ms"] = median_ms(lambda: free_flight_kernel(b, ld, act, 1e-9, state.box), 100)
for a in (pa.f_pair, pa.hist, pa.force, state.x, state.v, state.omega):
    digest.update(np.ascontiguousarray(a).tobytes())

state = tree_agglomerates_state(4 ** 3 * 64, p.radius, p.density, sc.delta_c, BOX_LENGTH)
state.v[:] = 0.05 * rng.standard_normal(state.v.shape)
f = 1e-3 * rng.standard_normal(state.v.shape)
m = 1e-6 * rng.standard_normal(state.v.shape)
dem = DEMSystem(state, mat, models=contact_models(cfg), overlap_tol=None)
dt_p = cfg.fluid.dt / cfg.time.particle_substeps
res["split_step_ms"] = median_ms(lambda: advance_split(state, rng.random(state.n) < 0.7, 12, dt_p, f, m,
                                                       dem.contacts), 25, skip=3)
for a in (state.x, state.v, state.omega, dem.contacts.hist):
    digest.update(np.ascontiguousarray(a).tobytes())
print(sys.argv[2], " ".join(f"{k} {v:.3f}" for k, v in res.items()), "digest", digest.hexdigest()[:16])
