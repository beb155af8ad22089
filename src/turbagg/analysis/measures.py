"""Population measures of agglomerates (paper §3.2: eqs. 27, 30, 31; Figures 3–9; physics.md §4).

Pure functions on per-agglomerate arrays (N_i, R_gyr,i, φ_i) and per-particle arrays with agglomerate
labels (-1 = single particle, excluded everywhere).

Binning conventions
* log₂ bins of N (Figures 6a, 9): bin b holds 2^b ≤ N_i < 2^(b+1), b = 1, 2, …, i.e. edges
  2, 4, 8, …; the bins run from [2, 4) to the one holding the largest agglomerate, empty ones
  included. ``n_b`` is the median N_i of the agglomerates in the bin (the paper's N_B); for an empty
  bin it is the median integer of the bin, (lo + hi − 1)/2.
* linear bins of R_gyr/r_p (Figures 6b, 7a): edges start, start + w, …, covering the largest value.
* A mean over an empty bin is NaN; its ``count`` is 0.
"""
from __future__ import annotations

import numpy as np


def mean_particles_per_agglomerate(n) -> float:
    """Mean N_i over agglomerates (Figures 3a, 4b). 0 agglomerates → NaN is avoided: returns 0.0."""
    n = np.asarray(n, dtype=float)
    return float(n.mean()) if len(n) else 0.0


def rgyr_weighted(n, r_gyr) -> float:
    """Particle-weighted mean radius of gyration Σ N_i R_gyr,i / Σ N_i.

    physics.md §4 [fix]: eq. 27 as printed divides by N_agg, which makes R̄_gyr scale with the mean
    agglomerate size; the caption's "particle-weighted average" is this form (our default).
    Returns 0.0 when there are no agglomerates.
    """
    n = np.asarray(n, dtype=float)
    r = np.asarray(r_gyr, dtype=float)
    return float(np.sum(n * r) / np.sum(n)) if len(n) else 0.0


def rgyr_eq27(n, r_gyr) -> float:
    """Eq. 27 literally: Σ N_i R_gyr,i / N_agg (reported alongside :func:`rgyr_weighted`)."""
    n = np.asarray(n, dtype=float)
    r = np.asarray(r_gyr, dtype=float)
    return float(np.sum(n * r) / len(n)) if len(n) else 0.0


def agglomerated_velocity_means(v, labels, u=None):
    """V_par = ⟨|v|⟩ and V_rel = ⟨|v − u|⟩ over particles in agglomerates (labels ≥ 0), single
    particles excluded (paper §3.2, before eq. 30); P = V_rel / V_par (eq. 30).

    Returns (v_par, v_rel, penetration); v_rel and penetration are None when ``u`` is None, and all
    three are None when no particle is in an agglomerate.
    """
    labels = np.asarray(labels)
    inside = labels >= 0
    if not np.any(inside):
        return None, None, None
    v = np.asarray(v, dtype=float)
    v_par = float(np.mean(np.linalg.norm(v[inside], axis=1)))
    if u is None:
        return v_par, None, None
    slip = np.linalg.norm(v[inside] - np.asarray(u, dtype=float)[inside], axis=1)
    v_rel = float(np.mean(slip))
    return v_par, v_rel, (v_rel / v_par if v_par > 0 else None)


def second_moment(x_unwrapped, labels, field, n_agglomerates: int | None = None) -> np.ndarray:
    """Second-moment measure μ_i(F) of a per-particle field F for every agglomerate (eq. 31):

        μ_i = N_i Σ_j |x_j − x̄_i|² F_j / ( Σ_j |x_j − x̄_i|² · Σ_j F_j ),

    with x̄_i the centroid of the (unwrapped) centres. μ = 1 for uniform F and for every N_i = 2
    agglomerate; μ > 1 when F is larger on the outside. Shape (A,); an agglomerate with Σ F_j = 0 (or
    all centres coincident) has no defined μ and gets NaN.
    """
    labels = np.asarray(labels)
    inside = labels >= 0
    lab = labels[inside]
    a = int(lab.max() + 1) if n_agglomerates is None and len(lab) else (n_agglomerates or 0)
    if a == 0:
        return np.zeros(0)
    xin = np.asarray(x_unwrapped, dtype=float)[inside]
    f = np.asarray(field, dtype=float)[inside]
    n_i = np.bincount(lab, minlength=a).astype(float)
    cen = np.stack([np.bincount(lab, weights=xin[:, d], minlength=a) for d in range(3)], axis=1)
    cen /= np.maximum(n_i, 1)[:, None]
    dr2 = np.sum((xin - cen[lab]) ** 2, axis=1)
    s_r2f = np.bincount(lab, weights=dr2 * f, minlength=a)
    s_r2 = np.bincount(lab, weights=dr2, minlength=a)
    s_f = np.bincount(lab, weights=f, minlength=a)
    den = s_r2 * s_f
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where(den != 0, n_i * s_r2f / np.where(den != 0, den, 1.0), np.nan)
    return mu


