"""The paper's two parameter series beside the reduced-scale study (after `turbagg analyze`).

    python examples/reproduction_series.py sweep runs/study [--csv FILE]
    python examples/reproduction_series.py spectra runs/study [--csv FILE]
    python examples/reproduction_series.py phi docs/reproduction [--csv FILE]

``sweep`` (Fig. 3, cases 9, 2, 10, 11, 12): per run at its last snapshot, Ad_0 (from the run's
mean q, as Fig. 3 of ``turbagg plot``), the mean number of particles per agglomerate and the
particle-weighted R̄_gyr/r_p (eq. 27), both without the box-spanning agglomerates (mean_n,
rgyr_weighted) and with them (mean_n_all, rgyr_weighted_all), their number (n_spanning), the
largest agglomerate and d_f.  The paper: both measures grow with Ad_0, two-way above one-way
(Fig. 3).

``phi`` (Fig. 7, eq. 29): per run in a folder of ``turbagg plot`` output, from its fig05.csv and
fig07.csv, d_f − 3 (the slope of Fig. 5a's fit line), the slope of Fig. 7b's eq. 29 fit line (the
per-agglomerate fit, which is d_f − 3 by construction: φ_i is N_i times a power of R_gyr,i), and
the least-squares slope of ln(mean φ) on ln(bin centre) over the bars of Fig. 7a (the bin means,
as the paper's figure shows them), which differs from d_f − 3 only by the binning.

``spectra`` (Fig. 2b, cases 1-8, two-way): per Stokes number, the turbulent kinetic energy of
the runs with adhesion (cases 1-4) and without (5-8) relative to the particle-free fluid (the
one-way case-2 run, whose fluid is bit-for-bit the particle-free one), from q at t = 87.5 and
from the means of q over 12.5 <= t <= 87.5 and 62.5 <= t <= 87.5 (q at a single time fluctuates
by about 6 % in this forced turbulence), and the
largest relative difference of the adhesive and non-adhesive e(k) at t = 87.5 over
1 <= k <= k_max; and the share of the forcing power that the particles' drag dissipates
(``drag_dissipation / power_in``, mean over 12.5 <= t <= 87.5), the direct and far less noisy
measure of how strongly the particles act on the fluid; and ε (the fluid's own dissipation,
weighted to high k) over 12.5 <= t <= 87.5 relative to the particle-free fluid's.  The paper: attenuation grows with St_K; with and without adhesion nearly the
same except at the largest St_K, where adhesion attenuates a little more.

Runs that are missing or unfinished are listed and left out.

Realisations: given a study folder, every realisation of the study in it (the folder itself and
its ``seed-<S>`` sub-folders, ``turbagg study … --realisations K``) is tabled, and each entry is
the mean ± standard error over the realisations that have it (column k); the CSV gives the
mean, ``<field>_se`` and ``<field>_n``. The paper's claims on the series are judged below the
table on the paired differences (one-way and two-way share a realisation's spin-up), in units of
their standard error: reproduced beyond +2 SE, contradicted beyond −2 SE, else not resolved
(:mod:`turbagg.analysis.ensemble`).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from turbagg.plots.load import last_result, load_run
from turbagg.run.study import finished, has_particles

SWEEP = (9, 2, 10, 11, 12)
STOKES_PAIRS = ((1, 5), (2, 6), (3, 7), (4, 8))
LATE = (62.5, 87.5)
RUN = (12.5, 87.5)



def _runs(root: Path, names):
    out, missing = {}, []
    for name in names:
        d = root / name
        if finished(d):
            out[name] = load_run(d)
        else:
            missing.append(name)
    return out, missing


def _ad0(run) -> float:
    q = float(np.mean(run.timeseries["q"]))
    d = 2 * float(run.param("particles", "radius"))
    return 2 * float(run.param("contact", "surface_energy")) / (float(run.param("particles", "density")) * (2 * q / 3) * d)


def sweep(root: Path):
    names = [f"case{c}-{m}" for c in SWEEP for m in ("one-way", "two-way")]
    runs, missing = _runs(root, names)
    rows = []
    for name, run in runs.items():
        res = last_result(run)
        if res is None:
            missing.append(f"{name} (no snapshot)")
            continue
        rows.append({"run": name, "ad_0": _ad0(run), "mean_n": res.get("mean_n"),
                     "rgyr_weighted": res.get("rgyr_weighted"), "max_n": res.get("max_n"), "d_f": res.get("d_f"), "n_agglomerates": res["n_agglomerates"],
                     "n_spanning": res.get("n_spanning"), "mean_n_all": res.get("mean_n_all"),
                     "rgyr_weighted_all": res.get("rgyr_weighted_all")})
    rows.sort(key=lambda r: (r["run"].endswith("two-way"), r["ad_0"]))
    return rows, missing


def _q_at(run, t):
    ts = run.timeseries
    return float(ts["q"][int(np.argmin(np.abs(ts["t"] - t)))])


def _q_mean(run, window, name="q"):
    t, q = run.timeseries["t"], run.timeseries[name]
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return float(np.mean(q[sel]))


def _spectrum_at(run, t):
    sp = run.spectra
    i = int(np.argmin(np.abs(sp["t"] - t)))
    return sp["k"], sp["e"][i], float(sp["t"][i])


def spectra(root: Path):
    names = ["case2-one-way"] + [f"case{c}-two-way" for pair in STOKES_PAIRS for c in pair]
    runs, missing = _runs(root, names)
    ref = runs.get("case2-one-way")
    rows = []
    if ref is None:
        return rows, missing
    q_ref, q_ref_run, q_ref_late = _q_at(ref, LATE[1]), _q_mean(ref, RUN), _q_mean(ref, LATE)
    k_max = ref.config["fluid"]["n"] // 3
    for a, b in STOKES_PAIRS:
        ra, rb = runs.get(f"case{a}-two-way"), runs.get(f"case{b}-two-way")
        row = {"cases": f"{a} / {b}", "radius": None, "q_ref": q_ref, "q_ref_run": q_ref_run,
               "q_ref_late": q_ref_late}
        for tag, run in (("adhesive", ra), ("no_adhesion", rb)):
            if run is None:
                continue
            row["radius"] = run.param("particles", "radius")
            row[f"q_{tag}"] = _q_at(run, LATE[1]) / q_ref
            row[f"q_run_{tag}"] = _q_mean(run, RUN) / q_ref_run
            row[f"q_late_{tag}"] = _q_mean(run, LATE) / q_ref_late
            row[f"drag_share_{tag}"] = _q_mean(run, RUN, "drag_dissipation") / _q_mean(run, RUN, "power_in")
            row[f"eps_run_{tag}"] = _q_mean(run, RUN, "epsilon") / _q_mean(ref, RUN, "epsilon")
        if ra is not None and rb is not None:
            k, ea, ta = _spectrum_at(ra, LATE[1])
            _, eb, tb = _spectrum_at(rb, LATE[1])
            if ta != tb:
                raise ValueError(f"cases {a} and {b}: spectra at t = {ta:g} and {tb:g}, not the same time")
            sel = (k >= 1) & (k <= k_max)
            row["max_rel_diff_e"] = float(np.max(np.abs(ea[sel] / eb[sel] - 1)))
            row["t_spectrum"] = ta
        rows.append(row)
    return rows, missing


def _figure_csv(path: Path) -> dict:
    """{run: {(panel, series): (x, y) arrays}} of a figure CSV written by ``turbagg plot``."""
    out: dict = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            key = (r["panel"], r["series"])
            out.setdefault(r["run"], {}).setdefault(key, []).append((float(r["x"]), float(r["y"])))
    return {run: {k: np.array(v) for k, v in d.items()} for run, d in out.items()}


def _line_slope(pts) -> float:
    """Slope on log-log axes of a fit line stored as its two end points."""
    (x0, y0), (x1, y1) = pts[0], pts[-1]
    return float(np.log(y1 / y0) / np.log(x1 / x0))


def phi(folder: Path):
    f5, f7 = _figure_csv(folder / "fig05.csv"), _figure_csv(folder / "fig07.csv")
    rows, missing = [], []
    for run, d7 in f7.items():
        d5 = f5.get(run, {})
        bars = d7.get(("a", "mean_phi"))
        if ("a", "fit") not in d5 or bars is None:
            missing.append(f"{run} (no d_f fit or no Fig. 7a bars)")
            continue
        ok = bars[:, 1] > 0
        binned = np.polyfit(np.log(bars[ok, 0]), np.log(bars[ok, 1]), 1)[0] if ok.sum() >= 2 else None
        eq29 = _line_slope(d7[("b", "fit")]) if ("b", "fit") in d7 else None
        rows.append({"run": run, "d_f_minus_3": _line_slope(d5[("a", "fit")]) - 3, "phi_slope": eq29,
                     "phi_slope_binned": None if binned is None else float(binned), "bins": int(ok.sum())})
    return rows, missing


def _per_run_phi(root: Path):
    """``phi`` of one realisation from its runs' analysis.h5 (the last snapshot's d_f − 3, eq. 29
    slope and the slope on the bin means)."""
    from turbagg.analysis import read_analysis

    rows, missing = [], []
    for d in sorted(p for p in root.iterdir() if (p / "config.toml").is_file() and has_particles(p)):
        if not (d / "analysis.h5").is_file():
            missing.append(f"{d.name} (not analysed)")
            continue
        ts = read_analysis(d / "analysis.h5")["timeseries"]
        last = {k: float(ts[k][-1]) if k in ts and len(ts[k]) else None for k in ("d_f", "phi_slope", "phi_slope_binned")}
        rows.append({"run": d.name, "d_f_minus_3": None if last["d_f"] is None else last["d_f"] - 3,
                     "phi_slope": last["phi_slope"], "phi_slope_binned": last["phi_slope_binned"]})
    return rows, missing



def _field(tables, key, name, field):
    """The value of ``field`` in the row ``key = name`` of each realisation's table (None where absent)."""
    return [next((r.get(field) for r in t if r[key] == name), None) for t in tables]


