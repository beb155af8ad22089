"""Ensemble statistics over independent realisations, and verdicts measured in standard errors.

For K independent realisations x_1 … x_K of a measure, the estimate is the sample mean
x̄ = Σ x_i / K with standard error SE = s / √K, s² = Σ (x_i − x̄)² / (K − 1) (the unbiased
sample variance). Values that are not finite (a measure a realisation lacks) are left out, so
K is counted per measure; with fewer than two values SE is undefined (NaN).

A claim "quantity A exceeds B" is judged on the difference d = A − B, taken per realisation when
A and B share their realisation (a one-way and a two-way run from the same spin-up: a paired
difference, which removes the turbulence both share), and otherwise as x̄_A − x̄_B with
SE² = SE_A² + SE_B². With z = d̄ / SE and the sign the paper claims, the verdict is
*reproduced* when z·sign > 2, *contradicted* when z·sign < −2 and *not resolved* otherwise
(:data:`Z_VERDICT`), and *not resolved* whenever SE is undefined or zero (K < 2, or realisations
without scatter, which are not independent). The 2 SE rule is a fixed yardstick, not a fixed
confidence level: for K realisations z follows Student's t with K − 1 degrees of freedom, so a
difference that is zero in truth passes |z| > 2 by chance with probability 0.30 for K = 2, 0.18
for K = 3, 0.14 for K = 4 and 0.10 for K = 6.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Estimate", "Verdict", "Z_VERDICT", "csv_fields", "difference", "ensemble_rows", "estimate",
           "estimate_series", "verdict"]

#: Standard errors beyond which a difference counts as resolved.
Z_VERDICT = 2.0


@dataclass(frozen=True)
class Estimate:
    """Mean, standard error and the number K of finite values it rests on."""

    mean: float
    se: float
    n: int

    def format(self, digits: int = 3) -> str:
        """``mean ± se`` (``mean`` alone for K = 1, ``–`` for K = 0)."""
        if self.n == 0:
            return "–"
        m = f"{self.mean:.{digits}g}"
        return m if self.n < 2 else f"{m} ± {self.se:.2g}"

    __str__ = format


def estimate(values) -> Estimate:
    """Mean and standard error s/√K of the finite entries of ``values`` (None counts as missing)."""
    x = np.array([np.nan if v is None else float(v) for v in np.ravel(np.asarray(values, dtype=object))])
    x = x[np.isfinite(x)]
    k = len(x)
    if k == 0:
        return Estimate(math.nan, math.nan, 0)
    se = float(np.std(x, ddof=1) / math.sqrt(k)) if k > 1 else math.nan
    return Estimate(float(np.mean(x)), se, k)


def difference(a, b, *, paired: bool) -> Estimate:
    """Estimate of A − B. ``paired``: ``a`` and ``b`` hold one value per realisation, in the same
    order, and the difference is taken realisation by realisation (pairs with a missing member
    are left out); otherwise the two means are differenced with SE² = SE_A² + SE_B² and K is the
    smaller of the two counts."""
    a, b = list(a), list(b)
    if paired:
        if len(a) != len(b):
            raise ValueError(f"paired difference of {len(a)} and {len(b)} values")
        return estimate([None if x is None or y is None else float(x) - float(y) for x, y in zip(a, b)])
    ea, eb = estimate(a), estimate(b)
    return Estimate(ea.mean - eb.mean, math.hypot(ea.se, eb.se), min(ea.n, eb.n))


@dataclass(frozen=True)
class Verdict:
    """The verdict on a claimed sign: ``word`` (reproduced | not resolved | contradicted) and
    z = d̄/SE, signed so that z > 0 agrees with the claim."""

    word: str
    z: float

    def format(self) -> str:
        return self.word if not math.isfinite(self.z) else f"{self.word} ({self.z:+.1f} SE)"

    __str__ = format


def verdict(d: Estimate, sign: int) -> Verdict:
    """Judge ``d`` against the claimed ``sign`` (+1: positive, −1: negative) at :data:`Z_VERDICT`."""
    if sign not in (1, -1):
        raise ValueError(f"sign must be +1 or -1, not {sign!r}")
    z = sign * d.mean / d.se if d.n > 1 and d.se > 0 else math.nan
    if not math.isfinite(z):  # K < 2, or no scatter at all (SE = 0: realisations that are not independent)
        return Verdict("not resolved", z)
    word = "reproduced" if z > Z_VERDICT else "contradicted" if z < -Z_VERDICT else "not resolved"
    return Verdict(word, z)


def estimate_series(series) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pointwise ensemble of time series ``[(t_i, y_i), …]``: (t, mean, se, n) on the times all of
    them share (to 1e-9; the first series' values), the SE NaN where fewer than two values are finite."""
    if not series:
        raise ValueError("estimate_series needs at least one series")
    keys = [np.round(np.asarray(t, float), 9) for t, _ in series]
    common = keys[0]
    for k in keys[1:]:
        common = np.intersect1d(common, k)
    rows = []
    for (t, y), k in zip(series, keys):
        idx = {v: i for i, v in enumerate(k)}
        rows.append(np.asarray(y, float)[[idx[v] for v in common]])
    first = {v: i for i, v in enumerate(keys[0])}
    common = np.asarray(series[0][0], float)[[first[v] for v in common]]  # the times as stored
    y = np.array(rows)
    ok = np.isfinite(y)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(np.where(ok, y, 0.0), axis=0) / np.maximum(n, 1), np.nan)
        dev2 = np.where(ok, (y - mean) ** 2, 0.0).sum(axis=0)
        se = np.where(n > 1, np.sqrt(dev2 / np.maximum(n - 1, 1) / np.maximum(n, 1)), np.nan)
    return common, mean, se, n


def ensemble_rows(tables, key: str) -> list[dict]:
    """Combine one table per realisation (each a list of dict rows) into one table: rows matched
    on ``key``, each numeric field an :class:`Estimate` over the realisations that have it, other
    fields taken from the first; ``k`` (after ``key``) is the number of realisations with the row. Rows keep the
    order in which they first appear."""
    merged: dict = {}
    for table in tables:
        for row in table:
            merged.setdefault(row[key], []).append(row)
    out = []
    for name, rows in merged.items():
        fields = [f for f in dict.fromkeys(f for r in rows for f in r) if f != key]
        row = {key: name, "k": len(rows)}
        for f in fields:
            vals = [r.get(f) for r in rows]
            numeric = [v for v in vals if v is not None]
            if numeric and all(isinstance(v, (int, float, np.floating, np.integer))
                                            and not isinstance(v, bool) for v in numeric):
                row[f] = estimate(vals)
            else:
                row[f] = next((v for v in vals if v is not None), None)
        out.append(row)
    return out


def csv_fields(row: dict) -> dict:
    """A row of :func:`ensemble_rows` flattened for a CSV: ``<field>`` (mean), ``<field>_se``
    and ``<field>_n`` for every estimate."""
    flat = {}
    for f, v in row.items():
        if isinstance(v, Estimate):
            flat.update({f: v.mean, f"{f}_se": v.se, f"{f}_n": v.n})
        else:
            flat[f] = v
    return flat
