"""Stationary statistics of a forced-turbulence run beside the paper's Table 1.

    turbagg run hit128 --out runs/hit128
    python examples/fluid_validation.py runs/hit128 --out docs/validation

Prints a Markdown table (time means over t >= output.average_from of the run, with the standard
deviation of the samples) and writes ``fluid_spectrum.png``: the spectrum averaged over the same
window with a k^(-5/3) guide, and ``fluid_stats.csv``.
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import h5py
import numpy as np

from turbagg.paper import TABLE1 as TABLE1_PUBLISHED
from turbagg.paper import table1_re_lambda

#: Dizaji & Marshall, Table 1, and the two Re_lambda definitions computed from its values.
TABLE1 = {**TABLE1_PUBLISHED, **table1_re_lambda()}
TOLERANCE = 0.15


def stats(run_dir: Path):
    with h5py.File(run_dir / "run.h5", "r") as f:
        cfg = tomllib.loads(f.attrs["config"])
        ts = {k: v[...] for k, v in f["timeseries"].items()}
        sp = {k: v[...] for k, v in f["spectra"].items()}
    t0 = cfg["output"]["average_from"]
    w = ts["t"] >= t0 - 1e-12
    rows = []
    for k, ref in TABLE1.items():
        m, s = float(ts[k][w].mean()), float(ts[k][w].std())
        rows.append((k, m, s, ref, m / ref - 1))
    ws = sp["t"] >= t0 - 1e-12
    return cfg, ts, w, rows, sp["k"], sp["e"][ws].mean(axis=0), int(ws.sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, default=Path("."))
    a = ap.parse_args(argv)
    cfg, ts, w, rows, k, e, n_spec = stats(a.run)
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
