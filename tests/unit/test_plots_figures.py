"""Figures 1-10 on a two-run fixture (one-way and two-way) written here in the run.h5 layout.

Every figure is checked twice: its artists against its CSV (each data artist carries the gid
"run|panel|series" of its rows), and its plotted numbers against values computed here,
independently of turbagg, from the fixture's construction (agglomerate sizes, unwrapped positions,
velocities) or, for the box-spanning ring, from the per-agglomerate table of the analysis.

Tolerances: CSV values are written with repr and read back exactly, so artists and CSV agree
exactly. Geometry recomputed from the unwrapped construction differs from turbagg's (wrapped, then
unwrapped along contacts) by round-off of a shift by L (|x| ~ L): relative 1e-9 is far above that
(~1e-14) and far below any slip in the definitions (a wrong normalisation or bin is >= 1e-2).
"""
import csv
from collections import defaultdict

import h5py
import numpy as np
import pytest

from turbagg.analysis import analyze_snapshot, write_analysis
from turbagg.plots import DRAW, last_result, load_run, plot_all

L = 2 * np.pi
R_P = 0.02
G = np.sqrt(2 / 5)  # R_gyr = G R_eff, the paper's choice for phi
#: Tree agglomerates built in snapshots 0, 1, 2 (distinct sizes: "the five largest" is unambiguous).
SIZES = ([2, 3, 4, 5, 6, 7, 8, 9], [2, 3, 5, 7, 9, 11, 13, 15, 17, 19], [2, 3, 4, 6, 8, 11, 14, 18, 23, 29, 36, 45])
#: Particles of the ring that closes on itself through the periodic boundary (snapshots 1 and 2).
RING = 157
N_SINGLE = 20
GAMMA, RHO_P = 0.2, 10.0


def config_text(mode, case="case2"):
    return (
        f'name = "{case}"\n[fluid]\nn = 16\nnu = 0.001\n[coupling]\nmode = "{mode}"\n'
        f"[particles]\nradius = {R_P}\ndensity = {RHO_P}\n[contact]\nsurface_energy = {GAMMA}\n"
    )


def snapshot_arrays(rng, sizes, ring):
    """Random branched chains of touching spheres (each sphere touches the previous one, one time in
    five an earlier one, in a direction near its parent's; the unwrapped positions are kept as the
    truth), optionally a ring winding once through the box along x, and free particles; positions
    stored wrapped."""
    xs, cs, members, off = [], [], [], 0
    for n in sizes:
        x = np.zeros((n, 3))
        heading = np.zeros((n, 3))
        heading[0] = rng.normal(size=3)
        for j in range(1, n):
            p = j - 1 if rng.uniform() < 0.8 else rng.integers(j)
            d = heading[p] / np.linalg.norm(heading[p]) + 0.7 * rng.normal(size=3)
            heading[j] = d
            x[j] = x[p] + 2 * R_P * d / np.linalg.norm(d)
            cs.append((p + off, j + off))
        xs.append(x + rng.uniform(0, L, 3))
        members.append(np.arange(off, off + n))
        off += n
    ring_idx = np.zeros(0, dtype=np.int64)
    if ring:
        xs.append(np.c_[np.arange(RING) * L / RING, np.full(RING, 1.0), np.full(RING, 2.0)])
        cs += [(off + k, off + (k + 1) % RING) for k in range(RING)]
        ring_idx = np.arange(off, off + RING)
        off += RING
    x_true = np.concatenate([*xs, rng.uniform(0, L, (N_SINGLE, 3))])
    n = len(x_true)
    v = rng.normal(scale=0.4, size=(n, 3))
    arrays = dict(x=np.mod(x_true, L), v=v, omega=rng.normal(size=(n, 3)), radius=np.full(n, R_P),
                  contacts=np.array(cs, dtype=np.int64), u_fluid=v + rng.normal(scale=0.1, size=(n, 3)),
                  strain_rate=rng.uniform(0.5, 2, n))
    return arrays, dict(x_true=x_true, members=members, ring=ring_idx)


