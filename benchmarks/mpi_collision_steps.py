"""The collision sub-steps of one particle step of the full case 2 on MPI ranks, three ways:
every rank taking the whole step (the particles' serial split step, what each rank did before
the clusters were shared out), the clusters shared out among the ranks
(turbagg.backends.mpi_particles, every particle on every rank), and the particles decomposed in
space (turbagg.backends.mpi_dem.DistributedDEM.advance_split, each rank its slab's particles
and their ghosts), interleaved in one process per rank so that all see the same machine, for
the two agglomerated stand-in states of ``turbagg bench coupled`` (every particle sub-stepped).
Rank 0 prints, and writes to ``OUT`` (JSON), the median seconds per particle step (n_c
sub-steps) of each over ``REPEATS`` rounds.

    mpiexec -n 2 python benchmarks/mpi_collision_steps.py OUT [REPEATS]
"""
import json
import sys
import time

import numpy as np
from mpi4py import MPI

from turbagg.backends import get_backend
from turbagg.backends.mpi_dem import DistributedDEM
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


def timed_space(dd, cfg):
    sub = np.ones(dd.own_idx.size, dtype=bool)
    dt_p = cfg.fluid.dt / cfg.time.particle_substeps
    COMM.Barrier()
    t0 = time.perf_counter()
    dd.advance_split(sub, cfg.time.collision_substeps, dt_p, reuse_forces=True)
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
        dd = DistributedDEM(COMM, dem_system(cfg, state.copy(), backend=be))
        dem = dem_system(cfg, state, backend=be)
        timed(serial_split, state, dem, cfg)  # compiles, and makes the pair results current
        timed(shared, state, dem, cfg)
        timed_space(dd, cfg)
        every, split, space = [], [], []
        for _ in range(repeats):
            every.append(timed(serial_split, state, dem, cfg))
            split.append(timed(shared, state, dem, cfg))
            space.append(timed_space(dd, cfg))
        result["states"][name] = {"every_rank_whole_step_s": every, "clusters_shared_s": split,
                                  "decomposed_s": space,
                                  "median_whole_s": float(np.median(every)), "median_shared_s": float(np.median(split)),
                                  "median_decomposed_s": float(np.median(space)),
                                  "speedup": float(np.median(every) / np.median(split)),
                                  "speedup_decomposed": float(np.median(every) / np.median(space)),
                                  "owned_per_rank": COMM.allgather(int(dd.own_idx.size)),
                                  "ghosts_per_rank": COMM.allgather(int(dd.ghosts.n)),
                                  "redone": shared.redone}
    if COMM.Get_rank() == 0:
        for name, r in result["states"].items():
            print(f"{name}: whole step on every rank {r['median_whole_s']:.3f} s, clusters shared "
                  f"{r['median_shared_s']:.3f} s (ratio {r['speedup']:.2f}, redone {r['redone']}), decomposed "
                  f"{r['median_decomposed_s']:.3f} s (ratio {r['speedup_decomposed']:.2f})")
        with open(out, "w") as f:
            json.dump(result, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1], *map(int, sys.argv[2:]))
