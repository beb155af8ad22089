"""Run under ``mpiexec -n R``: steps a 32^3 fluid on the distributed backend entry and writes,
from rank 0, the gathered state and the diagnostics to ``OUT`` (an .npz file).

    mpiexec -n 2 python tests/mpi/fluid_ranks.py {tgv|hit} STEPS OUT

Used by tests/mpi/test_mpi_fluid.py, which runs the same steps serially and compares.
"""
import sys

import numpy as np

from turbagg.backends import get_backend
from fluid_setups import SETUPS


def main(name: str, steps: int, out: str):
    backend = get_backend("mpi")
    backend.set_threads(1)
    solver, u_hat = SETUPS[name](backend)
    state = solver.make_state(u_hat)
    q = []
    for _ in range(steps):
        solver.step(state)
        solver.check_finite(state)
        q.append(solver.diagnostics(state)["q"])
    arrays = solver.host_arrays(state)
    d = solver.diagnostics(state)
    k, e = solver.spectrum(state)
    cfl = solver.cfl(state)
    u = solver.velocity(state)
    if solver.layout.rank == 0:
        np.savez(out, q=np.array(q), spectrum=e, cfl=cfl, velocity=u, ranks=solver.layout.ranks,
                 mean_velocity=d["mean_velocity"], epsilon=d["epsilon"], e_low=d["e_low"], **arrays)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
