r"""The paper's metrics and statistics (SPEC.md, the paper's Results and Table I).

For a scored pick, with the probe's attachment point :math:`r_{O,probe}`, the estimate
:math:`r_{O,est}` and the fruit centre at the window's first sample :math:`r_{a,0}`:

.. math::
    e_{loc} = \lVert r_{O,est} - r_{O,probe} \rVert, \qquad
    e_{orient} = \operatorname{atan2}(\lVert r_1 \times r_2 \rVert,\; r_1 \cdot r_2),
    \quad r_1 = r_{O,probe} - r_{a,0},\; r_2 = r_{O,est} - r_{a,0}.

Table I describes each metric by its median, interquartile range (Q3 − Q1, numpy's
default linear quantiles), mean and sample standard deviation (ddof = 1); successes and
failures are compared with two-sample Student t-tests (equal variances).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._typing import Array

__all__ = [
    "METRICS",
    "PAPER",
    "Describe",
    "TTest",
    "describe",
    "localization_error_cm",
    "orientation_error_deg",
    "student_t_test",
]

#: Table I's rows: the ``estimates.csv`` column, its label and its unit.
METRICS: Mapping[str, tuple[str, str]] = MappingProxyType({
    "final_mse": ("Final MSE", "N²"),
    "loc_err_cm": ("Localization error", "cm"),
    "orient_err_deg": ("Orientation error", "deg"),
    "runtime_s": ("Optimization runtime", "s"),
})


def localization_error_cm(estimate_w: ArrayLike, probe_w: ArrayLike) -> Array:
    """|r_O,est − r_O,probe| in cm.

    Parameters
    ----------
    estimate_w, probe_w : array_like, shape (..., 3)
        Estimated and probed attachment points in {W}, m.

    Returns
    -------
    ndarray, shape (...)
        The distance, cm.
    """
    diff = np.asarray(estimate_w, dtype=float) - np.asarray(probe_w, dtype=float)
    return np.asarray(100.0 * np.linalg.norm(diff, axis=-1), dtype=float)


def orientation_error_deg(estimate_w: ArrayLike, probe_w: ArrayLike,
                          fruit0_w: ArrayLike) -> Array:
    """The angle between r1 = probe − r_a0 and r2 = estimate − r_a0, degrees.

    ``atan2(|r1 × r2|, r1 · r2)``, in [0, 180]; stable at small and near-straight angles.

    Parameters
    ----------
    estimate_w, probe_w, fruit0_w : array_like, shape (..., 3)
        Estimated and probed attachment points and the fruit centre r_a0, in {W}, m.

    Returns
    -------
    ndarray, shape (...)
        The angle, degrees.
    """
    a0 = np.asarray(fruit0_w, dtype=float)
    r1 = np.asarray(probe_w, dtype=float) - a0
    r2 = np.asarray(estimate_w, dtype=float) - a0
    cross = np.linalg.norm(np.cross(r1, r2), axis=-1)
    dot = np.einsum("...i,...i->...", r1, r2)
    return np.asarray(np.degrees(np.arctan2(cross, dot)), dtype=float)


@dataclass(frozen=True)
class Describe:
    """One row of Table I: a metric over one outcome's picks.

    Attributes
    ----------
    median : float
    iqr : float
        Q3 − Q1 (numpy's default linear quantiles).
    mean : float
    std : float
        Sample standard deviation (ddof = 1); NaN with fewer than two values.
    n : int
        Values described (NaN for every statistic when 0).
    """

    median: float
    iqr: float
    mean: float
    std: float
    n: int

    def as_dict(self) -> dict[str, float | int]:
        """The fields as a plain dict."""
        return asdict(self)


def describe(values: ArrayLike) -> Describe:
    """Median, IQR, mean, sample std (ddof = 1) and count of the finite `values`.

    Parameters
    ----------
    values : array_like, shape (n,)
        Non-finite entries (a pick with nothing to describe) are left out.
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = math.nan
        return Describe(median=nan, iqr=nan, mean=nan, std=nan, n=0)
    q1, median, q3 = np.quantile(v, [0.25, 0.5, 0.75])
    # equal values (a batch's runtime is its time / its picks) have no spread: their mean's
    # rounding would otherwise show as a std of 1e-19
    spread = 0.0 if v.min() == v.max() else float(v.std(ddof=1))
    return Describe(
        median=float(median),
        iqr=float(q3 - q1),
        mean=float(v[0]) if spread == 0.0 else float(v.mean()),
        std=spread if v.size > 1 else math.nan,
        n=int(v.size),
    )


@dataclass(frozen=True)
class TTest:
    """A two-sample Student t-test (equal variances), successes against failures.

    Attributes
    ----------
    t : float
        The t statistic, positive when the first sample's mean is the larger.
    p : float
        The two-sided p-value.
    df : int
        Degrees of freedom, n_a + n_b − 2.
    n_a, n_b : int
        Sizes of the two samples.
    """

    t: float
    p: float
    df: int
    n_a: int
    n_b: int

    def as_dict(self) -> dict[str, float | int]:
        """The fields as a plain dict."""
        return asdict(self)


def student_t_test(a: ArrayLike, b: ArrayLike) -> TTest:
    """``scipy.stats.ttest_ind(a, b, equal_var=True)`` on the finite values of each sample.

    NaN t and p when either sample has fewer than two values or both have no spread.
    """
    from scipy import stats  # imported here: scipy.stats is slow to import

    va = np.asarray(a, dtype=float).ravel()
    vb = np.asarray(b, dtype=float).ravel()
    va, vb = va[np.isfinite(va)], vb[np.isfinite(vb)]
    df = va.size + vb.size - 2
    if va.size < 2 or vb.size < 2:
        return TTest(t=math.nan, p=math.nan, df=max(df, 0), n_a=int(va.size), n_b=int(vb.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        res: Any = stats.ttest_ind(va, vb, equal_var=True)
    return TTest(t=float(res.statistic), p=float(res.pvalue), df=int(df),
                 n_a=int(va.size), n_b=int(vb.size))


def _frozen(value: Any) -> Any:
    if isinstance(value, dict):
        return MappingProxyType({k: _frozen(v) for k, v in value.items()})
    return value


#: What the paper reports (Table I, Results and Discussion), for comparison.
#: ``None`` where the paper gives no number. Its runtime statistics leave out three
#: outliers; its failures are described only by two medians and the t-tests' p-values.
PAPER: Mapping[str, Any] = _frozen({
    "source": "Cravetz, Grimm, Davidson: Optimization-Based Mechanical Perception for "
              "Peduncle Localization During Robotic Fruit Harvest (Table I, Results, "
              "Discussion)",
    "success": {
        "n": 70,
        "final_mse": {"median": 0.63, "iqr": 2.15, "mean": 1.6, "std": 1.76},
        "loc_err_cm": {"median": 3.8, "iqr": 5.2, "mean": 5.6, "std": 4.3},
        "orient_err_deg": {"median": 16.8, "iqr": 28.3, "mean": 26.8, "std": 24.0},
        "runtime_s": {"median": 0.06, "iqr": 0.03, "mean": 0.06, "std": 0.03},
    },
    "failed": {
        "n": 35,
        "final_mse": {"median": 3.07, "iqr": None, "mean": None, "std": None},
        "loc_err_cm": {"median": 9.8, "iqr": None, "mean": None, "std": None},
        "orient_err_deg": {"median": None, "iqr": None, "mean": None, "std": None},
        "runtime_s": {"median": None, "iqr": None, "mean": None, "std": None},
    },
    "t_tests": {"loc_err_cm": {"p": 6.4e-5}, "final_mse": {"p": 5.2e-5}},
    "runtime_outliers_excluded": 3,
    "success_loc_err_cm_mean_below_median_mse": 3.0,
    "mean_window_samples": 226,
    "mean_window_duration_s": 0.45,
    "sample_rate_hz": 500,
})
