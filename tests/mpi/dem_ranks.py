"""Run under ``mpiexec -n R``: adhesive particles colliding without fluid, advanced by the
distributed DEM (turbagg.backends.mpi_dem, the particles decomposed in space) and, in the same
process, by the serial DEMSystem from the same start; rank 0 writes to ``OUT`` (JSON), after
each of the calls, whether the whole state and history are the serial ones bit for bit, and the
counts that show the decomposition was exercised: rebuilds, particles that changed rank, pairs
across a rank boundary, bonded ones among them.

    mpiexec -n 2 python tests/mpi/dem_ranks.py OUT

The set: 8^3 particles (r = 0.05, density 10) on a lattice in a box of side 2 with Gaussian
velocities (standard deviation 1 per component), the dem-gas preset's material (E = 1e6 and
the case-2 surface energy), Δt_c = 5e-5, 25 calls of 200 sub-steps (t = 0.25): particles
cross the slab edges (x = 1 and the box face for 2 ranks) and collide, and some stick. Then a
sheet of 16 particles that starts in one slab and crosses the box face (:func:`crossing`): ranks
that hold no particle, and a migration through the periodic face.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from turbagg.backends.mpi_dem import DistributedDEM
from turbagg.particles.initial import lattice
from turbagg.particles.material import Material
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

COMM = MPI.COMM_WORLD
RANK, SIZE = COMM.Get_rank(), COMM.Get_size()
DT, SUBSTEPS, CALLS = 5e-5, 200, 25


def system():
    state = lattice(8, 2.0, 0.05, density=10.0, velocity_std=1.0, seed=3)
    return DEMSystem(state, Material.from_physical(1e6, surface_energy=0.2))


def crossing():
    """16 touching-free particles in a 4 × 4 sheet near x = 0.3 of the 2π box, all moving in −x:
    they start in rank 0's slab, leave the others empty, and cross the box face into the last
    rank's slab."""
    x = np.array([[0.3 + 0.11 * i, 1.0 + 0.11 * j, 1.0] for i in range(4) for j in range(4)])
    v = np.zeros_like(x)
    v[:, 0] = -1.0
    state = ParticleState(x, v, np.zeros_like(x), 0.05, 10.0, 2 * np.pi)
    return DEMSystem(state, Material.from_physical(1e6, surface_energy=0.2))


def empty_ranks():
    """The crossing sheet over t = 0.5: whether the ranks give the serial bits, and how many
    particles each rank holds at the start and at the end."""
    serial, ranks = crossing(), DistributedDEM(COMM, crossing())
    start = COMM.allgather(int(ranks.own_idx.size))
    for _ in range(50):
        serial.step(DT, SUBSTEPS)
        ranks.step(DT, SUBSTEPS)
    whole = ranks.state
    same = all(np.array_equal(getattr(whole, k), getattr(serial.state, k)) for k in ("x", "v", "omega", "image"))
    return {"same": bool(same), "owned_at_start": start, "owned_at_end": COMM.allgather(int(ranks.own_idx.size))}


def main(out):
    serial, ranks = system(), DistributedDEM(COMM, system())
    calls, owners = [], ranks.domain.owner(serial.state.x)
    changed = np.zeros(serial.state.n, dtype=bool)
    for _ in range(CALLS):
        serial.step(DT, SUBSTEPS)
        ranks.step(DT, SUBSTEPS)
        whole, hist = ranks.state, ranks.get_history()
        s, h = serial.state, serial.get_history()
        same = all(np.array_equal(getattr(whole, k), getattr(s, k)) for k in ("x", "v", "omega", "image")) \
            and np.array_equal(hist["keys"], h["keys"]) and np.array_equal(hist["hist"], h["hist"])
        now = ranks.domain.owner(s.x)
        changed |= now != owners
        owners = now
        bonded = serial.bonded_pairs()
        calls.append({"same": bool(same),
                      "same_counts": [ranks.n_bonded(), ranks.n_contacts()] == [serial.n_bonded(), serial.n_contacts()],
                      "same_bonded_pairs": bool(np.array_equal(ranks.bonded_pairs(), bonded)),
                      "energy": [sum(ranks.kinetic_energy()), sum(serial.kinetic_energy())],
                      "momentum": [ranks.linear_momentum().tolist(), serial.linear_momentum().tolist()],
                      "bonded_across": int(np.count_nonzero(now[bonded[:, 0]] != now[bonded[:, 1]])),
                      "n_bonded": serial.n_bonded()})
    result = {"ranks": SIZE, "calls": calls, "changed_rank": int(np.count_nonzero(changed)),
              "rebuilds": COMM.allgather(ranks.cs.n_rebuilds), "serial_rebuilds": serial.contacts.n_rebuilds,
              "ghosts": COMM.allgather(ranks.ghosts.n), "empty_ranks": empty_ranks()}
    if RANK == 0:
        with open(out, "w") as fh:
            json.dump(result, fh, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
