"""Run under ``mpiexec -n 2``: a coupled run of the demo preset, made small, through the Python
API, then resumed from its checkpoint, and a run of particles alone; rank 0 writes to ``OUT``
(JSON) what each rank held on the way:

- the largest particle count of any neighbour list it built, and of any particle state it made
  (``ParticleState``: the initial set, a checkpoint's, a gathered one);
- how often it made the initial particles (``turbagg.particles.initial``);
- whether the checkpoint's particle arrays reached it when the run resumed;
- what ``Simulation.particles()`` and ``Simulation.agglomerates()`` returned to it;
- the number of particles, the snapshot rows of the coupled run's file, and its last
  n_agglomerates before the resumption (rank 0).

What each rank held is recorded per run: the coupled run, its resumption, the run of particles
alone.

    mpiexec -n 2 python tests/mpi/root_ranks.py OUT
"""
import json
import sys
from pathlib import Path

import h5py
from mpi4py import MPI

import turbagg.backends.mpi_dem as mpi_dem
import turbagg.particles.contacts as contacts
import turbagg.particles.initial as initial
from turbagg import Simulation
from turbagg.io.h5 import read_timeseries
from turbagg.particles.state import ParticleState
from turbagg.run.particles import DEMPart

COMM = MPI.COMM_WORLD
SIDE = 6  # 216 particles
SMALL = {"fluid.n": 16, "fluid.spinup": 0.2, "particles.n_per_side": SIDE, "time.t_end": 0.4,
         "output.interval": 0.1, "output.snapshot_interval": 0.2, "output.checkpoint_interval": 0.2,
         "output.progress": False}
held = {}


def phase(name):
    """Record what follows under ``name``."""
    held.clear()
    held.update(list=0, state=0, made_initial=0, restored_arrays=[])
    return held


def watch():
    """Record the sizes of what this rank builds (module docstring)."""
    for module in (contacts, mpi_dem):
        build = module.build_neighbor_list

        def counted(x, *args, _build=build, **kw):
            held["list"] = max(held["list"], len(x))
            return _build(x, *args, **kw)

        module.build_neighbor_list = counted
    post_init = ParticleState.__post_init__

    def made(self):
        post_init(self)
        held["state"] = max(held["state"], self.n)

    ParticleState.__post_init__ = made
    for name in ("lattice", "read_particles"):
        make = getattr(initial, name)

        def counted_make(*args, _make=make, **kw):
            held["made_initial"] += 1
            return _make(*args, **kw)

        setattr(initial, name, counted_make)
    restore = DEMPart.restore

    def restored(self, arrays, step):
        held["restored_arrays"].append(arrays["particles/x"] is not None)
        return restore(self, arrays, step)

    DEMPart.restore = restored


def main(out: str) -> None:
    watch()
    folder, mine = Path(out).parent / "coupled", {}
    phase("coupled")
    sim = Simulation.from_case("demo", set=SMALL, out=folder, overwrite=True)
    sim.run()
    particles, measures = sim.particles(), sim.agglomerates()
    mine["coupled"] = dict(held, n=sim.cfg.particles.n_per_side**3,
                           particles=None if particles is None else len(particles["x"]),
                           agglomerates=None if measures is None else int(measures["n_agglomerates"]))
    phase("resumed")
    resumed = Simulation.resume(folder, [("time.t_end", 0.6)], progress=False)
    resumed.run()
    mine["resumed"] = dict(held, n=resumed.cfg.particles.n_per_side**3)
    phase("alone")
    alone = Simulation.from_case("dem-gas", set={"time.t_end": 0.05, "output.progress": False},
                                 out=Path(out).parent / "alone", overwrite=True)
    alone.run()
    mine["alone"] = dict(held, n=alone.cfg.particles.n_per_side**3)
    every = COMM.gather(mine, root=0)
    if COMM.Get_rank() == 0:
        with h5py.File(folder / "run.h5") as f:
            rows = sorted(len(f["snapshots"][k]["x"]) for k in f["snapshots"])
        series = read_timeseries(folder / "run.h5")
        at_end = float(series["n_agglomerates"][series["t"] <= 0.4 + 1e-9][-1])  # where sim stopped
        with open(out, "w") as f:
            json.dump({"ranks": every, "snapshot_rows": rows, "n_agglomerates_at_end": at_end}, f)


if __name__ == "__main__":
    main(sys.argv[1])
