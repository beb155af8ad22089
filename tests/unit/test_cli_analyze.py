"""`turbagg analyze` on an external particle file and on a run without particles."""
import json

import numpy as np
import pytest

from turbagg.cli import main


def test_analyze_external_csv(tmp_path, capsys):
    # six chains of touching spheres (lengths 2..7) placed across the periodic boundary at x = 0
    L, r = 10.0, 0.1
    rows = []
    for c, n in enumerate(range(2, 8)):
        for j in range(n):
            rows.append(((L - 0.3 + 2 * r * j) % L, 1.0 + c, 5.0, r))
    csv = tmp_path / "p.csv"
    np.savetxt(csv, np.array(rows), delimiter=",", header="x,y,z,radius", comments="")
    js = tmp_path / "a.json"
    assert main(["analyze", str(csv), "--box", str(L), "--tolerance", "1e-9", "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["n_agglomerates"] == [6]
    assert sorted(d["sizes"]) == [2, 3, 4, 5, 6, 7]
    # straight chain: R_gyr / r_p = ((N^2 - 1)/3)^(1/2) exactly, also when wrapped
    for n, rg in zip(d["sizes"], d["r_gyr"]):
        assert rg / r == pytest.approx(np.sqrt((n * n - 1) / 3), rel=1e-9)
    assert d["d_f"][0] == pytest.approx(1.0, abs=0.1)
    assert (tmp_path / "p.analysis.h5").is_file()


def test_analyze_needs_box_and_snapshots(tmp_path, tiny_case, capsys):
    f = tmp_path / "p.csv"
    f.write_text("x,y,z,radius\n0,0,0,1\n")
    assert main(["analyze", str(f)]) == 2
    assert "--box" in capsys.readouterr().err
    run = tmp_path / "run"
    assert main(["run", str(tiny_case), "--out", str(run), "--quiet", "--set", "time.t_end=0.02"]) == 0
    assert main(["analyze", str(run)]) == 2
    assert "no particle snapshots" in capsys.readouterr().err
