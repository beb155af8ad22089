"""Ensemble statistics: mean ± s/√K, paired and unpaired differences, verdicts at 2 SE, and
pointwise series on shared times."""
import math

import numpy as np
import pytest

from turbagg.analysis import difference, ensemble_rows, estimate, estimate_series, verdict


def test_estimate_is_the_mean_and_the_standard_error_of_the_finite_values():
    x = [1.0, 2.0, 4.0, None, float("nan")]
    e = estimate(x)
    assert e.n == 3 and e.mean == pytest.approx(7 / 3)
    assert e.se == pytest.approx(np.std([1, 2, 4], ddof=1) / math.sqrt(3))
    assert e.format() == "2.33 ± 0.88"
    assert estimate([5.0]).format() == "5" and math.isnan(estimate([5.0]).se)
    assert estimate([]).n == 0 and estimate([]).format() == "–"


def test_paired_and_unpaired_differences():
    a, b = [1.0, 2.0, 3.0], [0.5, 1.6, 2.4]
    d = difference(a, b, paired=True)  # 0.5, 0.4, 0.6
    assert d.mean == pytest.approx(0.5) and d.se == pytest.approx(0.1 / math.sqrt(3))
    u = difference(a, [0.0, 1.0], paired=False)  # means differenced, SEs in quadrature
    assert u.mean == pytest.approx(2.0 - 0.5)
    assert u.se == pytest.approx(math.hypot(estimate(a).se, estimate([0.0, 1.0]).se))
    assert difference([1.0, None], [0.0, 5.0], paired=True).n == 1  # a pair with a missing member is left out
    with pytest.raises(ValueError, match="paired"):
        difference(a, [0.0, 1.0], paired=True)


def test_verdicts_at_two_standard_errors():
    d = difference([1.0, 2.0, 3.0], [0.5, 1.6, 2.4], paired=True)  # +8.7 SE
    assert verdict(d, 1).word == "reproduced" and verdict(d, 1).z == pytest.approx(0.5 / d.se)
    assert verdict(d, -1).word == "contradicted" and verdict(d, -1).z < -2
    small = estimate([0.1, -0.2, 0.15])  # 0.2 SE
    assert verdict(small, 1).word == "not resolved"
    assert verdict(estimate([0.3]), 1).word == "not resolved"  # one realisation: no SE
    assert verdict(estimate([0.3, 0.3]), 1).word == "not resolved"  # no scatter: not independent
    assert verdict(difference([101, 205], [100, 204], paired=True), 1).word == "not resolved"
    assert str(verdict(d, 1)) == f"reproduced (+{0.5 / d.se:.1f} SE)"
    with pytest.raises(ValueError):
        verdict(d, 0)


def test_series_on_the_times_all_share():
    t1, t2 = np.arange(0, 1.01, 0.1), np.arange(0.3, 1.51, 0.1)
    y1, y2 = t1**2, t2**2 + 1.0
    t, mean, se, n = estimate_series([(t1, y1), (t2, y2)])
    np.testing.assert_allclose(t, t1[3:])
    np.testing.assert_allclose(mean, t1[3:] ** 2 + 0.5, rtol=1e-12)
    np.testing.assert_allclose(se, 0.5, rtol=1e-12)
    assert (n == 2).all()


def test_rows_are_matched_on_their_key():
    rows = ensemble_rows([[{"case": "a", "x": 1.0, "s": "one"}], [{"case": "a", "x": 3.0}, {"case": "b", "x": 2.0}]],
                         "case")
    assert [r["case"] for r in rows] == ["a", "b"] and rows[0]["k"] == 2 and rows[1]["k"] == 1
    assert rows[0]["x"].mean == 2.0 and rows[0]["x"].se == pytest.approx(1.0) and rows[0]["s"] == "one"
