"""Fit the dataset-wide θ to the probed picks: robust, batched, sparse least squares.

:func:`calibrate_windows` solves :mod:`.residuals`' model with
``scipy.optimize.least_squares`` (trust-region reflective, its Jacobian by finite
analytic and sparse: every pick's rows depend on θ and on that pick's own five unknowns
only) and a ``soft_l1`` loss, in a few passes that re-estimate the block
scales and the spreads of l and k in between. A probe typo or a broken pick then pulls
with a bounded force; the picks whose residuals the loss down-weighted are reported.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..config import Config
from ..solvers.fused.arrays import solve
from ..window import Window
from .residuals import (
    LAYOUT,
    N_GLOBAL,
    N_LOCAL,
    CalibrationData,
    Priors,
    block_scales,
    calibration_data,
    jacobian,
    residuals,
    robust_rows,
    rows_per_pick,
)

__all__ = ["Calibration", "CalibrationOptions", "calibrate_windows"]



@dataclass(frozen=True)
class CalibrationOptions:
    """Settings of :func:`calibrate_windows`.

    Attributes
    ----------
    probe_sigma_m : float
        The probe's noise per axis, m.
    rest_sigma_m : float
        Model error of the stem at rest at the window's first sample, m.
    correction_sigma : float
        Prior σ of each entry of the wrench correction about no correction (about 5 % of
        reading: a sensor off by more is broken, not cross-talk).
    fruit_sigma_m : float
        Prior σ of the correction of ``fruit_in_sensor`` per axis, m.
    loss_scale : float
        Whitened residual beyond which the soft-L1 loss turns linear.
    passes : int
        Solves, with the block scales and spreads re-estimated after each but the last.
    min_picks : int
        Fewer probed picks than this are refused.
    """

    probe_sigma_m: float = 0.002
    rest_sigma_m: float = 0.002
    correction_sigma: float = 0.05
    fruit_sigma_m: float = 0.005
    loss_scale: float = 1.0
    passes: int = 3
    min_picks: int = 3


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate_windows` found.

    Attributes
    ----------
    fruit_in_sensor, fruit_in_sensor_se : ndarray, shape (3,)
        The corrected fruit centre in {S} and its standard errors, m.
    wrench_correction, wrench_correction_se : ndarray, shape (6, 6)
        The whole correction C (the one the windows had, times the increment found) and
        the standard errors of the increment's entries (0 for the torque columns, which
        are not estimated: see :mod:`.residuals`).
    rest_length, rest_length_se : float
        Nominal l and its standard error, m.
    stiffness, stiffness_se : float
        Nominal k and its standard error, N/m.
    rest_length_sigma_m, rest_length_sigma_se : float
        The spread of l from pick to pick and its standard error, m.
    stiffness_rel_sigma, stiffness_rel_sigma_se : float
        The relative spread of k from pick to pick and its standard error.
    picks : tuple of str
        The picks it was fitted to.
    weights : ndarray, shape (m,)
        Per pick, the loss's weight on its worst-fitting part (its probe, or its data): 1
        for a pick the fit took at face value.
    probe_offset_m : ndarray, shape (m,)
        How far each pick's fitted r_O lies from its probe, m.
    scales : ndarray, shape (3,)
        The final torque (N m), direction (N) and magnitude (m) scales.
    iterations : int
        Residual evaluations, all passes.
    elapsed_s : float
        Wall-clock time, s.
    """

    fruit_in_sensor: Array
    fruit_in_sensor_se: Array
    wrench_correction: Array
    wrench_correction_se: Array
    rest_length: float
    rest_length_se: float
    stiffness: float
    stiffness_se: float
    rest_length_sigma_m: float
    rest_length_sigma_se: float
    stiffness_rel_sigma: float
    stiffness_rel_sigma_se: float
    picks: tuple[str, ...]
    weights: Array
    probe_offset_m: Array
    scales: Array
    iterations: int
    elapsed_s: float

    def down_weighted(self, below: float = 0.5) -> list[tuple[str, float, float]]:
        """(pick, weight, probe offset m) of the picks the loss weighed below `below`
        times the median pick's weight (every pick's model error is down-weighted a
        little; these stand out)."""
        cut = below * float(np.median(self.weights)) if self.weights.size else 0.0
        return [(p, float(w), float(o)) for p, w, o in
                zip(self.picks, self.weights, self.probe_offset_m, strict=True) if w < cut]

    def apply(self, config: Config) -> Config:
        """`config` with this calibration in ``[model]`` and ``[calibration]``."""
        model = replace(config.model, stiffness=float(self.stiffness),
                        rest_length=float(self.rest_length),
                        fruit_in_sensor=(float(self.fruit_in_sensor[0]),
                                         float(self.fruit_in_sensor[1]),
                                         float(self.fruit_in_sensor[2])))
        cal = replace(config.calibration,
                      wrench_correction=tuple(float(v) for v in self.wrench_correction.ravel()),
                      rest_length_sigma_m=float(self.rest_length_sigma_m),
                      stiffness_rel_sigma=float(self.stiffness_rel_sigma))
        return replace(config, model=model, calibration=cal)


