"""Box-spanning agglomerates (physics.md §4; docs/analysis.md): detected by a nonzero winding,
counted, and left out of the mean size and R_gyr-bar by default, with the *_all forms beside;
stored in analysis.h5, in the --json summary and in a coupled run's timeseries."""
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from turbagg.analysis import agglomerate_table, analyze_snapshot, read_analysis, write_analysis
from turbagg.analysis.snapshot import NOTES, SCALAR_KEYS
from turbagg.backends import get_backend

L = 2 * np.pi
R_P = 0.02


def chain(n, start, direction):
    d = np.asarray(direction, float)
    return np.asarray(start, float) + 2 * R_P * np.arange(n)[:, None] * d / np.linalg.norm(d)


def ring(m, y, z):
    """m spheres on a line along x, the last bonded to the first through the boundary (winding 1)."""
    return np.c_[np.arange(m) * L / m, np.full(m, y), np.full(m, z)]


def snapshot(chain_sizes=(2, 3, 5, 8, 13, 21), ring_sizes=(157,)):
    """Straight chains (R_gyr / r_p = ((N² − 1)/3)^½ exactly) and rings; returns x, contacts."""
    xs, cs, off = [], [], 0
    for k, n in enumerate(chain_sizes):
        xs.append(chain(n, [0.5 + 0.4 * k, 1.0, 3.0], [1.0, 0.3, 0.2]))
        cs += [(off + j, off + j + 1) for j in range(n - 1)]
        off += n
    for k, m in enumerate(ring_sizes):
        xs.append(ring(m, 4.0 + 0.5 * k, 5.0))
        cs += [(off + j, off + (j + 1) % m) for j in range(m)]
        off += m
    return np.mod(np.concatenate(xs), L), np.array(cs)


def test_spanning_agglomerates_are_counted_but_left_out_of_the_means():
    sizes = np.array([2, 3, 5, 8, 13, 21])
    x, c = snapshot(sizes)
    res = analyze_snapshot(x, R_P, c, L)
    rg = np.sqrt((sizes**2 - 1) / 3)  # straight chains, exactly
    assert res["n_agglomerates"] == 7 and res["n_spanning"] == 1 and res["max_n"] == 157
    assert res["agglomerates"]["spanning"].tolist() == [True] + [False] * 6
    assert res["mean_n"] == pytest.approx(sizes.mean(), rel=1e-12)
    assert res["rgyr_weighted"] == pytest.approx(np.sum(sizes * rg) / sizes.sum(), rel=1e-9)
    assert res["rgyr_eq27"] == pytest.approx(np.sum(sizes * rg) / 6, rel=1e-9)
    # with the ring: its R_gyr is that of the tree-unwrapped positions (not meaningful, but defined)
    n_all = np.r_[157, sizes[::-1]]  # ids by decreasing size
    assert res["agglomerates"]["n"].tolist() == n_all.tolist()
    r_all = res["agglomerates"]["r_gyr_over_rp"]
    assert res["mean_n_all"] == pytest.approx(n_all.mean(), rel=1e-12)
    assert res["rgyr_weighted_all"] == pytest.approx(np.sum(n_all * r_all) / n_all.sum(), rel=1e-12)
    assert res["rgyr_eq27_all"] == pytest.approx(np.sum(n_all * r_all) / 7, rel=1e-12)
    assert res["rgyr_weighted_all"] > 5 * res["rgyr_weighted"]
    # R_gyr distributions and fits without it, size distribution with it
    assert res["rgyr_bins"]["count"].sum() == 6 and res["phi_bins"]["count"].sum() == 6
    assert res["size_bins"]["count"].sum() == 7 and res["fit_count"] == 6


def test_every_agglomerate_spanning_leaves_the_means_undefined():
    x, c = snapshot(chain_sizes=(), ring_sizes=(157, 160))
    res = analyze_snapshot(x, R_P, c, L)
    assert res["n_spanning"] == 2 and res["n_agglomerates"] == 2
    assert res["mean_n"] is None and res["rgyr_weighted"] is None and res["rgyr_eq27"] is None
    assert res["mean_n_all"] == 158.5
    none = analyze_snapshot(np.array([[1.0, 1, 1], [3.0, 3, 3]]), R_P, np.zeros((0, 2), int), L)
    assert none["mean_n"] == 0.0 and none["mean_n_all"] == 0.0 and none["n_spanning"] == 0


