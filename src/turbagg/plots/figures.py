"""The paper's Figures 1–10, one function each: ``figure_NN(runs, out_dir) -> Path | Skipped``.

Each takes a list of :class:`~turbagg.plots.load.RunRecord` and writes ``figNN.png`` and
``figNN.csv`` (the plotted data, long format: run, panel, series, x, y) into ``out_dir``. A figure
whose data no run provides returns :class:`Skipped` with the reason. Styles follow the captions:
one-way dashed with deltas, two-way solid with circles; bars blue (one-way) and red (two-way).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from turbagg.analysis import nearest_time_index  # noqa: E402

from .load import RunRecord, last_result, load_snapshot, series  # noqa: E402

#: Analysis time of the paper's Figures 2–9 (t = 87.5); runs shorter than that use their last snapshot.
PAPER_T_END = 87.5


@dataclass(frozen=True)
class Skipped:
    """A figure that could not be drawn, and why."""

    figure: str
    reason: str


_LINE = {"one-way": dict(ls="--", marker="^"), "two-way": dict(ls="-", marker="o"), "none": dict(ls=":", marker="s")}
_BAR = {"one-way": "tab:blue", "two-way": "tab:red", "none": "tab:gray"}


def _line_style(run: RunRecord, n_points: int) -> dict:
    st = dict(_LINE.get(run.coupling_mode, dict(ls="-.", marker="x")))
    st["markevery"] = max(1, n_points // 12)
    st["ms"] = 4
    return st


def _bar_colour(run: RunRecord, k: int) -> str:
    return _BAR.get(run.coupling_mode, f"C{k + 2}")


class _Figure:
    """Collects the plotted rows and writes PNG + CSV."""

    def __init__(self, name: str, n_panels: int, out_dir, three_d: bool = False, width: float = 5.0):
        self.name = name
        self.out_dir = Path(out_dir)
        self.rows: list = []
        kw = {"subplot_kw": {"projection": "3d"}} if three_d else {}
        self.fig, axes = plt.subplots(1, n_panels, figsize=(width * n_panels, 4.2), squeeze=False, **kw)
        self.axes = list(axes[0])

    def record(self, run: str, panel: str, series_name: str, x, y):
        for xi, yi in zip(np.ravel(x), np.ravel(y)):
            self.rows.append((run, panel, series_name, float(xi), float(yi)))

    def save(self) -> Path:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for ax in self.axes:
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
        self.fig.tight_layout()
        png = self.out_dir / f"{self.name}.png"
        self.fig.savefig(png, dpi=120)
        plt.close(self.fig)
        with open(self.out_dir / f"{self.name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["run", "panel", "series", "x", "y"])
            w.writerows(self.rows)
        return png

    def discard(self):
        plt.close(self.fig)


def _time_series_figure(name, runs, out_dir, panels, xlabel="t"):
    """panels: list of (panel id, [(quantity, ylabel)], log-y)."""
    fig = _Figure(name, len(panels), out_dir)
    drawn = 0
    for ax, (pid, quantities, logy) in zip(fig.axes, panels):
        for run in runs:
            for q, ylabel in quantities:
                s = series(run, q)
                if s is None:
                    continue
                t, y = s
                ok = np.isfinite(y)
                if not ok.any():
                    continue
                lab = run.label if len(quantities) == 1 else f"{ylabel}, {run.label}"
                ax.plot(t[ok], y[ok], label=lab, color=f"C{runs.index(run)}", **_line_style(run, ok.sum()))
                fig.record(run.label, pid, q, t[ok], y[ok])
                drawn += 1
        ax.set_xlabel(xlabel)
        ax.set_ylabel(" / ".join(lbl for _, lbl in quantities))
        if logy:
            ax.set_yscale("log")
        ax.set_title(f"({pid})")
    if drawn == 0:
        fig.discard()
        return Skipped(name, "no run has " + ", ".join(q for _, qs, _ in panels for q, _ in qs))
    return fig.save()


def figure_01(runs, out_dir):
    """Figure 1: (a) turbulent kinetic energy q(t), (b) dissipation rate ε(t)."""
    return _time_series_figure("fig01", runs, out_dir, [("a", [("q", "q")], False), ("b", [("epsilon", "ε")], False)])


def _kolmogorov_line(ax, k, e):
    """A k^(-5/3) guide through the spectrum at k = 3..15 (above it by a factor 2)."""
    ok = (k >= 3) & (e > 0)
    if ok.sum() < 3:
        return
    ks = np.array([3.0, min(15.0, float(k[ok].max()))])
    e0 = float(np.interp(ks[0], k, e))
    ax.plot(ks, 2 * e0 * (ks / ks[0]) ** (-5 / 3), "k--", lw=0.8, label="$k^{-5/3}$")


def _spectrum_limits(ax, spectra):
    """Show ten decades below the peak: the initial model spectrum and the dealiased shells fall
    to ~1e-300, which would squash the resolved range."""
    peak = max(float(np.max(e)) for e in spectra)
    ax.set_ylim(peak * 1e-10, peak * 3)


def figure_02(runs, out_dir):
    """Figure 2: (a) spectrum of the two-way run at t = 0, mid-run (paper: 50) and end (87.5);
    (b) spectra of the two-way runs (all runs when none is two-way) at min(87.5, last stored time), coloured by particle radius (Stokes number),
    solid with adhesion (surface_energy > 0), dashed without."""
    with_spec = [r for r in runs if r.spectra is not None and len(r.spectra["t"])]
    if not with_spec:
        return Skipped("fig02", "no run has spectra")
    two = [r for r in with_spec if r.coupling_mode == "two-way"] or with_spec
    ref = two[0]
    ts = ref.spectra["t"]
    i0 = nearest_time_index(ts, 0.0)
    if i0 is None:
        return Skipped("fig02", f"{ref.label}: no spectrum at t = 0 (first at t = {ts.min():g})")
    fig = _Figure("fig02", 2, out_dir)
    ax = fig.axes[0]
    k = ref.spectra["k"]
    t_end = min(PAPER_T_END, ts.max())
    picks = [i0, int(np.argmin(np.abs(ts - t_end * 50 / PAPER_T_END))), int(np.argmin(np.abs(ts - t_end)))]
    for i, c in zip(dict.fromkeys(picks), ("k", "tab:blue", "tab:red")):
        e = ref.spectra["e"][i]
        ok = (k > 0) & (e > 0)
        ax.loglog(k[ok], e[ok], color=c, label=f"t = {ts[i]:g}")
        fig.record(ref.label, "a", f"t={ts[i]:g}", k[ok], e[ok])
    _kolmogorov_line(ax, k, ref.spectra["e"][picks[-1]])
    _spectrum_limits(ax, [ref.spectra["e"][i] for i in picks])
    ax.set_xlabel("k"), ax.set_ylabel("e(k)"), ax.set_title(f"(a) {ref.label}")
    ax = fig.axes[1]
    radii = sorted({r.param("particles", "radius", 0.0) for r in two})
    for run in two:
        t2, k2 = run.spectra["t"], run.spectra["k"]
        i = int(np.argmin(np.abs(t2 - min(PAPER_T_END, t2.max()))))
        e = run.spectra["e"][i]
        ok = (k2 > 0) & (e > 0)
        adhesive = float(run.param("contact", "surface_energy", 0.0) or 0.0) > 0
        colour = ("k", "tab:blue", "tab:red", "tab:green", "C4", "C5")[radii.index(run.param("particles", "radius", 0.0)) % 6]
        ax.loglog(k2[ok], e[ok], color=colour, ls="-" if adhesive else "--",
                  label=f"{run.label}, " + (f"r_p={run.param('particles', 'radius')}, " if run.param("particles", "radius") else "") + f"t={t2[i]:g}")
        fig.record(run.label, "b", f"t={t2[i]:g}", k2[ok], e[ok])
    _spectrum_limits(ax, [run.spectra["e"][-1] for run in two])
    ax.set_xlabel("k"), ax.set_ylabel("e(k)"), ax.set_title("(b)")
    return fig.save()


def _adhesion_parameter(run: RunRecord):
    """Ad_0 = 2γ/(ρ_p u0² d) with u0 = (2⟨q⟩/3)^½ from the run's q time series (physics.md §0)."""
    gamma = run.param("contact", "surface_energy")
    rho_p = run.param("particles", "density")
    r = run.param("particles", "radius")
    s = series(run, "q") if "q" in run.timeseries else None
    if None in (gamma, rho_p, r) or s is None:
        return None
    q = np.nanmean(s[1])
    return 2 * float(gamma) / (float(rho_p) * (2 * q / 3) * 2 * float(r))


