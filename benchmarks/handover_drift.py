"""Momentum balance of a coupled preset, fluid step by fluid step, under a chosen hand-over
scheme of the multiple-time-step loop (turbagg.particles.handover).

    python benchmarks/handover_drift.py case2 --t-end 10 --handover redo --csv drift.csv \
        --set fluid.init=/path/to/hit128/checkpoint.h5 --set time.collision_substeps=12 \
        --set coupling.phi_update=fluid_step

The run is assembled exactly as ``turbagg run`` assembles it (nothing is written but the CSV).
Per fluid step the CSV holds t, the total momentum defect |P(t) - P(0)| (fluid
(2 pi)^3 rho_f u_hat(0) plus particles sum m v, largest component) divided by the momentum
scale sum_p m_p |v_p| at t = 0, the defect of this step alone, the step statistics of the
hand-over (frozen_contacts, missed_contacts, handover_added, late_contacts), the
sub-stepped fraction, the number of bonded pairs, and the wall seconds of the step and of its
collisions phase.  ``--handover count`` runs the scheme
before the exact hand-over (held particles as obstacles, events counted, nothing redone), which
is bit for bit the earlier code path; ``--substepping all`` the uniform-dt_c reference.
Forcing with k = 0 excluded leaves the total momentum constant, so in exact arithmetic every
defect is zero.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time

import numpy as np

from turbagg.config import load_config
from turbagg.coupling.momentum import fluid_momentum
from turbagg.run.simulation import Simulation

COLUMNS = ("t", "drift", "step_defect", "frozen_contacts", "missed_contacts", "handover_added",
           "late_contacts", "substepped_fraction", "n_bonded", "step_s", "collisions_s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("case")
    ap.add_argument("--t-end", type=float, required=True)
    ap.add_argument("--handover", default="join")
    ap.add_argument("--substepping", default="adaptive")
    ap.add_argument("--csv", required=True)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args(argv)

    cfg = load_config(args.case, args.set)
    sim = Simulation(cfg, "unused", progress=False)
    st = sim.part("coupling").stepper
    st.handover, st.substepping = args.handover, args.substepping
    fs, ps = sim.part("fluid").state, st.dem.state

    def momentum():
        return fluid_momentum(fs.u_hat, st.rho_f) + (ps.mass[:, None] * ps.v).sum(axis=0)

    scale = float((ps.mass * np.linalg.norm(ps.v, axis=1)).sum())
    p0 = momentum()
    steps = int(round(args.t_end / st.dt_f))
    wall = time.perf_counter()
    with open(args.csv, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(COLUMNS)
        for n in range(1, steps + 1):
            before = momentum()
            t0 = time.perf_counter()
            stats = st.step(fs)
            step_s = time.perf_counter() - t0
            st.settle()  # the particles where momentum() reads them
            after = momentum()
            row = [fs.t, np.abs(after - p0).max() / scale, np.abs(after - before).max() / scale]
            row += [stats[k] for k in COLUMNS[3:8]] + [st.dem.n_bonded(), step_s,
                                                       stats["timing"]["collisions"]]
            out.writerow(row)
            if n % 200 == 0 or n == steps:
                fh.flush()
                print(f"t = {fs.t:.3f}: drift {row[1]:.3e}, frozen {stats['frozen_contacts']}, "
                      f"joined {stats['handover_added']}, bonded {row[8]}, "
                      f"{time.perf_counter() - wall:.0f} s", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