def _claim(text, a, b, sign):
    """A claim on the paired difference a − b (one value per realisation) with its claimed sign."""
    from turbagg.analysis import difference, verdict

    d = difference(a, b, paired=True)
    return {"claim": text, "difference": d, "verdict": verdict(d, sign)}


def claims(series: str, tables) -> list[dict]:
    """The paper's claims on the series, each judged on the realisations' paired differences."""
    out = []
    if series == "sweep":
        for c in SWEEP:
            for q in ("mean_n", "rgyr_weighted"):
                out.append(_claim(f"case {c}: {q} two-way − one-way > 0",
                                  _field(tables, "run", f"case{c}-two-way", q), _field(tables, "run", f"case{c}-one-way", q), 1))
        lo, hi = SWEEP[0], SWEEP[-1]
        for m in ("one-way", "two-way"):
            for q in ("mean_n", "rgyr_weighted"):
                out.append(_claim(f"{m}: {q} case {hi} − case {lo} > 0 (grows with Ad_0)",
                                  _field(tables, "run", f"case{hi}-{m}", q), _field(tables, "run", f"case{lo}-{m}", q), 1))
    elif series == "spectra":
        (a0, b0), (a1, b1) = STOKES_PAIRS[0], STOKES_PAIRS[-1]
        first, last = f"{a0} / {b0}", f"{a1} / {b1}"
        for q, grows in (("q_run", -1), ("drag_share", 1)):
            for tag in ("adhesive", "no_adhesion"):
                out.append(_claim(f"{q}_{tag}: largest − smallest St_K {'<' if grows < 0 else '>'} 0 "
                                  "(attenuation grows with St_K)",
                                  _field(tables, "cases", last, f"{q}_{tag}"),
                                  _field(tables, "cases", first, f"{q}_{tag}"), grows))
        ones = [1.0] * len(tables)
        out.append(_claim(f"cases {first}: q_run adhesive − 1 < 0 (attenuation at the smallest St_K; the paper: "
                          "almost none)", _field(tables, "cases", first, "q_run_adhesive"), ones, -1))
        out.append(_claim(f"cases {last}: q_run adhesive − without adhesion < 0 (adhesion attenuates more)",
                          _field(tables, "cases", last, "q_run_adhesive"),
                          _field(tables, "cases", last, "q_run_no_adhesion"), -1))
        for a, b in STOKES_PAIRS[1:]:  # not a claim of the paper: the reduced study's finding
            out.append(_claim(f"cases {a} / {b}: drag share adhesive − without adhesion < 0 (adhesion drains less "
                              "through slip)", _field(tables, "cases", f"{a} / {b}", "drag_share_adhesive"),
                              _field(tables, "cases", f"{a} / {b}", "drag_share_no_adhesion"), -1))
    return out


