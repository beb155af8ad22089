"""Split of one DEM collision sub-step of the full case 2 (46,656 particles in 729 random-tree
agglomerates of 64, the ``agglomerated_tree`` state of ``turbagg bench coupled``): the pair loop,
the gather, and a whole ``advance`` per sub-step for k = n_c = 40 and k = n_c = 12 sub-steps per
call, each with its own Δt_c = Δt_f / (n_p n_c).

    NUMBA_NUM_THREADS=1 python benchmarks/dem_substep_split.py
    python benchmarks/dem_substep_split.py

Prints medians in ms (30 pair loops and gathers, 5 advances).  The gather is timed on copies of
the particle arrays (a few per cent of its time), so the state stays fixed.  Last, the pair loop
with fewer sub-models (JKR always; then without twisting and rolling, without sliding, without
damping) shows what each costs.
"""
import time

import numba
import numpy as np

from turbagg.bench.coupled import tree_agglomerates_state
from turbagg.config import load_config
from turbagg.fluid.grid import BOX_LENGTH
from turbagg.run.particles import contact_models, material_from_config
from turbagg.particles.integrator import advance, gather_kick_drift
from turbagg.particles.material import stiffest_pair_scales
from turbagg.particles.records import Loads, bodies, pair_arrays, pair_list
from turbagg.particles.system import DEMSystem


def median_ms(f, n):
    f()
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return float(np.median(t)) * 1e3


def main():
    cfg = load_config("case2", ["fluid.init=random"])
    p = cfg.particles
    mat = material_from_config(cfg)
    sc = stiffest_pair_scales(mat, np.array([p.radius]), np.array([p.density]))
    dem = DEMSystem(tree_agglomerates_state(36**3, p.radius, p.density, sc.delta_c, BOX_LENGTH), mat,
                    models=contact_models(cfg), overlap_tol=None)
    cs, s = dem.contacts, dem.state
    dt_p = cfg.fluid.dt / cfg.time.particle_substeps
    dt = dt_p / cfg.time.collision_substeps
    advance(s, None, 5, dt, None, None, cs)
    nl = cs.nlist
    act = np.ones(s.n, np.uint8)
    b = bodies(s, s.mass, 1.0 / s.mass, 1.0 / s.inertia)
    no_loads = Loads(np.zeros((0, 3)), np.zeros((0, 3)), False)

    def pair_loop():
        cs.law.pair_loop_cached(b, s.box, pair_list(nl), act, pair_arrays(cs), 0.0)

    def gather():
        copy = b._replace(x=s.x.copy(), v=s.v.copy(), omega=s.omega.copy(), image=s.image.copy())
        gather_kick_drift(pair_list(nl), pair_arrays(cs), copy, no_loads, act, dt, s.box, True, False)

    print(f"threads {numba.get_num_threads()}: {s.n} particles, {nl.n_pairs} listed pairs, "
          f"{dem.n_bonded()} bonded contacts")
    print(f"pair loop {median_ms(pair_loop, 30):.2f} ms, gather {median_ms(gather, 30):.2f} ms")
    for k in (40, 12):
        per = median_ms(lambda: advance(s, None, k, dt_p / k, None, None, cs), 5) / k
        print(f"advance({k}): {per:.2f} ms per sub-step")
    full = contact_models(cfg)
    for drop in ((), ("twisting", "rolling"), ("twisting", "rolling", "sliding"),
                 ("twisting", "rolling", "sliding", "damping")):
        models = dict(full, **{axis: "none" for axis in drop})
        d = DEMSystem(dem.state.copy(), mat, models=models, overlap_tol=None)
        c, st = d.contacts, d.state  # the same agglomerates: overlapping pairs bond at the first step
        advance(st, None, 3, dt, None, None, c)

        bt = bodies(st, st.mass, 1.0 / st.mass, 1.0 / st.inertia)

        def loop():
            c.law.pair_loop_cached(bt, st.box, pair_list(c.nlist), act, pair_arrays(c), dt)
        label = "full law" if not drop else "without " + ", ".join(drop)
        print(f"pair loop, {label}: {median_ms(loop, 20):.2f} ms ({d.n_bonded()} bonded)")


if __name__ == "__main__":
    main()