def write_run(run_dir, mode, seed, spectra_from):
    """A run directory; returns the truth of each snapshot (construction and stored arrays)."""
    rng = np.random.default_rng(seed)
    run_dir.mkdir()
    t = np.linspace(0, 2, 21)
    truth = []
    with h5py.File(run_dir / "run.h5", "w") as f:
        f.attrs["config"] = config_text(mode)
        ts = f.create_group("timeseries")
        ts["t"] = t
        ts["q"] = 0.11 + 0.01 * np.sin(t)
        ts["epsilon"] = 0.0135 + 0.001 * np.cos(t)
        ts["momentum_fluid"] = np.zeros((len(t), 3))
        sp = f.create_group("spectra")
        st = np.array([spectra_from, 1.0, 2.0])
        k = np.arange(1, 9, dtype=float)
        sp["t"], sp["k"] = st, k
        sp["e"] = np.outer(np.ones(3), 0.05 * k ** (-5 / 3)) * (1 - 0.1 * st[:, None])
        for i, ti in enumerate([0.0, 1.0, 2.0]):
            arrays, tr = snapshot_arrays(rng, SIZES[i], ring=i > 0)
            g = f.create_group(f"snapshots/{i}")
            g.attrs["t"] = ti
            for key, arr in arrays.items():
                g[key] = arr
            truth.append({**tr, **arrays, "t": ti})
    return truth


def analyse(run_dir):
    """analyze_snapshot of every stored snapshot (the analysis the figures are compared with)."""
    out = []
    with h5py.File(run_dir / "run.h5") as f:
        for name in sorted(f["snapshots"], key=int):
            g = f["snapshots"][name]
            out.append(analyze_snapshot(g["x"][()], g["radius"][()], g["contacts"][()], L, v=g["v"][()],
                                        u=g["u_fluid"][()], strain_rate=g["strain_rate"][()], t=g.attrs["t"]))
    return out


@pytest.fixture
def two_runs(tmp_path):
    one, two = tmp_path / "oneway", tmp_path / "twoway"
    truth = {"case2 (one-way)": write_run(one, "one-way", 1, spectra_from=0.0),
             "case2 (two-way)": write_run(two, "two-way", 2, spectra_from=0.5)}  # no spectrum at t = 0: no Fig. 2
    # the two-way run also has an analysis.h5, the one-way run is analysed from its snapshots
    write_analysis(two / "analysis.h5", analyse(two), names=["0", "1", "2"])
    return one, two, truth


# -- independent measures of the fixture ------------------------------------------------------


def tree_measures(snap):
    """Per tree agglomerate, from the unwrapped construction: N, R_gyr/r_p, phi, and the members."""
    out = []
    for idx in snap["members"]:
        x = snap["x_true"][idx]
        r = np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=1))) / R_P
        out.append((len(idx), r, len(idx) * (G / r) ** 3, idx))
    return out


def population(snap):
    """mean N and R_gyr-bar/r_p (particle-weighted) over the tree agglomerates (the ring, which
    spans the box, left out), and the number of agglomerates."""
    t = tree_measures(snap)
    n = np.array([a[0] for a in t], float)
    r = np.array([a[1] for a in t])
    return n.mean(), np.sum(n * r) / n.sum(), len(t) + (len(snap["ring"]) > 0)


def mu(x, field):
    """eq. 31 directly: N sum r^2 F / (sum r^2 sum F), r about the centroid."""
    r2 = np.sum((x - x.mean(axis=0)) ** 2, axis=1)
    return len(x) * np.sum(r2 * field) / (np.sum(r2) * np.sum(field))


def ad_0(q):
    return 2 * GAMMA / (RHO_P * (2 * np.mean(q) / 3) * 2 * R_P)


# -- reading a figure back --------------------------------------------------------------------


def csv_groups(path):
    out = defaultdict(list)
    with open(path) as fh:
        for r in csv.DictReader(fh):
            out[(r["run"], r["panel"], r["series"])].append((float(r["x"]), float(r["y"])))
    return {k: np.array(v) for k, v in out.items()}


