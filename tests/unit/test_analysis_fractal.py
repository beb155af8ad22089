"""Fractal-dimension and volume-fraction fits (paper eqs. 28–29) on agglomerates built here."""
import numpy as np
import pytest

from turbagg.analysis import (
    InsufficientDataError,
    agglomerate_table,
    analyze_snapshot,
    fit_fractal_dimension,
    fit_volume_fraction,
    infer_contacts,
)

L = 2 * np.pi
R_P = 0.01


def place(clusters, spacing=0.4):
    """Concatenate clusters (lists of centres), each moved to its own cell of a coarse grid so that
    no two clusters touch; returns x and the cluster start offsets."""
    xs, g = [], int(np.ceil(len(clusters) ** (1 / 3)))
    for k, c in enumerate(clusters):
        cell = np.array([k % g, (k // g) % g, k // (g * g)]) * spacing + 0.3
        xs.append(c - c.mean(axis=0) + cell)
    return np.concatenate(xs)


def test_chains_give_df_one():
    # Chains of N = 8..64: R/r_p = ((N²−1)/3)^½, so the local slope d ln N / d ln R = (N²−1)/N² lies in
    # [63/64, 1); the least-squares slope is a weighted mean of local slopes, hence 1 − 1/64 ≤ d_f < 1.
    rng = np.random.default_rng(1)
    clusters, contacts, off = [], [], 0
    for n in range(8, 65):
        d = rng.normal(size=3)
        clusters.append(2 * R_P * np.arange(n)[:, None] * d / np.linalg.norm(d))
        contacts.append(np.c_[np.arange(n - 1), np.arange(1, n)] + off)
        off += n
    x = place(clusters, spacing=1.4)
    tab = agglomerate_table(x, R_P, np.concatenate(contacts), L)
    fit = fit_fractal_dimension(tab.n, tab.r_gyr_over_rp)
    assert fit.count == 57
    assert 1 - 1 / 64 - 1e-9 <= fit.d_f < 1
    assert fit.k == pytest.approx(np.sqrt(3), rel=0.02)  # N ≈ √3 R/r_p for long chains
    assert fit.rgyr_range == pytest.approx((np.sqrt(63 / 3), np.sqrt((64**2 - 1) / 3)))


def lattice_cube(m):
    g = np.arange(m) * 2 * R_P
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def test_lattice_cubes_give_df_three():
    # Simple-cubic cubes of side m (spacing 2 r_p, nearest neighbours touching): N = m³ and
    # R/r_p = (m² − 1)^½ exactly, so the local slope is 3(m² − 1)/m² ∈ [3·15/16, 3) for m ≥ 4,
    # a finite-size correction that bounds the fit: 2.8125 ≤ d_f < 3. It is the compact limit.
    clusters = [lattice_cube(m) for m in range(4, 11)]
    x = place(clusters)
    contacts = infer_contacts(x, R_P, L, tolerance=1e-9)
    tab = agglomerate_table(x, R_P, contacts, L)
    assert sorted(tab.n.tolist()) == [m**3 for m in range(4, 11)]
    assert np.allclose(np.sort(tab.r_gyr_over_rp), np.sqrt(np.arange(4, 11) ** 2 - 1))
    fit = fit_fractal_dimension(tab.n, tab.r_gyr_over_rp)
    assert 3 * 15 / 16 <= fit.d_f < 3
    # and eq. 29: φ ∝ R^(d_f − 3) with the slope from the same data
    pf = fit_volume_fraction(tab.phi, tab.r_gyr_over_rp, tab.n)
    assert pf.exponent == pytest.approx(fit.d_f - 3, abs=1e-9)


def test_lattice_balls_give_df_three():
    # Lattice points within radius ρ (2 r_p units), ρ = 3..7: the count error of a lattice ball is a
    # surface term whose sign oscillates with ρ, so it largely cancels in the fit (measured 3.00 for
    # ρ up to 12); 0.06 tolerates the coarser range used here while rejecting, e.g., a fit on R²
    # (d_f = 1.5) or a wrong R normalisation (which changes K, not d_f — checked via K below).
    g = np.arange(-8, 9) * 2 * R_P
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    clusters = [grid[np.linalg.norm(grid, axis=1) <= 2 * R_P * rho + 1e-12] for rho in np.arange(3, 7.5, 0.5)]
    x = place(clusters)
    tab = agglomerate_table(x, R_P, infer_contacts(x, R_P, L, tolerance=1e-9), L)
    fit = fit_fractal_dimension(tab.n, tab.r_gyr_over_rp)
    assert fit.d_f == pytest.approx(3.0, abs=0.06)
    # solid ball: N ≈ (4π/3)(R_ball/2r_p)³ and R_gyr ≈ (3/5)^½ R_ball → K ≈ (π/6)(5/3)^{3/2}
    assert fit.k == pytest.approx(np.pi / 6 * (5 / 3) ** 1.5, rel=0.15)


def test_too_few_agglomerates_is_a_clear_error_not_nan():
    with pytest.raises(InsufficientDataError, match=r"3 agglomerate\(s\), at least 5 required") as e:
        fit_fractal_dimension([2, 3, 4], [1.0, 1.6, 2.0])
    assert e.value.count == 3
    with pytest.raises(InsufficientDataError, match="1 agglomerate"):
        fit_fractal_dimension([2], [1.0], min_count=2)
    with pytest.raises(InsufficientDataError, match="same R_gyr"):
        fit_fractal_dimension([2, 2, 2, 2, 2, 2], [1.0] * 6)
    with pytest.raises(ValueError, match="min_count"):
        fit_fractal_dimension([2, 3], [1.0, 2.0], min_count=1)
    # parameter honoured
    fit = fit_fractal_dimension([2, 3, 4], [1.0, 1.6, 2.0], min_count=3)
    assert np.isfinite(fit.d_f)


def test_snapshot_reports_refused_fit_as_none_with_reason():
    x = np.array([[1.0, 1, 1], [1.02, 1, 1], [3.0, 3, 3], [3.02, 3, 3], [5.0, 5, 5]])
    res = analyze_snapshot(x, R_P, [[0, 1], [2, 3]], L)
    assert res["n_agglomerates"] == 2 and res["mean_n"] == 2.0
    assert res["d_f"] is None and res["k_f"] is None and res["phi_slope"] is None
    assert "2 agglomerate(s), at least 5 required" in res["d_f_reason"]
    assert res["phi_fit_reason"] and res["fit_count"] == 2
    assert res["v_par"] is None and res["moment_slip_bins"] is None
