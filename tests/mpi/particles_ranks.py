"""Run under ``mpiexec -n 2``: particle steps of the cradles of
tests/unit/test_coupling_handover.py with the clusters shared out among the ranks
(turbagg.backends.mpi_particles) and, in the same process, the serial split step; rank 0 writes
to ``OUT`` (JSON), per case, whether the two are the same bits on every rank, the steps redone
the serial way, and the particles each rank advanced in the first step.

    mpiexec -n 2 python tests/mpi/particles_ranks.py OUT
"""
import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))
from test_coupling_handover import ADHESIVE, RAD, _cradles  # noqa: E402

from turbagg.backends.mpi_particles import particle_kernels, share_clusters  # noqa: E402
from turbagg.particles.handover import advance_split  # noqa: E402
from turbagg.particles.state import ParticleState  # noqa: E402
from turbagg.particles.system import DEMSystem  # noqa: E402

COMM = MPI.COMM_WORLD
DT_P, N_C = 5e-4, 40


def shared_middle():
    """Two cradles whose C is one particle between the two B's: both hits push it."""
    d = np.array([1.0, 0.0, 0.0])
    c = np.array([3.0, 3.0, 3.0])
    b1, b2 = c - d * (2 * RAD + 0.005 * RAD), c + d * (2 * RAD + 0.005 * RAD)
    x = np.array([b1 - d * (2 * RAD + 0.03 * RAD), b1, c, b2, b2 + d * (2 * RAD + 0.03 * RAD)])
    v = np.array([d, 0 * d, 0 * d, 0 * d, -d])
    return ParticleState(x, v, np.zeros_like(x), RAD, 10.0, 2 * np.pi)


def selection(n, case):
    """What the look-ahead takes: every A and B (C outside)."""
    sub = np.ones(n, dtype=bool)
    if case == "shared":
        sub[2] = False
    else:
        sub[2::3] = False
    return sub


CASES = {  # name: (state builder, skin)
    "clusters": (lambda: _cradles(gap_ab=0.03 * RAD), 0.5 * RAD),
    "rebuilds": (lambda: _cradles(gap_ab=0.03 * RAD), 0.002 * RAD),
    "shared": (shared_middle, 0.5 * RAD),
}


def arrays(ps, dem):
    cs = dem.contacts
    return [ps.x, ps.v, ps.omega, ps.image, cs.hist, cs.f_pair, cs.ti_pair, cs.tj_pair, cs.force, cs.torque,
            cs.nlist.keys]


def run(case):
    build, skin = CASES[case]
    ranked = particle_kernels(COMM).advance_split
    out = {}
    finals = {}
    for how, split in (("ranks", ranked), ("serial", advance_split)):
        ps = build()
        dem = DEMSystem(ps, ADHESIVE, skin=skin)
        f_ext = np.zeros((ps.n, 3))
        f_ext[:, 2] = 1e-3 * ps.mass
        added = 0
        for step in range(2):
            sub = selection(ps.n, case)
            if how == "ranks" and step == 0:
                owner = share_clusters(dem.contacts.nlist.pi, dem.contacts.nlist.pj, sub, COMM.Get_size())
                out["advanced_per_rank"] = np.bincount(owner[owner >= 0], minlength=COMM.Get_size()).tolist()
            added += split(ps, sub, N_C, DT_P, f_ext, None, dem.contacts, reuse_forces=step > 0)["added"]
        finals[how] = arrays(ps, dem)
        out[f"added_{how}"] = added
        out[f"momentum_{how}"] = (ps.mass[:, None] * ps.v).sum(axis=0).tolist()
    same = all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(finals["ranks"], finals["serial"]))
    digest = [a.tobytes() for a in finals["ranks"]]
    out["same_as_serial"] = bool(COMM.allreduce(int(same), op=MPI.MIN))
    out["same_on_ranks"] = all(d == digest for d in COMM.allgather(digest))
    out["redone"] = ranked.redone
    return out


def main(path):
    result = {case: run(case) for case in CASES}
    if COMM.Get_rank() == 0:
        Path(path).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])
