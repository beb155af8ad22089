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


def touching_chains_csv(path, L, r, rng):
    """Chains of 2..9 spheres at exactly 2r spacing along random directions, some across the
    periodic boundary, plus free spheres; coordinates written with Python's repr (exact round trip).
    Returns the positions as read back."""
    rows = []
    for n in range(2, 10):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        start = rng.uniform(0, L, 3)
        rows += [np.mod(start + 2 * r * j * d, L) for j in range(n)]
    rows += [np.array([0.5 + 1.1 * k, 9.0, 9.0]) for k in range(5)]  # free spheres, far apart
    write_repr_csv(path, rows, r)
    return np.array(rows)


def write_repr_csv(path, rows, r):
    """x, y, z, radius rows, each number written with repr of a Python float."""
    path.write_text("x,y,z,radius\n" + "".join(",".join(repr(float(v)) for v in (*p, r)) + "\n" for p in rows))


def test_touching_spheres_written_with_repr_touch_by_default(tmp_path, capsys):
    L, r = 10.0, 0.1
    csv = tmp_path / "touching.csv"
    x = touching_chains_csv(csv, L, r, np.random.default_rng(3))
    # the premise: round-off puts some of the touching pairs a few 1e-16 apart (beyond 2r)
    i = np.arange(len(x) - 6)
    d = np.linalg.norm((x[i + 1] - x[i]) - L * np.round((x[i + 1] - x[i]) / L), axis=1)
    touching = np.abs(d - 2 * r) < 1e-12
    assert np.any(d[touching] > 2 * r) and np.all(np.abs(d[touching] - 2 * r) < 1e-14)
    js = tmp_path / "a.json"
    assert main(["analyze", str(csv), "--box", str(L), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    s = json.loads(js.read_text())
    assert s["n_agglomerates"] == [8] and sorted(s["sizes"]) == list(range(2, 10))
    assert "(r_i + r_j)(1 + 1e-09) + 0" in out  # the tolerance used is printed
    assert s["rel_tolerance"] == 1e-9 and s["tolerance"] == 0.0
    for n, rg in zip(s["sizes"], s["r_gyr"]):  # straight chains: R_gyr / r_p = ((N^2 - 1)/3)^(1/2)
        assert rg / r == pytest.approx(np.sqrt((n * n - 1) / 3), rel=1e-9)
    # a gap of 1e-6 (r_i + r_j), 300 times below the smallest JKR break separation of the paper's
    # cases (3e-4), is no contact at the default tolerance: it only absorbs round-off
    x2 = x.copy()
    x2[1] = x2[0] + (x[1] - x[0]) * (1 + 1e-6)
    write_repr_csv(csv, np.mod(x2, L), r)
    assert main(["analyze", str(csv), "--box", str(L), "--json", str(js)]) == 0
    assert sorted(json.loads(js.read_text())["sizes"]) == list(range(3, 10))


def test_analyze_summary_reports_spanning_and_the_derived_phi_slope(tmp_path, capsys):
    # straight chains of 2..9 spheres, and a ring of 50 touching spheres closing through the boundary
    L, r = 10.0, 0.1
    rows = [(1.0 + 2 * r * j, 1.0 + 0.5 * c, 5.0) for c, n in enumerate(range(2, 10)) for j in range(n)]
    rows += [(2 * r * j, 8.0, 8.0) for j in range(int(round(L / (2 * r))))]
    csv = tmp_path / "p.csv"
    write_repr_csv(csv, rows, r)
    js = tmp_path / "a.json"
    assert main(["analyze", str(csv), "--box", str(L), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    s = json.loads(js.read_text())
    assert s["n_agglomerates"] == [9] and s["n_spanning"] == [1]
    assert s["spanning"] == [True] + [False] * 8 and s["sizes"][0] == 50
    assert s["mean_n"] == [pytest.approx(44 / 8)] and s["mean_n_all"] == [pytest.approx(94 / 9)]
    chains = np.arange(2, 10)
    rg = np.sqrt((chains**2 - 1) / 3)
    assert s["rgyr_weighted"] == [pytest.approx(np.sum(chains * rg) / 44, rel=1e-9)]
    assert s["rgyr_weighted_all"][0] > s["rgyr_weighted"][0]
    # eq. 29 per agglomerate restates eq. 28: slope = d_f - 3 (round-off of two 8-point fits)
    assert s["phi_slope"][0] == pytest.approx(s["d_f"][0] - 3, abs=1e-12)
    assert s["phi_slope_derived_from"] == "d_f" and "d_f - 3" in s["notes"]["phi_slope"]
    assert "phi_slope_binned" in s and "binning" in s["notes"]["phi_slope_binned"]
    assert "spanning" in s["notes"]["mean_n"]
    assert "N_span" in out and "derived from d_f" in out and "Fig. 7a" in out
