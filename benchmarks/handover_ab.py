"""Cost of the exact multiple-time-step hand-over: the coupled fluid step of a case with
``handover="count"`` (the scheme before it, held particles as obstacles) against ``"join"`` (the
exact one), in one process, steps interleaved, on the three particle states of
``turbagg bench coupled`` (dispersed lattice, compact cubes, random trees), two-way.

    python benchmarks/handover_ab.py --case case2 --steps 5 --json out.json \
        --set time.collision_substeps=12 --set coupling.phi_update=fluid_step

Separate processes on these shared machines differ by 10-15 % in the same code, so the ratio is
taken within one run.  Prints and writes, per state and scheme, the median wall seconds of a
fluid step and of its collisions phase, and the ratios join / count.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from turbagg.bench.coupled import bench_states
from turbagg.config import load_config
from turbagg.coupling.stepper import TIMING_KEYS, CoupledStepper
from turbagg.run.coupled import coupling_settings
from turbagg.run.particles import dem_system

SCHEMES = ("count", "join")


def _stepper(cfg, solver, state, handover):
    dem = dem_system(cfg, state.copy())
    return CoupledStepper(solver, dem, replace(coupling_settings(cfg), mode="two-way", handover=handover))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="case2")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--json", required=True)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args(argv)
    cfg = load_config(args.case, args.set)
    fluid, states = bench_states(cfg)
    fs0 = fluid.state
    col = TIMING_KEYS.index("collisions")
    out = {"case": args.case, "set": args.set, "steps": args.steps, "states": {}}
    for name, state in states.items():
        runs = {}
        for h in SCHEMES:
            st = _stepper(cfg, fluid.solver, state, h)
            fs = fs0.copy()
            st.init_particles_from_fluid(fs)
            st.step(fs)  # warm-up: compilation, the solver's AB2 history
            runs[h] = (st, fs, [], [])
        for _ in range(args.steps):
            for h in SCHEMES:
                st, fs, total, split = runs[h]
                t0 = time.perf_counter()
                stats = st.step(fs)
                total.append(time.perf_counter() - t0)
                split.append([stats["timing"][k] for k in TIMING_KEYS])
        rec = {h: {"step_s": float(np.median(r[2])), "collisions_s": float(np.median(np.array(r[3])[:, col]))}
               for h, r in runs.items()}
        rec["ratio_step"] = rec["join"]["step_s"] / rec["count"]["step_s"]
        rec["ratio_collisions"] = rec["join"]["collisions_s"] / rec["count"]["collisions_s"]
        out["states"][name] = rec
        print(f"{name}: step {rec['count']['step_s']:.3f} s (count) vs {rec['join']['step_s']:.3f} s (join), "
              f"ratio {rec['ratio_step']:.3f}; collisions ratio {rec['ratio_collisions']:.3f}", flush=True)
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
