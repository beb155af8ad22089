"""The paper's Figures 1–10, one pair of functions each: ``draw_NN(runs) -> _Figure | Skipped`` draws
it, ``figure_NN(runs, out_dir) -> Path | Skipped`` draws and writes it.

Each takes a list of :class:`~turbagg.plots.load.RunRecord`. ``figure_NN`` writes ``figNN.png`` and
``figNN.csv`` (the plotted data, long format: run, panel, series, x, y) into ``out_dir``. Every artist
that shows data carries the gid "run|panel|series" of its CSV rows (:func:`artist_gid`), so the
figure can be checked against its CSV. A figure whose data no run provides returns :class:`Skipped`
with the reason. Styles follow the captions: one-way dashed with deltas, two-way solid with circles;
bars blue (one-way) and red (two-way). Measures with box-spanning agglomerates (``*_all``) are drawn
faint beside the default ones, which leave them out (docs/analysis.md).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from turbagg.analysis import estimate, estimate_series, nearest_time_index  # noqa: E402

from .load import (  # noqa: E402
    RunRecord,
    ensemble_series,
    group_realisations,
    last_result,
    load_snapshot,
    representatives,
    series,
)

#: Analysis time of the paper's Figures 2–9 (t = 87.5); runs shorter than that use their last snapshot.
PAPER_T_END = 87.5


@dataclass(frozen=True)
class Skipped:
    """A figure that could not be drawn, and why."""

    figure: str
    reason: str


_LINE = {"one-way": dict(ls="--", marker="^"), "two-way": dict(ls="-", marker="o"), "none": dict(ls=":", marker="s")}
_BAR = {"one-way": "tab:blue", "two-way": "tab:red", "none": "tab:gray"}
#: Style added to a measure drawn with the box-spanning agglomerates (``*_all``).
_FAINT = dict(alpha=0.5, lw=0.9, mfc="none")


def _line_style(run: RunRecord, n_points: int) -> dict:
    st = dict(_LINE.get(run.coupling_mode, dict(ls="-.", marker="x")))
    st["markevery"] = max(1, n_points // 12)
    st["ms"] = 4
    return st


def _bar_colour(run: RunRecord, k: int) -> str:
    return _BAR.get(run.coupling_mode, f"C{k + 2}")


def _point_colour(run: RunRecord, runs) -> str:
    return {"one-way": "tab:blue", "two-way": "tab:red"}.get(run.coupling_mode, f"C{runs.index(run)}")


def _num(v) -> float:
    return np.nan if v is None else float(v)


def artist_gid(run: str, panel: str, series_name: str) -> str:
    """The gid of the artists that show the CSV rows (run, panel, series)."""
    return f"{run}|{panel}|{series_name}"


class _Figure:
    """A drawn figure: ``fig``, ``axes`` and the plotted rows (run, panel, series, x, y). The drawing
    methods plot and record in one call, and tag the artists with :func:`artist_gid`."""

    def __init__(self, name: str, n_panels: int, three_d: bool = False, width: float = 5.0):
        self.name = name
        self.rows: list = []
        kw = {"subplot_kw": {"projection": "3d"}} if three_d else {}
        self.fig, axes = plt.subplots(1, n_panels, figsize=(width * n_panels, 4.8 if three_d else 4.2), squeeze=False,
                                      **kw)
        self.axes = list(axes[0])

    def record(self, run: str, panel: str, series_name: str, x, y):
        for xi, yi in zip(np.ravel(x), np.ravel(y)):
            self.rows.append((run, panel, series_name, float(xi), float(yi)))

    def line(self, ax, run: str, panel: str, series_name: str, x, y, fmt: str = "", **kw):
        """``ax.plot(x, y, fmt)``, recorded under (run, panel, series)."""
        (ln,) = ax.plot(x, y, *([fmt] if fmt else []), gid=artist_gid(run, panel, series_name), **kw)
        self.record(run, panel, series_name, x, y)
        return ln

    def band(self, ax, run: str, panel: str, series_name: str, x, y, se, **kw):
        """A band y ± se (where se is finite), recorded as series ``<series_name>_se`` (x, se)."""
        ok = np.isfinite(se)
        ax.fill_between(x[ok], (y - se)[ok], (y + se)[ok], alpha=0.25, lw=0,
                        gid=artist_gid(run, panel, f"{series_name}_se"), **kw)
        self.record(run, panel, f"{series_name}_se", x[ok], se[ok])

    def errorbars(self, ax, run: str, panel: str, series_name: str, x, y, se, **kw):
        """Error bars y ± se, recorded as series ``<series_name>_se`` (x, se)."""
        ok = np.isfinite(se)
        ax.errorbar(x[ok], y[ok], yerr=se[ok], fmt="none", capsize=3, lw=0.8,
                    gid=artist_gid(run, panel, f"{series_name}_se"), **kw)
        self.record(run, panel, f"{series_name}_se", x[ok], se[ok])

    def bars(self, ax, run: str, panel: str, series_name: str, x_drawn, x, height, width, **kw):
        """Bars of ``height`` drawn at ``x_drawn`` (bins side by side), recorded at the bin's ``x``."""
        ax.bar(x_drawn, height, width=width, gid=artist_gid(run, panel, series_name), **kw)
        self.record(run, panel, series_name, x, height)

    def note(self, ax, run: str, panel: str, series_name: str, x, y, value: float, text: str):
        """A text at (x, y) giving a ``value``, recorded as (x, value)."""
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                    gid=artist_gid(run, panel, series_name))
        self.record(run, panel, series_name, [x], [value])

    def save(self, out_dir) -> Path:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        for ax in self.axes:
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
        self.fig.tight_layout()
        png = out_dir / f"{self.name}.png"
        self.fig.savefig(png, dpi=120)
        plt.close(self.fig)
        with open(out_dir / f"{self.name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["run", "panel", "series", "x", "y"])
            w.writerows(self.rows)
        return png

    def discard(self):
        plt.close(self.fig)


def _save(drawn, out_dir):
    return drawn if isinstance(drawn, Skipped) else drawn.save(out_dir)


def _group_label(group) -> str:
    """A case's label, with the number of realisations when there are several."""
    return group[0].label if len(group) == 1 else f"{group[0].label}, mean of {len(group)}"


def _time_series_figure(name, runs, panels, xlabel="t"):
    """panels: list of (panel id, y label, [(quantity, legend, extra style)], log-y).

    The realisations of one case (:func:`~turbagg.plots.load.group_realisations`) are drawn as
    their mean with a band of ±1 standard error (CSV series ``<quantity>`` and ``<quantity>_se``)."""
    fig = _Figure(name, len(panels))
    groups = group_realisations(runs)
    drawn = 0
    for ax, (pid, ylabel, quantities, logy) in zip(fig.axes, panels):
        for g, group in enumerate(groups):
            label = _group_label(group)
            for q, legend, extra in quantities:
                s = ensemble_series(group, q)
                if s is None:
                    continue
                t, y, se, _ = s
                ok = np.isfinite(y)
                if not ok.any():
                    continue
                lab = label if len(quantities) == 1 else f"{legend}, {label}"
                style = {**_line_style(group[0], ok.sum()), **extra}
                fig.line(ax, label, pid, q, t[ok], y[ok], label=lab, color=f"C{g}", **style)
                if len(group) > 1:
                    fig.band(ax, label, pid, q, t[ok], y[ok], se[ok], color=f"C{g}")
                drawn += 1
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if logy:
            ax.set_yscale("log")
        ax.set_title(f"({pid})")
    if drawn == 0:
        fig.discard()
        return Skipped(name, "no run has " + ", ".join(q for _, _, qs, _ in panels for q, _, _ in qs))
    return fig


def draw_01(runs):
    """Figure 1: (a) turbulent kinetic energy q(t), (b) dissipation rate ε(t)."""
    return _time_series_figure("fig01", runs, [("a", "q", [("q", "q", {})], False),
                                               ("b", "ε", [("epsilon", "ε", {})], False)])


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


def _group_spectrum(group, t):
    """(k, mean e, se of e, time) of the group's spectra stored nearest to ``t`` (the first run's
    time; every run of a case stores its spectra at the same times)."""
    ts = group[0].spectra["t"]
    t_found = float(ts[int(np.argmin(np.abs(ts - t)))])
    es = [r.spectra["e"][int(np.argmin(np.abs(r.spectra["t"] - t_found)))] for r in group]
    _, e, se, _ = estimate_series([(group[0].spectra["k"], e) for e in es])
    return group[0].spectra["k"], e, se, t_found


def _spectrum_line(fig, ax, group, panel, t, **kw):
    """The group's mean spectrum at ``t`` (series "t=<time>"), with its ±1 SE band for several
    realisations; returns (mean spectrum, time)."""
    k, e, se, t_found = _group_spectrum(group, t)
    ok = (k > 0) & (e > 0)
    fig.line(ax, _group_label(group), panel, f"t={t_found:g}", k[ok], e[ok], **kw)
    if len(group) > 1:
        fig.band(ax, _group_label(group), panel, f"t={t_found:g}", k[ok], e[ok], se[ok], color=kw.get("color"))
    return e, t_found


def draw_02(runs):
    """Figure 2: (a) spectrum of the two-way run at t = 0, mid-run (paper: 50) and end (87.5);
    (b) spectra of the two-way runs (all runs when none is two-way) at min(87.5, last stored time),
    coloured by particle radius (Stokes number), solid with adhesion (surface_energy > 0), dashed
    without. Realisations of one case: their mean spectrum with a ±1 SE band."""
    with_spec = [r for r in runs if r.spectra is not None and len(r.spectra["t"])]
    if not with_spec:
        return Skipped("fig02", "no run has spectra")
    groups = group_realisations(with_spec)
    two = [g for g in groups if g[0].coupling_mode == "two-way"] or groups
    ref = two[0]
    ts = ref[0].spectra["t"]
    i0 = nearest_time_index(ts, 0.0)
    if i0 is None:
        return Skipped("fig02", f"{ref[0].label}: no spectrum at t = 0 (first at t = {ts.min():g})")
    fig = _Figure("fig02", 2)
    ax = fig.axes[0]
    t_end = min(PAPER_T_END, ts.max())
    picks = [float(ts[i]) for i in (i0, int(np.argmin(np.abs(ts - t_end * 50 / PAPER_T_END))),
                                    int(np.argmin(np.abs(ts - t_end))))]
    drawn = [_spectrum_line(fig, ax, ref, "a", t, color=c, label=f"t = {t:g}")[0]
             for t, c in zip(dict.fromkeys(picks), ("k", "tab:blue", "tab:red"))]
    _kolmogorov_line(ax, ref[0].spectra["k"], drawn[-1])
    _spectrum_limits(ax, drawn)
    ax.set_xscale("log"), ax.set_yscale("log")
    ax.set_xlabel("k"), ax.set_ylabel("e(k)"), ax.set_title(f"(a) {_group_label(ref)}")
    ax = fig.axes[1]
    radii = sorted({g[0].param("particles", "radius", 0.0) for g in two})
    drawn = []
    for group in two:
        run = group[0]
        adhesive = float(run.param("contact", "surface_energy", 0.0) or 0.0) > 0
        colour = ("k", "tab:blue", "tab:red", "tab:green", "C4", "C5")[radii.index(run.param("particles", "radius", 0.0)) % 6]
        radius = run.param("particles", "radius")
        t2 = run.spectra["t"]
        t = float(t2[int(np.argmin(np.abs(t2 - min(PAPER_T_END, t2.max()))))])
        label = f"{_group_label(group)}, " + (f"r_p={radius}, " if radius else "") + f"t={t:g}"
        drawn.append(_spectrum_line(fig, ax, group, "b", t, color=colour, ls="-" if adhesive else "--", label=label)[0])
    _spectrum_limits(ax, drawn)
    ax.set_xscale("log"), ax.set_yscale("log")
    ax.set_xlabel("k"), ax.set_ylabel("e(k)"), ax.set_title("(b)")
    return fig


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


def draw_03(runs):
    """Figure 3: (a) mean particles per agglomerate and (b) R̄_gyr/r_p (particle-weighted) at the
    last snapshot versus Ad_0, one line per coupling mode: without the box-spanning agglomerates
    (series mean_n, rgyr_weighted), and faint with them (mean_n_all, rgyr_weighted_all), each point
    with box-spanning agglomerates labelled with their number (series n_spanning, y = the number).
    Realisations of one case: Ad_0 and each measure are their means, with ±1 SE error bars
    (series ``<measure>_se``) and the mean number of spanning agglomerates."""
    pts = {}
    for group in group_realisations(runs):
        found = [(ad, res) for ad, res in ((_adhesion_parameter(r), last_result(r)) for r in group)
                 if ad is not None and res is not None]
        if found:
            pts.setdefault(group[0].coupling_mode, []).append((estimate([a for a, _ in found]).mean,
                                                               [res for _, res in found], group[0]))
    if not pts:
        return Skipped("fig03", "no run has both the adhesion parameters (q, surface_energy, density, radius) and agglomerates")
    fig = _Figure("fig03", 2)
    for mode, p in pts.items():
        p.sort(key=lambda a: a[0])
        ad = np.array([a[0] for a in p])
        proxy = p[0][2]
        col = _bar_colour(proxy, 0)

        def of(key):  # mean and SE over the realisations of each point
            e = [estimate([res.get(key) for res in a[1]]) for a in p]
            return np.array([x.mean for x in e]), np.array([x.se for x in e])

        n_span = of("n_spanning")[0]
        for ax, pid, q in ((fig.axes[0], "a", "mean_n"), (fig.axes[1], "b", "rgyr_weighted")):
            (y, se), (y_all, _) = of(q), of(f"{q}_all")
            st = _line_style(proxy, len(ad))
            fig.line(ax, mode, pid, q, ad, y, label=f"{mode}, without box-spanning", color=col, **st)
            if np.isfinite(se).any():
                fig.errorbars(ax, mode, pid, q, ad, y, se, color=col)
            fig.line(ax, mode, pid, f"{q}_all", ad, y_all, label=f"{mode}, with box-spanning", color=col,
                     **{**st, **_FAINT})
            for k in np.flatnonzero(n_span > 0):
                fig.note(ax, mode, pid, "n_spanning", ad[k], y_all[k], n_span[k], f"{n_span[k]:.3g} spanning")
    for ax, lbl, pid in zip(fig.axes, ("mean N per agglomerate", "R̄_gyr / r_p"), "ab"):
        ax.set_xlabel("Ad_0"), ax.set_ylabel(lbl), ax.set_title(f"({pid})")
    return fig


def draw_04(runs):
    """Figure 4: time variation of (a) N_agg (and, faint, the number of box-spanning agglomerates),
    (b) mean N per agglomerate, (c) R̄_gyr/r_p, each without the box-spanning agglomerates and,
    faint, with them."""
    return _time_series_figure("fig04", runs, [
        ("a", "number of agglomerates",
         [("n_agglomerates", "all", {}), ("n_spanning", "box-spanning", _FAINT)], False),
        ("b", "mean N per agglomerate",
         [("mean_n", "without box-spanning", {}), ("mean_n_all", "with box-spanning", _FAINT)], False),
        ("c", "R̄_gyr / r_p",
         [("rgyr_weighted", "without box-spanning", {}), ("rgyr_weighted_all", "with box-spanning", _FAINT)], False),
    ])


def _last_results(runs):
    out = []
    for run in runs:
        res = last_result(run)
        if res is not None and res.get("agglomerates") is not None and len(res["agglomerates"]["n"]):
            out.append((run, res))
    return out


def _spanning(tab) -> np.ndarray:
    span = tab.get("spanning")
    return np.zeros(len(tab["n"]), dtype=bool) if span is None else np.asarray(span, dtype=bool)


def draw_05(runs):
    """Figure 5: (a) N versus R_gyr/r_p at the last snapshot (series N; box-spanning agglomerates,
    which have no R_gyr and are not fitted, apart as N_spanning) with the eq. 28 fit (slope d_f);
    (b) d_f(t) (realisations of one case: their mean with a ±1 SE band; panel (a) shows the
    first realisation)."""
    reps = representatives(runs)
    lr = _last_results(reps)
    ts = [(g, ensemble_series(g, "d_f")) for g in group_realisations(runs)]
    ts = [(g, s) for g, s in ts if s is not None and np.isfinite(s[1]).any()]
    if not lr and not ts:
        return Skipped("fig05", "no run has agglomerates")
    fig = _Figure("fig05", 2)
    ax = fig.axes[0]
    for run, res in lr:
        tab = res["agglomerates"]
        r, n, span = np.asarray(tab["r_gyr_over_rp"]), np.asarray(tab["n"]), _spanning(tab)
        mk = {"one-way": "x", "two-way": "o"}.get(run.coupling_mode, "s")
        col = _point_colour(run, reps)
        fig.line(ax, run.label, "a", "N", r[~span], n[~span], mk, color=col, ms=4, mfc="none", label=run.label)
        if span.any():
            fig.line(ax, run.label, "a", "N_spanning", r[span], n[span], "*", color=col, ms=7,
                     label=f"{run.label}, box-spanning (not fitted)")
        df, kf = res.get("d_f"), res.get("k_f")
        if df is not None and kf is not None:
            rr = np.array([r[~span].min(), r[~span].max()])
            fig.line(ax, run.label, "a", "fit", rr, kf * rr**df, "-", color=col, lw=1, label=f"d_f = {df:.3f}")
    ax.set_xscale("log"), ax.set_yscale("log")
    ax.set_xlabel("R_gyr / r_p"), ax.set_ylabel("N"), ax.set_title("(a)")
    ax = fig.axes[1]
    for g, (group, (t, y, se, _)) in enumerate(ts):
        ok = np.isfinite(y)
        fig.line(ax, _group_label(group), "b", "d_f", t[ok], y[ok], color=f"C{g}", label=_group_label(group),
                 **_line_style(group[0], ok.sum()))
        if len(group) > 1:
            fig.band(ax, _group_label(group), "b", "d_f", t[ok], y[ok], se[ok], color=f"C{g}")
    ax.set_xlabel("t"), ax.set_ylabel("d_f"), ax.set_title("(b)")
    return fig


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
        fig.bars(ax, run.label, panel, quantity, xs[ok], x[ok], y[ok], w[ok], color=_bar_colour(run, k), alpha=0.8,
                 label=run.label)
    if logx:
        ax.set_xscale("log")


def draw_06(runs):
    """Figure 6: number of agglomerates per (a) log₂ bin of N (at the bin's median N_B; all
    agglomerates), (b) linear bin of R_gyr/r_p (box-spanning agglomerates left out), at the last
    snapshot."""
    lr = _last_results(representatives(runs))
    if not lr:
        return Skipped("fig06", "no run has agglomerates")
    fig = _Figure("fig06", 2)
    _grouped_bars(fig.axes[0], fig, [(r, s["size_bins"]) for r, s in lr], "a", "n_b", "count", True, "count")
    fig.axes[0].set_yscale("log"), fig.axes[0].set_xlabel("N_B"), fig.axes[0].set_ylabel("number of agglomerates")
    _grouped_bars(fig.axes[1], fig, [(r, s["rgyr_bins"]) for r, s in lr], "b", "centre", "count", False, "count")
    fig.axes[1].set_yscale("log"), fig.axes[1].set_xlabel("R_gyr / r_p"), fig.axes[1].set_ylabel("number of agglomerates")
    fig.axes[0].set_title("(a)"), fig.axes[1].set_title("(b)")
    return fig


def draw_07(runs):
    """Figure 7: (a) mean φ per R_gyr/r_p bin (log-linear bars, series mean_phi) with eq. 29 fitted on
    these bin means (fit_binned, as the figure shows them); (b) φ versus R_gyr/r_p (series phi;
    box-spanning agglomerates apart as phi_spanning) with the per-agglomerate eq. 29 fit, whose slope
    is d_f − 3 by construction (φ_i is N_i times a power of R_gyr,i; physics.md §4 [fix])."""
    runs = representatives(runs)
    lr = _last_results(runs)
    if not lr:
        return Skipped("fig07", "no run has agglomerates")
    fig = _Figure("fig07", 2)
    ax = fig.axes[0]
    _grouped_bars(ax, fig, [(r, s["phi_bins"]) for r, s in lr], "a", "centre", "mean", False, "mean_phi")
    for run, res in lr:
        p0b, sb, pb = res.get("phi_0_binned"), res.get("phi_slope_binned"), res.get("phi_bins")
        if p0b is None or sb is None or pb is None:
            continue
        c = np.asarray(pb["centre"], dtype=float)
        sel = (np.asarray(pb["count"]) > 0) & np.isfinite(pb["mean"]) & (np.asarray(pb["mean"]) > 0)
        xx = np.linspace(c[sel].min(), c[sel].max(), 50)
        fig.line(ax, run.label, "a", "fit_binned", xx, p0b * xx**sb, "-", color=_point_colour(run, runs), lw=1,
                 label=f"bin means: slope = {sb:.3f}")
    ax.set_yscale("log"), ax.set_xlabel("R_gyr / r_p"), ax.set_ylabel("φ (bin mean)")
    ax = fig.axes[1]
    for run, res in lr:
        tab = res["agglomerates"]
        r, phi, span = np.asarray(tab["r_gyr_over_rp"]), np.asarray(tab["phi"]), _spanning(tab)
        ok = np.isfinite(phi) & (phi > 0)
        col = _point_colour(run, runs)
        mk = {"one-way": "x"}.get(run.coupling_mode, "o")
        fig.line(ax, run.label, "b", "phi", r[ok & ~span], phi[ok & ~span], mk, color=col, ms=4, mfc="none",
                 label=run.label)
        if (ok & span).any():
            fig.line(ax, run.label, "b", "phi_spanning", r[ok & span], phi[ok & span], "*", color=col, ms=7,
                     label=f"{run.label}, box-spanning (not fitted)")
        p0, sl = res.get("phi_0"), res.get("phi_slope")
        if p0 is not None and sl is not None:
            rr = np.array([r[ok & ~span].min(), r[ok & ~span].max()])
            fig.line(ax, run.label, "b", "fit", rr, p0 * rr**sl, "-", color=col, lw=1,
                     label=f"eq. 29: slope = {sl:.3f} (= d_f − 3)")
    ax.set_xscale("log"), ax.set_yscale("log")
    ax.set_xlabel("R_gyr / r_p"), ax.set_ylabel("φ")
    fig.axes[0].set_title("(a)"), ax.set_title("(b)")
    return fig


def draw_08(runs):
    """Figure 8: (a) V_par (upper) and V_rel (lower) versus t; (b) P = V_rel/V_par (eq. 30)."""
    return _time_series_figure("fig08", runs, [
        ("a", "V_par / V_rel", [("v_par", "V_par", {}), ("v_rel", "V_rel", {})], False),
        ("b", "P", [("penetration", "P", {})], False),
    ])


def draw_09(runs):
    """Figure 9: mean second moment μ (eq. 31) per log₂ bin of N for (a) F = |v − u|, (b) F = S."""
    lr = _last_results(representatives(runs))
    slip = [(r, s["moment_slip_bins"]) for r, s in lr if s.get("moment_slip_bins") is not None]
    strain = [(r, s["moment_strain_bins"]) for r, s in lr if s.get("moment_strain_bins") is not None]
    if not slip and not strain:
        return Skipped("fig09", "no run has the fluid velocity or strain rate at the particles")
    fig = _Figure("fig09", 2)
    for ax, entries, pid, q in ((fig.axes[0], slip, "a", "mu_slip"), (fig.axes[1], strain, "b", "mu_strain")):
        if entries:
            _grouped_bars(ax, fig, entries, pid, "n_b", "mean", True, q)
            ax.axhline(1.0, color="k", lw=0.6)
        else:
            ax.text(0.5, 0.5, "not stored", ha="center", transform=ax.transAxes)
        ax.set_xlabel("N_B"), ax.set_ylabel(f"μ({'|v − u|' if pid == 'a' else 'S'})"), ax.set_title(f"({pid})")
    return fig


def draw_10(runs, n_largest: int = 5):
    """Figure 10: the five largest agglomerates of the two-way run (else the last run given), last
    snapshot, unwrapped, each about its centroid and set side by side along x (largest first),
    coloured by (a) |v − u| and (b) S. The CSV gives, per particle, each coordinate against F
    (series "<field>:x", ":y", ":z"; the scatter's gid names series "<field>")."""
    cands = [r for r in representatives(runs) if r.snapshots]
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
    fig = _Figure("fig10", len(fields), three_d=True)
    for ax, (pid, lbl, q, f) in zip(fig.axes, fields):
        sc = ax.scatter(xs[:, 0], xs[:, 1], xs[:, 2], c=f, cmap="jet", s=12, depthshade=False,
                        gid=artist_gid(run.label, pid, q))
        ax.set_box_aspect((max(np.ptp(xs[:, 0]), 1e-12), max(np.ptp(xs[:, 1]), 1e-12), max(np.ptp(xs[:, 2]), 1e-12)))
        # the colour bar below the axes, where no axis label can reach it; the offsets along x
        # carry no meaning, so no axis has tick labels (the title gives the scale instead)
        fig.fig.colorbar(sc, ax=ax, orientation="horizontal", shrink=0.6, pad=0.02, aspect=30, label=lbl)
        ax.set_title(f"({pid}) {run.label}, t = {snap['t']:g}\n{len(ids)} largest, side by side; "
                     f"largest extent {2 * half.max():.2g}", fontsize=9)
        ax.set_xlabel("x", labelpad=-8), ax.set_ylabel("y", labelpad=-8), ax.set_zlabel("z", labelpad=-8)
        ax.set_xticklabels([]), ax.set_yticklabels([]), ax.set_zticklabels([])
        for j, axis in enumerate("xyz"):
            fig.record(run.label, pid, f"{q}:{axis}", xs[:, j], f)
    return fig


#: Figure name → function drawing it (returns the open figure, or Skipped).
DRAW = {
    "fig01": draw_01, "fig02": draw_02, "fig03": draw_03, "fig04": draw_04, "fig05": draw_05,
    "fig06": draw_06, "fig07": draw_07, "fig08": draw_08, "fig09": draw_09, "fig10": draw_10,
}


def _writer(name, draw):
    """``figure(runs, out_dir, **kw)``: draw ``name`` with ``draw`` and write its PNG and CSV."""
    def figure(runs, out_dir, **kw):
        return _save(draw(runs, **kw), out_dir)

    figure.__name__ = f"figure_{name[3:]}"
    figure.__doc__ = f"Draw {name} (:func:`{draw.__name__}`) and write {name}.png / {name}.csv."
    return figure


#: Figure name → function drawing and writing it (returns the PNG path, or Skipped).
FIGURES = {name: _writer(name, draw) for name, draw in DRAW.items()}
