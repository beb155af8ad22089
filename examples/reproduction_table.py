"""The paper's case-2 claims beside the one-way and two-way runs of a study (after `turbagg analyze`).

    python examples/reproduction_table.py runs/study [--case 2] [--csv FILE]

Every realisation of the study in the folder (the folder itself and its ``seed-<S>`` sub-folders,
``turbagg study … --realisations K``) that has both ``case<C>-one-way`` and ``case<C>-two-way``
analysed contributes one value per quantity; the table gives the mean ± standard error over them
(turbagg.analysis.ensemble) beside the paper's numbers, the paired difference two-way − one-way
(the two couplings share a realisation's spin-up), and the verdict on the paper's claim in units of
that difference's standard error: reproduced beyond +2 SE in the claimed direction, contradicted
beyond −2 SE, else not resolved.

The quantities: d_f and the φ slope at the last snapshot (paper 2.064/2.118 and −0.935/−0.882 at
t = 87.5; the per-agglomerate φ slope of eq. 29 is d_f − 3 by construction, so the slope of eq. 29
on the bin means of Fig. 7a is given beside it, which differs from d_f − 3 only by the binning),
the peak number of agglomerates and its time (paper ≈ 7400 at t ≈ 15 with 46,656 particles), the
V_par range (paper 0.35–0.45), V_rel and P at the first and last sample with agglomerates and
their ratio (paper: constant one-way, falling two-way), μ(S) in the largest-size bin (paper: above
1 for large agglomerates under two-way coupling), and at the end the mean N and R̄_gyr/r_p (without
box-spanning agglomerates), the mean N with them, their number and the largest N (paper, Fig. 3:
two-way agglomerates larger, with more particles).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from turbagg.analysis import difference, estimate, read_analysis, verdict
from turbagg.run.study import find_realisations, finished

#: (field, quantity, paper, claimed sign of two-way − one-way or None, or "two-way > 1")
ROWS = (
    ("d_f", "d_f at the end", "2.064 / 2.118", 1),
    ("phi_slope", "φ slope (eq. 29, per agglomerate: = d_f − 3 by construction)", "−0.935 / −0.882", None),
    ("phi_slope_binned", "φ slope on the bin means of Fig. 7a", "–", None),
    ("peak_n", "peak N_agg", "≈ 7400 (46,656 particles)", None),
    ("peak_t", "time of the peak N_agg", "≈ 15", None),
    ("v_par_min", "V_par, smallest", "0.35", None),
    ("v_par_max", "V_par, largest", "0.45", None),
    ("v_rel_first", "V_rel, first sample with agglomerates", "–", None),
    ("v_rel_last", "V_rel, last", "–", None),
    ("v_rel_ratio", "V_rel last / first", "constant / falls to ≈ ½", -1),
    ("p_first", "P, first sample with agglomerates", "–", None),
    ("p_last", "P, last", "–", None),
    ("p_ratio", "P last / first", "constant / falls", -1),
    ("mu_s", "μ(S), largest bin", "> 1 two-way", "two-way > 1"),
    ("mu_s_nb", "N_B of the largest μ(S) bin", "–", None),
    ("mean_n", "mean N at the end (without box-spanning)", "two-way more (Fig. 3a)", 1),
    ("rgyr_weighted", "R̄_gyr/r_p at the end (without box-spanning)", "two-way larger (Fig. 3b)", 1),
    ("mean_n_all", "mean N at the end, with box-spanning", "–", None),
    ("n_spanning", "box-spanning agglomerates at the end", "–", None),
    ("max_n", "largest N at the end", "several hundred", None),
)



def claims(run: Path) -> dict:
    """The quantities of :data:`ROWS` for one analysed run (None where the run has no value)."""
    a = read_analysis(run / "analysis.h5")
    ts = a["timeseries"]
    t = np.asarray(ts["t"])
    n = np.asarray(ts["n_agglomerates"], float)
    i_peak = int(np.nanargmax(n))
    has = n > 0
    first = int(np.flatnonzero(has)[0]) if has.any() else 0
    last = a["snapshots"][a["last_snapshot"]]
    mom = last.get("moment_strain_bins")
    mu_s = nb = None
    if mom is not None and np.any(mom["count"] > 0):
        k = int(np.flatnonzero(mom["count"] > 0)[-1])
        mu_s, nb = float(mom["mean"][k]), float(mom["n_b"][k])
    vp = np.asarray(ts["v_par"], float)[has]

    def at(name, i=-1):  # None for a measure an older analysis.h5 lacks
        return float(ts[name][i]) if name in ts else None

    out = {
        "t_end": float(t[-1]), "d_f": at("d_f"), "phi_slope": at("phi_slope"), "phi_slope_binned": at("phi_slope_binned"),
        "peak_n": float(n[i_peak]), "peak_t": float(t[i_peak]),
        "v_par_min": float(np.nanmin(vp)) if vp.size else None, "v_par_max": float(np.nanmax(vp)) if vp.size else None,
        "v_rel_first": at("v_rel", first), "v_rel_last": at("v_rel"),
        "p_first": at("penetration", first), "p_last": at("penetration"), "mu_s": mu_s, "mu_s_nb": nb,
        "mean_n": at("mean_n"), "rgyr_weighted": at("rgyr_weighted"), "mean_n_all": at("mean_n_all"),
        "n_spanning": at("n_spanning"), "max_n": at("max_n"),
    }
    for q in ("v_rel", "p"):
        a0, a1 = out[f"{q}_first"], out[f"{q}_last"]
        out[f"{q}_ratio"] = a1 / a0 if a0 and a1 is not None else None
    return out


def realisations(root: Path, case: int = 2):
    """[(one-way claims, two-way claims)] of each realisation with both runs finished and
    analysed, and the realisation folders left out."""
    pairs, left_out = [], []
    for r in find_realisations(root):
        runs = [r / f"case{case}-{m}" for m in ("one-way", "two-way")]
        if all(finished(d) and (d / "analysis.h5").is_file() for d in runs):
            pairs.append(tuple(claims(d) for d in runs))
        else:
            left_out.append(str(r))
    return pairs, left_out


def table(pairs) -> list[dict]:
    """One row per quantity: estimates one-way, two-way, their paired difference, the verdict."""
    rows = []
    for field, quantity, paper, claim in ROWS:
        one, two = [p[0][field] for p in pairs], [p[1][field] for p in pairs]
        if claim == "two-way > 1":
            d = difference(two, [1.0] * len(two), paired=True)
            v = verdict(d, 1)
        else:
            d = difference(two, one, paired=True)
            v = verdict(d, claim) if claim is not None else None
        rows.append({"field": field, "quantity": quantity, "paper": paper, "one_way": estimate(one),
                     "two_way": estimate(two), "difference": d, "verdict": v})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="study folder")
    ap.add_argument("--case", type=int, default=2)
    ap.add_argument("--csv", type=Path)
    args = ap.parse_args(argv)
    pairs, left_out = realisations(args.root, args.case)
    if left_out:
        print(f"left out (case {args.case} not finished and analysed with both couplings): {', '.join(left_out)}")
    if not pairs:
        return
    rows = table(pairs)
    t_end = estimate([p[1]["t_end"] for p in pairs]).mean
    print(f"case {args.case}, {len(pairs)} realisation(s), at t = {t_end:g}: mean ± standard error")
    print("| quantity | paper one-way / two-way | turbagg one-way | turbagg two-way | two-way − one-way | verdict |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        d = r["difference"]
        diff = f"{d.format(3)} (two-way − 1)" if r["field"] == "mu_s" else d.format(3)
        print(f"| {r['quantity']} | {r['paper']} | {r['one_way']} | {r['two_way']} | {diff} | "
              f"{r['verdict'] or '–'} |")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["field", "one_way", "one_way_se", "two_way", "two_way_se", "difference", "difference_se",
                        "k", "z", "verdict"])
            for r in rows:
                e1, e2, d, v = r["one_way"], r["two_way"], r["difference"], r["verdict"]
                w.writerow([r["field"], e1.mean, e1.se, e2.mean, e2.se, d.mean, d.se, d.n,
                            "" if v is None else v.z, "" if v is None else v.word])


if __name__ == "__main__":
    main()