#: Starting scales of the torque (N m), direction (N) and magnitude (m) blocks.
_START_SCALES = np.array([0.005, 0.05, 0.002])
#: Lowest scales: a noiseless simulation still gets finite weights.
_SCALE_FLOORS = np.array([2e-4, 0.005, 2e-4])
#: The σ of the picks' l_j and ln k_j about l0 and ln k0 in the fit: broad, so that each
#: pick's own values come from its data (the robust loss makes l0, ln k0 robust centres).
_BROAD_SPREADS = (0.02, 0.5)
#: Lowest spreads of l (m) and ln k.
_SPREAD_FLOORS = (5e-4, 0.01)


def _spread(x: Array, centre: float, var: Array, floor: float) -> float:
    """A robust σ of `x` about `centre` (1.4826 MAD) less the typical variance `var` of
    each value's own estimate, at least `floor`."""
    raw = 1.4826 * float(np.median(np.abs(x - centre)))
    return max(math.sqrt(max(raw**2 - float(np.median(var)), 0.0)), floor)


def _start(data: CalibrationData, config: Config) -> Array:
    m = data.n_picks
    x = np.zeros(N_GLOBAL + N_LOCAL * m)
    x[LAYOUT.rest_length] = config.model.rest_length
    x[LAYOUT.log_stiffness] = math.log(config.model.stiffness)
    local = x[N_GLOBAL:].reshape(m, N_LOCAL)
    d0 = np.einsum("mji,mj->mi", data.rot0, data.probe_w - data.pos0) - data.fruit_in_sensor
    local[:, 3] = np.linalg.norm(d0, axis=1)
    local[:, 4] = math.log(config.model.stiffness)
    return x


def _weights(x: Array, data: CalibrationData, priors: Priors, scale: float) -> Array:
    """Per pick, the soft-L1 weight of its probe and of its data, the smaller."""
    m = data.n_picks
    rows = rows_per_pick(int(data.mask.shape[1]))
    r = residuals(x, data, priors)[: m * rows].reshape(m, rows)
    w = 1.0 / np.sqrt(1.0 + (r / scale) ** 2)
    n = int(data.mask.shape[1])
    keep = np.concatenate((np.repeat(data.mask, 3, axis=1), np.repeat(data.mask, 3, axis=1),
                           data.mask), axis=1) > 0
    data_w = np.array([float(np.sum((r[j, :7 * n] ** 2 * w[j, :7 * n])[keep[j]])
                             / max(np.sum(r[j, :7 * n][keep[j]] ** 2), 1e-300))
                       for j in range(m)])
    probe_w = w[:, 7 * n + 1: 7 * n + 4].min(axis=1)
    return np.asarray(np.minimum(data_w, probe_w))


def _soft_l1(r: Array, scale: float, robust: NDArray[np.bool_]) -> tuple[float, Array]:
    """The cost, soft-L1 on the `robust` rows (sum 2 f^2 (sqrt(1 + (r/f)^2) - 1)) and
    quadratic on the others (the priors), and its IRLS weights."""
    z = np.sqrt(1.0 + (r[robust] / scale) ** 2)
    w = np.ones_like(r)
    w[robust] = 1.0 / z
    quad = r[~robust]
    return float(2.0 * scale**2 * np.sum(z - 1.0) + np.dot(quad, quad)), w


def _robust_gauss_newton(x: Array, data: CalibrationData, priors: Priors,
                         scale: float) -> tuple[Array, Array, int]:
    """Minimise the soft-L1 cost of :func:`residuals` from `x`: Gauss-Newton on the
    reweighted normal equations (iteratively reweighted least squares), Levenberg-damped
    where a step would raise the cost. The normal matrix is small (41 + 5 per pick
    unknowns) and built from the sparse Jacobian in one product.

    Returns x, the inverse of the reweighted normal matrix there (the covariance of x for
    whitened residuals) and the number of residual evaluations.
    """
    robust = robust_rows(data.n_picks, int(data.mask.shape[1]))
    r = residuals(x, data, priors)
    cost, w = _soft_l1(r, scale, robust)
    damping = 1e-6
    n_eval = 1
    hessian = np.eye(x.size)
    for _ in range(_MAX_STEPS):
        jac = jacobian(x, data, priors)
        jw = jac.multiply(w[:, None]).tocsr()
        hessian = np.asarray((jac.T @ jw).todense())
        grad = np.asarray(jw.T @ r).ravel()
        diag = np.maximum(np.diag(hessian), 1e-12)
        while True:
            step = _solve(hessian + damping * np.diag(diag), -grad[:, None])[:, 0]
            x_new = x + step
            r_new = residuals(x_new, data, priors)
            n_eval += 1
            cost_new, w_new = _soft_l1(r_new, scale, robust)
            if np.isfinite(cost_new) and cost_new <= cost:
                damping = max(damping / 10.0, 1e-9)
                break
            damping *= 10.0
            if damping > 1e8:
                return x, _inverse(hessian), n_eval
        done = cost - cost_new <= _RTOL * max(cost, 1e-300)
        x, r, cost, w = x_new, r_new, cost_new, w_new
        if done:
            break
    return x, _inverse(hessian), n_eval


