"""The local volume fraction's kernel with each pair's minimum image and with each neighbour
cell's image (`turbagg.coupling.volume_fraction.cell_images`), interleaved in one process on
one numba thread: the medians of the two ways and a check that they give the same bits.

States: the full case 2's 46,656 particles in the `bench coupled` stand-ins (dispersed lattice,
compact cubes, trees) and, when a finished reduced run is given, its last checkpoint's 2,744
particles (the agglomerated end state of a study run).

    NUMBA_NUM_THREADS=1 python benchmarks/phi_cell_images_ab.py OUT.json [RUN_DIR] [CALLS]
"""
import json
import sys
import time

import h5py
import numpy as np

from turbagg.bench.coupled import agglomerated_state, tree_agglomerates_state
from turbagg.config import load_config
from turbagg.coupling import volume_fraction as vf
from turbagg.fluid.grid import BOX_LENGTH
from turbagg.particles.initial import lattice
from turbagg.particles.material import stiffest_pair_scales
from turbagg.run.particles import material_from_config


def states(run_dir):
    cfg = load_config("case2")
    p = cfg.particles
    sc = stiffest_pair_scales(material_from_config(cfg), np.array([p.radius]), np.array([p.density]))
    n = p.n_per_side ** 3
    out = {"dispersed": lattice(p.n_per_side, BOX_LENGTH, p.radius, p.density),
           "agglomerated": agglomerated_state(n, p.radius, p.density, sc.delta_c, BOX_LENGTH),
           "agglomerated_tree": tree_agglomerates_state(n, p.radius, p.density, sc.delta_c, BOX_LENGTH)}
    out = {k: (s.x, s.radius) for k, s in out.items()}
    if run_dir:
        with h5py.File(f"{run_dir}/checkpoint.h5", "r") as f:
            out["reduced_end"] = (f["particles/x"][()], f["particles/radius"][()])
    return out


def time_both(x, radius, calls):
    x, radius, r_phi = vf.check_inputs(x, radius, vf.R_PHI_FACTOR, BOX_LENGTH)
    m = x.shape[0]
    nc = vf.cells_per_side(float(r_phi.max()), m, BOX_LENGTH)
    start, order, cell = vf._cell_sort(x, BOX_LENGTH, nc)
    phi = {False: np.zeros(m), True: np.zeros(m)}
    times = {False: [], True: []}
    for k in range(calls + 1):
        for by_cell in (False, True):
            t0 = time.perf_counter()
            vf._phi_kernel(x, radius, r_phi, BOX_LENGTH, nc, cell, start, order, phi[by_cell], 0, m, by_cell)
            if k:  # the first call of each compiles
                times[by_cell].append(time.perf_counter() - t0)
    return {"particles": m, "nc": nc, "mean_phi": float(phi[True].mean()),
            "same_bits": bool(np.array_equal(phi[False], phi[True])),
            "pair_images_s": float(np.median(times[False])), "cell_images_s": float(np.median(times[True])),
            "ratio": float(np.median(times[False]) / np.median(times[True]))}


def main():
    out, run_dir = sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None
    calls = int(sys.argv[3]) if len(sys.argv) > 3 else 15
    res = {name: time_both(x, r, calls) for name, (x, r) in states(run_dir).items()}
    for name, r in res.items():
        print(name, r)
    with open(out, "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