def artists(drawn):
    """{(run, panel, series): (kind, data)} of every artist carrying a gid."""
    out = {}
    for ax in drawn.fig.axes:
        for ln in ax.get_lines():
            if ln.get_gid():
                out[tuple(ln.get_gid().split("|"))] = ("line", np.c_[ln.get_xdata(), ln.get_ydata()])
        bars = defaultdict(list)
        for p in ax.patches:
            if p.get_gid():
                bars[tuple(p.get_gid().split("|"))].append(p.get_height())
        out.update({k: ("bars", np.array(h)) for k, h in bars.items()})
        notes = defaultdict(list)
        for t in ax.texts:
            if t.get_gid():
                notes[tuple(t.get_gid().split("|"))].append((t.xy[0], int(t.get_text().split()[0])))
        out.update({k: ("note", np.array(v, float)) for k, v in notes.items()})
        for c in ax.collections:
            if c.get_gid():
                out[tuple(c.get_gid().split("|"))] = ("scatter", np.asarray(c.get_array()))
    return out


def draw_and_check(name, runs, out_dir):
    """Draw figure ``name``, write it, and check that every artist shows exactly its CSV rows and
    every CSV series is drawn. Returns the CSV groups."""
    drawn = DRAW[name](runs)
    arts = artists(drawn)
    drawn.save(out_dir)
    rows = csv_groups(out_dir / f"{name}.csv")
    assert (out_dir / f"{name}.png").stat().st_size > 5000  # a rendered canvas
    covered = set()
    for key, (kind, data) in arts.items():
        if kind == "scatter":  # Fig. 10: one scatter, its coordinates as series "<field>:x|y|z"
            for axis in "xyz":
                sub = (key[0], key[1], f"{key[2]}:{axis}")
                np.testing.assert_array_equal(rows[sub][:, 1], data)
                covered.add(sub)
            continue
        covered.add(key)
        if kind == "bars":
            np.testing.assert_array_equal(rows[key][:, 1], data)
        else:
            np.testing.assert_array_equal(rows[key], data)
    assert covered == set(rows), f"{name}: CSV series without an artist: {set(rows) - covered}"
    return rows


def runs_of(two_runs):
    return [load_run(two_runs[0]), load_run(two_runs[1])]


LABELS = ("case2 (one-way)", "case2 (two-way)")


# -- tests -------------------------------------------------------------------------------------


def test_load_run_reads_config_and_index(two_runs):
    rec = load_run(two_runs[1])
    assert rec.coupling_mode == "two-way" and rec.case_name == "case2"
    assert rec.label == "case2 (two-way)" and rec.box_length == pytest.approx(L)
    assert [t for _, t in rec.snapshots] == [0.0, 1.0, 2.0]
    assert rec.analysis is not None and load_run(two_runs[0]).analysis is None


def test_plot_all_writes_what_it_can_and_names_the_rest(two_runs, tmp_path):
    written, skipped = plot_all(two_runs[:2], tmp_path / "figs")
    assert sorted(p.stem for p in written) == ["fig01", "fig03", "fig04", "fig05", "fig06", "fig07", "fig08",
                                               "fig09", "fig10"]
    assert [s[0] for s in skipped] == ["fig02"] and "t = 0" in skipped[0][1]


def test_fig01_time_series(two_runs, tmp_path):
    rows = draw_and_check("fig01", runs_of(two_runs), tmp_path)
    t = np.linspace(0, 2, 21)
    for run in LABELS:
        np.testing.assert_array_equal(rows[(run, "a", "q")], np.c_[t, 0.11 + 0.01 * np.sin(t)])
        np.testing.assert_array_equal(rows[(run, "b", "epsilon")], np.c_[t, 0.0135 + 0.001 * np.cos(t)])


def test_fig03_with_and_without_spanning(two_runs, tmp_path):
    rows = draw_and_check("fig03", runs_of(two_runs), tmp_path)
    q = 0.11 + 0.01 * np.sin(np.linspace(0, 2, 21))
    analysis = {run: analyse(d)[-1] for run, d in zip(LABELS, two_runs[:2])}
    for run, mode in zip(LABELS, ("one-way", "two-way")):
        last = two_runs[2][run][-1]
        mean_n, rgyr, n_agg = population(last)
        n_all = np.array([a[0] for a in tree_measures(last)] + [RING], float)
        ring_r = analysis[run]["agglomerates"]["r_gyr_over_rp"][0]  # the ring is the largest: id 0
        r_all = np.array([a[1] for a in tree_measures(last)] + [ring_r])
        x = ad_0(q)
        assert rows[(mode, "a", "mean_n")] == pytest.approx(np.array([[x, mean_n]]), rel=1e-9)
        assert rows[(mode, "a", "mean_n_all")] == pytest.approx(np.array([[x, n_all.mean()]]), rel=1e-9)
        assert rows[(mode, "b", "rgyr_weighted")] == pytest.approx(np.array([[x, rgyr]]), rel=1e-9)
        assert rows[(mode, "b", "rgyr_weighted_all")] == pytest.approx(
            np.array([[x, np.sum(n_all * r_all) / n_all.sum()]]), rel=1e-9)
        for panel in "ab":
            assert rows[(mode, panel, "n_spanning")].tolist() == [[pytest.approx(x), 1.0]]
        # the spanning ring dominates the "all" measures: leaving it out must matter here
        assert n_all.mean() > 1.5 * mean_n


