"""Run under ``mpiexec -n 2``: a coupled run's particle check on ranks whose particle states
agree, then after rank 1 moves one particle; rank 0 writes both messages to ``OUT`` (JSON).

    mpiexec -n 2 python tests/mpi/particles_diverged.py OUT
"""
import json
import sys

from turbagg.run.simulation import Simulation

TINY = {"fluid.n": "8", "fluid.spinup": "0", "particles.n_per_side": "3", "time.t_end": "0.04",
        "output.progress": "false"}


def main(out: str):
    sim = Simulation.from_case("demo", set=TINY, out=out + ".run")
    part = sim.part("particles")
    same = part.check_state(0, 0.0)
    if sim.ranks.rank == 1:
        part.system.state.x[0, 0] += 1e-12
    moved = part.check_state(0, 0.0)
    messages = sim.ranks.comm.allgather(moved)
    if sim.ranks.root:
        with open(out, "w") as f:
            json.dump({"same": same, "moved": messages}, f)


if __name__ == "__main__":
    main(sys.argv[1])
