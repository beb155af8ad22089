"""How the reduced two-way case 2 depends on the collision sub-steps n_c (after `turbagg analyze`).

    turbagg study collision-steps --out runs/study --realisations 3
    for d in runs/study/case2-two-way* runs/study/seed-*/case2-two-way*; do turbagg analyze $d; done
    python examples/reproduction_collision_steps.py runs/study [--csv FILE]

The study runs the reduced two-way case 2 at the preset's n_c = 10 (22.7 collision sub-steps per
contact time) and at 20 and 40, from the same spin-up in each realisation (the folder itself and
its ``seed-<S>`` sub-folders). Every realisation whose three runs are finished and analysed
contributes one value per quantity and n_c; the table gives the mean ± standard error over them
(turbagg.analysis.ensemble) and, for n_c = 20 and 40, the paired difference from n_c = 10 (the
runs of a realisation share its spin-up) in units of its standard error. A difference within
2 SE is not resolved: the runs do not tell that n_c matters for that quantity; beyond 2 SE it is
resolved, and the sign says which way. With K = 1 there is no standard error and no verdict.

The quantities: the peak number of agglomerates and its time, and at the end the mean N and
R̄_gyr/r_p (without box-spanning agglomerates), d_f, V_rel and the penetration P (the analysed
measures of examples/reproduction_table.py); over the run (12.5 <= t <= 87.5) the means of the
fluid's q, of the drag share of the forcing power (drag_dissipation / power_in) and of the
fraction of the particles that took collision sub-steps (what the full-scale projection uses).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from turbagg.analysis import difference, estimate
from turbagg.plots import load_run
from turbagg.run.study import find_realisations, finished

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reproduction_table import claims  # noqa: E402  (the analysed measures, one definition)

#: The study's runs: n_c → run folder name (turbagg.run.study.COLLISION_STEPS).
RUNS = {10: "case2-two-way", 20: "case2-two-way-nc20", 40: "case2-two-way-nc40"}
BASE = 10
#: The whole-run window of the timeseries means (examples/reproduction_series.py).
WINDOW = (12.5, 87.5)
#: (field, quantity)
ROWS = (
    ("peak_n", "peak N_agg"),
    ("peak_t", "time of the peak N_agg"),
    ("mean_n", "mean N at the end (without box-spanning)"),
    ("rgyr_weighted", "R̄_gyr/r_p at the end (without box-spanning)"),
    ("d_f", "d_f at the end"),
    ("v_rel_last", "V_rel at the end"),
    ("p_last", "penetration P at the end"),
    ("q", "q, whole run"),
    ("drag_share", "drag share of the forcing power, whole run"),
    ("substepped_fraction", "sub-stepped fraction, whole run"),
)


def _mean(ts, name):
    t, y = np.asarray(ts["t"]), np.asarray(ts[name], float)
    sel = (t >= WINDOW[0] - 1e-9) & (t <= WINDOW[1] + 1e-9)
    return float(np.mean(y[sel])) if sel.any() else None


def measures(run: Path) -> dict:
    """The quantities of :data:`ROWS` for one finished, analysed run."""
    out = claims(run)
    ts = load_run(run).timeseries
    out["q"] = _mean(ts, "q")
    drag, power = _mean(ts, "drag_dissipation"), _mean(ts, "power_in")
    out["drag_share"] = drag / power if drag is not None and power else None
    out["substepped_fraction"] = _mean(ts, "substepped_fraction")
    return out


def realisations(root: Path):
    """[{n_c: measures}] of each realisation with all three runs finished and analysed, and the
    realisation folders left out."""
    found, left_out = [], []
    for r in find_realisations(root):
        dirs = {n_c: r / name for n_c, name in RUNS.items()}
        if all(finished(d) and (d / "analysis.h5").is_file() for d in dirs.values()):
            found.append({n_c: measures(d) for n_c, d in dirs.items()})
        else:
            left_out.append(str(r))
    return found, left_out


def table(found) -> list[dict]:
    """One row per quantity: the estimate at each n_c and the paired differences from n_c = 10."""
    rows = []
    for field, quantity in ROWS:
        vals = {n_c: [f[n_c][field] for f in found] for n_c in RUNS}
        row = {"field": field, "quantity": quantity, "estimates": {n_c: estimate(v) for n_c, v in vals.items()},
               "differences": {n_c: difference(vals[n_c], vals[BASE], paired=True) for n_c in RUNS if n_c != BASE}}
        rows.append(row)
    return rows


def z_score(d) -> float:
    """d̄ / SE (NaN without a standard error)."""
    return d.mean / d.se if d.n > 1 and d.se > 0 else float("nan")


def _word(d) -> str:
    z = z_score(d)
    if not np.isfinite(z):
        return "–"
    return f"{z:+.1f} SE, " + ("not resolved" if abs(z) <= 2.0 else "resolved")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="study folder")
    ap.add_argument("--csv", type=Path)
    args = ap.parse_args(argv)
    found, left_out = realisations(args.root)
    if left_out:
        print(f"left out (the three n_c runs not all finished and analysed): {', '.join(left_out)}")
    if not found:
        return
    rows = table(found)
    print(f"reduced two-way case 2, {len(found)} realisation(s): mean ± standard error; "
          f"differences from n_c = {BASE} paired by realisation")
    others = [n for n in RUNS if n != BASE]
    print("| quantity | " + " | ".join(f"n_c = {n}" for n in RUNS) + " | "
          + " | ".join(f"n_c = {n} − {BASE}" for n in others) + " |")
    print("|---|" + "---|" * (len(RUNS) + len(others)))
    for r in rows:
        est = " | ".join(r["estimates"][n].format(3) for n in RUNS)
        dif = " | ".join(f"{r['differences'][n].format(2)} ({_word(r['differences'][n])})" for n in others)
        print(f"| {r['quantity']} | {est} | {dif} |")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["field", "k"] + [f"nc{n}{s}" for n in RUNS for s in ("", "_se")]
                       + [f"nc{n}_minus_nc{BASE}{s}" for n in others for s in ("", "_se", "_z")])
            for r in rows:
                e, d = r["estimates"], r["differences"]
                w.writerow([r["field"], e[BASE].n] + [x for n in RUNS for x in (e[n].mean, e[n].se)]
                           + [x for n in others for x in (d[n].mean, d[n].se, z_score(d[n]))])


if __name__ == "__main__":
    main()
