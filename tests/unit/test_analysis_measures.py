"""Population measures (eqs. 27, 30, 31) and the binned distributions of Figures 6, 7a, 9."""
import numpy as np
import pytest

from turbagg.analysis import (
    agglomerate_table,
    agglomerated_velocity_means,
    analyze_snapshot,
    log2_bins,
    moment_by_size,
    phi_distribution,
    rgyr_distribution,
    rgyr_eq27,
    rgyr_weighted,
    second_moment,
)

L = 2 * np.pi
R_P = 0.01


def test_rgyr_weighted_and_literal_eq27():
    n = np.array([2, 10])
    r = np.array([1.0, 4.0])
    assert rgyr_weighted(n, r) == pytest.approx((2 + 40) / 12)
    assert rgyr_eq27(n, r) == pytest.approx((2 + 40) / 2)
    assert rgyr_weighted([], []) == 0.0


def test_velocity_means_exclude_single_particles():
    labels = np.array([0, 0, -1, 1, 1])
    v = np.array([[1.0, 0, 0], [0, 2, 0], [100, 0, 0], [0, 0, 3], [0, 0, 4]])
    u = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0]])
    v_par, v_rel, p = agglomerated_velocity_means(v, labels, u)
    assert v_par == pytest.approx(10 / 4)
    assert v_rel == pytest.approx((0 + 1 + 2 + 4) / 4)
    assert p == pytest.approx(v_rel / v_par)
    assert agglomerated_velocity_means(v, labels) == (pytest.approx(2.5), None, None)
    assert agglomerated_velocity_means(v, -np.ones(5, int), u) == (None, None, None)


def blob(rng, n, centre):
    return centre + rng.normal(scale=0.05, size=(n, 3))


def test_second_moment_uniform_field_and_pairs_are_one():
    rng = np.random.default_rng(3)
    x = np.concatenate([blob(rng, 30, 1.0), blob(rng, 2, 3.0), blob(rng, 2, 4.0)])
    labels = np.r_[np.zeros(30, int), [1, 1], [2, 2]]
    mu = second_moment(x, labels, np.full(len(x), 0.7))
    assert np.allclose(mu, 1.0)
    mu_rand = second_moment(x, labels, rng.uniform(0.1, 5, len(x)))
    assert np.allclose(mu_rand[1:], 1.0)  # N = 2: both particles equidistant from the centroid


def test_second_moment_grows_with_field_increasing_outward():
    rng = np.random.default_rng(4)
    x = blob(rng, 200, 2.0)
    labels = np.zeros(200, int)
    dist = np.linalg.norm(x - x.mean(axis=0), axis=1)
    mu_out = second_moment(x, labels, dist)[0]
    mu_in = second_moment(x, labels, 1.0 / (dist + 1e-3))[0]
    assert mu_out > 1.2 and mu_in < 1.0
    # analytic: F = |x − x̄|² gives μ = N Σr⁴ / (Σr²)², ≥ 1 by Cauchy–Schwarz
    mu_sq = second_moment(x, labels, dist**2)[0]
    assert mu_sq == pytest.approx(200 * np.sum(dist**4) / np.sum(dist**2) ** 2)
    # ΣF = 0 has no μ: NaN, left out of the bin mean and count
    assert np.isnan(second_moment(x, labels, np.zeros(200))[0])


def test_log2_bins_edges_and_median():
    n = np.array([2, 3, 3, 4, 7, 8, 15, 16, 40])
    b = log2_bins(n)
    assert b["n_lo"].tolist() == [2, 4, 8, 16, 32]
    assert b["n_hi"].tolist() == [4, 8, 16, 32, 64]
    assert b["count"].tolist() == [3, 2, 2, 1, 1]
    assert b["n_b"].tolist() == [3.0, 5.5, 11.5, 16.0, 40.0]  # medians of the members
    assert b["index"].tolist() == [0, 0, 0, 1, 1, 2, 2, 3, 4]
    big = 2 ** np.arange(1, 40)
    assert np.array_equal(log2_bins(big)["index"], np.arange(39))
    with pytest.raises(ValueError):
        log2_bins([1, 2])


def test_empty_log2_bin_uses_integer_median():
    b = log2_bins([2, 9])
    assert b["count"].tolist() == [1, 0, 1]
    assert b["n_b"][1] == pytest.approx(5.5)


def test_linear_and_phi_distributions():
    r = np.array([1.0, 1.2, 2.9, 5.5])
    d = rgyr_distribution(r, width=1.0)
    assert d["lo"].tolist() == [0, 1, 2, 3, 4, 5] and d["count"].tolist() == [0, 2, 1, 0, 0, 1]
    p = phi_distribution([0.4, 0.2, 0.1, 0.05], r, width=2.0)
    assert p["count"].tolist() == [2, 1, 1]
    assert np.allclose(p["mean"], [0.3, 0.1, 0.05])
    with pytest.raises(ValueError):
        rgyr_distribution(r, width=0)


def test_moment_by_size_averages_per_bin():
    m = moment_by_size([2, 3, 5, 6], [1.0, 1.0, 1.2, 1.4])
    assert np.allclose(m["mean"], [1.0, 1.3]) and m["count"].tolist() == [2, 2]


def test_analyze_snapshot_end_to_end():
    rng = np.random.default_rng(7)
    xs, cs, off = [], [], 0
    for k, n in enumerate([2, 3, 5, 8, 13, 21, 34]):
        x = np.zeros((n, 3))
        for j in range(1, n):
            d = rng.normal(size=3)
            x[j] = x[rng.integers(j)] + 2 * R_P * d / np.linalg.norm(d)
            cs.append([off + j - 1, off + j])  # contacts listed along the build order
        xs.append(x + [0.5 + 0.7 * k, 1.0, 1.0])
        off += n
    xs.append(np.array([[5.0, 5.0, 5.0]]))  # one single particle
    x = np.concatenate(xs)
    c = np.array(cs)
    v = rng.normal(size=x.shape)
    u = rng.normal(size=x.shape)
    s = rng.uniform(1, 2, len(x))
    res = analyze_snapshot(x, R_P, c, L, v=v, u=u, strain_rate=s, t=87.5)
    tab = agglomerate_table(x, R_P, c, L)
    assert res["t"] == 87.5 and res["n_agglomerates"] == 7 and res["n_in_agglomerates"] == 86
    assert res["mean_n"] == pytest.approx(86 / 7) and res["max_n"] == 34
    assert res["rgyr_weighted"] == pytest.approx(np.sum(tab.n * tab.r_gyr_over_rp) / 86)
    assert res["d_f"] is not None and res["d_f_reason"] == "" and res["fit_count"] == 7
    assert res["penetration"] == pytest.approx(res["v_rel"] / res["v_par"])
    assert res["size_bins"]["count"].sum() == 7
    assert res["agglomerates"]["mu_slip"][-1] == pytest.approx(1.0)  # the N = 2 agglomerate
    assert res["moment_strain_bins"]["count"].sum() == 7
    assert res["agglomerates"]["n"].tolist() == [34, 21, 13, 8, 5, 3, 2]
    assert res["largest"].tolist() == [0, 1, 2, 3, 4]
    assert res["agglomerate_id"][-1] == -1
