"""examples/reproduction_table.py on hand-made analysed runs of three realisations with known
values: mean ± standard error per coupling, the paired difference and the verdict in SE units."""
import json
from pathlib import Path

import numpy as np
import pytest

from turbagg.analysis import write_analysis

from conftest import load_example


def _load():
    return load_example("reproduction_table")


def _analysed(d: Path, d_f: float, v_rel_last: float, mu_s: float):
    """Two analysed snapshots: agglomerates from t = 1 on, V_rel 0.2 → v_rel_last."""
    d.mkdir(parents=True)
    (d / "config.toml").write_text("[particles]\nradius = 0.05\n")
    (d / "summary.json").write_text(json.dumps({"finished": True}))
    bins = {"count": np.array([3, 1]), "mean": np.array([0.9, mu_s]), "n_b": np.array([4.0, 40.0])}
    res = [{"t": t, "n_agglomerates": n, "v_par": 0.4, "v_rel": v, "penetration": v / 0.4, "d_f": d_f,
            "mean_n": 10.0 * d_f, "max_n": 100.0, "moment_strain_bins": bins,
            "agglomerates": {}, "largest": [], "agglomerate_id": []}
           for t, n, v in ((1.0, 5, 0.2), (2.0, 3, v_rel_last))]
    write_analysis(d / "analysis.h5", res)


ONE = {"d_f": (2.0, 2.1, 2.05), "v_rel_last": (0.2, 0.21, 0.19), "mu_s": (1.0, 0.9, 1.1)}
TWO = {"d_f": (2.2, 2.25, 2.3), "v_rel_last": (0.1, 0.12, 0.11), "mu_s": (1.2, 1.0, 1.3)}


def test_table_over_three_realisations(tmp_path, capsys):
    mod = _load()
    for i, root in enumerate((tmp_path, tmp_path / "seed-2", tmp_path / "seed-3")):
        for mode, vals in (("one-way", ONE), ("two-way", TWO)):
            _analysed(root / f"case2-{mode}", vals["d_f"][i], vals["v_rel_last"][i], vals["mu_s"][i])
    (tmp_path / "seed-4" / "case2-one-way").mkdir(parents=True)  # a realisation still running: left out
    (tmp_path / "seed-4" / "case2-one-way" / "config.toml").write_text("[particles]\nradius = 0.05\n")
    pairs, left_out = mod.realisations(tmp_path)
    assert len(pairs) == 3 and left_out == [str(tmp_path / "seed-4")]
    rows = {r["field"]: r for r in mod.table(pairs)}

    def se(x):
        return np.std(x, ddof=1) / np.sqrt(len(x))

    r = rows["d_f"]
    assert r["one_way"].mean == pytest.approx(np.mean(ONE["d_f"])) and r["one_way"].se == pytest.approx(se(ONE["d_f"]))
    d = np.subtract(TWO["d_f"], ONE["d_f"])  # paired: 0.2, 0.15, 0.25
    assert r["difference"].mean == pytest.approx(d.mean()) and r["difference"].se == pytest.approx(se(d))
    assert r["verdict"].word == "reproduced" and r["verdict"].z == pytest.approx(d.mean() / se(d))
    ratio = np.divide(TWO["v_rel_last"], 0.2) - np.divide(ONE["v_rel_last"], 0.2)  # two-way falls: claim −
    assert rows["v_rel_ratio"]["difference"].mean == pytest.approx(ratio.mean())
    assert rows["v_rel_ratio"]["verdict"].word == "reproduced"
    mu = np.subtract(TWO["mu_s"], 1.0)  # 0.2, 0.0, 0.3: 1.9 SE, within 2
    assert rows["mu_s"]["verdict"].word == "not resolved"
    assert rows["mu_s"]["verdict"].z == pytest.approx(mu.mean() / se(mu))
    assert rows["phi_slope"]["verdict"] is None
    mod.main([str(tmp_path), "--csv", str(tmp_path / "t.csv")])
    out = capsys.readouterr().out
    assert "3 realisation(s)" in out and "| d_f at the end | 2.064 / 2.118 | 2.05 ± 0.029 |" in out
    assert (tmp_path / "t.csv").read_text().splitlines()[1].startswith("d_f,2.05")
