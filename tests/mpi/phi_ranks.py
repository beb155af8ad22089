"""Run under ``mpiexec -n R``: the local volume fraction phi of each rank's owned particles,
computed over its owned and ghost particles as the coupled stepper on ranks computes it
(turbagg.backends.mpi_stepper: ghosts out to R_phi, the whole set's cell list), against phi of
the whole set in one process; rank 0 writes to ``OUT`` (JSON), before each of 6 calls of the
DEM's collisions, whether every rank's values are the serial ones bit for bit, and how many
particles have a neighbour in their ball and how many ghosts the ranks hold.

    mpiexec -n 2 python tests/mpi/phi_ranks.py OUT

The set is that of dem_ranks.py (8^3 particles, r = 0.05, colliding in a box of side 2), with
R_phi = 8 r = 0.4, so that each lattice particle has its 18 nearest lattice neighbours in its
ball and the ball reaches across the slab edges.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from dem_ranks import COMM, DT, RANK, SUBSTEPS, system
from turbagg.backends.mpi_dem import DistributedDEM
from turbagg.coupling.volume_fraction import cells_per_side, local_volume_fraction

FACTOR, RADIUS, BOX, CALLS = 8.0, 0.05, 2.0, 6


def main(out: str) -> None:
    serial = system()
    ranked = DistributedDEM(COMM, system(), reach=FACTOR * RADIUS)
    cells = cells_per_side(FACTOR * RADIUS, serial.state.n, BOX)
    steps = []
    for _ in range(CALLS):
        whole = local_volume_fraction(serial.state.x, serial.state.radius, FACTOR, BOX)
        ranked.refresh_ghosts()
        s = ranked.local
        mine = local_volume_fraction(s.x, s.radius, FACTOR, BOX, cells=cells)[ranked.own_idx]
        same = np.array_equal(mine.view(np.int64), whole[ranked.gid[ranked.own_idx]].view(np.int64))
        steps.append({"same": bool(COMM.allreduce(same, op=MPI.LAND)), "crowded": int(np.count_nonzero(whole)),
                      "ghosts": int(COMM.allreduce(ranked.ghost_idx.size))})
        serial.step(DT, SUBSTEPS)
        ranked.step(DT, SUBSTEPS)
    if RANK == 0:
        with open(out, "w") as f:
            json.dump({"ranks": COMM.Get_size(), "steps": steps}, f)


if __name__ == "__main__":
    main(sys.argv[1])
