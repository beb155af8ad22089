"""Run under ``mpiexec -n R``: the particles' spatial decomposition (turbagg.backends.mpi_domain)
on a known global set, checked on every rank against the set itself; rank 0 writes to ``OUT``
(JSON) each check's result on every rank, and the counts behind them.

    mpiexec -n 2 python tests/mpi/domain_ranks.py OUT

The set (the same on every rank, from one seed): 600 particles in the 2π box, a third of them
within 0.1 of a slab edge or a box face, and every pair within REACH of each other (minimum
image) as the listed pairs, with rows that encode their gids. Every rank starts with a random
share of the particles (and sends the pairs whose first particle it holds), as after some steps
without migration.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from turbagg.backends.mpi_domain import SlabDomain

COMM = MPI.COMM_WORLD
RANK, SIZE = COMM.Get_rank(), COMM.Get_size()
BOX = 2 * np.pi
N = 600
REACH, HALO = 0.25, 0.3


def global_set():
    rng = np.random.default_rng(7)
    edges = np.arange(SIZE + 1) * BOX / SIZE
    x = rng.uniform(0, BOX, (N, 3))
    near = rng.choice(N, N // 3, replace=False)
    x[near, 0] = np.mod(rng.choice(edges, near.size) + rng.uniform(-0.1, 0.1, near.size), BOX)
    gid = np.arange(N)
    rows = {"x": x, "v": np.column_stack([gid, -gid, 2 * gid]).astype(float),
            "image": rng.integers(-3, 4, (N, 3)), "fixed": gid % 5 == 0}
    d = x[:, None, :] - x[None, :, :]
    d -= BOX * np.round(d / BOX)
    i, j = np.nonzero(np.triu(np.linalg.norm(d, axis=2) < REACH, k=1))
    pairs = np.column_stack([i, j])
    pair_rows = {"hist": np.column_stack([i, j, i * N + j, i - j, np.full(i.size, 0.5)]).astype(float)}
    start_share = rng.integers(0, SIZE, N)  # who holds each particle before the migration
    return x, rows, pairs, pair_rows, start_share


def main(out):
    x, rows, pairs, pair_rows, share = global_set()
    domain = SlabDomain.equal(COMM, BOX)
    owner = domain.owner(x)
    checks, counts = {}, {}

    mine = np.flatnonzero(share == RANK)
    gid, moved = domain.migrate(mine, x[mine], {k: a[mine] for k, a in rows.items()})
    expect = np.flatnonzero(owner == RANK)
    checks["owned_are_the_slab"] = bool(np.array_equal(gid, expect))
    checks["rows_travel_exactly"] = all(np.array_equal(moved[k], a[expect]) and moved[k].dtype == a.dtype
                                        for k, a in rows.items())
    # each rank sends the pairs whose first particle it held to the owners of both particles
    held = np.flatnonzero(share[pairs[:, 0]] == RANK)
    my_pairs, my_pair_rows = domain.send_pairs(pairs[held], {k: a[held] for k, a in pair_rows.items()},
                                               owner[pairs[held, 0]], owner[pairs[held, 1]])
    expect_pairs = np.flatnonzero((owner[pairs[:, 0]] == RANK) | (owner[pairs[:, 1]] == RANK))  # (i, j) order already
    checks["pairs_reach_both_owners"] = bool(np.array_equal(my_pairs, pairs[expect_pairs]))
    checks["pair_rows_travel_exactly"] = bool(np.array_equal(my_pair_rows["hist"], pair_rows["hist"][expect_pairs]))
    checks["every_particle_once"] = COMM.allreduce(gid.size) == N
    counts["owned"] = int(gid.size)
    counts["pairs"] = int(my_pairs.shape[0])

    ghosts = domain.ghosts(gid, moved["x"], HALO)
    near = [k for r in range(SIZE) if r != RANK
            for k in np.flatnonzero((owner == r) & (domain.distance_to_slab(x[:, 0], RANK) < HALO))]
    checks["ghosts_are_the_halo"] = bool(np.array_equal(ghosts.gid, np.array(near, dtype=np.int64)))
    gx, gv, gimage = ghosts.forward(moved["x"], moved["v"], moved["image"])
    checks["forward_copies_exactly"] = bool(np.array_equal(gx, x[ghosts.gid]) and np.array_equal(gv, rows["v"][ghosts.gid])
                                            and np.array_equal(gimage, rows["image"][ghosts.gid]))
    moved["v"] += 1.0  # the owners' rows change: a new forward sees it
    (gv,) = ghosts.forward(moved["v"])
    checks["forward_refreshes"] = bool(np.array_equal(gv, rows["v"][ghosts.gid] + 1.0))
    local = set(gid.tolist()) | set(ghosts.gid.tolist())
    checks["both_particles_are_local"] = all(int(i) in local and int(j) in local for i, j in my_pairs)
    counts["ghosts"] = ghosts.n
    counts["pairs_with_a_ghost"] = int(sum(not (int(i) in set(gid.tolist()) and int(j) in set(gid.tolist()))
                                           for i, j in my_pairs))

    try:
        domain.ghosts(np.array([0]), np.array([[domain.edges[(RANK + 1) % SIZE] + 1e-3, 0.0, 0.0]]), HALO)
        checks["outside_slab_refused"] = SIZE == 1
    except ValueError:
        checks["outside_slab_refused"] = True
    try:
        domain.ghosts(gid, moved["x"], 0.5 * BOX)
        checks["halo_too_large_refused"] = False
    except ValueError:
        checks["halo_too_large_refused"] = True

    every = COMM.gather({"checks": checks, "counts": counts}, root=0)
    if RANK == 0:
        with open(out, "w") as fh:
            json.dump({"ranks": SIZE, "per_rank": every}, fh, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
