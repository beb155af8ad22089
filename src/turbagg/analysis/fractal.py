"""Power-law fits over the agglomerate population (paper eqs. 28–29; physics.md §4).

* Fractal dimension: N_i = K (R_gyr,i / r_p)^d_f (eq. 28), fitted by ordinary least squares of
  ln N_i on ln(R_gyr,i / r_p), one point per agglomerate.
* Volume fraction: φ_i = φ_0 (R_gyr,i / r_p)^(d_f − 3) (eq. 29), fitted the same way. physics.md §4
  [fix]: φ_i = N_i (r_p/R_eff,i)³ = g³ N_i (R_gyr,i/r_p)^(−3) (g = R_gyr/R_eff, a constant), so
  ln φ_i = ln N_i − 3 ln(R_gyr,i/r_p) + const and the least-squares slope over the same agglomerates
  as eq. 28 is d_f − 3 to round-off (for equal radii; polydisperse radii enter only through Σ r_j³).
  The slope restates d_f and cannot confirm it; the paper's −0.9351 and −0.8818 are its d_f − 3
  (−0.936, −0.882) to 1e-3.
  :func:`fit_binned_volume_fraction` fits eq. 29 on the bin means of Figure 7a instead, as the
  figure shows them; it differs from d_f − 3 only by the binning.

A fit on too few agglomerates, or on agglomerates that all have the same R_gyr, is refused with
:class:`InsufficientDataError` — never a NaN (``scipy.stats.linregress`` on one point returns NaN
with only a warning, so the sample is checked first).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Smallest number of agglomerates a fit is made on unless the caller says otherwise.
DEFAULT_MIN_COUNT = 5


class InsufficientDataError(ValueError):
    """A fit was asked for on data that cannot determine it (too few points, no spread)."""

    def __init__(self, message: str, count: int):
        super().__init__(message)
        self.count = count


@dataclass(frozen=True)
class PowerLawFit:
    """y = prefactor · x^exponent, fitted as ln y = ln(prefactor) + exponent · ln x.

    count: points used; x_range: (min, max) of x over those points; stderr: standard error of the
    exponent (0 for a perfect fit, NaN-free: it is 0 when count == 2); r_squared: coefficient of
    determination of the log-log fit.
    """

    exponent: float
    prefactor: float
    count: int
    x_range: tuple[float, float]
    stderr: float
    r_squared: float


@dataclass(frozen=True)
class FractalFit:
    """Result of eq. 28: d_f, pre-factor K, number of agglomerates and R_gyr/r_p range fitted."""

    d_f: float
    k: float
    count: int
    rgyr_range: tuple[float, float]
    stderr: float
    r_squared: float


def fit_power_law(x, y, *, min_count: int = DEFAULT_MIN_COUNT, what: str = "power-law",
                  unit: str = "agglomerate") -> PowerLawFit:
    """Least-squares fit of ln y on ln x. Both must be positive and finite. ``what`` and ``unit``
    (what one point is) name the fit in a refusal's message."""
    if min_count < 2:
        raise ValueError(f"min_count must be >= 2 (a line needs two points), got {min_count}")
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(x > 0) and np.all(y > 0)):
        raise ValueError(f"{what} fit needs positive, finite values")
    count = len(x)
    if count < min_count:
        raise InsufficientDataError(
            f"{what} fit refused: {count} {unit}(s), at least {min_count} required", count
        )
    lx, ly = np.log(x), np.log(y)
    sxx = np.sum((lx - lx.mean()) ** 2)
    if sxx <= (1e-12 * max(1.0, np.abs(lx).max())) ** 2 * count:
        raise InsufficientDataError(
            f"{what} fit refused: all {count} {unit}s have the same R_gyr "
            f"(= {x[0]:.6g} r_p), the slope is undetermined",
            count,
        )
    slope = float(np.sum((lx - lx.mean()) * (ly - ly.mean())) / sxx)
    intercept = float(ly.mean() - slope * lx.mean())
    resid = ly - (intercept + slope * lx)
    ss_res = float(np.sum(resid**2))
    ss_tot = float(np.sum((ly - ly.mean()) ** 2))
    stderr = float(np.sqrt(ss_res / (count - 2) / sxx)) if count > 2 else 0.0
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return PowerLawFit(slope, float(np.exp(intercept)), count, (float(x.min()), float(x.max())), stderr, r2)


