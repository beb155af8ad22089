"""Eq. 29: the per-agglomerate φ slope restates d_f (physics.md §4 [fix]); the fit on the bin means
of Fig. 7a, which differs from d_f − 3 only by the binning."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from turbagg.analysis import AnalysisOptions, InsufficientDataError, analyze_snapshot, fit_binned_volume_fraction

L = 2 * np.pi
R_P = 0.02
G = np.sqrt(2 / 5)


def branched(rng, sizes, persistence=0.7):
    """Random branched agglomerates of touching spheres, each placed apart in the box."""
    xs, cs, off = [], [], 0
    for k, n in enumerate(sizes):
        x = np.zeros((n, 3))
        head = rng.normal(size=(n, 3))
        for j in range(1, n):
            p = j - 1 if rng.uniform() < 0.8 else rng.integers(j)
            d = head[p] / np.linalg.norm(head[p]) + persistence * rng.normal(size=3)
            head[j] = d
            x[j] = x[p] + 2 * R_P * d / np.linalg.norm(d)
            cs.append((off + p, off + j))
        xs.append(x + rng.uniform(0, L, 3))
        off += n
    return np.mod(np.concatenate(xs), L), np.array(cs), xs


@settings(deadline=None, max_examples=30)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(2, 60), min_size=5, max_size=25))
def test_phi_slope_is_d_f_minus_3_to_round_off(seed, sizes):
    # ln φ_i = ln N_i − 3 ln(R_gyr,i/r_p) + 3 ln g: the two least-squares slopes over the same points
    # differ by exactly 3. Both are sums over ≤ 25 points of O(1) logs: round-off ≲ 1e-13; 1e-10.
    x, c, _ = branched(np.random.default_rng(seed), sizes)
    res = analyze_snapshot(x, R_P, c, L)
    if res["d_f"] is None:  # all R_gyr equal (e.g. only pairs): both fits refused together
        assert res["phi_slope"] is None and res["phi_fit_reason"]
        return
    assert res["phi_slope"] == pytest.approx(res["d_f"] - 3, abs=1e-10)


def test_binned_slope_is_the_fit_on_the_bin_means():
    rng = np.random.default_rng(4)
    sizes = list(range(2, 80, 3))
    x, c, truth = branched(rng, sizes)
    res = analyze_snapshot(x, R_P, c, L)
    # independent: R_gyr/r_p and φ from the unwrapped construction, unit bins from 0
    r = np.array([np.sqrt(np.mean(np.sum((t - t.mean(axis=0)) ** 2, axis=1))) / R_P for t in truth])
    phi = np.array(sizes) * (G / r) ** 3
    b = np.floor(r).astype(int)
    centre = np.unique(b) + 0.5
    mean = np.array([phi[b == k].mean() for k in np.unique(b)])
    slope, intercept = np.polyfit(np.log(centre), np.log(mean), 1)
    assert res["phi_binned_count"] == len(centre) >= 5 and res["phi_binned_fit_reason"] == ""
    assert res["phi_slope_binned"] == pytest.approx(slope, rel=1e-9)
    assert res["phi_0_binned"] == pytest.approx(np.exp(intercept), rel=1e-9)
    assert np.allclose(res["phi_bins"]["mean"][res["phi_bins"]["count"] > 0], mean, rtol=1e-9)
    # the binning alone separates it from d_f − 3 (here by more than 0.01)
    assert abs(res["phi_slope_binned"] - (res["d_f"] - 3)) > 1e-2
    # binning the exact power law φ = φ_0 R^s (one agglomerate per bin centre) returns s
    f = fit_binned_volume_fraction(centre, 0.7 * centre**-1.2, np.ones(len(centre)))
    assert f.exponent == pytest.approx(-1.2, abs=1e-12) and f.prefactor == pytest.approx(0.7, rel=1e-12)


def test_binned_fit_uses_the_agglomerates_of_the_d_f_fit():
    rng = np.random.default_rng(8)
    x, c, truth = branched(rng, list(range(2, 80, 3)))
    res = analyze_snapshot(x, R_P, c, L, options=AnalysisOptions(fit_n_min=20))
    sizes = np.array([len(t) for t in truth])
    r = np.array([np.sqrt(np.mean(np.sum((t - t.mean(axis=0)) ** 2, axis=1))) / R_P for t in truth])
    keep = sizes >= 20
    b = np.floor(r[keep]).astype(int)
    mean = np.array([(sizes[keep] * (G / r[keep]) ** 3)[b == k].mean() for k in np.unique(b)])
    assert res["fit_count"] == keep.sum()
    assert res["phi_slope_binned"] == pytest.approx(np.polyfit(np.log(np.unique(b) + 0.5), np.log(mean), 1)[0],
                                                    rel=1e-9)
    assert res["phi_bins"]["count"].sum() == len(sizes)  # Fig. 7a's bars keep every size


def test_binned_fit_refused_on_few_bins():
    with pytest.raises(InsufficientDataError, match=r"3 bin\(s\), at least 5 required") as e:
        fit_binned_volume_fraction([0.5, 1.5, 2.5, 3.5], [0.5, 0.2, 0.1, np.nan], [2, 1, 1, 0])
    assert e.value.count == 3
    x, c, _ = branched(np.random.default_rng(0), [2, 3, 4, 5, 6])
    res = analyze_snapshot(x, R_P, c, L)
    assert res["phi_slope_binned"] is None and "bin(s)" in res["phi_binned_fit_reason"]
