r"""The nominal l and k refined on what the calibration is for: the free fits' misses.

:mod:`.fit` fits θ jointly with every probed pick's unknowns, each pick's r_O tied to its
probe. Where the model is exact that is the θ the data were made with. Where it is not,
it is the θ under which the model best explains the data *with r_O held at the probe*,
and for the nominal rest length and stiffness that is not the θ under which the method,
r_O free, lands nearest the probe. On pedloc's reference dataset (nothing systematic
wrong) the tied fit wants l0 76 mm against the simulator's 80: its rest block, measured
at the window's first sample (after the pull has begun, the fruit lagging the hand in
its grasp), sees the centre a few mm nearer r_O than l, most on failed grasps. In a free
fit, l and c are nearly degenerate with r_O's position along the line of action, where
the torque lines say little, so that l0 moves r_O along the line by about as much and
the held picks' median error grows from 0.58 to 0.65-0.75 cm. The fruit's correction
and the force-to-torque block are geometric (the grasp's centre, the torque lines'
shift), are what an exact model recovers (``tests/test_calibrate.py``), and stay
the tied fit's.

So l0 and ln c0 are then fitted to the fused method's own batch fit under the
calibrated config (:func:`free_fits`: the windows corrected as the config cuts them,
the spreads it writes): they minimise

.. math:: \sum_j w_j\,\lVert \hat r_{O,j}(l_0, c_0) - p_j\rVert^2 / s_{g(j)}^2
          + (l_0 - l_\text{cfg})^2/\sigma_l^2 + (\ln c_0 - \ln c_\text{cfg})^2/\sigma_k^2,

:math:`p_j` the probe, :math:`s_g^2` the probe's variance plus pick j's group's typical
squared miss per axis (1.4826 MAD; the groups are the picks' outcomes: a failed grasp's
misses are larger, and without their own scale they would set the nominal for the held
ones), :math:`w_j` soft-L1 weights as the tie's, the priors :mod:`.fit`'s. Gauss–Newton
from the tied fit's values, the Jacobian by forward differences of the batch fit (two
extra batch fits per step), each step halved until the objective falls.

Standard errors: the larger of :math:`A^{-1}` (A the normal matrix above, the prior in
it) and the picks' own scatter, at most the prior's σ. The scatter is the jackknife's
over picks, each pick's score put through the normal matrix without it,
:math:`\tfrac{m-1}{m}\sum_j (A - A_j)^{-1}\tilde s_j\tilde s_j^T(A - A_j)^{-1}` (the
one-step leave-one-out, CR3 of the cluster-robust estimators), not :math:`A^{-1}`'s: with
two unknowns from a few picks each pick weighs much in A, and the plain sandwich then
reads their scatter as a third of what it is (on the reference dataset, 5 picks: ln k0's
spread from draw to draw 0.27 against a median se of 0.16), so that the shrinkage keeps
noise as a move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..model import StemModel
from ..solvers.fused.bins import bin_samples, pack
from ..solvers.fused.context import build_context
from ..solvers.fused.gauss_newton import steps
from ..solvers.fused.layout import R_O
from ..solvers.fused.options import FusedOptions
from ..solvers.fused.signal import flatten, sample_noise
from ..window import Window
from .residuals import Theta

__all__ = ["Nominal", "corrected_window", "free_fits", "miss_weights", "refine_nominal"]

#: Gauss–Newton steps at most, halvings per step at most, and the step (in its own
#: standard deviations, squared, summed) below which none is taken. Along l against k
#: the objective is nearly flat where nothing is wrong; up to 8 steps moved the learning
#: curve's held medians by under 0.01 cm on the reference dataset and cost up to 4 times
#: the batch fits.
_MAX_STEPS = 3
_HALVINGS = 3
_STEP_TOL = 1e-2
#: Forward-difference steps of l0 (m) and ln c0; the largest step of ln c0.
_DIFF = np.array([1e-4, 2e-3])
_MAX_LOG_C = 0.2


@dataclass(frozen=True)
class Nominal:
    """What :func:`refine_nominal` found.

    Attributes
    ----------
    rest_length, rest_length_se : float
        l0 and its standard error, m.
    compliance, compliance_se : float
        c0 = 1/k0 and its standard error, m/N.
    fits : int
        Batch fits of the picks it took.
    """

    rest_length: float
    rest_length_se: float
    compliance: float
    compliance_se: float
    fits: int


def corrected_window(window: Window, fruit_shift: Array, torque_block: Array) -> Window:
    """`window` as a config with ``fruit_in_sensor`` moved by `fruit_shift` ({S}, m) and
    the force-to-torque block B (3 x 3, N m per N) added to its wrench correction cuts
    it: the fruit centre moves by R Δa and the torque gains the couple R B F_S; the force,
    and with it the window's samples, are unchanged."""
    rot = window.sensor2world_rot
    force_s = np.einsum("nji,nj->ni", rot, window.force_w)
    return replace(window,
                   fruit_w=window.fruit_w + rot @ fruit_shift,
                   torque_w=window.torque_w + np.einsum("nab,nb->na", rot,
                                                        force_s @ torque_block.T),
                   fruit_in_sensor=np.asarray(window.fruit_in_sensor) + fruit_shift)


