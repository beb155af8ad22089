"""A fluid-only run from Python: the time-averaged energy spectrum against Kolmogorov's −5/3 law.

    python examples/fluid_spectrum.py --out runs/spectrum-example            # hit64 to t = 20
    python examples/fluid_spectrum.py --out /tmp/s --set fluid.n=32 --set time.t_end=2 --average-from 1

Builds the run with :meth:`turbagg.Simulation.from_case`, and a callback every ``--every`` time
units from ``--average-from`` on accumulates the shell spectrum e(k) (:meth:`Simulation.spectrum`)
and the dissipation ε (:meth:`Simulation.fluid_statistics`). It writes ``spectrum.png``:
(a) the mean e(k) with the inertial-range law e(k) = C_K ε^{2/3} k^{−5/3} (C_K = 1.5, the
Kolmogorov constant of the three-dimensional spectrum; Pope 2000, Turbulent Flows, §6.5.3), and
(b) the compensated spectrum e(k) ε^{−2/3} k^{5/3}, flat at C_K where the range is inertial;
and ``spectrum.csv`` (k, mean e, compensated). Prints the least-squares slope of ln e on ln k
over 3 ≤ k ≤ k_max/2, which approaches −5/3 only at the Reynolds numbers of ``hit128``: the
default ``hit64`` (ν = 0.01, k_max η ≈ 1) has no inertial range (slope −4.3 over 3 ≤ k ≤ 10.5,
its 21 spectra of t = 10–20), while the spectra of ``hit128`` (seed 2, t = 40–70) give −1.9
over 3 ≤ k ≤ 21, with the compensated spectrum at 2.0–2.5 for 4 ≤ k ≤ 11 (``--case hit128``,
hours on two cores).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import turbagg
from turbagg.config import parse_overrides

#: Kolmogorov constant of the 3-D energy spectrum E(k) = C_K ε^{2/3} k^{-5/3} (Pope 2000, §6.5.3).
C_K = 1.5


class SpectrumAverage:
    """A callback: the running mean of e(k) and of ε from time ``start`` on."""

    def __init__(self, start: float):
        self.start, self.count, self.e, self.eps = start, 0, None, 0.0

    def __call__(self, sim) -> None:
        if sim.t < self.start - 1e-9:
            return
        k, e = sim.spectrum()
        self.k = k
        self.e = e if self.e is None else self.e + e
        self.eps += sim.fluid_statistics()["epsilon"]
        self.count += 1

    def mean(self):
        """(k, mean e(k), mean ε)."""
        if not self.count:
            raise RuntimeError("no spectrum was averaged: the run ended before --average-from")
        return self.k, self.e / self.count, self.eps / self.count


def inertial_slope(k, e, k_max: float) -> float:
    """Least-squares slope of ln e on ln k over 3 ≤ k ≤ k_max/2 (NaN with fewer than 3 shells)."""
    sel = (k >= 3) & (k <= k_max / 2) & (e > 0)
    return float(np.polyfit(np.log(k[sel]), np.log(e[sel]), 1)[0]) if sel.sum() >= 3 else float("nan")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="hit64")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--average-from", type=float, default=10.0)
    ap.add_argument("--every", type=float, default=0.5)
    args = ap.parse_args(argv)
    values = dict(parse_overrides(args.set))  # what --set of `turbagg run` reads
    sim = turbagg.Simulation.from_case(args.case, set={"output.progress": False, **values}, out=args.out,
                                       overwrite=True)
    avg = SpectrumAverage(args.average_from)
    sim.add_callback(avg, every=args.every)
    sim.run()
    k, e, eps = avg.mean()
    k_max = sim.cfg.fluid.n // 3
    comp = e * eps ** (-2 / 3) * np.where(k > 0, k, 1.0) ** (5 / 3)
    slope = inertial_slope(k, e, k_max)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    ok = (k >= 1) & (k <= k_max)
    a.loglog(k[ok], e[ok], "b-", label=f"{args.case}, mean of {avg.count} spectra")
    a.loglog(k[ok], C_K * eps ** (2 / 3) * k[ok] ** (-5 / 3), "k--", lw=0.8, label=r"$C_K\,\varepsilon^{2/3}k^{-5/3}$")
    a.set_xlabel("k"), a.set_ylabel("e(k)"), a.set_title(f"(a) slope over 3 ≤ k ≤ {k_max / 2:g}: {slope:.2f}")
    a.legend(fontsize=8)
    b.semilogx(k[ok], comp[ok], "b-")
    b.axhline(C_K, color="k", ls="--", lw=0.8)
    b.set_xlabel("k"), b.set_ylabel(r"$e(k)\,\varepsilon^{-2/3}k^{5/3}$"), b.set_title("(b) compensated")
    fig.tight_layout()
    fig.savefig(args.out / "spectrum.png", dpi=110)
    plt.close(fig)
    with open(args.out / "spectrum.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["k", "e", "compensated"])
        w.writerows(zip(k.tolist(), e.tolist(), comp.tolist()))
    print(f"mean of {avg.count} spectra from t = {args.average_from:g}; epsilon = {eps:.4g}; "
          f"slope of ln e on ln k over 3 <= k <= {k_max / 2:g}: {slope:.3f} (Kolmogorov -5/3)")
    print(f"wrote {args.out / 'spectrum.png'} and {args.out / 'spectrum.csv'}")
    return {"k": k, "e": e, "epsilon": eps, "slope": slope, "count": avg.count, "sim": sim}


if __name__ == "__main__":
    main()