def log2_bins(n) -> dict:
    """log₂ bins of agglomerate size N (edges 2, 4, 8, …). Returns dict of arrays over bins:
    ``n_lo`` (inclusive), ``n_hi`` (exclusive), ``n_b`` (median N in the bin, see module doc),
    ``count``, and ``index`` (A,) the bin of each agglomerate."""
    n = np.asarray(n, dtype=np.int64)
    if len(n) and n.min() < 2:
        raise ValueError("log2 bins are for agglomerates, N >= 2")
    b = np.floor(np.log2(np.maximum(n, 2))).astype(np.int64) - 1 if len(n) else np.zeros(0, np.int64)
    # guard against log2 rounding at exact powers of two
    b = np.where((2 ** (b + 1)) > n, b - 1, b)
    b = np.where(2 ** (b + 2) <= n, b + 1, b)
    nb = int(b.max() + 1) if len(b) else 0
    lo = 2 ** (np.arange(nb) + 1)
    hi = 2 * lo
    count = np.bincount(b, minlength=nb)
    n_b = (lo + hi - 1) / 2.0
    for k in np.flatnonzero(count):
        n_b[k] = float(np.median(n[b == k]))
    return {"n_lo": lo, "n_hi": hi, "n_b": n_b, "count": count, "index": b}


def size_distribution_log2(n) -> dict:
    """Number of agglomerates per log₂ bin of N (Figure 6a): n_lo, n_hi, n_b, count."""
    d = log2_bins(n)
    d.pop("index")
    return d


def linear_bins(values, width: float = 1.0, start: float = 0.0) -> dict:
    """Linear bins of ``values`` (e.g. R_gyr/r_p) of constant ``width`` from ``start``.
    Returns lo, hi, centre, count (over bins) and index (per value)."""
    if width <= 0:
        raise ValueError(f"bin width must be positive, got {width}")
    v = np.asarray(values, dtype=float)
    if len(v) and v.min() < start:
        raise ValueError(f"values below the first bin edge {start}: min {v.min()}")
    idx = np.floor((v - start) / width).astype(np.int64) if len(v) else np.zeros(0, np.int64)
    nb = int(idx.max() + 1) if len(idx) else 0
    lo = start + width * np.arange(nb)
    return {
        "lo": lo,
        "hi": lo + width,
        "centre": lo + 0.5 * width,
        "count": np.bincount(idx, minlength=nb),
        "index": idx,
    }


def rgyr_distribution(r_gyr_over_rp, width: float = 1.0, start: float = 0.0) -> dict:
    """Number of agglomerates per linear bin of R_gyr/r_p (Figure 6b): lo, hi, centre, count."""
    d = linear_bins(r_gyr_over_rp, width, start)
    d.pop("index")
    return d


def _bin_mean(values, index, nb):
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    count = np.bincount(index[ok], minlength=nb)
    s = np.bincount(index[ok], weights=values[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, s / np.maximum(count, 1), np.nan)
    return mean, count


def phi_distribution(phi, r_gyr_over_rp, width: float = 1.0, start: float = 0.0) -> dict:
    """Mean agglomerate volume fraction φ per linear bin of R_gyr/r_p (Figure 7a):
    lo, hi, centre, mean, count."""
    d = linear_bins(r_gyr_over_rp, width, start)
    mean, count = _bin_mean(phi, d.pop("index"), len(d["lo"]))
    d["mean"], d["count"] = mean, count
    return d


def moment_by_size(n, mu) -> dict:
    """Mean of μ_i(F) per log₂ bin of N (Figure 9): n_lo, n_hi, n_b, mean, count (agglomerates with a
    defined μ). NaN μ (Σ F = 0) are left out of the mean and the count."""
    d = log2_bins(n)
    mean, count = _bin_mean(mu, d.pop("index"), len(d["n_lo"]))
    d["mean"], d["count"] = mean, count
    return d