def free_fits(windows: list[Window], fused: FusedOptions, theta: Array,
              spreads: tuple[float, float, float],
              own: tuple[Array, Array] | None = None) -> Array:
    """r_O of the fused method's batch fit of `windows` under θ and the spreads of l, k
    and the stem end's offset (:class:`.residuals.Theta`; the fit the calibrated config
    makes), {W}, (m, 3); `own`: each pick's own rest length and compliance, NaN where
    it follows θ's (:class:`.fit.ProbedProblem`)."""
    block = np.asarray(theta[Theta.torque_block], dtype=float).reshape(3, 3)
    cut = [corrected_window(w, np.asarray(theta[Theta.fruit], dtype=float), block)
           for w in windows]
    m = len(windows)
    rest, comp = own if own is not None else (np.full(m, np.nan), np.full(m, np.nan))
    rest = np.where(np.isnan(rest), float(theta[Theta.rest_length]), rest)
    comp = np.where(np.isnan(comp), float(theta[Theta.compliance]), comp)
    stems = [StemModel(stiffness=1.0 / float(c), rest_length=float(r))
             for r, c in zip(rest, comp, strict=True)]
    opts = replace(fused, rest_length_sigma_m=spreads[0], stiffness_rel_sigma=spreads[1],
                   fruit_offset_sigma_m=spreads[2])
    flat = flatten(cut, stems)
    noise = sample_noise(flat, opts)
    bins, means, var = bin_samples(flat, noise, opts.max_bins)
    ctx = build_context(pack(flat, bins, means, var, noise.sigma, range(len(cut))), opts)
    return np.asarray(steps(ctx, opts).x[:, R_O] + ctx.bins.origin)


def miss_weights(e: Array, probe_sigma_m: float, loss_scale: float,
                 groups: Array, kept: NDArray[np.bool_] | None = None
                 ) -> tuple[Array, Array]:
    """Soft-L1 weights of the misses `e` (m, 3) and each pick's variance per axis: the
    probe's plus its group's typical miss's, (1.4826 MAD)², over the picks `kept` (a
    mask, by default all; a group with none kept takes all of its own)."""
    s2 = np.empty(e.shape[0])
    for g in np.unique(groups):
        sel = groups == g
        typical = sel if kept is None or not np.any(sel & kept) else sel & kept
        s2[sel] = probe_sigma_m ** 2 + (1.4826 * float(np.median(np.abs(e[typical])))) ** 2
    q2 = (e * e).sum(axis=1) / (3.0 * s2)
    return np.asarray(1.0 / np.sqrt(1.0 + q2 / loss_scale ** 2)), s2


def _jackknife(a: Array, a_j: Array, score_j: Array) -> Array:
    """The jackknife's covariance over picks from one step of each leave-one-out fit:
    (m-1)/m sum_j d_j d_j^T, d_j = (A - A_j)^-1 s_j; `a` (k, k), `a_j` (m, k, k) each
    pick's part of it, `score_j` (m, k) their (centred) scores."""
    m = score_j.shape[0]
    d = np.linalg.solve(a[None] - a_j, score_j[..., None])[..., 0]
    return np.asarray(d.T @ d * (m - 1) / max(m, 1))