def figure_03(runs, out_dir):
    """Figure 3: (a) mean particles per agglomerate and (b) R̄_gyr/r_p (particle-weighted) at the
    last snapshot versus Ad_0, one line per coupling mode."""
    pts = {}
    for run in runs:
        ad = _adhesion_parameter(run)
        res = last_result(run)
        if ad is None or res is None:
            continue
        pts.setdefault(run.coupling_mode, []).append((ad, res["mean_n"], res["rgyr_weighted"], run))
    if not pts:
        return Skipped("fig03", "no run has both the adhesion parameters (q, surface_energy, density, radius) and agglomerates")
    fig = _Figure("fig03", 2, out_dir)
    for mode, p in pts.items():
        p.sort(key=lambda a: a[0])
        ad = np.array([a[0] for a in p])
        proxy = p[0][3]
        for ax, j, pid, q in ((fig.axes[0], 1, "a", "mean_n"), (fig.axes[1], 2, "b", "rgyr_weighted")):
            y = np.array([np.nan if a[j] is None else a[j] for a in p], dtype=float)
            ax.plot(ad, y, label=mode, color=_bar_colour(proxy, 0), **_line_style(proxy, len(ad)))
            fig.record(mode, pid, q, ad, y)
    for ax, lbl, pid in zip(fig.axes, ("mean N per agglomerate", "R̄_gyr / r_p"), "ab"):
        ax.set_xlabel("Ad_0"), ax.set_ylabel(lbl), ax.set_title(f"({pid})")
    return fig.save()


