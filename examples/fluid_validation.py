"""Stationary statistics of forced-turbulence runs beside the paper's Table 1.

    turbagg run hit128 --out runs/hit128
    python examples/fluid_validation.py runs/hit128 --out docs/validation
    python examples/fluid_validation.py runs/hit128-s1 runs/hit128-s2 ... --out docs/validation

For one run: prints a Markdown table (time means over t >= output.average_from of the run, with
the standard deviation of the samples) and writes ``fluid_spectrum.png``, the spectrum averaged
over the same window with a k^(-5/3) guide, and ``fluid_stats.csv``.

``--until T`` ends the averaging window at t = T (runs of different lengths compared over one
window); ``--since T`` starts it at t = T instead of the run's ``output.average_from`` (a later
window of continued runs). For several runs (spin-up seeds of one preset, ``--set fluid.seed=S``): each run's
window mean is one realisation, and the table gives their mean ± standard error (s/√K over the K runs) with the
smallest and largest run mean, beside Table 1, and the difference in units of the SE; writes
``fluid_stats_seeds.csv`` (one row per quantity: its name, mean, se, min, max, Table 1, then each run's
mean) and ``fluid_seeds.png``: per run (a) q and (b) ℓ0 as means over consecutive blocks of
``--block`` time units, and (c) the energy of the |k| = 1 shell and of the shells 1 ≤ k < k_f
(which hold the forced band 0 < |k| < k_f = 5 but for its modes with 4.5 ≤ |k| < 5) from the
stored spectra, for the question whether the large scales
settle or keep a long memory of their start. It prints, too, the standard deviation of the runs'
window means of q beside what the fluctuations inside each window imply for it,
std(q)·(2τ/T)^½ with τ the integral time of q within the window of length T: a spread well
above that comes from variations slower than the window.
"""
from __future__ import annotations

import argparse
import csv
import tomllib
from pathlib import Path

import h5py
import numpy as np

from turbagg.paper import TABLE1 as TABLE1_PUBLISHED
from turbagg.paper import table1_re_lambda

#: Dizaji & Marshall, Table 1, and the two Re_lambda definitions computed from its values.
TABLE1 = {**TABLE1_PUBLISHED, **table1_re_lambda()}
TOLERANCE = 0.15


def stats(run_dir: Path, until: float = np.inf, since: float | None = None):
    """Window means over since (default output.average_from) <= t <= until of one run."""
    with h5py.File(run_dir / "run.h5", "r") as f:
        cfg = tomllib.loads(f.attrs["config"])
        ts = {k: v[...] for k, v in f["timeseries"].items()}
        sp = {k: v[...] for k, v in f["spectra"].items()}
    t0 = cfg["output"]["average_from"] if since is None else since
    w = (ts["t"] >= t0 - 1e-12) & (ts["t"] <= until + 1e-12)
    rows = []
    for k, ref in TABLE1.items():
        m, s = float(ts[k][w].mean()), float(ts[k][w].std())
        rows.append((k, m, s, ref, m / ref - 1))
    ws = (sp["t"] >= t0 - 1e-12) & (sp["t"] <= until + 1e-12)
    return cfg, ts, w, rows, sp["k"], sp["e"][ws].mean(axis=0), int(ws.sum())


def block_means(t, y, block: float):
    """Means of y over consecutive blocks [t0, t0 + block) from t = 0: (block starts, means)."""
    starts = np.arange(0.0, t.max() - block + 1e-9, block)
    return starts, np.array([y[(t >= s - 1e-9) & (t < s + block - 1e-9)].mean() for s in starts])


def integral_time(t, y) -> float:
    """Integral time of y(t) on a uniform grid: ∫ ρ(τ) dτ of the sample autocorrelation ρ up to
    its first zero (trapezoidal), the time over which y remembers itself."""
    y = np.asarray(y, float) - np.mean(y)
    n = len(y)
    rho = np.correlate(y, y, "full")[n - 1:] / np.arange(n, 0, -1) / np.var(y)
    end = int(np.argmax(rho <= 0)) if (rho <= 0).any() else n
    return float((t[1] - t[0]) * (0.5 * rho[0] + rho[1:end].sum()))


def _labels(runs) -> list[str]:
    """Each run's folder relative to the folders' common parent (``hit48`` and ``seed-2/hit48``)."""
    import os

    common = Path(os.path.commonpath([r.resolve() for r in runs])) if len(runs) > 1 else runs[0].parent
    return [r.resolve().relative_to(common).as_posix() or r.name for r in runs]