def test_fig04_time_series_from_analysis_and_from_snapshots(two_runs, tmp_path):
    """The two-way run's series come from analysis.h5, the one-way run's are computed."""
    rows = draw_and_check("fig04", runs_of(two_runs), tmp_path)
    for run in LABELS:
        pops = [population(s) for s in two_runs[2][run]]
        t = [0.0, 1.0, 2.0]
        assert rows[(run, "a", "n_agglomerates")].tolist() == [[ti, p[2]] for ti, p in zip(t, pops)]
        assert [p[2] for p in pops] == [8, 11, 13]
        assert rows[(run, "a", "n_spanning")].tolist() == [[0.0, 0.0], [1.0, 1.0], [2.0, 1.0]]
        assert rows[(run, "b", "mean_n")][:, 1] == pytest.approx([p[0] for p in pops], rel=1e-9)
        assert rows[(run, "c", "rgyr_weighted")][:, 1] == pytest.approx([p[1] for p in pops], rel=1e-9)
        mean_all = [(sum(SIZES[i]) + RING * (i > 0)) / (len(SIZES[i]) + (i > 0)) for i in range(3)]
        assert rows[(run, "b", "mean_n_all")][:, 1] == pytest.approx(mean_all, rel=1e-12)
        # R-bar with the ring: the ring's R_gyr (tree-dependent, not meaningful) from the analysis
        res = analyse(two_runs[0] if run == LABELS[0] else two_runs[1])
        for i in (1, 2):
            tm = tree_measures(two_runs[2][run][i])
            n = np.array([a[0] for a in tm] + [RING], float)
            r = np.array([a[1] for a in tm] + [res[i]["agglomerates"]["r_gyr_over_rp"][0]])
            assert rows[(run, "c", "rgyr_weighted_all")][i, 1] == pytest.approx(np.sum(n * r) / n.sum(), rel=1e-9)


def test_fig05_sizes_against_radii_and_fits(two_runs, tmp_path):
    rows = draw_and_check("fig05", runs_of(two_runs), tmp_path)
    for run in LABELS:
        tm = tree_measures(two_runs[2][run][-1])
        want = sorted((a[1], a[0]) for a in tm)
        got = sorted(map(tuple, rows[(run, "a", "N")]))
        assert [g[1] for g in got] == [w[1] for w in want]
        assert [g[0] for g in got] == pytest.approx([w[0] for w in want], rel=1e-9)
        assert rows[(run, "a", "N_spanning")][:, 1].tolist() == [RING]  # drawn apart, not fitted
        d_f = np.polyfit(np.log([a[1] for a in tm]), np.log([a[0] for a in tm]), 1)[0]
        (x0, y0), (x1, y1) = rows[(run, "a", "fit")]
        assert np.log(y1 / y0) / np.log(x1 / x0) == pytest.approx(d_f, rel=1e-9)
        d_f_t = [np.polyfit(np.log([a[1] for a in tree_measures(s)]), np.log([a[0] for a in tree_measures(s)]), 1)[0]
                 for s in two_runs[2][run]]
        assert rows[(run, "b", "d_f")][:, 1] == pytest.approx(d_f_t, rel=1e-9)