def figure_04(runs, out_dir):
    """Figure 4: time variation of (a) N_agg, (b) mean N per agglomerate, (c) R̄_gyr/r_p."""
    return _time_series_figure("fig04", runs, out_dir, [
        ("a", [("n_agglomerates", "number of agglomerates")], False),
        ("b", [("mean_n", "mean N per agglomerate")], False),
        ("c", [("rgyr_weighted", "R̄_gyr / r_p")], False),
    ])


def _last_results(runs):
    out = []
    for run in runs:
        res = last_result(run)
        if res is not None and res.get("agglomerates") is not None and len(res["agglomerates"]["n"]):
            out.append((run, res))
    return out


def figure_05(runs, out_dir):
    """Figure 5: (a) N versus R_gyr/r_p at the last snapshot with the eq. 28 fit (slope d_f);
    (b) d_f(t)."""
    lr = _last_results(runs)
    ts = [(run, series(run, "d_f")) for run in runs]
    ts = [(r, s) for r, s in ts if s is not None and np.isfinite(s[1]).any()]
    if not lr and not ts:
        return Skipped("fig05", "no run has agglomerates")
    fig = _Figure("fig05", 2, out_dir)
    ax = fig.axes[0]
    for run, res in lr:
        tab = res["agglomerates"]
        r, n = tab["r_gyr_over_rp"], tab["n"]
        mk = {"one-way": "x", "two-way": "o"}.get(run.coupling_mode, "s")
        col = {"one-way": "tab:blue", "two-way": "tab:red"}.get(run.coupling_mode, f"C{runs.index(run)}")
        ax.loglog(r, n, mk, color=col, ms=4, mfc="none", label=run.label)
        fig.record(run.label, "a", "N", r, n)
        df, kf = res.get("d_f"), res.get("k_f")
        if df is not None and kf is not None:
            rr = np.array([r.min(), r.max()])
            ax.loglog(rr, kf * rr**df, "-", color=col, lw=1, label=f"d_f = {df:.3f}")
            fig.record(run.label, "a", "fit", rr, kf * rr**df)
    ax.set_xlabel("R_gyr / r_p"), ax.set_ylabel("N"), ax.set_title("(a)")
    ax = fig.axes[1]
    for run, (t, y) in ts:
        ok = np.isfinite(y)
        ax.plot(t[ok], y[ok], color=f"C{runs.index(run)}", label=run.label, **_line_style(run, ok.sum()))
        fig.record(run.label, "b", "d_f", t[ok], y[ok])
    ax.set_xlabel("t"), ax.set_ylabel("d_f"), ax.set_title("(b)")
    return fig.save()