KEY = {"sweep": "run", "spectra": "cases", "phi": "run"}


def tables_of(series: str, root: Path):
    """One table per realisation of the study in ``root`` (turbagg.run.study.find_realisations),
    or the one table of a figure folder (``phi`` on a ``turbagg plot`` output); and what is missing."""
    from turbagg.run.study import find_realisations

    if series == "phi" and (root / "fig05.csv").is_file():
        rows, missing = phi(root)
        return [rows], missing
    fn = {"sweep": sweep, "spectra": spectra, "phi": _per_run_phi}[series]
    tables, missing = [], []
    for r in find_realisations(root):
        rows, miss = fn(r)
        tables.append(rows)
        missing += [m if r == root else f"{r.name}/{m}" for m in miss]
    return tables, missing


def _markdown(rows, keys, fmt):
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(fmt(r.get(k)) for k in keys) + " |")


def main(argv=None):
    from turbagg.analysis import Estimate, csv_fields, ensemble_rows

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("series", choices=["sweep", "spectra", "phi"])
    ap.add_argument("root", type=Path, help="study folder (its realisations: the folder and its seed-S "
                    "sub-folders), or for phi also a figure folder")
    ap.add_argument("--csv", type=Path)
    args = ap.parse_args(argv)
    tables, missing = tables_of(args.series, args.root)
    if missing:
        print(f"not finished (left out): {', '.join(missing)}")
    rows = ensemble_rows(tables, KEY[args.series])
    if not rows:
        return
    print(f"{len(tables)} realisation(s); mean ± standard error over the k realisations that have each row")
    keys = list(dict.fromkeys(k for r in rows for k in r))

    def fmt(v):
        if isinstance(v, Estimate):
            return v.format(4)
        return "–" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))

    _markdown(rows, keys, fmt)
    judged = claims(args.series, tables)
    if judged:
        print()
        _markdown(judged, ["claim", "difference", "verdict"], fmt)
    if args.csv:
        flat = [csv_fields(r) for r in rows]
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in flat for k in r)))
            w.writeheader()
            w.writerows(flat)


if __name__ == "__main__":
    main()