def _solve(a: Array, b: Array) -> Array:
    """a^-1 b for one symmetric a (through LAPACK directly: small matrices)."""
    return np.asarray(solve(a[None], b[None])[0])


def _inverse(a: Array) -> Array:
    """The inverse of the normal matrix, the pseudo-inverse if it is singular."""
    out = _solve(a, np.eye(a.shape[0]))
    return out if np.isfinite(out).all() else np.asarray(np.linalg.pinv(a), dtype=float)


#: Steps per solve at most, and the relative cost decrease at which a solve stops.
_MAX_STEPS = 30
_RTOL = 1e-9


def calibrate_windows(windows: list[Window], probes_w: Array, names: list[str],
                      config: Config, *,
                      options: CalibrationOptions | None = None) -> Calibration:
    """Fit θ to probed picks' windows (all windowed under `config`).

    Parameters
    ----------
    windows : list of Window
        The probed picks' windows.
    probes_w : array_like, shape (m, 3)
        Their probed attachment points in {W}, m.
    names : list of str
        Their trial names (for the report).
    config : Config
        The configuration the windows were cut with (its ``fruit_in_sensor``, wrench
        correction, nominal k and l are the starting point).

    Raises
    ------
    ConfigError
        Fewer than ``options.min_picks`` probed picks.
    """
    from ..errors import ConfigError

    opts = options or CalibrationOptions()
    started = time.perf_counter()
    m = len(windows)
    if m < opts.min_picks:
        raise ConfigError(f"calibrate: {m} probed pick(s) could be windowed, need at least "
                          f"{opts.min_picks}")
    data = calibration_data(windows, np.asarray(probes_w, dtype=float))
    x = _start(data, config)
    priors = Priors(probe_sigma_m=opts.probe_sigma_m, rest_sigma_m=opts.rest_sigma_m,
                    rest_length_sigma_m=_BROAD_SPREADS[0], stiffness_rel_sigma=_BROAD_SPREADS[1],
                    correction_sigma=opts.correction_sigma, fruit_sigma_m=opts.fruit_sigma_m,
                    scales=_START_SCALES.copy())
    nfev = 0
    cov = np.eye(x.size)
    for p in range(opts.passes):
        x, cov, n_eval = _robust_gauss_newton(x, data, priors, opts.loss_scale)
        nfev += n_eval
        if p < opts.passes - 1:
            priors = replace(priors, scales=block_scales(x, data, _SCALE_FLOORS))
    local = x[N_GLOBAL:].reshape(m, N_LOCAL)
    # the spreads: of the picks' own l_j and ln k_j (their priors are broad), less what
    # their own standard errors add
    var_local = np.diag(cov)[N_GLOBAL:].reshape(m, N_LOCAL)
    sigma_l = _spread(local[:, 3], x[LAYOUT.rest_length], var_local[:, 3], _SPREAD_FLOORS[0])
    sigma_k = _spread(local[:, 4], x[LAYOUT.log_stiffness], var_local[:, 4], _SPREAD_FLOORS[1])
    # a last solve with those spreads as the priors of l_j and ln k_j: l0 and ln k0, and
    # their standard errors, as the hierarchical model has them
    priors = replace(priors, rest_length_sigma_m=sigma_l, stiffness_rel_sigma=sigma_k)
    x, cov, n_eval = _robust_gauss_newton(x, data, priors, opts.loss_scale)
    nfev += n_eval
    local = x[N_GLOBAL:].reshape(m, N_LOCAL)
    se = np.sqrt(np.maximum(np.diag(cov)[:N_GLOBAL], 0.0))
    increment = np.eye(6)
    increment[:, :3] += x[LAYOUT.correction].reshape(6, 3)
    correction_se = np.zeros((6, 6))
    correction_se[:, :3] = se[LAYOUT.correction].reshape(6, 3)
    k0 = math.exp(x[LAYOUT.log_stiffness])
    spread_se = 1.0 / math.sqrt(2.0 * max(m - 1, 1))
    return Calibration(
        fruit_in_sensor=data.fruit_in_sensor + x[LAYOUT.fruit],
        fruit_in_sensor_se=se[LAYOUT.fruit],
        wrench_correction=increment @ config.calibration.correction_matrix,
        wrench_correction_se=correction_se,
        rest_length=float(x[LAYOUT.rest_length]), rest_length_se=float(se[LAYOUT.rest_length]),
        stiffness=k0, stiffness_se=k0 * float(se[LAYOUT.log_stiffness]),
        rest_length_sigma_m=sigma_l, rest_length_sigma_se=sigma_l * spread_se,
        stiffness_rel_sigma=sigma_k, stiffness_rel_sigma_se=sigma_k * spread_se,
        picks=tuple(names), weights=_weights(x, data, priors, opts.loss_scale),
        probe_offset_m=np.linalg.norm(local[:, :3], axis=1), scales=priors.scales,
        iterations=nfev, elapsed_s=time.perf_counter() - started)