def _grouped_bars(ax, fig, entries, panel, key_x, key_y, logx, quantity):
    """entries: list of (run, dict with key_x, key_y, count). Bars side by side per bin."""
    m = len(entries)
    for k, (run, d) in enumerate(entries):
        x = np.asarray(d[key_x], dtype=float)
        y = np.asarray(d[key_y], dtype=float)
        ok = np.isfinite(y) & (np.asarray(d["count"]) > 0)
        if logx:
            w = x * 0.35 / max(m, 1)
            xs = x * 2 ** ((k - (m - 1) / 2) * 0.4 / max(m, 1))
        else:
            step = np.min(np.diff(x)) if len(x) > 1 else 1.0
            w = np.full(len(x), 0.8 * step / max(m, 1))
            xs = x + (k - (m - 1) / 2) * w
        ax.bar(xs[ok], y[ok], width=w[ok], color=_bar_colour(run, k), alpha=0.8, label=run.label)
        fig.record(run.label, panel, quantity, x[ok], y[ok])
    if logx:
        ax.set_xscale("log")


def figure_06(runs, out_dir):
    """Figure 6: number of agglomerates per (a) log₂ bin of N (at the bin's median N_B),
    (b) linear bin of R_gyr/r_p, at the last snapshot."""
    lr = _last_results(runs)
    if not lr:
        return Skipped("fig06", "no run has agglomerates")
    fig = _Figure("fig06", 2, out_dir)
    _grouped_bars(fig.axes[0], fig, [(r, s["size_bins"]) for r, s in lr], "a", "n_b", "count", True, "count")
    fig.axes[0].set_yscale("log"), fig.axes[0].set_xlabel("N_B"), fig.axes[0].set_ylabel("number of agglomerates")
    _grouped_bars(fig.axes[1], fig, [(r, s["rgyr_bins"]) for r, s in lr], "b", "centre", "count", False, "count")
    fig.axes[1].set_yscale("log"), fig.axes[1].set_xlabel("R_gyr / r_p"), fig.axes[1].set_ylabel("number of agglomerates")
    fig.axes[0].set_title("(a)"), fig.axes[1].set_title("(b)")
    return fig.save()


def figure_07(runs, out_dir):
    """Figure 7: (a) mean φ per R_gyr/r_p bin (log-linear bars); (b) φ versus R_gyr/r_p with the
    eq. 29 fit (slope compared with d_f − 3)."""
    lr = _last_results(runs)
    if not lr:
        return Skipped("fig07", "no run has agglomerates")
    fig = _Figure("fig07", 2, out_dir)
    _grouped_bars(fig.axes[0], fig, [(r, s["phi_bins"]) for r, s in lr], "a", "centre", "mean", False, "mean_phi")
    fig.axes[0].set_yscale("log"), fig.axes[0].set_xlabel("R_gyr / r_p"), fig.axes[0].set_ylabel("φ (bin mean)")
    ax = fig.axes[1]
    for run, res in lr:
        tab = res["agglomerates"]
        r, phi = tab["r_gyr_over_rp"], tab["phi"]
        ok = np.isfinite(phi) & (phi > 0)
        col = {"one-way": "tab:blue", "two-way": "tab:red"}.get(run.coupling_mode, f"C{runs.index(run)}")
        ax.loglog(r[ok], phi[ok], {"one-way": "x"}.get(run.coupling_mode, "o"), color=col, ms=4, mfc="none", label=run.label)
        fig.record(run.label, "b", "phi", r[ok], phi[ok])
        p0, sl = res.get("phi_0"), res.get("phi_slope")
        if p0 is not None and sl is not None:
            rr = np.array([r.min(), r.max()])
            ax.loglog(rr, p0 * rr**sl, "-", color=col, lw=1, label=f"slope = {sl:.3f}")
            fig.record(run.label, "b", "fit", rr, p0 * rr**sl)
    ax.set_xlabel("R_gyr / r_p"), ax.set_ylabel("φ")
    fig.axes[0].set_title("(a)"), ax.set_title("(b)")
    return fig.save()


def figure_08(runs, out_dir):
    """Figure 8: (a) V_par (upper) and V_rel (lower) versus t; (b) P = V_rel/V_par (eq. 30)."""
    return _time_series_figure("fig08", runs, out_dir, [
        ("a", [("v_par", "V_par"), ("v_rel", "V_rel")], False),
        ("b", [("penetration", "P")], False),
    ])


