"""The collision sub-steps of one particle step of the full case 2 on MPI ranks: every rank
taking the whole step (the particles' serial split step, what each rank did before the
clusters were shared out) against the clusters shared out among the ranks
(turbagg.backends.mpi_particles), interleaved in one process per rank so that both see the
same machine, for the two agglomerated stand-in states of ``turbagg bench coupled`` (every
particle sub-stepped). Rank 0 prints, and writes to ``OUT`` (JSON), the median seconds per
particle step (n_c sub-steps) of each over ``REPEATS`` pairs.

    mpiexec -n 2 python benchmarks/mpi_collision_steps.py OUT [REPEATS]
"""
import json
import sys
import time

import numpy as np
from mpi4py import MPI

from turbagg.backends import get_backend
from turbagg.bench.coupled import agglomerated_state, tree_agglomerates_state
from turbagg.config import load_config
from turbagg.particles.handover import advance_split as serial_split
from turbagg.particles.material import stiffest_pair_scales
from turbagg.run.particles import dem_system, material_from_config

COMM = MPI.COMM_WORLD


def timed(split, state, dem, cfg):
    sub = np.ones(state.n, dtype=bool)
    dt_p = cfg.fluid.dt / cfg.time.particle_substeps
    COMM.Barrier()
    t0 = time.perf_counter()
    split(state, sub, cfg.time.collision_substeps, dt_p, None, None, dem.contacts, reuse_forces=True)
    COMM.Barrier()
    return time.perf_counter() - t0


def main(out, repeats=7):
    cfg = load_config("case2", [])
    be = get_backend("mpi")
    be.set_threads(1)
    p = cfg.particles
    sc = stiffest_pair_scales(material_from_config(cfg), np.array([p.radius]), np.array([p.density]))
    n = 36 ** 3
    states = {"agglomerated": agglomerated_state(n, p.radius, p.density, sc.delta_c, 2 * np.pi),
              "agglomerated_tree": tree_agglomerates_state(n, p.radius, p.density, sc.delta_c, 2 * np.pi)}
    result = {"ranks": COMM.Get_size(), "threads_per_rank": 1, "particles": n,
              "collision_substeps": cfg.time.collision_substeps, "repeats": repeats, "states": {}}
    shared = be.particles.advance_split
    for name, state in states.items():
        dem = dem_system(cfg, state, backend=be)
        timed(serial_split, state, dem, cfg)  # compiles, and makes the pair results current
        timed(shared, state, dem, cfg)
        every, split = [], []
        for _ in range(repeats):
            every.append(timed(serial_split, state, dem, cfg))
            split.append(timed(shared, state, dem, cfg))
        result["states"][name] = {"every_rank_whole_step_s": every, "clusters_shared_s": split,
                                  "median_whole_s": float(np.median(every)), "median_shared_s": float(np.median(split)),
                                  "speedup": float(np.median(every) / np.median(split)),
                                  "redone": shared.redone}
    if COMM.Get_rank() == 0:
        for name, r in result["states"].items():
            print(f"{name}: whole step on every rank {r['median_whole_s']:.3f} s, clusters shared "
                  f"{r['median_shared_s']:.3f} s, ratio {r['speedup']:.2f} (redone {r['redone']})")
        with open(out, "w") as f:
            json.dump(result, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1], *map(int, sys.argv[2:]))