def test_fig06_bin_counts(two_runs, tmp_path):
    rows = draw_and_check("fig06", runs_of(two_runs), tmp_path)
    for run in LABELS:
        tm = tree_measures(two_runs[2][run][-1])
        n_all = np.array([a[0] for a in tm] + [RING])
        b = np.floor(np.log2(n_all)).astype(int)  # 2^b <= N < 2^(b+1)
        want = [[float(np.median(n_all[b == k])), float(np.sum(b == k))] for k in np.unique(b)]
        assert rows[(run, "a", "count")].tolist() == want
        rb = np.floor([a[1] for a in tm]).astype(int)  # the ring (no R_gyr) is left out
        assert rows[(run, "b", "count")].tolist() == [[k + 0.5, float(np.sum(rb == k))] for k in np.unique(rb)]


def test_fig07_phi_bins_and_both_eq29_fits(two_runs, tmp_path):
    rows = draw_and_check("fig07", runs_of(two_runs), tmp_path)
    for run in LABELS:
        tm = tree_measures(two_runs[2][run][-1])
        r = np.array([a[1] for a in tm])
        phi = np.array([a[2] for a in tm])
        rb = np.floor(r).astype(int)
        centre = np.unique(rb) + 0.5
        mean = np.array([phi[rb == k].mean() for k in np.unique(rb)])
        got = rows[(run, "a", "mean_phi")]
        assert got[:, 0].tolist() == centre.tolist()
        assert got[:, 1] == pytest.approx(mean, rel=1e-9)
        # eq. 29 on the bin means: the drawn curve is p0 x^s with s the least-squares slope over the bars
        s_binned = np.polyfit(np.log(centre), np.log(mean), 1)[0]
        fx, fy = rows[(run, "a", "fit_binned")].T
        assert np.log(fy[-1] / fy[0]) / np.log(fx[-1] / fx[0]) == pytest.approx(s_binned, rel=1e-9)
        assert (fx[0], fx[-1]) == (centre[0], centre[-1])
        # per agglomerate: phi points, and a slope of d_f - 3 (to round-off: it restates eq. 28)
        assert sorted(rows[(run, "b", "phi")][:, 1]) == pytest.approx(sorted(phi), rel=1e-9)
        d_f = np.polyfit(np.log(r), np.log([a[0] for a in tm]), 1)[0]
        (x0, y0), (x1, y1) = rows[(run, "b", "fit")]
        assert np.log(y1 / y0) / np.log(x1 / x0) == pytest.approx(d_f - 3, abs=1e-9)
        assert abs(s_binned - (d_f - 3)) > 1e-3  # the binned fit is not the same number
        assert (run, "b", "phi_spanning") in rows


def test_fig08_velocity_means(two_runs, tmp_path):
    rows = draw_and_check("fig08", runs_of(two_runs), tmp_path)
    for run in LABELS:
        vp, vr = [], []
        for s in two_runs[2][run]:
            inside = np.unique(s["contacts"])  # particles in agglomerates; the free ones are excluded
            vp.append(np.mean(np.linalg.norm(s["v"][inside], axis=1)))
            vr.append(np.mean(np.linalg.norm(s["v"][inside] - s["u_fluid"][inside], axis=1)))
        assert rows[(run, "a", "v_par")][:, 1] == pytest.approx(vp, rel=1e-12)
        assert rows[(run, "a", "v_rel")][:, 1] == pytest.approx(vr, rel=1e-12)
        assert rows[(run, "b", "penetration")][:, 1] == pytest.approx(np.array(vr) / vp, rel=1e-12)


def test_fig09_second_moment_bins(two_runs, tmp_path):
    rows = draw_and_check("fig09", runs_of(two_runs), tmp_path)
    for run, d in zip(LABELS, two_runs[:2]):
        s = two_runs[2][run][-1]
        slip = np.linalg.norm(s["v"] - s["u_fluid"], axis=1)
        tm = tree_measures(s)
        ring = analyse(d)[-1]["agglomerates"]  # the ring's mu rests on its unwrapping: from the analysis
        for field, series_name, ring_mu in ((slip, "mu_slip", ring["mu_slip"][0]),
                                            (s["strain_rate"], "mu_strain", ring["mu_strain"][0])):
            n = np.array([a[0] for a in tm] + [RING])
            m = np.array([mu(s["x_true"][a[3]], field[a[3]]) for a in tm] + [ring_mu])
            b = np.floor(np.log2(n)).astype(int)
            want = [[float(np.median(n[b == k])), m[b == k].mean()] for k in np.unique(b)]
            panel = "a" if series_name == "mu_slip" else "b"
            assert rows[(run, panel, series_name)] == pytest.approx(np.array(want), rel=1e-9)


