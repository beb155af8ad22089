"""examples/reproduction_series.py on hand-made run folders with known q(t) and e(k)."""
import importlib.util
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "examples" / "reproduction_series.py"


def _load():
    spec = importlib.util.spec_from_file_location("reproduction_series", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
