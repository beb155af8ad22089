"""The paper's case-2 claims beside a one-way and a two-way run (after `turbagg analyze`).

    python examples/reproduction_table.py runs/study/case2-one-way runs/study/case2-two-way

Prints a Markdown table: d_f and the φ slope at the last snapshot (paper 2.064/2.118 and
−0.935/−0.882 at t = 87.5; the per-agglomerate φ slope of eq. 29 is d_f − 3 by construction, so the
slope of eq. 29 on the bin means of Fig. 7a is printed beside it, which differs from d_f − 3 only by
the binning), the peak number of agglomerates and its time (paper ≈ 7400 at
t ≈ 15 with 46,656 particles), the V_par range (paper 0.35–0.45), V_rel and P at the first and
last sample with agglomerates (paper: constant one-way, falling two-way), and μ(S) in the
largest-size bin (paper: above 1 for large agglomerates under two-way coupling), and the mean and
largest N at the end (mean N without and with box-spanning agglomerates, and their number).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from turbagg.analysis import read_analysis


def claims(run: Path) -> dict:
    a = read_analysis(run / "analysis.h5")
    ts = a["timeseries"]
    t = np.asarray(ts["t"])
    n = np.asarray(ts["n_agglomerates"], float)
    i_peak = int(np.nanargmax(n))
    has = n > 0
    last = a["snapshots"][a["last_snapshot"]]
    mom = last.get("moment_strain_bins")
    mu_s = None
    if mom is not None and np.any(mom["count"] > 0):
        k = int(np.flatnonzero(mom["count"] > 0)[-1])
        mu_s = (float(mom["mean"][k]), float(mom["n_b"][k]))
    first = int(np.flatnonzero(has)[0]) if has.any() else 0
    vp = np.asarray(ts["v_par"], float)[has]

    def last_of(name):  # None for a measure an older analysis.h5 lacks
        return float(ts[name][-1]) if name in ts else None

    return {
        "t_end": float(t[-1]), "d_f": float(ts["d_f"][-1]), "phi_slope": float(ts["phi_slope"][-1]),
        "phi_slope_binned": last_of("phi_slope_binned"),
        "peak": (float(n[i_peak]), float(t[i_peak])), "v_par": (float(np.nanmin(vp)), float(np.nanmax(vp))),
        "v_rel": (float(ts["v_rel"][first]), float(ts["v_rel"][-1])),
        "p": (float(ts["penetration"][first]), float(ts["penetration"][-1])), "mu_s": mu_s,
        "mean_n": last_of("mean_n"), "mean_n_all": last_of("mean_n_all"), "n_spanning": last_of("n_spanning"),
        "max_n": float(ts["max_n"][-1]),
    }


def main(one: str, two: str) -> None:
    a, b = claims(Path(one)), claims(Path(two))
    f = lambda v: "–" if v is None or v != v else f"{v:.3g}"  # noqa: E731
    print("| quantity | paper one-way / two-way | turbagg one-way | turbagg two-way |")
    print("|---|---|---|---|")
    print(f"| d_f at the end (t = {a['t_end']:g}) | 2.064 / 2.118 | {f(a['d_f'])} | {f(b['d_f'])} |")
    print(f"| φ slope (eq. 29, per agglomerate: = d_f − 3 by construction) | −0.935 / −0.882 | "
          f"{f(a['phi_slope'])} | {f(b['phi_slope'])} |")
    print(f"| φ slope on the bin means of Fig. 7a | – | {f(a['phi_slope_binned'])} | {f(b['phi_slope_binned'])} |")
    print(f"| peak N_agg (time) | ≈ 7400 (t ≈ 15), 46,656 particles | {f(a['peak'][0])} (t = {a['peak'][1]:g}) | "
          f"{f(b['peak'][0])} (t = {b['peak'][1]:g}) |")
    print(f"| V_par range | 0.35–0.45 | {f(a['v_par'][0])}–{f(a['v_par'][1])} | {f(b['v_par'][0])}–{f(b['v_par'][1])} |")
    print(f"| V_rel first → last | constant / falls to ≈ ½ | {f(a['v_rel'][0])} → {f(a['v_rel'][1])} | "
          f"{f(b['v_rel'][0])} → {f(b['v_rel'][1])} |")
    print(f"| P first → last | constant / falls | {f(a['p'][0])} → {f(a['p'][1])} | {f(b['p'][0])} → {f(b['p'][1])} |")
    ms = lambda c: "–" if c["mu_s"] is None else f"{c['mu_s'][0]:.3g} (N_B = {c['mu_s'][1]:.3g})"  # noqa: E731
    print(f"| μ(S), largest bin | > 1 two-way | {ms(a)} | {ms(b)} |")

    def mn(c):
        return f"{f(c['mean_n'])} (all {f(c['mean_n_all'])}, {f(c['n_spanning'])} spanning) / {f(c['max_n'])}"

    print(f"| mean N (without box-spanning) / max N at the end | several hundred (max) | {mn(a)} | {mn(b)} |")


if __name__ == "__main__":
    main(*sys.argv[1:3])