def test_an_open_chain_longer_than_the_box_is_not_spanning():
    # the decision in spanning_flags: no winding, a unique unwrapped shape, a defined R_gyr
    n = 200  # 200 · 2 r_p = 8 > L along x, without closing on itself
    x = chain(n, [0.1, 1.0, 1.0], [1.0, 0.0, 0.0])
    c = np.c_[np.arange(n - 1), np.arange(1, n)]
    tab = agglomerate_table(np.mod(x, L), R_P, c, L)
    assert tab.spanning.tolist() == [False]
    assert tab.r_gyr_over_rp[0] == pytest.approx(np.sqrt((n**2 - 1) / 3), rel=1e-9)
    # a ring of spheres closing on itself through the boundary spans; opened by one contact, it does not
    m = int(round(L / (2 * R_P)))
    xr = ring(m, 1.0, 1.0)
    cr = np.c_[np.arange(m), (np.arange(m) + 1) % m]
    assert agglomerate_table(xr, R_P, cr, L).spanning.tolist() == [True]
    assert agglomerate_table(xr, R_P, cr[:-1], L).spanning.tolist() == [False]


def test_store_keeps_both_forms_and_describes_them(tmp_path):
    x, c = snapshot()
    res = analyze_snapshot(x, R_P, c, L, t=1.0)
    p = write_analysis(tmp_path / "analysis.h5", [res])
    back = read_analysis(p)
    ts = back["timeseries"]
    for k in ("n_spanning", "mean_n", "mean_n_all", "rgyr_weighted", "rgyr_weighted_all", "rgyr_eq27_all"):
        assert ts[k][0] == pytest.approx(res[k], rel=1e-15)
    assert set(SCALAR_KEYS) <= set(ts)
    assert "spanning" in back["descriptions"]["mean_n"] and back["descriptions"] == {
        k: v for k, v in NOTES.items()}
    with h5py.File(p) as f:
        assert f.attrs["format_version"] == 2
        assert f["timeseries/phi_slope"].attrs["derived_from"] == "d_f"
    # a version-1 file's mean_n was over all agglomerates: it is read as mean_n_all
    with h5py.File(p, "a") as f:
        f.attrs["format_version"] = 1
        for k in ("mean_n", "rgyr_weighted", "rgyr_eq27"):
            del f[f"timeseries/{k}_all"]
    old = read_analysis(p)["timeseries"]
    assert "mean_n" not in old and old["mean_n_all"][0] == res["mean_n"]
    assert "rgyr_weighted" not in old and "rgyr_eq27" not in old and "rgyr_weighted_all" in old


def test_summary_json_keeps_old_keys_and_adds_the_spanning_ones():
    from turbagg.run.postprocess import summary_json

    x, c = snapshot()
    res = analyze_snapshot(x, R_P, c, L)
    s = summary_json([res])
    for k in ("t", "n_agglomerates", "mean_n", "rgyr_weighted", "d_f", "k_f", "d_f_reason", "sizes", "r_gyr"):
        assert k in s  # the original keys, unchanged
    assert s["mean_n"] == [res["mean_n"]] and s["mean_n_all"] == [res["mean_n_all"]]
    assert s["n_spanning"] == [1] and s["spanning"][0] is True
    assert s["rgyr_weighted_all"] == [res["rgyr_weighted_all"]]
    assert "tolerance" not in s  # a run's contacts are the DEM's, not inferred


def test_coupled_sample_writes_both_forms(tmp_path):
    """CoupledPart.sample on a stand-in system (no solver): the row holds every COUPLED_SERIES
    name, with the agglomerate measures of analyze_snapshot."""
    from turbagg.coupling.stepper import TIMING_KEYS
    from turbagg.run.coupled import COUPLED_SERIES, STEP_STATS, CoupledPart
    from turbagg.run.ranks import Ranks

    x, c = snapshot()
    n = len(x)
    rng = np.random.default_rng(0)
    v, u = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    state = SimpleNamespace(x=x, radius=np.full(n, R_P), box=L, v=v)
    part = CoupledPart.__new__(CoupledPart)
    part.stepper = SimpleNamespace(particle_fields=lambda fs: {"u_fluid": u})
    part.particles = SimpleNamespace(system=SimpleNamespace(state=state, bonded_pairs=lambda: c))
    part.fluid = SimpleNamespace(state=SimpleNamespace(u_hat=np.zeros((3, 2, 2, 2), complex)),
                                 solver=SimpleNamespace(backend=get_backend("cpu"),
                                                        mean_mode=lambda st: np.zeros(3, complex)))
    part._acc = np.zeros(len(STEP_STATS) + len(TIMING_KEYS))
    part._count = 0
    part._ranks = Ranks(None)
    row = part.sample()
    assert set(row) == set(COUPLED_SERIES)
    res = analyze_snapshot(x, R_P, c, L, v=v, u=u)
    for k in ("n_agglomerates", "n_spanning", "mean_n", "mean_n_all", "rgyr_weighted", "rgyr_weighted_all"):
        assert row[k] == res[k]
    assert row["n_spanning"] == 1 and row["mean_n_all"] > row["mean_n"]
