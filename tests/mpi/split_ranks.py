"""Run under ``mpiexec -n R``: the split particle step of the multiple-time-step loop (the
collision sub-steps of a selected set, the exact hand-over, the free flight of the others) on
the distributed DEM (turbagg.backends.mpi_dem, the particles decomposed in space) against the
serial step (turbagg.particles.handover.advance_split) from the same start, in the same
process; rank 0 writes to ``OUT`` (JSON), after each particle step, whether the selection, the
whole state, the history and the grown set are the serial ones bit for bit, and the counts that
show the hand-over and the rank boundaries were exercised.

    mpiexec -n 2 python tests/mpi/split_ranks.py OUT

The set is that of dem_ranks.py (8^3 adhesive particles colliding in a box of side 2) after
t = 0.25 of its collisions (agglomerates of a few particles, some across the rank boundaries),
then under a drag-like load towards a steady cellular flow, F = m (u(x) - v) / tau, M = -I Omega / tau, fixed
over each particle step as the fluid force is. The selection's safety factor is 0.1, below the
kinematic bound, so that particles the look-ahead leaves out are reached inside the sub-steps
and join them (the hand-over); 60 particle steps of 20 sub-steps, the forces reused within each
run of 5 steps (as within a fluid step of n_p = 5). The steps of the second half begin with the
coupled stepper's look-ahead check of the list (cover_flight), those of the first do not, so that
the list is rebuilt inside the sub-steps in the first half and between the steps in the second.

Then a Newton's cradle across the first slab edge e (:func:`cradle`): four particles in a row
along x, l just below e and k, j, i above it, i moving towards the others, which are at rest.
The selection takes i and j; inside the first particle step (of 200 sub-steps of 5e-5) j
pushes k and k pushes l, which join one after the other. Without the look-ahead check j lies
beyond the ghosts' halo of l's slab, so l's rank learns that k joined only from k's owner: the
chain of joins across a rank boundary. With the check, i's flight over a step is longer than
the skin, which the check widens, and the halo with it.
"""
import json
import sys

import numpy as np
from mpi4py import MPI

from dem_ranks import system
from turbagg.backends.mpi_dem import DistributedDEM
from turbagg.coupling.mts import substep_mask
from turbagg.particles.contact.compose import H_BONDED
from turbagg.particles.contacts import cover_flight, rebuild
from turbagg.particles.handover import advance_split
from turbagg.particles.material import Material
from turbagg.particles.state import ParticleState
from turbagg.particles.system import DEMSystem

COMM = MPI.COMM_WORLD
RANK, SIZE = COMM.Get_rank(), COMM.Get_size()
N_C, DT_P, STEPS, N_P = 20, 1e-3, 60, 5
SAFETY, TAU, U = 0.1, 0.05, 1.5


def loads(s):
    """The drag-like load of the module docstring on every particle."""
    k = np.pi  # one cell per box side 2
    u = U * np.column_stack([np.sin(k * s.x[:, 1]), np.sin(k * s.x[:, 2]), np.sin(k * s.x[:, 0])])
    return s.mass[:, None] * (u - s.v) / TAU, -s.inertia[:, None] * s.omega / TAU


def every(check) -> bool:
    """Whether a check holds on every rank."""
    return bool(COMM.allreduce(bool(check), op=MPI.LAND))


def step_both(serial, ranks, f, m, safety, reuse, dt_p=DT_P, n_c=N_C, cover=True):
    """One split particle step of both, each from its own selection; returns (whether the
    ranks' selection is the serial one bit for bit on every rank, whether their state, history,
    grown set and counts after the step are, the serial step's counts, the serial selection
    before the step and after it)."""
    s, cs = serial.state, serial.contacts
    accel = f / s.mass[:, None]
    delta_sep = float(serial.law.separation_gap(s.radius))
    own = ranks.gid[ranks.own_idx]
    # the look-ahead check of the coupled stepper, with the kinematic bound at least
    covered, same_cover = (False, False), True
    if cover:
        covered = cover_flight(cs, s, s.v, accel, dt_p, max(safety, 1.0), delta_sep)
        same_cover = every(ranks.cover_flight(accel[own], dt_p, max(safety, 1.0), delta_sep) == covered)
    mask = np.empty(s.n, dtype=np.uint8)
    _, late = substep_mask(cs.nlist.pi, cs.nlist.pj, cs.hist[:, H_BONDED], s.x, s.v, accel, s.radius, s.box,
                           dt_p, delta_sep, safety, mask)
    sub = mask != 0
    before = sub.copy()
    own = ranks.gid[ranks.own_idx]
    sub_r, late_r = ranks.substep_mask(accel[own], dt_p, delta_sep, safety)
    same_selection = same_cover and every(np.array_equal(sub_r, sub[own]) and late_r == late)
    res = advance_split(s, sub, n_c, dt_p, f, m, cs, reuse_forces=reuse)
    res_r = ranks.advance_split(sub_r, n_c, dt_p, f[own], m[own], reuse_forces=reuse)
    whole, hist, h = ranks.state, ranks.get_history(), serial.get_history()
    same = all(np.array_equal(getattr(whole, a), getattr(s, a)) for a in ("x", "v", "omega", "image")) \
        and np.array_equal(hist["keys"], h["keys"]) and np.array_equal(hist["hist"], h["hist"]) \
        and np.array_equal(res_r["sub"], sub[ranks.gid[ranks.own_idx]]) and res_r["added"] == res["added"] \
        and res_r["rebuilds"] == res["rebuilds"]
    res["covered"] = covered
    return same_selection, every(same), res, before, sub


