"""Table I's statistics, the t-test and the two error metrics, against hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from pedloc.evaluate import (
    PAPER,
    describe,
    localization_error_cm,
    orientation_error_deg,
    student_t_test,
)


def test_describe_five_values_by_hand():
    # sorted 1 2 4 7 11: Q1 = 2 (position 1), Q3 = 7 (position 3); deviations from the
    # mean 5 are -4 -3 -1 2 6, squares sum to 66, over n - 1 = 4: 16.5.
    d = describe([7, 1, 11, 2, 4])
    assert d.median == 4.0
    assert d.iqr == 5.0
    assert d.mean == 5.0
    assert d.std == pytest.approx(math.sqrt(16.5), rel=1e-12)
    assert d.n == 5


def test_describe_interpolates_quartiles_linearly():
    # sorted 1 1 3 4 5 9: Q1 at position 1.25 = 1 + 0.25 * 2 = 1.5; median (3 + 4) / 2;
    # Q3 at position 3.75 = 4 + 0.75 * 1 = 4.75; sum of squares 133, mean 23/6:
    # var = (133 - 6 (23/6)^2) / 5 = 269/30.
    d = describe([3, 1, 4, 1, 5, 9])
    assert d.median == 3.5
    assert d.iqr == pytest.approx(3.25, abs=1e-12)
    assert d.mean == pytest.approx(23 / 6, rel=1e-12)
    assert d.std == pytest.approx(math.sqrt(269 / 30), rel=1e-12)


def test_describe_skips_missing_values_and_handles_tiny_samples():
    assert describe([2.0, math.nan, 4.0]).as_dict() == pytest.approx(
        {"median": 3.0, "iqr": 1.0, "mean": 3.0, "std": math.sqrt(2.0), "n": 2})
    one = describe([0.5])
    assert (one.median, one.iqr, one.mean, one.n) == (0.5, 0.0, 0.5, 1)
    assert math.isnan(one.std)
    none = describe([])
    assert none.n == 0
    assert all(math.isnan(v) for v in (none.median, none.iqr, none.mean, none.std))


def test_t_test_by_hand():
    # means 2 and 5, both variances 1: pooled s^2 = 1, se = sqrt(2/3), df = 4.
    t = student_t_test([1, 2, 3], [4, 5, 6])
    assert t.t == pytest.approx(-3.0 / math.sqrt(2.0 / 3.0), rel=1e-12)
    assert t.df == 4
    assert t.p == pytest.approx(2.0 * stats.t.sf(3.0 / math.sqrt(2.0 / 3.0), 4), rel=1e-12)
    assert (t.n_a, t.n_b) == (3, 3)


def test_t_test_matches_scipy_student():
    rng = np.random.default_rng(3)
    a, b = rng.normal(3.8, 4.3, 70), rng.normal(9.8, 6.0, 35)
    ours = student_t_test(a, b)
    ref = stats.ttest_ind(a, b, equal_var=True)
    assert ours.t == pytest.approx(ref.statistic, rel=1e-12)
    assert ours.p == pytest.approx(ref.pvalue, rel=1e-12)
    welch = stats.ttest_ind(a, b, equal_var=False)
    assert ours.p != pytest.approx(welch.pvalue, rel=1e-6)


def test_t_test_needs_two_values_each():
    t = student_t_test([1.0], [2.0, 3.0])
    assert math.isnan(t.t)
    assert math.isnan(t.p)


def test_localization_error_is_the_distance_in_cm():
    assert localization_error_cm([0.1, 0.2, 0.3], [0.1, 0.23, 0.34]) == pytest.approx(5.0)
    many = localization_error_cm(np.zeros((4, 3)), np.tile([0.0, 0.0, 0.01], (4, 1)))
    assert many.shape == (4,)
    assert many == pytest.approx(1.0)


@pytest.mark.parametrize(("estimate", "expected"), [
    ((0.0, 0.0, 0.2), 0.0),        # same direction, twice as far: no angle
    ((0.1, 0.0, 0.0), 90.0),
    ((0.0, 0.0, -0.05), 180.0),
    ((0.1, 0.0, 0.1), 45.0),
])
def test_orientation_error_from_the_fruit(estimate, expected):
    fruit0 = np.array([0.5, 0.1, 0.4])
    probe = fruit0 + [0.0, 0.0, 0.1]
    got = orientation_error_deg(fruit0 + np.asarray(estimate), probe, fruit0)
    assert got == pytest.approx(expected, abs=1e-9)


def test_orientation_error_is_stable_at_tiny_angles():
    # arccos of a dot product loses this angle; atan2 keeps it.
    eps = 1e-9
    got = orientation_error_deg([1.0, eps, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert got == pytest.approx(math.degrees(eps), rel=1e-6)


def test_paper_numbers():
    s = PAPER["success"]
    assert s["n"] == 70
    assert [s["final_mse"][k] for k in ("median", "iqr", "mean", "std")] == [0.63, 2.15, 1.6, 1.76]
    assert [s["loc_err_cm"][k] for k in ("median", "iqr", "mean", "std")] == [3.8, 5.2, 5.6, 4.3]
    assert [s["orient_err_deg"][k] for k in ("median", "iqr", "mean", "std")] == [
        16.8, 28.3, 26.8, 24.0]
    assert [s["runtime_s"][k] for k in ("median", "iqr", "mean", "std")] == [
        0.06, 0.03, 0.06, 0.03]
    f = PAPER["failed"]
    assert f["n"] == 35
    assert f["loc_err_cm"]["median"] == 9.8
    assert f["final_mse"]["median"] == 3.07
    assert f["loc_err_cm"]["mean"] is None
    assert PAPER["t_tests"]["loc_err_cm"]["p"] == 6.4e-5
    assert PAPER["t_tests"]["final_mse"]["p"] == 5.2e-5
    assert PAPER["runtime_outliers_excluded"] == 3


def test_equal_values_have_no_spread():
    """A batch's runtime per pick is its time / its picks, the same for every pick: the
    mean of 70 such values rounds, and the std showed 2.4e-19 s in Table I."""
    d = describe(np.full(70, 0.0977 / 105))
    assert (d.std, d.iqr, d.mean, d.median) == (0.0, 0.0, 0.0977 / 105, 0.0977 / 105)