def _select(n, r_over_rp, n_min, n_max):
    n = np.asarray(n)
    r = np.asarray(r_over_rp, dtype=float)
    keep = n >= n_min
    if n_max is not None:
        keep &= n <= n_max
    return keep, r


def fit_fractal_dimension(
    n,
    r_gyr_over_rp,
    *,
    min_count: int = DEFAULT_MIN_COUNT,
    n_min: int = 2,
    n_max: int | None = None,
) -> FractalFit:
    """d_f and K of eq. 28 from per-agglomerate N_i and R_gyr,i/r_p.

    ``n_min``/``n_max`` restrict the fit to agglomerates with n_min ≤ N_i ≤ n_max (default: all
    agglomerates, N_i ≥ 2, as in the paper's Figure 5a). Raises :class:`InsufficientDataError`
    (with ``.count``) when fewer than ``min_count`` agglomerates remain or their R_gyr are all equal.
    """
    keep, r = _select(n, r_gyr_over_rp, n_min, n_max)
    f = fit_power_law(r[keep], np.asarray(n, dtype=float)[keep], min_count=min_count, what="fractal-dimension")
    return FractalFit(f.exponent, f.prefactor, f.count, f.x_range, f.stderr, f.r_squared)


def fit_volume_fraction(
    phi,
    r_gyr_over_rp,
    n=None,
    *,
    min_count: int = DEFAULT_MIN_COUNT,
    n_min: int = 2,
    n_max: int | None = None,
) -> PowerLawFit:
    """φ_0 (``prefactor``) and slope (``exponent``) of eq. 29, one point per agglomerate.

    Over the same agglomerates as :func:`fit_fractal_dimension` the slope is d_f − 3 to round-off for
    equal radii (module docstring): it is derived from d_f, not a test of it.
    ``n`` (per-agglomerate N_i) is needed only to apply ``n_min``/``n_max``.
    """
    phi = np.asarray(phi, dtype=float)
    if n is None:
        keep = np.ones(len(phi), dtype=bool)
        r = np.asarray(r_gyr_over_rp, dtype=float)
    else:
        keep, r = _select(n, r_gyr_over_rp, n_min, n_max)
    return fit_power_law(r[keep], phi[keep], min_count=min_count, what="volume-fraction")


def fit_binned_volume_fraction(centre, mean, count, *, min_count: int = DEFAULT_MIN_COUNT) -> PowerLawFit:
    """Eq. 29 on the bin means of Figure 7a: least squares of ln(mean φ) on ln(bin centre of
    R_gyr/r_p), one point per bin holding agglomerates (each bin weighted equally, as the bars of the
    figure), from :func:`turbagg.analysis.measures.phi_distribution`'s ``centre``, ``mean``, ``count``.

    The mean of φ over a bin and the bin's centre replace each agglomerate's φ_i and R_gyr,i, so the
    slope differs from d_f − 3 (the per-agglomerate fit) by the binning alone. Refused
    (:class:`InsufficientDataError`, ``.count`` = bins) with fewer than ``min_count`` such bins.
    """
    centre = np.asarray(centre, dtype=float)
    mean = np.asarray(mean, dtype=float)
    keep = (np.asarray(count) > 0) & np.isfinite(mean) & (mean > 0) & (centre > 0)
    return fit_power_law(centre[keep], mean[keep], min_count=min_count, what="binned volume-fraction",
                         unit="bin")
