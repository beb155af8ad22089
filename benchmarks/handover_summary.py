"""Window summary of per-fluid-step CSVs of ``benchmarks/handover_drift.py`` (one per scheme).

    python benchmarks/handover_summary.py --window 0.5 --out docs/validation/coupling_case2.csv \
        count=case2_nc12_count.csv join=case2_nc12_join.csv

Per window of simulated time and scheme: the total momentum drift at the window's end, the
largest single-step defect, the sums of the hand-over events, the fluid steps whose defect
exceeds 1e-13 of the momentum scale, and how many of those had no hand-over event
(frozen_contacts = missed_contacts = late_contacts = 0): a step that departs from the momentum
identity without an event would point to another cause.
"""
from __future__ import annotations

import argparse
import csv
import math

EVENTS = ("frozen_contacts", "missed_contacts", "late_contacts", "handover_added")
DEFECT = 1e-13
COLUMNS = ("scheme", "t_end", "drift", "max_step_defect") + EVENTS + (
    "steps_with_defect", "defect_steps_without_event", "n_bonded")


def summarize(rows, window):
    out = []
    group = []
    edge = window
    for r in rows:
        group.append(r)
        if float(r["t"]) >= edge - 1e-9 or r is rows[-1]:
            defect = [g for g in group if float(g["step_defect"]) > DEFECT]
            out.append({
                "t_end": round(float(r["t"]), 6), "drift": float(r["drift"]),
                "max_step_defect": max(float(g["step_defect"]) for g in group),
                **{k: int(sum(float(g[k]) for g in group)) for k in EVENTS},
                "steps_with_defect": len(defect),
                "defect_steps_without_event": sum(
                    1 for g in defect if all(float(g[k]) == 0 for k in EVENTS[:3])),
                "n_bonded": int(float(r["n_bonded"]))})
            group = []
            edge = window * (math.floor(float(r["t"]) / window + 1e-9) + 1)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="SCHEME=CSV")
    ap.add_argument("--window", type=float, default=0.5)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        for item in args.runs:
            scheme, path = item.split("=", 1)
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
            for rec in summarize(rows, args.window):
                w.writerow({"scheme": scheme, **rec})


if __name__ == "__main__":
    main()