def refine_nominal(windows: list[Window], probes_w: Array, fused: FusedOptions,
                   theta: Array, spreads: tuple[float, float, float], *,
                   config_rest_length: float,
                   config_compliance: float, rest_length_sigma_m: float,
                   stiffness_log_sigma: float, probe_sigma_m: float, loss_scale: float,
                   compliance_limits: tuple[float, float],
                   groups: Array | None = None,
                   own: tuple[Array, Array] | None = None,
                   pick_weights: Array | None = None) -> Nominal:
    """l0 and c0 fitted to the free fits' misses from the probes `probes_w` (see the
    module's text), from θ's (the rest of θ held), c0 kept within `compliance_limits`;
    `own` as :func:`free_fits` takes it; `pick_weights` the joint fit's weights of the
    picks in θ (:func:`.fit.pick_weights`; by default 1), which these multiply, a pick
    weighed 0 left out of the groups' scales too."""
    m = len(windows)
    groups = np.zeros(m, dtype=int) if groups is None else np.asarray(groups)
    omega = np.ones(m) if pick_weights is None else np.asarray(pick_weights, dtype=float)
    kept = omega > 0
    prior = np.array([rest_length_sigma_m ** -2, stiffness_log_sigma ** -2])
    centre = np.array([config_rest_length, math.log(config_compliance)])
    log_lo, log_hi = (math.log(v) for v in compliance_limits)

    def misses(phi: Array) -> Array:
        th = theta.copy()
        th[Theta.rest_length] = phi[0]
        th[Theta.compliance] = math.exp(float(phi[1]))
        return free_fits(windows, fused, th, spreads, own) - probes_w

    def objective(phi: Array, e: Array, w: Array) -> float:
        d = phi - centre
        return float((w * (e * e).sum(axis=1)).sum() + (prior * d * d).sum())

    phi = np.array([float(theta[Theta.rest_length]),
                    math.log(float(theta[Theta.compliance]))])
    e = misses(phi)
    fits = 1
    a_inv = np.diag(1.0 / prior)
    sandwich = np.zeros((2, 2))
    for it in range(_MAX_STEPS + 1):
        weights, s2 = miss_weights(e, probe_sigma_m, loss_scale, groups, kept)
        w = omega * weights / s2
        jac = np.empty((m, 3, 2))
        for k in range(2):
            moved = phi.copy()
            moved[k] += _DIFF[k]
            jac[:, :, k] = (misses(moved) - e) / _DIFF[k]
        fits += 2
        jt = jac.transpose(0, 2, 1)
        a = (w[:, None, None] * (jt @ jac)).sum(axis=0) + np.diag(prior)
        score_j = w[:, None] * (jt @ e[..., None])[..., 0]
        a_inv = np.linalg.inv(a)
        sandwich = _jackknife(a, (w[:, None, None] * (jt @ jac))[kept],
                              score_j[kept] - score_j[kept].mean(axis=0))
        step = -a_inv @ (score_j.sum(axis=0) + prior * (phi - centre))
        if it == _MAX_STEPS or float(step @ a @ step) < _STEP_TOL:
            break
        step *= min(1.0, _MAX_LOG_C / max(abs(float(step[1])), 1e-300))
        before = objective(phi, e, w)
        for _ in range(_HALVINGS + 1):
            trial = phi + step
            trial[1] = min(max(float(trial[1]), log_lo), log_hi)
            e_trial = misses(trial)
            fits += 1
            if objective(trial, e_trial, w) <= before:
                phi, e = trial, e_trial
                break
            step *= 0.5
        else:
            break
    var = np.minimum(np.maximum(np.diag(a_inv), np.diag(sandwich)), 1.0 / prior)
    se = np.sqrt(np.maximum(var, 0.0))
    c0 = math.exp(float(phi[1]))
    return Nominal(rest_length=float(phi[0]), rest_length_se=float(se[0]), compliance=c0,
                   compliance_se=c0 * float(se[1]), fits=fits)
