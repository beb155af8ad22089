"""The example scripts run at a small size, and what they report holds: the spectrum sums to q,
the capture count covers every bond formed, Table 1 over several runs is their mean ± s/√K."""
import csv
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import load_example


def test_fluid_spectrum_example(tmp_path):
    mod = load_example("fluid_spectrum")
    res = mod.main(["--out", str(tmp_path), "--set", "fluid.n=32", "--set", "time.t_end=2", "--average-from", "1"])
    sim = res["sim"]
    assert res["count"] == 3  # t = 1, 1.5, 2
    k, e = sim.spectrum()
    assert e.sum() == pytest.approx(sim.fluid_statistics()["q"], rel=1e-12)  # Σ_k e(k) = q
    rows = list(csv.DictReader(open(tmp_path / "spectrum.csv")))
    kk, ee, cc = (np.array([float(r[c]) for r in rows]) for c in ("k", "e", "compensated"))
    np.testing.assert_allclose(cc[1:], ee[1:] * res["epsilon"] ** (-2 / 3) * kk[1:] ** (5 / 3), rtol=1e-12)
    assert (tmp_path / "spectrum.png").stat().st_size > 10_000 and np.isfinite(res["slope"])


def test_collision_rate_example(tmp_path):
    mod = load_example("collision_rate")
    res = mod.main(["--out", str(tmp_path), "--set", "time.t_end=0.6", "--set", "coupling.mode=one-way",
                    "--set", "fluid.spinup=2", "--early", "0.6"])
    c = res["captures"]
    assert (np.diff(c) >= 0).all() and c[-1] >= res["bonded_end"] > 0  # every bond now was a capture
    sim = res["sim"]
    eps = np.array([float(r["epsilon"]) for r in csv.DictReader(open(tmp_path / "captures.csv"))])
    n, a, nu = 8000, 0.06, sim.cfg.fluid.nu
    beta = np.sqrt(8 * np.pi / 15) * (2 * a) ** 3 * np.sqrt(eps.mean() / nu)
    assert res["saffman_turner"] == pytest.approx(0.5 * n**2 / (2 * np.pi) ** 3 * beta, rel=1e-12)
    assert (tmp_path / "captures.png").stat().st_size > 10_000


def _fluid_run(d: Path, q_level: float):
    """A hand-made hit128-like run: stationary series at known levels from t = 40 on."""
    from turbagg.paper import TABLE1

    d.mkdir()
    t = np.round(np.arange(0, 70.01, 0.1), 10)
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = '[fluid]\nn = 16\n[forcing]\nk_f = 5.0\n[output]\naverage_from = 40.0\n'
        for name, ref in TABLE1.items():
            f[f"timeseries/{name}"] = np.where(t >= 40, ref * q_level, 0.5 * ref) * (1 + 0.01 * np.sin(t))
        for name in ("re_lambda", "re_lambda_q"):
            f[f"timeseries/{name}"] = np.full_like(t, 90.0 * q_level)
        f["timeseries/t"] = t
        st, k = np.arange(0, 70.01, 2.5), np.arange(9, dtype=float)
        f["spectra/t"], f["spectra/k"] = st, k
        f["spectra/e"] = np.outer(np.ones(len(st)), np.exp(-k))


def test_fluid_validation_over_seeds(tmp_path, capsys):
    mod = load_example("fluid_validation")
    levels = (1.0, 1.1, 0.95, 1.2)
    runs = [tmp_path / f"s{i}" for i in range(len(levels))]
    for d, lv in zip(runs, levels):
        _fluid_run(d, lv)
    mod.main([*map(str, runs), "--out", str(tmp_path / "out")])
    rows = list(csv.reader(open(tmp_path / "out" / "fluid_stats_seeds.csv")))
    assert rows[0][:6] == ["quantity", "mean", "se", "min", "max", "table1"] and rows[0][6:] == ["s0", "s1", "s2", "s3"]
    assert rows[1][0] == "q"
    table = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    ref = mod.TABLE1["q"]
    t = np.round(np.arange(0, 70.01, 0.1), 10)
    t = t[t >= 40 - 1e-12]
    per_run = [float(np.mean(ref * lv * (1 + 0.01 * np.sin(t)))) for lv in levels]
    mean, se, lo, hi = table[0, :4]
    assert mean == pytest.approx(np.mean(per_run), rel=1e-12)
    assert se == pytest.approx(np.std(per_run, ddof=1) / 2, rel=1e-9)
    assert (lo, hi) == (pytest.approx(min(per_run)), pytest.approx(max(per_run)))
    np.testing.assert_allclose(table[0, 5:], per_run, rtol=1e-12)
    assert "| q |" in capsys.readouterr().out and (tmp_path / "out" / "fluid_seeds.png").is_file()
    # a later window: t = 55 .. 65 of the same runs
    mod.main([*map(str, runs), "--out", str(tmp_path / "late"), "--since", "55", "--until", "65"])
    late = np.array([[float(v) for v in r[1:]] for r in list(csv.reader(open(tmp_path / "late" / "fluid_stats_seeds.csv")))[1:]])
    t = t[(t >= 55 - 1e-12) & (t <= 65 + 1e-12)]
    np.testing.assert_allclose(late[0, 5:], [np.mean(ref * lv * (1 + 0.01 * np.sin(t))) for lv in levels], rtol=1e-12)
