"""examples/reproduction_series.py on hand-made run folders with known q(t) and e(k)."""
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import load_example


def _load():
    return load_example("reproduction_series")


def _run(root, name, q, e_scale, radius=0.05, gamma=0.5, mode="two-way", finished=True):
    d = root / name
    d.mkdir()
    t = np.arange(0, 88.0, 0.5)
    k = np.arange(17, dtype=float)
    config = (f'[fluid]\nn = 48\n[particles]\nradius = {radius}\ndensity = 10.0\n'
              f'[contact]\nsurface_energy = {gamma}\n[coupling]\nmode = "{mode}"\n')
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = config
        f["timeseries/t"] = t
        f["timeseries/q"] = q(t)
        f["timeseries/drag_dissipation"] = 0.1 * q(t)
        f["timeseries/power_in"] = np.full_like(t, 0.015)
        f["timeseries/epsilon"] = 0.15 * q(t)
        ts = np.array([0.0, 87.5])
        f["spectra/t"] = ts
        f["spectra/k"] = k
        f["spectra/e"] = np.outer(np.ones(2), e_scale * np.exp(-k / 4)).ravel()
    (d / "summary.json").write_text(json.dumps({"finished": finished}))
    return d


def test_spectra_ratios_against_the_particle_free_run(tmp_path, capsys):
    mod = _load()
    _run(tmp_path, "case2-one-way", lambda t: 0.1 + 0 * t, 1.0, mode="one-way")
    # q = 0.09 until t = 62.5, 0.08 after: whole-run and late means differ
    _run(tmp_path, "case1-two-way", lambda t: np.where(t < 62.5, 0.09, 0.08), 0.9)
    _run(tmp_path, "case5-two-way", lambda t: 0.085 + 0 * t, 0.8, gamma=0.0)
    _run(tmp_path, "case3-two-way", lambda t: 0.1 + 0 * t, 1.0, finished=False)
    rows, missing = mod.spectra(tmp_path)
    assert "case3-two-way" in missing and "case7-two-way" in missing
    r = rows[0]
    assert r["cases"] == "1 / 5"
    assert r["q_adhesive"] == pytest.approx(0.8)  # q(87.5) / q_ref
    t = np.arange(0, 88.0, 0.5)
    sel = (t >= 12.5) & (t <= 87.5)
    assert r["q_run_adhesive"] == pytest.approx(np.where(t[sel] < 62.5, 0.9, 0.8).mean())
    assert r["q_late_adhesive"] == pytest.approx(0.8)
    assert r["q_no_adhesion"] == pytest.approx(0.85)
    assert r["drag_share_no_adhesion"] == pytest.approx(0.0085 / 0.015)
    assert r["eps_run_no_adhesion"] == pytest.approx(0.85)
    assert r["max_rel_diff_e"] == pytest.approx(0.9 / 0.8 - 1)  # e ratio is 9/8 at every k
    assert "q_adhesive" not in rows[2]  # case 3 unfinished: no entry
    mod.main(["spectra", str(tmp_path), "--csv", str(tmp_path / "s.csv")])
    assert "| 1 / 5 |" in capsys.readouterr().out
    assert (tmp_path / "s.csv").read_text().startswith("cases,")


def test_phi_slopes_from_figure_csvs(tmp_path, capsys):
    """``phi``: d_f − 3 from Fig. 5a's fit line, the eq. 29 slope from Fig. 7b's, and the fit on
    Fig. 7a's bin means, on CSVs with known slopes (exact power laws: the fits return them to
    round-off, 1e-12)."""
    mod = _load()
    rows5 = ["run,panel,series,x,y"]
    rows7 = ["run,panel,series,x,y"]
    for run, d_f, s_bins in (("a (one-way)", 2.1, -0.75), ("b (two-way)", 1.9, -0.95)):
        rows5 += [f"{run},a,N,1.0,2.0", f"{run},a,fit,1.0,{2.0!r}", f"{run},a,fit,20.0,{2.0 * 20.0 ** d_f!r}"]
        centre = np.arange(8) + 0.5
        rows7 += [f"{run},a,mean_phi,{float(c)!r},{float(0.6 * c ** s_bins)!r}" for c in centre]
        rows7 += [f"{run},a,fit_binned,0.5,1.0", f"{run},b,phi,1.0,0.3"]
        rows7 += [f"{run},b,fit,1.0,{0.25!r}", f"{run},b,fit,20.0,{0.25 * 20.0 ** (d_f - 3)!r}"]
    (tmp_path / "fig05.csv").write_text("\n".join(rows5) + "\n")
    (tmp_path / "fig07.csv").write_text("\n".join(rows7) + "\n")
    rows, missing = mod.phi(tmp_path)
    assert missing == []
    for r, d_f, s_bins in zip(rows, (2.1, 1.9), (-0.75, -0.95)):
        assert r["d_f_minus_3"] == pytest.approx(d_f - 3, abs=1e-12)
        assert r["phi_slope"] == pytest.approx(d_f - 3, abs=1e-12)
        assert r["phi_slope_binned"] == pytest.approx(s_bins, abs=1e-12) and r["bins"] == 8
    mod.main(["phi", str(tmp_path)])
    assert "| a (one-way) | 1 | -0.9 |" in capsys.readouterr().out


