"""examples/reproduction_collision_steps.py on hand-made runs of three realisations at n_c = 10,
20 and 40 with known values: mean ± standard error per n_c, the paired difference from n_c = 10
and its size in SE units."""
import h5py
import numpy as np
import pytest

from test_reproduction_table import _analysed

from conftest import load_example

#: d_f per realisation and n_c; the drag share's dissipation per realisation and n_c.
D_F = {10: (2.0, 2.1, 2.05), 20: (2.02, 2.13, 2.06), 40: (2.3, 2.4, 2.36)}
DRAG = {10: (1e-3, 1.2e-3, 1.1e-3), 20: (1e-3, 1.2e-3, 1.1e-3), 40: (1e-3, 1.2e-3, 1.1e-3)}


def _run(d, d_f, drag):
    _analysed(d, d_f, 0.1, 1.0)
    t = np.linspace(0.0, 87.5, 36)
    with h5py.File(d / "run.h5", "w") as f:
        g = f.create_group("timeseries")
        g["t"] = t
        g["q"] = np.where(t < 12.5, 5.0, 0.1)  # the spin-up's transient is outside the window
        g["drag_dissipation"] = np.full_like(t, drag)
        g["power_in"] = np.full_like(t, 0.01)
        g["substepped_fraction"] = np.full_like(t, 0.5)


def test_table_over_three_realisations(tmp_path, capsys):
    mod = load_example("reproduction_collision_steps")
    for i, root in enumerate((tmp_path, tmp_path / "seed-2", tmp_path / "seed-3")):
        for n_c, name in mod.RUNS.items():
            _run(root / name, D_F[n_c][i], DRAG[n_c][i])
    (tmp_path / "seed-4" / "case2-two-way").mkdir(parents=True)  # a realisation still running: left out
    (tmp_path / "seed-4" / "case2-two-way" / "config.toml").write_text("[particles]\nradius = 0.05\n")
    found, left_out = mod.realisations(tmp_path)
    assert len(found) == 3 and left_out == [str(tmp_path / "seed-4")]
    rows = {r["field"]: r for r in mod.table(found)}

    def se(x):
        return np.std(x, ddof=1) / np.sqrt(len(x))

    r = rows["d_f"]
    assert r["estimates"][20].mean == pytest.approx(np.mean(D_F[20]))
    assert r["estimates"][20].se == pytest.approx(se(D_F[20]))
    d20, d40 = np.subtract(D_F[20], D_F[10]), np.subtract(D_F[40], D_F[10])  # 0.02, 0.03, 0.01; 0.3, 0.3, 0.31
    assert r["differences"][20].mean == pytest.approx(d20.mean()) and r["differences"][20].se == pytest.approx(se(d20))
    assert mod.z_score(r["differences"][20]) == pytest.approx(d20.mean() / se(d20))  # 3.5 SE: resolved
    assert r["differences"][40].mean == pytest.approx(d40.mean())
    assert mod.z_score(r["differences"][40]) == pytest.approx(d40.mean() / se(d40))
    assert rows["q"]["estimates"][10].mean == pytest.approx(0.1)
    assert rows["drag_share"]["estimates"][40].mean == pytest.approx(np.mean(DRAG[40]) / 0.01)
    assert not np.isfinite(mod.z_score(rows["drag_share"]["differences"][40]))  # no scatter: no verdict
    mod.main([str(tmp_path), "--csv", str(tmp_path / "t.csv")])
    out = capsys.readouterr().out
    assert "3 realisation(s)" in out and "+3.5 SE, resolved" in out
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].startswith("field,k,nc10,nc10_se,nc20") and any(row.startswith("d_f,3,2.05") for row in lines)