def test_fig10_largest_agglomerates_of_the_two_way_run(two_runs, tmp_path):
    rows = draw_and_check("fig10", runs_of(two_runs), tmp_path)
    run = LABELS[1]
    assert {k[0] for k in rows} == {run}
    s = two_runs[2][run][-1]
    tm = sorted(tree_measures(s), key=lambda a: -a[0])[:4]  # with the ring: the five largest
    sel = np.sort(np.concatenate([a[3] for a in tm] + [s["ring"]]))
    slip = np.linalg.norm(s["v"] - s["u_fluid"], axis=1)
    assert rows[(run, "a", "slip:x")][:, 1] == pytest.approx(slip[sel], rel=1e-12)
    assert rows[(run, "b", "strain_rate:y")][:, 1].tolist() == s["strain_rate"][sel].tolist()
    # y and z about each agglomerate's centroid, from the construction (the ring lies on y = 1, z = 2)
    rel = np.zeros((len(s["x"]), 3))
    for a in tm:
        rel[a[3]] = s["x_true"][a[3]] - s["x_true"][a[3]].mean(axis=0)
    for j, axis in ((1, "y"), (2, "z")):
        assert rows[(run, "a", f"slip:{axis}")][:, 0] == pytest.approx(rel[sel, j], abs=1e-12)


def test_figure_skipped_without_data(tmp_path):
    d = tmp_path / "bare"
    d.mkdir()
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = config_text("one-way")
        f.create_group("timeseries")["t"] = np.arange(3.0)
    written, skipped = plot_all([d], tmp_path / "out")
    assert written == []
    assert len(skipped) == 10 and all(reason for _, reason in skipped)


def test_fig02_spectra_when_t0_is_stored(tmp_path):
    write_run(tmp_path / "a", "two-way", 3, spectra_from=0.0)
    write_run(tmp_path / "b", "one-way", 4, spectra_from=0.0)
    runs = [load_run(tmp_path / "a"), load_run(tmp_path / "b")]
    rows = draw_and_check("fig02", runs, tmp_path / "out")
    k = np.arange(1, 9, dtype=float)
    for ti in (0.0, 1.0, 2.0):
        np.testing.assert_array_equal(rows[("case2 (two-way)", "a", f"t={ti:g}")],
                                      np.c_[k, 0.05 * k ** (-5 / 3) * (1 - 0.1 * ti)])
    assert {key[0] for key in rows if key[1] == "b"} == {"case2 (two-way)"}  # as in the paper
    np.testing.assert_array_equal(rows[("case2 (two-way)", "b", "t=2")], np.c_[k, 0.05 * k ** (-5 / 3) * 0.8])


def test_files_from_before_the_spanning_split_are_not_misread(two_runs, tmp_path):
    """A run.h5 whose timeseries have mean_n but no mean_n_all, and an analysis.h5 of format
    version 1, hold mean_n and rgyr_weighted over all agglomerates: they are shown as the *_all
    series, and the measures without box-spanning agglomerates are computed from the snapshots."""
    one, two, truth = two_runs
    with h5py.File(one / "run.h5", "a") as f:
        ts = f["timeseries"]
        ts["mean_n"] = np.full(21, 999.0)  # an old run's sampled series (over all agglomerates)
        ts["rgyr_weighted"] = np.full(21, 555.0)
    with h5py.File(two / "analysis.h5", "a") as f:  # as version 1 wrote it: the *_all values, unsuffixed
        f.attrs["format_version"] = 1
        for k in ("mean_n", "rgyr_weighted", "rgyr_eq27"):
            old = f[f"timeseries/{k}_all"][()]
            del f[f"timeseries/{k}_all"], f[f"timeseries/{k}"]
            f[f"timeseries/{k}"] = old
    rows = draw_and_check("fig04", runs_of(two_runs), tmp_path)
    mean_all = [(sum(SIZES[i]) + RING * (i > 0)) / (len(SIZES[i]) + (i > 0)) for i in range(3)]
    for run in LABELS:
        pops = [population(s) for s in truth[run]]
        assert rows[(run, "b", "mean_n")][:, 1] == pytest.approx([p[0] for p in pops], rel=1e-9)
        assert rows[(run, "c", "rgyr_weighted")][:, 1] == pytest.approx([p[1] for p in pops], rel=1e-9)
    assert set(rows[(LABELS[0], "b", "mean_n_all")][:, 1]) == {999.0}
    assert set(rows[(LABELS[0], "c", "rgyr_weighted_all")][:, 1]) == {555.0}
    assert rows[(LABELS[1], "b", "mean_n_all")][:, 1] == pytest.approx(mean_all, rel=1e-12)
    rows3 = draw_and_check("fig03", runs_of(two_runs), tmp_path / "3")
    for mode, run in zip(("one-way", "two-way"), LABELS):
        assert rows3[(mode, "a", "mean_n")][0, 1] == pytest.approx(population(truth[run][-1])[0], rel=1e-9)


