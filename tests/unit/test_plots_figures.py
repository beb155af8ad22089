"""plot_all on a tiny two-run fixture (one-way and two-way) written here in the run.h5 layout."""
import csv

import h5py
import numpy as np
import pytest

from turbagg.analysis import analyze_snapshot, write_analysis
from turbagg.plots import load_run, plot_all

L = 2 * np.pi
R_P = 0.02


def config_text(mode, case="case2"):
    return (
        f'case = "{case}"\n[fluid]\nn = 16\nnu = 0.001\n[coupling]\nmode = "{mode}"\n'
        f"[particles]\nradius = {R_P}\ndensity = 10.0\n[contact]\nsurface_energy = 0.2\n"
    )


def snapshot_arrays(rng, sizes):
    xs, cs, off = [], [], 0
    for n in sizes:
        x = np.zeros((n, 3))
        for j in range(1, n):
            p = rng.integers(j)
            d = rng.normal(size=3)
            x[j] = x[p] + 2 * R_P * d / np.linalg.norm(d)
            cs.append((p + off, j + off))
        xs.append(x + rng.uniform(0, L, 3))
        off += n
    x = np.mod(np.concatenate([*xs, rng.uniform(0, L, (20, 3))]), L)
    c = np.array(cs, dtype=np.int64)
    n = len(x)
    v = rng.normal(scale=0.4, size=(n, 3))
    return dict(x=x, v=v, omega=rng.normal(size=(n, 3)), radius=np.full(n, R_P), contacts=c,
                u_fluid=v + rng.normal(scale=0.1, size=(n, 3)), strain_rate=rng.uniform(0.5, 2, n))


def write_run(run_dir, mode, seed, spectra_from):
    rng = np.random.default_rng(seed)
    run_dir.mkdir()
    t = np.linspace(0, 2, 21)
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
            sizes = rng.integers(2, 6 + 10 * i, size=8 + 2 * i)
            g = f.create_group(f"snapshots/{i}")
            g.attrs["t"] = ti
            for key, arr in snapshot_arrays(rng, sizes).items():
                g[key] = arr


@pytest.fixture
def two_runs(tmp_path):
    one, two = tmp_path / "oneway", tmp_path / "twoway"
    write_run(one, "one-way", 1, spectra_from=0.0)
    write_run(two, "two-way", 2, spectra_from=0.5)  # no spectrum at t = 0: Figure 2 is skipped
    # the two-way run also has an analysis.h5, the one-way run is analysed from its snapshots
    rec = load_run(two)
    results = []
    with h5py.File(two / "run.h5") as f:
        for name, _t in rec.snapshots:
            g = f["snapshots"][name]
            results.append(analyze_snapshot(g["x"][()], g["radius"][()], g["contacts"][()], L,
                                            v=g["v"][()], u=g["u_fluid"][()], strain_rate=g["strain_rate"][()],
                                            t=g.attrs["t"]))
    write_analysis(two / "analysis.h5", results, names=[n for n, _ in rec.snapshots])
    return one, two


def test_load_run_reads_config_and_index(two_runs):
    rec = load_run(two_runs[1])
    assert rec.coupling_mode == "two-way" and rec.case_name == "case2"
    assert rec.label == "case2 (two-way)" and rec.box_length == pytest.approx(L)
    assert [t for _, t in rec.snapshots] == [0.0, 1.0, 2.0]
    assert rec.analysis is not None and load_run(two_runs[0]).analysis is None


def test_plot_all_writes_what_it_can_and_names_the_rest(two_runs, tmp_path):
    out = tmp_path / "figs"
    written, skipped = plot_all(two_runs, out)
    names = sorted(p.stem for p in written)
    skipped_names = [s[0] for s in skipped]
    assert names == ["fig01", "fig03", "fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10"]
    assert skipped_names == ["fig02"] and "t = 0" in skipped[0][1]
    for p in written:
        assert p.stat().st_size > 5000  # a real PNG, not an empty canvas
        with open(p.with_suffix(".csv")) as fh:
            rows = list(csv.DictReader(fh))
        want = {"fig10": {"case2 (two-way)"}, "fig03": {"one-way", "two-way"}}.get(
            p.stem, {"case2 (one-way)", "case2 (two-way)"})
        assert {r["run"] for r in rows} == want
    # both runs overlaid in the time-series figures, with both coupling modes
    with open(out / "fig04.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["run"] for r in rows} == {"case2 (one-way)", "case2 (two-way)"}
    # N_agg per snapshot: 8, 10, 12 agglomerates were built (two-way from analysis.h5, one-way computed)
    for run in ("case2 (one-way)", "case2 (two-way)"):
        assert [float(r["y"]) for r in rows if r["run"] == run and r["panel"] == "a"] == [8.0, 10.0, 12.0]


def test_figure_skipped_without_data(tmp_path):
    d = tmp_path / "bare"
    d.mkdir()
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = config_text("one-way")
        f.create_group("timeseries")["t"] = np.arange(3.0)
    written, skipped = plot_all([d], tmp_path / "out")
    assert written == []
    assert len(skipped) == 10 and all(reason for _, reason in skipped)


def test_spectrum_figure_when_t0_is_stored(tmp_path):
    from turbagg.plots.figures import figure_02

    write_run(tmp_path / "a", "two-way", 3, spectra_from=0.0)
    write_run(tmp_path / "b", "one-way", 4, spectra_from=0.0)
    runs = [load_run(tmp_path / "a"), load_run(tmp_path / "b")]
    png = figure_02(runs, tmp_path / "out")
    with open(png.with_suffix(".csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert {r["series"] for r in rows if r["panel"] == "a"} == {"t=0", "t=1", "t=2"}
    assert {r["run"] for r in rows if r["panel"] == "b"} == {"case2 (two-way)"}  # as in the paper