def seeds(runs, out: Path, block: float, until: float = np.inf, since: float | None = None) -> None:
    """Table 1 over several spin-up seeds: mean ± SE of the runs' window means (see the module)."""
    from turbagg.analysis import estimate

    per = [stats(r, until, since) for r in runs]
    names = _labels(runs)
    start = "output.average_from" if since is None else f"{since:g}"
    print(f"{len(runs)} runs: {', '.join(names)}; each the mean over {start} <= t <= {until:g} of that run")
    print("| quantity | mean ± SE over the runs | smallest – largest run | Table 1 | difference | in SE |")
    print("|---|---|---|---|---|---|")
    table = []
    for i, (name, ref) in enumerate(TABLE1.items()):
        means = [p[3][i][1] for p in per]
        e = estimate(means)
        table.append([name, e.mean, e.se, min(means), max(means), ref, *means])
        z = f"{(e.mean - ref) / e.se:+.1f}" if e.se > 0 else "–"
        print(f"| {name} | {e.mean:.4g} ± {e.se:.2g} | {min(means):.4g} – {max(means):.4g} | {ref:.4g} | "
              f"{100 * (e.mean / ref - 1):+.1f} % | {z} |")
    shells = []
    for r, p in zip(runs, per):
        k, e_mean = p[4], p[5]
        shells.append((float(e_mean[k == 1][0]), float(e_mean[(k >= 1) & (k < p[0]["forcing"]["k_f"])].sum())))
    for j, what in enumerate(("|k| = 1 shell", "forced band 1 <= |k| < k_f")):
        e = estimate([s[j] for s in shells])
        print(f"energy of the {what} over the window: {e.mean:.4g} ± {e.se:.2g} "
              f"(runs: {', '.join(f'{s[j]:.4g}' for s in shells)})")
    # how far apart the runs' window means should be if each window held the run's whole memory:
    # SE of one window mean ≈ std · (2 τ / T)^½ with τ the integral time within the window
    taus, implied = [], []
    for p in per:
        t, q = p[1]["t"][p[2]], p[1]["q"][p[2]]
        taus.append(integral_time(t, q))
        implied.append(np.std(q) * np.sqrt(2 * taus[-1] / (t[-1] - t[0])))
    spread = np.std([p[3][0][1] for p in per], ddof=1)
    print(f"q: standard deviation of the runs' window means {spread:.2g}; integral times within the "
          f"windows {', '.join(f'{x:.1f}' for x in taus)}, which make {np.mean(implied):.2g} expected "
          "from the fluctuations inside the windows alone")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "fluid_stats_seeds.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["quantity", "mean", "se", "min", "max", "table1", *names])
        w.writerows(table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), dpi=110)
    for j, (name, (cfg, ts, _, _, _, _, _)) in enumerate(zip(names, per)):
        for ax, q in zip(axes[:2], ("q", "l0")):
            b, m = block_means(ts["t"], ts[q], block)
            ax.hlines(m, b, b + block, color=f"C{j}", label=name)
        with h5py.File(runs[j] / "run.h5", "r") as f:
            st, k, e = f["spectra/t"][()], f["spectra/k"][()], f["spectra/e"][()].reshape(-1, len(f["spectra/k"]))
        band = (k >= 1) & (k < cfg["forcing"]["k_f"])
        axes[2].plot(st, e[:, np.flatnonzero(k == 1)[0]], color=f"C{j}")
        axes[2].plot(st, e[:, band].sum(axis=1), color=f"C{j}", ls="--", lw=0.8)
    for ax, lab, ref in ((axes[0], "q", TABLE1["q"]), (axes[1], "ℓ0", TABLE1["l0"])):
        ax.axhline(ref, color="k", lw=0.6, ls=":", label="Table 1")
        ax.set_xlabel("t"), ax.set_ylabel(f"{lab}, {block:g}-unit block means")
    axes[2].set_xlabel("t"), axes[2].set_ylabel("energy of the shells")
    axes[0].legend(fontsize=7)
    for ax, pid in zip(axes, "abc"):
        ax.set_title(f"({pid})")
    axes[2].set_title("(c) solid: shell |k| = 1; dashed: shells 1 ≤ k < k_f", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fluid_seeds.png")
    print(f"wrote {out / 'fluid_seeds.png'} and {out / 'fluid_stats_seeds.csv'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, default=Path("."))
    ap.add_argument("--block", type=float, default=10.0, help="block length of fluid_seeds.png (time units)")
    ap.add_argument("--until", type=float, default=np.inf, help="end of the averaging window (default: the run's end)")
    ap.add_argument("--since", type=float, default=None,
                    help="start of the averaging window (default: the run's output.average_from)")
    a = ap.parse_args(argv)
    if len(a.run) > 1:
        return seeds(a.run, a.out, a.block, a.until, a.since)
    cfg, ts, w, rows, k, e, n_spec = stats(a.run[0], a.until, a.since)
    t = ts["t"][w]
    print(f"window t = {t[0]:g} .. {t[-1]:g} ({w.sum()} samples, {(t[-1] - t[0]) / rows[6][1]:.1f} T_l)")
    print("| quantity | turbagg (mean ± std) | Table 1 | difference | within 15 % |")
    print("|---|---|---|---|---|")
    for name, m, s, ref, d in rows:
        print(f"| {name} | {m:.4g} ± {s:.2g} | {ref:.4g} | {100 * d:+.1f} % | {'yes' if abs(d) <= TOLERANCE else 'no'} |")
    a.out.mkdir(parents=True, exist_ok=True)
    np.savetxt(a.out / "fluid_stats.csv", np.array([[m, s, ref, d] for _, m, s, ref, d in rows]), delimiter=",",
               header="mean,std,table1,rel_diff  rows: " + " ".join(r[0] for r in rows), comments="")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=110)
    ok = (k > 0) & (e > e.max() * 1e-10)
    ax.loglog(k[ok], e[ok], "b-", label=f"turbagg hit128, mean of {n_spec} spectra")
    ks = np.array([3.0, 20.0])
    ax.loglog(ks, 2 * np.interp(3.0, k, e) * (ks / 3.0) ** (-5 / 3), "k--", lw=0.8, label="$k^{-5/3}$")
    ax.axvline(cfg["fluid"]["n"] / 3, color="0.6", lw=0.6, ls=":")
    ax.set_xlabel("k"), ax.set_ylabel("e(k)"), ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "fluid_spectrum.png")
    print(f"wrote {a.out / 'fluid_spectrum.png'} and {a.out / 'fluid_stats.csv'}")


if __name__ == "__main__":
    main()