def test_realisations_of_one_case_are_drawn_as_mean_and_standard_error(tmp_path):
    """Two realisations of the two-way case (same config, other snapshots, q and e(k) scaled by
    1.1 and 1.2 in the second): Figs. 1 and 2 draw the mean with a ±1 SE band, Fig. 3 the mean
    Ad_0 and measures with SE error bars, the snapshot figures the first realisation, named."""
    from turbagg.analysis import estimate
    from turbagg.plots.load import group_realisations

    a, b = tmp_path / "r1", tmp_path / "r2"
    write_run(a, "two-way", 2, spectra_from=0.0)
    write_run(b, "two-way", 3, spectra_from=0.0)
    with h5py.File(b / "run.h5", "a") as f:
        f["timeseries/q"][...] = 1.1 * f["timeseries/q"][()]
        f["spectra/e"][...] = 1.2 * f["spectra/e"][()]
    runs = [load_run(a), load_run(b)]
    assert len(group_realisations(runs)) == 1
    label = "case2 (two-way), mean of 2"
    t = np.linspace(0, 2, 21)
    q = 0.11 + 0.01 * np.sin(t)
    rows = csv_groups(DRAW["fig01"](runs).save(tmp_path / "f") and tmp_path / "f" / "fig01.csv")
    np.testing.assert_allclose(rows[(label, "a", "q")][:, 1], 1.05 * q, rtol=1e-14)
    np.testing.assert_allclose(rows[(label, "a", "q_se")][:, 1], 0.05 * q, rtol=1e-12)  # |a − b| / 2
    drawn = DRAW["fig02"](runs)
    band = next(c for c in drawn.axes[1].collections if c.get_gid() == f"{label}|b|t=2_se")
    lo, hi = band.get_paths()[0].vertices[:, 1].min(), band.get_paths()[0].vertices[:, 1].max()
    e = 0.05 * np.arange(1, 9, dtype=float) ** (-5 / 3) * 0.8  # e(k) at t = 2
    assert lo == pytest.approx(1.0 * e.min()) and hi == pytest.approx(1.2 * e.max())
    drawn.save(tmp_path / "f")
    rows = csv_groups(DRAW["fig03"](runs).save(tmp_path / "f") and tmp_path / "f" / "fig03.csv")
    rgyr = estimate([last_result(r)["rgyr_weighted"] for r in runs])  # the chains' shapes differ
    x = np.mean([ad_0(q), ad_0(1.1 * q)])
    assert rows[("two-way", "b", "rgyr_weighted")] == pytest.approx(np.array([[x, rgyr.mean]]), rel=1e-12)
    assert rows[("two-way", "b", "rgyr_weighted_se")] == pytest.approx(np.array([[x, rgyr.se]]), rel=1e-12)
    assert rgyr.se > 0
    rows = csv_groups(DRAW["fig05"](runs).save(tmp_path / "f") and tmp_path / "f" / "fig05.csv")
    assert {k[0] for k in rows if k[1] == "a"} == {"case2 (two-way), realisation 1 of 2"}
    assert (label, "b", "d_f_se") in rows