def test_sweep_reports_measures_with_and_without_spanning(tmp_path):
    """``sweep`` on a finished run whose last snapshot holds two chains and a ring that winds
    through the box: mean N and R̄_gyr/r_p without and with the ring, and its count."""
    mod = _load()
    d = tmp_path / "case9-two-way"
    d.mkdir()
    L, r = 2 * np.pi, 0.02
    m = int(round(L / (2 * r)))
    x = np.concatenate([np.c_[np.arange(2) * 2 * r + 1.0, [1.0, 1.0], [1.0, 1.0]],
                        np.c_[np.arange(4) * 2 * r + 1.0, [2.0] * 4, [2.0] * 4],
                        np.c_[np.arange(m) * L / m, [4.0] * m, [4.0] * m]])
    c = np.array([(0, 1), (2, 3), (3, 4), (4, 5)] + [(6 + k, 6 + (k + 1) % m) for k in range(m)])
    config = ('[fluid]\nn = 48\n[particles]\nradius = 0.02\ndensity = 10.0\n'
              '[contact]\nsurface_energy = 0.1\n[coupling]\nmode = "two-way"\n')
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = config
        f["timeseries/t"] = np.array([0.0, 1.0])
        f["timeseries/q"] = np.array([0.1, 0.1])
        g = f.create_group("snapshots/000000")
        g.attrs["t"] = 1.0
        g["x"], g["radius"], g["contacts"] = x, np.full(len(x), r), c
    (d / "summary.json").write_text(json.dumps({"finished": True}))
    rows, missing = mod.sweep(tmp_path)
    (row,) = rows
    assert row["n_spanning"] == 1 and row["n_agglomerates"] == 3
    assert row["mean_n"] == pytest.approx(3.0) and row["mean_n_all"] == pytest.approx((2 + 4 + m) / 3)
    # straight chains: R_gyr / r_p = ((N² − 1)/3)^½; weighted by N over the two chains
    assert row["rgyr_weighted"] == pytest.approx((2 * 1.0 + 4 * np.sqrt(5)) / 6, rel=1e-9)
    assert row["rgyr_weighted_all"] > row["rgyr_weighted"]


def test_spectra_over_realisations_mean_standard_error_and_verdicts(tmp_path, capsys):
    """Three realisations (the folder and seed-2, seed-3) with known q ratios: each entry is their
    mean ± s/√3, the CSV carries mean, _se and _n, and the claims are judged in SE units."""
    mod = _load()
    ratios = {"1": (0.95, 0.96, 0.97), "4": (0.80, 0.84, 0.82), "8": (0.90, 0.86, 0.91)}
    roots = [tmp_path, tmp_path / "seed-2", tmp_path / "seed-3"]
    for i, root in enumerate(roots):
        root.mkdir(exist_ok=True)
        _run(root, "case2-one-way", lambda t: 0.1 + 0 * t, 1.0, mode="one-way")
        for c, r in ratios.items():
            _run(root, f"case{c}-two-way", lambda t, r=r[i]: 0.1 * r + 0 * t, 1.0, gamma=0.0 if c == "8" else 0.5)
    tables, missing = mod.tables_of("spectra", tmp_path)
    assert len(tables) == 3
    from turbagg.analysis import ensemble_rows

    rows = {r["cases"]: r for r in ensemble_rows(tables, "cases")}
    for cases, c, tag in (("1 / 5", "1", "adhesive"), ("4 / 8", "4", "adhesive"), ("4 / 8", "8", "no_adhesion")):
        e = rows[cases][f"q_run_{tag}"]
        assert e.n == 3 and rows[cases]["k"] == 3
        assert e.mean == pytest.approx(np.mean(ratios[c]), rel=1e-12)
        assert e.se == pytest.approx(np.std(ratios[c], ddof=1) / np.sqrt(3), rel=1e-9)
    judged = mod.claims("spectra", tables)
    grows = next(j for j in judged if j["claim"].startswith("q_run_adhesive"))
    d = np.subtract(ratios["4"], ratios["1"])  # paired: −0.15, −0.12, −0.15
    assert grows["difference"].mean == pytest.approx(d.mean(), rel=1e-12)
    assert grows["verdict"].word == "reproduced"
    assert grows["verdict"].z == pytest.approx(-d.mean() / (np.std(d, ddof=1) / np.sqrt(3)), rel=1e-9)
    more = next(j for j in judged if "adhesion attenuates more" in j["claim"])
    d = np.subtract(ratios["4"], ratios["8"])  # −0.10, −0.02, −0.09: 2.8 SE
    assert more["verdict"].z == pytest.approx(-d.mean() / (np.std(d, ddof=1) / np.sqrt(3)), rel=1e-9)
    assert more["verdict"].word == "reproduced"
    least = next(j for j in judged if "q_run adhesive − 1" in j["claim"])
    d = np.subtract(ratios["1"], 1.0)  # −0.05, −0.04, −0.03
    assert least["verdict"].z == pytest.approx(-d.mean() / (np.std(d, ddof=1) / np.sqrt(3)), rel=1e-9)
    # the drag share of these runs is 0.1 q / 0.015, so it falls with St_K here: contradicted
    share = next(j for j in judged if j["claim"].startswith("drag_share_adhesive"))
    d = np.subtract(ratios["4"], ratios["1"]) * 0.1 * 0.1 / 0.015
    assert share["difference"].mean == pytest.approx(d.mean(), rel=1e-9)
    assert share["verdict"].word == "contradicted"
    mod.main(["spectra", str(tmp_path), "--csv", str(tmp_path / "s.csv")])
    out = capsys.readouterr().out
    assert "3 realisation(s)" in out and "reproduced (+" in out
    import csv

    row = next(r for r in csv.DictReader(open(tmp_path / "s.csv")) if r["cases"] == "4 / 8")
    assert float(row["q_run_adhesive"]) == pytest.approx(0.82)
    assert float(row["q_run_adhesive_se"]) == pytest.approx(np.std(ratios["4"], ddof=1) / np.sqrt(3))
    assert row["q_run_adhesive_n"] == "3"
