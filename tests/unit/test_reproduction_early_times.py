"""examples/reproduction_early_times.py on hand-made runs with known N_agg(t)."""
import h5py
import numpy as np
import pytest

from conftest import load_example


def _run(root, name, rate, peak_at, n_per_side=10):
    """N_agg rising linearly at ``rate`` per unit time to its peak at ``peak_at``, then falling."""
    d = root / name
    d.mkdir()
    t = np.arange(0, 30.01, 0.5)
    n = np.where(t <= peak_at, rate * t, rate * peak_at - 2.0 * (t - peak_at))
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = f'[particles]\nn_per_side = {n_per_side}\n[coupling]\nmode = "two-way"\n'
        f["timeseries/t"] = t
        f["timeseries/n_agglomerates"] = n
    return d


def test_paired_early_measures_with_known_means_and_errors(tmp_path):
    mod = load_example("reproduction_early_times")
    # realisation i: the base run peaks at t = 10, the other 1 + i later at the same rise rate
    base = [_run(tmp_path, f"a{i}", rate=20.0 + i, peak_at=10.0) for i in range(3)]
    other = [_run(tmp_path, f"b{i}", rate=20.0 + i, peak_at=11.0 + i) for i in range(3)]
    rows = {r["measure"]: r for r in mod.table(base, other, t_max=20.0)}
    # peak per particle: rate * peak_at / 1000
    assert rows["peak_per_particle"]["runs_mean"] == pytest.approx(np.mean([0.2, 0.21, 0.22]))
    assert rows["peak_per_particle"]["runs_se"] == pytest.approx(np.std([0.2, 0.21, 0.22], ddof=1) / np.sqrt(3))
    d_peak = [(20.0 + i) * (11.0 + i) / 1000 - (20.0 + i) * 10.0 / 1000 for i in range(3)]
    assert rows["peak_per_particle"]["difference"] == pytest.approx(np.mean(d_peak))
    assert rows["peak_per_particle"]["difference_se"] == pytest.approx(np.std(d_peak, ddof=1) / np.sqrt(3))
    assert rows["peak_t"]["difference"] == pytest.approx(2.0)  # 1, 2, 3 later
    assert rows["peak_t"]["z"] == pytest.approx(2.0 / (1.0 / np.sqrt(3)))
    # t_half = peak_at / 2 exactly on a linear rise (interpolated between samples)
    assert rows["t_half"]["runs_mean"] == pytest.approx(5.0)
    assert rows["t_half"]["against_mean"] == pytest.approx(6.0)
    # before either peak the runs agree: N/particle = rate t / 1000, difference exactly 0
    assert rows["n_per_particle_t5"]["runs_mean"] == pytest.approx(0.105)
    assert rows["n_per_particle_t5"]["difference"] == 0.0
    with pytest.raises(SystemExit, match="pair them"):
        mod.table(base, other[:2], t_max=20.0)


def test_main_writes_the_table_csv_and_figure(tmp_path, capsys):
    mod = load_example("reproduction_early_times")
    a = [_run(tmp_path, f"a{i}", rate=20.0, peak_at=10.0 + i) for i in range(2)]
    b = [_run(tmp_path, f"b{i}", rate=10.0, peak_at=12.0 + i) for i in range(2)]
    mod.main(["--runs", *map(str, a), "--against", *map(str, b), "--names", "fluid", "rest",
              "--csv", str(tmp_path / "t.csv"), "--png", str(tmp_path / "f.png")])
    out = capsys.readouterr().out
    assert "| measure | fluid | rest | rest − fluid (K = 2) |" in out
    rows = (tmp_path / "t.csv").read_text().splitlines()
    assert rows[0].startswith("measure,k,") and len(rows) == 1 + 7
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _snapshot_run(root, name, doublets, triplets, n_per_side=10):
    """Snapshots every 2.5 holding ``doublets(t)`` bonded pairs and ``triplets(t)`` bonded chains
    of three, disjoint, among n_per_side³ particles."""
    d = root / name
    d.mkdir()
    n = n_per_side**3
    with h5py.File(d / "run.h5", "w") as f:
        f.attrs["config"] = f'[particles]\nn_per_side = {n_per_side}\n[coupling]\nmode = "two-way"\n'
        f["timeseries/t"] = np.arange(0, 20.01, 0.5)
        f["timeseries/n_agglomerates"] = np.zeros(41)  # not read when counting from snapshots
        for k, t in enumerate(np.arange(0, 20.01, 2.5)):
            pairs, p = [], 0
            for _ in range(doublets(t)):
                pairs.append((p, p + 1))
                p += 2
            for _ in range(triplets(t)):
                pairs += [(p, p + 1), (p + 1, p + 2)]
                p += 3
            g = f.create_group(f"snapshots/{k:04d}")
            g.attrs["t"] = t
            g["x"] = np.zeros((n, 3))
            g["contacts"] = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    return d


def test_two_definitions_of_an_agglomerate_paired_on_the_same_runs(tmp_path):
    """The same runs counted with pairs (M = 2) and without (M = 3): the difference is minus
    the doublets, known per realisation."""
    mod = load_example("reproduction_early_times")
    runs = [_snapshot_run(tmp_path, f"r{i}", doublets=lambda t, i=i: int((10 + 5 * i) * (t > 0)),
                          triplets=lambda t: int(4 * min(t, 10.0) - 2 * max(t - 10.0, 0.0))) for i in range(3)]
    rows = {r["measure"]: r for r in mod.table(runs, runs, t_max=20.0, min_size=(2, 3))}
    # at t = 5: 20 triplets, and 10, 15, 20 doublets
    assert rows["n_per_particle_t5"]["runs_mean"] == pytest.approx((20 + 15) / 1000)
    assert rows["n_per_particle_t5"]["against_mean"] == pytest.approx(20 / 1000)
    assert rows["n_per_particle_t5"]["difference"] == pytest.approx(-15 / 1000)
    assert rows["n_per_particle_t5"]["difference_se"] == pytest.approx(np.std([10, 15, 20], ddof=1) / 1000 / np.sqrt(3))
    # the triplets alone peak at t = 10 (40 of them), as do triplets plus the constant doublets
    assert rows["peak_t"]["against_mean"] == pytest.approx(10.0) and rows["peak_t"]["runs_mean"] == pytest.approx(10.0)
    assert rows["peak_per_particle"]["against_mean"] == pytest.approx(40 / 1000)
    # M = 1 counts the single particles too: each bond joins two components into one
    t = np.arange(0, 20.01, 2.5)
    bonds = 10 * (t > 0) + 2 * np.floor(4 * np.minimum(t, 10.0) - 2 * np.maximum(t - 10.0, 0.0))
    np.testing.assert_allclose(mod.series(runs[0], 20.0, 1)[1], (1000 - bonds) / 1000, rtol=1e-15)