def test_realisations_are_told_apart_by_physics_only(tmp_path):
    """A realisation resumed to a later t_end, with other output intervals, from another
    spin-up checkpoint and seed, is still a realisation of its case; a run from a random field
    or with another radius is another case."""
    from turbagg.plots.load import group_realisations

    def rec(extra_fluid="", extra=""):
        d = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        d.mkdir()
        text = config_text("two-way").replace("[fluid]\n", f"[fluid]\n{extra_fluid}") + extra
        with h5py.File(d / "run.h5", "w") as f:
            f.attrs["config"] = text
        return load_run(d)

    a = rec('init = "runs/a/checkpoint.h5"\nseed = 1\n', "[time]\nt_end = 87.5\n[output]\ninterval = 0.5\n")
    b = rec('init = "runs/seed-2/a/checkpoint.h5"\nseed = 2\n', "[time]\nt_end = 100.0\n[output]\ninterval = 0.1\n")
    c = rec('init = "random"\nseed = 3\n', "[time]\nt_end = 87.5\n")
    d = rec('init = "runs/a/checkpoint.h5"\n', "[time]\nt_end = 87.5\n")
    d.config["particles"]["radius"] = 2 * R_P
    groups = group_realisations([a, b, c, d])
    assert [len(g) for g in groups] == [2, 1, 1] and [r.run_dir for r in groups[0]] == [a.run_dir, b.run_dir]
    # the four share a name and coupling: each case's label names what sets it apart
    assert [g[0].variant for g in groups] == [
        f"fluid.init=<checkpoint>, particles.radius={R_P}", f"fluid.init=random, particles.radius={R_P}",
        f"fluid.init=<checkpoint>, particles.radius={2 * R_P}"]


def test_a_key_missing_from_an_older_config_counts_as_its_default(tmp_path):
    """A run written before a config key existed ran with its default: it is a realisation of a
    run that states the default, and not of one that sets another value."""
    from turbagg.config import CouplingConfig
    from turbagg.plots.load import group_realisations

    default = CouplingConfig().initial_velocity
    other = next(v for v in ("fluid", "rest") if v != default)

    def rec(name, coupling_extra):
        d = tmp_path / name
        d.mkdir()
        text = config_text("two-way").replace("[coupling]\n", f"[coupling]\n{coupling_extra}")
        with h5py.File(d / "run.h5", "w") as f:
            f.attrs["config"] = text
        return load_run(d)

    old, stated, changed = rec("old", ""), rec("stated", f'initial_velocity = "{default}"\n'), \
        rec("changed", f'initial_velocity = "{other}"\n')
    groups = group_realisations([old, stated, changed])
    assert [[r.run_dir.name for r in g] for g in groups] == [["old", "stated"], ["changed"]]
    assert [g[0].label for g in groups] == [f"case2 (two-way), coupling.initial_velocity={default}",
                                            f"case2 (two-way), coupling.initial_velocity={other}"]


def test_cases_of_one_name_differing_in_n_c_are_drawn_apart(tmp_path):
    """Two realisations at n_c = 10 and one at n_c = 20 of the two-way case 2 (a collision-step
    study): Fig. 1 draws two curves, a mean of 2 and a single run, each labelled with its n_c."""
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d, seed in ((a, 2), (b, 3), (c, 4)):
        write_run(d, "two-way", seed, spectra_from=0.0)
    with h5py.File(c / "run.h5", "a") as f:
        f.attrs["config"] = config_text("two-way") + "[time]\ncollision_substeps = 20\n"
        f["timeseries/q"][...] = 2.0 * f["timeseries/q"][()]
    with h5py.File(a / "run.h5", "a") as f:
        f.attrs["config"] = config_text("two-way") + "[time]\ncollision_substeps = 10\n"
    with h5py.File(b / "run.h5", "a") as f:
        f.attrs["config"] = config_text("two-way") + "[time]\ncollision_substeps = 10\n"
    DRAW["fig01"]([load_run(d) for d in (a, b, c)]).save(tmp_path / "f")
    rows = csv_groups(tmp_path / "f" / "fig01.csv")
    q = 0.11 + 0.01 * np.sin(np.linspace(0, 2, 21))
    ten, twenty = ("case2 (two-way), time.collision_substeps=10, mean of 2",
                   "case2 (two-way), time.collision_substeps=20")
    np.testing.assert_allclose(rows[(ten, "a", "q")][:, 1], q, rtol=1e-14)
    np.testing.assert_allclose(rows[(twenty, "a", "q")][:, 1], 2.0 * q, rtol=1e-14)