def cradle(cover: bool, speed: float = 2.0):
    """The cradle of the module docstring over 4 particle steps, with the look-ahead check of
    the list (``cover``) or without, i moving at ``speed`` (0: no particle is sub-stepped, and
    the step is the free flight alone): whether the ranks give the serial bits, the particles
    sub-stepped at the start of each step and those that joined in it, whether j was absent
    from l's rank before each step, and whether the look-ahead widened the skin."""
    r, gap = 0.05, 0.005
    e = 2.0 / SIZE  # the first slab edge of R equal slabs of the box of side 2
    x0 = e - 0.03 + np.array([0.0, 2 * r + 0.0005, 4 * r + 0.0005 + gap, 6 * r + 0.0005 + 2 * gap])
    x = np.column_stack([x0, np.full(4, 0.5), np.full(4, 0.5)])
    v = np.zeros_like(x)
    v[3, 0] = -speed

    def make():
        return DEMSystem(ParticleState(x.copy(), v.copy(), np.zeros_like(x), r, 10.0, 2.0),
                         Material.from_physical(1e6, surface_energy=0.2))

    serial, ranks = make(), DistributedDEM(COMM, make())
    zero = np.zeros((4, 3))
    out, widened = [], False
    joined, j_absent = [], []
    for k in range(4):
        l_here = np.any(ranks.gid[ranks.own_idx] == 0)
        j_absent.append(every(not l_here or not np.any(ranks.gid == 2)))
        sel, same, res, before, _ = step_both(serial, ranks, zero, zero, 2.0, k > 0, dt_p=0.01, n_c=200,
                                              cover=cover)
        out.append(sel and same)
        widened = widened or res["covered"][1]
        joined.append([int(np.count_nonzero(before)), res["added"]])
    return {"same": all(out), "substepped_and_joined": joined, "j_absent_from_l_rank": j_absent,
            "skin_widened": bool(widened)}


def main(out):
    serial = system()
    for _ in range(25):
        serial.step(5e-5, 200)
    rebuild(serial.contacts, serial.state)  # the list the ranks build from these positions
    ranks = DistributedDEM(COMM, serial)
    steps = []
    for k in range(STEPS):
        s, cs = serial.state, serial.contacts
        owner, pi, pj = ranks.domain.owner(s.x), cs.nlist.pi.copy(), cs.nlist.pj.copy()
        f, m = loads(s)
        # the look-ahead check in the second half only, so that the first has rebuilds inside the sub-steps
        same_selection, same, res, before, sub = step_both(serial, ranks, f, m, SAFETY, k % N_P > 0,
                                                           cover=k >= STEPS // 2)
        joined = sub & ~before
        # pairs of a particle that joined and a member of the step's start on another rank
        across = (joined[pi] & before[pj]) | (before[pi] & joined[pj])
        owner_now = ranks.domain.owner(s.x)
        bonded = serial.bonded_pairs()
        steps.append({"same_selection": same_selection, "same": same, "added": res["added"],
                      "rebuilds": res["rebuilds"], "covered": list(res["covered"]), "substepped": int(np.count_nonzero(before)),
                      "joined_across": int(np.count_nonzero(across & (owner[pi] != owner[pj]))),
                      "bonded_across": int(np.count_nonzero(owner_now[bonded[:, 0]] != owner_now[bonded[:, 1]]))})
    result = {"ranks": SIZE, "steps": steps, "cradle": cradle(False), "cradle_covered": cradle(True),
              "cradle_at_rest": cradle(True, 0.0)}
    if RANK == 0:
        with open(out, "w") as fh:
            json.dump(result, fh, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
