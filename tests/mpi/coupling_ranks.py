"""Run under ``mpiexec -n R``: the coupling's interpolation and spreading on x-slabs of the grid
(turbagg.backends.mpi_coupling) against one process's, for particles anywhere in the box;
rank 0 writes to ``OUT`` (JSON) each check's measure on every rank.

    mpiexec -n 2 python tests/mpi/coupling_ranks.py OUT

The grid is 24^3, split into slabs of unequal plane counts (:data:`COUNTS`), with fields from
one seed on every rank. The particles: 400 anywhere in the box, and on each slab edge x0 h
three more, at the edge, one ulp below it and one ulp above it (where X / h rounds across the
edge), and one at the last float below L.

Then the same particles held as a decomposition of the particles in space holds them between
its rebuilds (turbagg.backends.mpi_coupling.SlabCoupling): each by the rank whose slab holds its
centre shifted by up to 1.7 grid spacings, so that some lie outside their rank's slab, by more
than one plane; each rank interpolates and spreads only its own.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from turbagg.backends import cpu
from turbagg.backends.mpi_coupling import SlabCoupling, coupling_kernels
from turbagg.backends.mpi_domain import SlabDomain
from turbagg.coupling.interpolation import INTERPOLATION_SCHEMES
from turbagg.coupling.spreading import SPREADING_KERNELS
from turbagg.fluid.grid import BOX_LENGTH

COMM = MPI.COMM_WORLD
RANK, SIZE = COMM.Get_rank(), COMM.Get_size()
N = 24
#: The ranks' plane counts (unequal, so that the slab edges are not those of equal slabs).
COUNTS = {1: [24], 2: [10, 14], 3: [7, 9, 8]}[SIZE]


def particles(rng):
    x = rng.uniform(0.0, BOX_LENGTH, (400, 3))
    edges = np.cumsum([0] + COUNTS[:-1]) * (BOX_LENGTH / N)
    at = np.concatenate([edges, np.nextafter(edges[1:], 0.0), np.nextafter(edges, BOX_LENGTH),
                         [np.nextafter(BOX_LENGTH, 0.0)]])
    extra = rng.uniform(0.0, BOX_LENGTH, (at.size, 3))
    extra[:, 0] = at
    return np.concatenate([x, extra])


def main(out):
    rng = np.random.default_rng(11)
    nm = rng.standard_normal((N, N, N, 6))  # node-major [u; omega] of the whole grid
    x = particles(rng)
    force = rng.standard_normal((x.shape[0], 3))
    x0 = sum(COUNTS[:RANK])
    nx = COUNTS[RANK]
    mine_nm = np.ascontiguousarray(nm[x0:x0 + nx])
    ranks, serial = coupling_kernels(COMM), cpu.coupling()
    result = {}
    for scheme in INTERPOLATION_SCHEMES:
        six = ranks.interpolate(np.moveaxis(mine_nm, -1, 0), x, scheme)
        three = ranks.interpolate(np.ascontiguousarray(np.moveaxis(mine_nm[..., :3], -1, 0)), x, scheme)
        ref = serial.interpolate(np.moveaxis(nm, -1, 0), x, scheme)
        result[f"interpolate_{scheme}_bits"] = bool(np.array_equal(six, ref) and np.array_equal(three, ref[:, :3]))
    for kernel in SPREADING_KERNELS:
        grid = np.zeros((3, nx, N, N))
        ranks.spread_add(grid, x, force, kernel, scale=0.5)
        whole = np.concatenate(COMM.allgather(grid), axis=1)
        ref = serial.spread_add(np.zeros((3, N, N, N)), x, force, kernel, scale=0.5)
        result[f"spread_{kernel}_max_diff"] = float(np.abs(whole - ref).max() / np.abs(ref).max())
        total, ref_total = whole.sum(axis=(1, 2, 3)), ref.sum(axis=(1, 2, 3))
        result[f"spread_{kernel}_total_diff"] = float(np.abs(total - ref_total).max() / np.abs(ref_total).max())
    # held off their slabs: each rank its own, interpolated and spread alone
    domain = SlabDomain.planes(COMM, COUNTS, N, BOX_LENGTH)
    h = BOX_LENGTH / N
    shifted = x.copy()
    shifted[:, 0] = np.mod(x[:, 0] + rng.uniform(-1.7 * h, 1.7 * h, x.shape[0]), BOX_LENGTH)
    held = np.flatnonzero(domain.owner(shifted) == RANK)
    below, above = domain.outside(x[held])
    result["held_outside"] = int(np.count_nonzero(domain.owner(x[held]) != RANK))
    result["held_planes_out"] = [below / h, above / h]
    sc = SlabCoupling(COMM)
    for scheme in INTERPOLATION_SCHEMES:
        got = sc.interpolate(np.moveaxis(mine_nm, -1, 0), x[held], scheme)
        ref = serial.interpolate(np.moveaxis(nm, -1, 0), x, scheme)[held]
        result[f"held_interpolate_{scheme}_bits"] = bool(np.array_equal(got, ref))
    for kernel in SPREADING_KERNELS:
        grid = np.zeros((3, nx, N, N))
        sc.spread_add(grid, x[held], force[held], kernel, scale=0.5)
        whole = np.concatenate(COMM.allgather(grid), axis=1)
        ref = serial.spread_add(np.zeros((3, N, N, N)), x, force, kernel, scale=0.5)
        result[f"held_spread_{kernel}_max_diff"] = float(np.abs(whole - ref).max() / np.abs(ref).max())
        total, ref_total = whole.sum(axis=(1, 2, 3)), ref.sum(axis=(1, 2, 3))
        result[f"held_spread_{kernel}_total_diff"] = float(np.abs(total - ref_total).max() / np.abs(ref_total).max())
    every = COMM.gather(result)
    if RANK == 0:
        with open(out, "w") as f:
            json.dump({"ranks": SIZE, "particles": int(x.shape[0]), "per_rank": every}, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
