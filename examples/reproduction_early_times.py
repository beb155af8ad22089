"""The early agglomeration of two sets of runs that differ in one setting, paired by realisation.

    python examples/reproduction_early_times.py --names fluid rest \
        --runs runs/study/case2-two-way runs/study/seed-2/case2-two-way \
        --against runs/iso/rest-s1 runs/iso/rest-s2 [--min-size M M] [--csv FILE] [--png FILE]

Each run of ``--runs`` is paired with the run of ``--against`` at the same place in the list:
the two start from the same spin-up (one realisation) and differ in the setting under test
(the particles' initial velocity, say). From each run's timeseries (``n_agglomerates``, every
``output.interval``; box-spanning agglomerates are counted, as in Fig. 4a) the measures are:

- the peak of N_agg over the runs' common span, per particle (N_agg / number of particles, so
  runs of either scale compare), and its time;
- t_half, the first time N_agg reaches half its peak, linear between samples (the rise, less
  noisy than the time of a broad peak);
- N_agg per particle at t = 2.5, 5, 10 and 20 (where the runs reach them).

``--min-size M_runs M_against`` counts the agglomerates of each set anew from its snapshots (every
``output.snapshot_interval``; connected components of the bonded contacts of at least M
particles, :func:`turbagg.analysis.agglomerates.agglomerate_labels`), instead of reading the
timeseries (M = 2). Given the same runs twice, it pairs two definitions of an agglomerate: the
difference is then the definition's, with no scatter of the turbulence in it.

The table gives the mean ± standard error of each measure over the realisations
(turbagg.analysis.ensemble) for both sets, and their paired difference in SE units: within 2 SE
the setting's effect is not resolved. ``--png`` draws N_agg per particle against t for both
sets, each as its mean with a band of ±1 standard error (turbagg.analysis.estimate_series).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from turbagg.analysis import difference, estimate, estimate_series
from turbagg.analysis.agglomerates import agglomerate_labels
from turbagg.plots import load_run
from turbagg.plots.load import load_snapshot

#: Times at which N_agg per particle is read (nearest sample).
TIMES = (2.5, 5.0, 10.0, 20.0)


def measures(run_dir: Path, t_max: float, min_size: int | None = None) -> dict[str, float]:
    """The early-time measures of one run (module docstring), over t <= t_max."""
    t, n = series(run_dir, t_max, min_size)
    i = int(np.nanargmax(n))
    out = {"peak_per_particle": n[i], "peak_t": float(t[i]), "t_half": _rise(t, n, 0.5 * n[i])}
    for tk in TIMES:
        j = int(np.argmin(np.abs(t - tk)))
        out[f"n_per_particle_t{tk:g}"] = n[j] if abs(t[j] - tk) < 0.26 else np.nan
    return out


def series(run_dir: Path, t_max: float, min_size: int | None = None):
    """(t, N_agg per particle) of one run over t <= t_max: from its timeseries, or with
    ``min_size`` counted from its snapshots (agglomerates of at least ``min_size`` particles)."""
    run = load_run(run_dir)
    if min_size is None:
        t, n = np.asarray(run.timeseries["t"]), np.asarray(run.timeseries["n_agglomerates"], float)
    else:
        names = [name for name, ts in run.snapshots if ts <= t_max + 1e-9]
        if not names:
            raise SystemExit(f"{run_dir}: no snapshots up to t = {t_max:g} to count agglomerates in")
        t, n = np.empty(len(names)), np.empty(len(names))
        for k, name in enumerate(names):
            snap = load_snapshot(run, name)
            t[k], n[k] = snap["t"], agglomerate_labels(len(snap["x"]), snap["contacts"], min_size).max() + 1
    keep = t <= t_max + 1e-9
    return t[keep], n[keep] / _particle_count(run)


def _rise(t, n, level) -> float:
    """The first time n(t) reaches ``level``, linear between the samples around it."""
    j = int(np.flatnonzero(n >= level)[0])
    if j == 0:
        return float(t[0])
    return float(t[j - 1] + (level - n[j - 1]) / (n[j] - n[j - 1]) * (t[j] - t[j - 1]))


def _particle_count(run) -> int:
    return int(run.param("particles", "n_per_side")) ** 3


def table(runs: list[Path], against: list[Path], t_max: float, min_size=(None, None)) -> list[dict]:
    """One row per measure: both sets' estimates and the paired difference (against − runs);
    ``min_size``: the smallest agglomerate counted in each set (None: the timeseries)."""
    if len(runs) != len(against):
        raise SystemExit(f"--runs has {len(runs)} runs and --against {len(against)}: pair them one to one")
    a = [measures(d, t_max, min_size[0]) for d in runs]
    b = [measures(d, t_max, min_size[1]) for d in against]
    rows = []
    for key in a[0]:
        ea, eb = estimate([m[key] for m in a]), estimate([m[key] for m in b])
        d = difference([m[key] for m in b], [m[key] for m in a], paired=True)
        z = d.mean / d.se if d.n > 1 and d.se > 0 else np.nan
        rows.append({"measure": key, "k": d.n, "runs_mean": ea.mean, "runs_se": ea.se, "against_mean": eb.mean,
                     "against_se": eb.se, "difference": d.mean, "difference_se": d.se, "z": z})
    return rows


def figure(sets: dict[str, list[Path]], t_max: float, path: Path, min_size=(None, None)) -> None:
    """N_agg per particle against t, each set's mean ± 1 SE over its runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for (name, dirs), m in zip(sets.items(), min_size):
        t, mean, se, _ = estimate_series([series(d, t_max, m) for d in dirs])
        (line,) = ax.plot(t, mean, label=f"{name} (K = {len(dirs)})")
        ax.fill_between(t, mean - se, mean + se, color=line.get_color(), alpha=0.3, lw=0)
    ax.set_xlabel("t")
    ax.set_ylabel("N_agg per particle")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", type=Path, required=True)
    ap.add_argument("--against", nargs="+", type=Path, required=True)
    ap.add_argument("--names", nargs=2, default=("runs", "against"))
    ap.add_argument("--t-max", type=float, default=20.0, help="common span of the runs (default 20)")
    ap.add_argument("--min-size", nargs=2, type=int, metavar=("M_RUNS", "M_AGAINST"),
                    help="count agglomerates of at least M particles from the snapshots, per set")
    ap.add_argument("--csv", type=Path)
    ap.add_argument("--png", type=Path)
    args = ap.parse_args(argv)
    if args.min_size and min(args.min_size) < 1:
        ap.error(f"--min-size must be at least 1, got {args.min_size}")
    min_size = tuple(args.min_size) if args.min_size else (None, None)
    rows = table(args.runs, args.against, args.t_max, min_size)
    first, second = args.names
    print(f"| measure | {first} | {second} | {second} − {first} (K = {rows[0]['k']}) |")
    print("|---|---|---|---|")
    for r in rows:
        z = "" if not np.isfinite(r["z"]) else f" ({r['z']:+.1f} SE)"
        print(f"| {r['measure']} | {r['runs_mean']:.4g} ± {r['runs_se']:.2g} | {r['against_mean']:.4g} ± "
              f"{r['against_se']:.2g} | {r['difference']:+.4g} ± {r['difference_se']:.2g}{z} |")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    if args.png:
        figure({first: args.runs, second: args.against}, args.t_max, args.png, min_size)


if __name__ == "__main__":
    main()