def figure_09(runs, out_dir):
    """Figure 9: mean second moment μ (eq. 31) per log₂ bin of N for (a) F = |v − u|, (b) F = S."""
    lr = _last_results(runs)
    slip = [(r, s["moment_slip_bins"]) for r, s in lr if s.get("moment_slip_bins") is not None]
    strain = [(r, s["moment_strain_bins"]) for r, s in lr if s.get("moment_strain_bins") is not None]
    if not slip and not strain:
        return Skipped("fig09", "no run has the fluid velocity or strain rate at the particles")
    fig = _Figure("fig09", 2, out_dir)
    for ax, entries, pid, q in ((fig.axes[0], slip, "a", "mu_slip"), (fig.axes[1], strain, "b", "mu_strain")):
        if entries:
            _grouped_bars(ax, fig, entries, pid, "n_b", "mean", True, q)
            ax.axhline(1.0, color="k", lw=0.6)
        else:
            ax.text(0.5, 0.5, "not stored", ha="center", transform=ax.transAxes)
        ax.set_xlabel("N_B"), ax.set_ylabel(f"μ({'|v − u|' if pid == 'a' else 'S'})"), ax.set_title(f"({pid})")
    return fig.save()


def figure_10(runs, out_dir, n_largest: int = 5):
    """Figure 10: the five largest agglomerates of the two-way run (else the last run given), last
    snapshot, unwrapped, each about its centroid and set side by side along x (largest first),
    coloured by (a) |v − u| and (b) S. The CSV gives, per particle, each coordinate against F."""
    cands = [r for r in runs if r.snapshots]
    if not cands:
        return Skipped("fig10", "no run has snapshots")
    run = ([r for r in cands if r.coupling_mode == "two-way"] or cands)[-1]
    name = run.snapshots[-1][0]
    snap = load_snapshot(run, name)
    if "u_fluid" not in snap and "strain_rate" not in snap:
        return Skipped("fig10", f"{run.label}: snapshot {name} has neither u_fluid nor strain_rate")
    from turbagg.analysis import agglomerate_table

    rad = snap.get("radius", run.param("particles", "radius", 1.0))
    tab = agglomerate_table(snap["x"], rad, snap["contacts"], run.box_length)
    ids = tab.largest(n_largest)
    if len(ids) == 0:
        return Skipped("fig10", f"{run.label}: no agglomerates in snapshot {name}")
    sel = np.isin(tab.labels, ids)
    # Agglomerates are tiny next to the box: draw each unwrapped about its own centroid, set side by
    # side along x (gap: one largest extent), so their inner structure is visible.
    lab = tab.labels[sel]
    rel = tab.x_unwrapped[sel] - tab.centroid_unwrapped[lab]
    half = np.array([np.abs(rel[lab == i]).max() for i in ids])
    gap = 0.5 * half.max()
    centres = np.cumsum(2 * half + gap) - half - gap
    xs = rel + np.c_[centres[lab], np.zeros(len(lab)), np.zeros(len(lab))]
    fields = []
    if "u_fluid" in snap and "v" in snap:
        fields.append(("a", "|v − u|", "slip", np.linalg.norm(snap["v"] - snap["u_fluid"], axis=1)[sel]))
    if "strain_rate" in snap:
        fields.append(("b", "S", "strain_rate", np.asarray(snap["strain_rate"])[sel]))
    if not fields:
        return Skipped("fig10", f"{run.label}: snapshot {name} has u_fluid but no v")
    fig = _Figure("fig10", len(fields), out_dir, three_d=True)
    for ax, (pid, lbl, q, f) in zip(fig.axes, fields):
        sc = ax.scatter(xs[:, 0], xs[:, 1], xs[:, 2], c=f, cmap="jet", s=12, depthshade=False)
        ax.set_box_aspect((max(np.ptp(xs[:, 0]), 1e-12), max(np.ptp(xs[:, 1]), 1e-12), max(np.ptp(xs[:, 2]), 1e-12)))
        fig.fig.colorbar(sc, ax=ax, shrink=0.7, label=lbl)
        ax.set_title(f"({pid}) {run.label}, t = {snap['t']:g}")
        ax.set_xlabel("x − x̄ + offset"), ax.set_ylabel("y − ȳ"), ax.set_zlabel("z − z̄")
        ax.set_yticklabels([]), ax.set_zticklabels([])
        for j, axis in enumerate("xyz"):
            fig.record(run.label, pid, f"{q}:{axis}", xs[:, j], f)
    return fig.save()


FIGURES = {
    "fig01": figure_01, "fig02": figure_02, "fig03": figure_03, "fig04": figure_04, "fig05": figure_05,
    "fig06": figure_06, "fig07": figure_07, "fig08": figure_08, "fig09": figure_09, "fig10": figure_10,
}
