r"""Fit the dataset-wide θ to the probed picks: robust Gauss–Newton, the picks eliminated.

:func:`calibrate_windows` solves :mod:`.residuals`' model. It starts where the fused
method's own batch fit of the probed picks ends (their x_j, and the block scales each
pick's fit found, held from there), then takes Gauss–Newton steps on all unknowns at
once: per pick the fused method's own normal equations in :math:`x_j` (14 x 14, from
``linearise`` and ``normal_equations``) plus the probe's tie and the torque block's
terms in B; θ couples the picks only through small blocks :math:`H_{j\theta}`. As in
bundle adjustment each step eliminates the picks' unknowns (a batched 14 x 14 solve per
pick) and solves the reduced system in θ alone (Schur complement,
:math:`S = H_{\theta\theta} - \sum_j H_{\theta j}H_{jj}^{-1}H_{j\theta}`), then
back-substitutes: a step costs about one linearisation of the batch.

Robust loss, in two stages. The first pass is convex: the probe's tie carries a soft-L1
weight, :math:`w_j = 1/\sqrt{1 + q_j^2/c^2}` with :math:`q_j` the fitted r_O's distance
from its probe in units of the picks' typical one (iteratively reweighted), so that a
probe typo or a broken pick pulls θ with a bounded force. Bounded is not removed: one
10 cm typo of 40 picks still moved θ by 1–3 of its standard errors, through the tie and
through what the tie does to the pick's own unknowns (along the line of action r_O is
pulled to the probe at the cost of the pick's l_j and c_j, and so of l0, k0 and the
spreads). From there on the picks are weighed by a redescending loss (:func:`pick_weights`,
Tukey's biweight, c = ``reject_scale``): each pick's strain is its probe's distance from
where its data alone put r_O, in that fit's covariance with the probe's noise
(:func:`free_misses`: the tie taken out, so what the tie did to the pick's other
unknowns does not hide it), scaled by its outcome's typical strain (a median, over the
picks kept). The weight multiplies the pick's whole objective in θ (its Schur complement
and reduced score; its tie too, so that a pick left out relaxes to its own fit) and its
place in the spreads' and c0's medians and in the nominal's refit: a pick beyond c is
left out of the calibration altogether, as if it had not been given. A typo and a
broken recording look alike (the data and the probe disagree), so neither part is
trusted. The weights are refreshed between passes until they settle. Those weighed
below half the median are reported.

Passes: the first with broad priors on the picks' :math:`l_j` and :math:`c_j`; then,
until they settle, the spreads of :math:`l_j`, :math:`\ln c_j` and :math:`\delta_j` about
their centres become the next pass's priors (a robust EM for the hierarchical variances,
:func:`_spread`); the last ones are the reported ``rest_length_sigma_m`` and
``stiffness_rel_sigma``. :math:`c_0` is the picks' median :math:`c_j` between passes
(:func:`_centre_compliance`), not a Gauss–Newton unknown.

Priors (a maximum-a-posteriori calibration): every entry of θ has one centred on the
config's own value, with a σ from PHYSICS.md (:class:`CalibrationOptions`): Δa and B
about no correction, :math:`l_0` about ``rest_length`` (in the Gauss–Newton system, so
in S), :math:`\ln c_0` about the config's :math:`-\ln k` (the picks' median shrunk
towards it, precision-weighted), and the spreads of l and ln c pooled with the config's
own as ``spread_prior_picks`` picks' worth. A few picks move θ only as far as their
evidence outweighs the prior; many move it freely.

After the joint fit (each a switch of :class:`CalibrationOptions`): every block of θ
(the force-to-torque block, the fruit's correction, l0, ln c0) is shrunk towards the
config by its own standard errors (:func:`shrunk`: an empirical-Bayes posterior mean, so
that noise about the model's own error is not written as a correction), and l0 and c0,
between the two, are refitted to what the calibration is for, the fused method's free
fits' misses from the probes (:mod:`.predict`: the tied fit's l and k are not the free
fit's).

Standard errors: the larger of the model's (:math:`S^{-1}`, the prior in it) and the
picks' own scatter (the sandwich over picks, :math:`S^{-1}(\sum_j \tilde s_j\tilde
s_j^T)S^{-1}\,m/(m-1)` with :math:`\tilde s_j` pick j's reduced score less the picks'
mean, the prior's pull at the MAP), since one pick's bins share its model error; at most
the prior's σ. The spreads written are a new pick's about the calibrated centres: the
picks' spread and the centre's standard error in quadrature.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..api import calibrated_options, stem_for
from ..config import Config
from ..limits import REST_LENGTH_M, STIFFNESS_N_PER_M
from ..solvers.fused.arrays import solve
from ..solvers.fused.gauss_newton import linearise, normal_equations, steps
from ..solvers.fused.layout import COMPLIANCE, FRUIT_OFFSET, R_O, REST, REST_LENGTH, TORQUE
from ..solvers.fused.options import FusedOptions
from ..solvers.fused.priors import prior_template, priors
from ..window import Window
from .predict import miss_weights, refine_nominal
from .residuals import N_THETA, Theta, build, torque_pieces
from .result import Calibration, CalibrationOptions

__all__ = ["Calibration", "CalibrationOptions", "ProbedProblem", "calibrate_windows",
           "rest_from_calibrated_centre", "shrunk"]


#: The σ of the picks' l_j (m) and relative c_j about l0 and c0 in the first pass:
#: broad, so that each pick's own values come from its data.
_BROAD_SPREADS = (0.02, 0.5)
#: Lowest and highest spreads of l (m), of ln k and of δ (m, per axis: the stem's end is
#: on the fruit, whose radius is at most about 5 cm).
_SPREAD_FLOORS = (1e-3, 0.02, 1e-3)
_SPREAD_CEILINGS = (0.05, 1.0, 0.05)
#: A step is the last when θ moved by less than this in its own standard deviations
#: (squared, summed) and every r_O by less than _STEP_TOL_M.
_THETA_TOL = 1e-4
_STEP_TOL_M = 1e-5
#: Step caps: r_O per pick, Δa, m.
_MAX_STEP_M = (0.01, 0.005)


def weighted_median(values: Array, weights: Array) -> float:
    """The median of `values` (m,) or (m, k) with each row weighing `weights` (m,): the
    value below and above which half the weight lies, the two middle values' mean
    where the halves meet at one (so that equal weights give :func:`numpy.median`)."""
    rows = np.asarray(values, dtype=float).reshape(values.shape[0], -1)
    w = np.broadcast_to(np.asarray(weights, dtype=float)[:, None], rows.shape).ravel()
    v = rows.ravel()
    v, w = v[w > 0], w[w > 0]
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cum = np.cumsum(w)
    half = 0.5 * cum[-1]
    k = int(np.searchsorted(cum, half * (1.0 - 1e-12)))
    if math.isclose(float(cum[k]), half, rel_tol=1e-9) and k + 1 < v.size:
        return 0.5 * float(v[k] + v[k + 1])
    return float(v[k])


def _spread(x: Array, centre: Array | float, var: Array, floor: float,
            ceiling: float, weights: Array, prior: tuple[float, float] | None = None
            ) -> float:
    """The picks' spread about `centre` for the next pass, within [floor, ceiling]: the
    expectation step of an EM for a hierarchical variance, robust, s² = (1.4826 MAD of
    the estimates `x`)² + the median of their own variances `var` (estimates under a
    prior shrink towards its centre; their variances put back what they lost), each pick
    weighing its `weights` (the picks' weights in θ). With a `prior` (s0, ν0), pooled with
    it as ν0 picks of spread s0: (ν0 s0² + m s²)/(ν0 + m), m the picks' weight."""
    raw = 1.4826 * weighted_median(np.abs(x - centre), weights)
    var_hat = raw**2 + weighted_median(var, weights)
    if prior is not None:
        s0, nu0 = prior
        m = float(np.sum(weights))
        var_hat = (nu0 * s0 * s0 + m * var_hat) / (nu0 + m)
    return min(max(math.sqrt(var_hat), floor), ceiling)


def _log_compliance_prior(prob: ProbedProblem, m: float, spread: float
                          ) -> tuple[float, float]:
    """The variance of the picks' median ln c_j as the centre of ln c0 (1.2533 s/√m, m
    the picks' weight), and the prior's: (median's, prior's)."""
    return (1.2533 * spread) ** 2 / m, prob.opts.stiffness_log_sigma ** 2


def _centre_compliance(state: _State, prob: ProbedProblem) -> float:
    """c0 for the next pass: the picks' median c_j (in logs), shrunk towards the
    config's 1/k by its prior (precision-weighted in logs: the median's variance is
    1.2533² s²/m, s the robust spread of ln c_j), within pedloc's plausible
    stiffnesses. Not a least-squares centre: c's prior is one-sided (tight on the stiff
    side, weak on the soft), and its weighted centre runs to the stiffest pick's c_j,
    to c = 0 if one pick's is."""
    follows = np.isnan(prob.own_compliance) & (state.omega > 0)
    log_c = np.log(np.maximum(state.x[follows, COMPLIANCE], 1e-12))
    if log_c.size == 0:  # every pick's k is its own: nothing informs c0
        return math.exp(prob.log_c_config)
    w = state.omega[follows]
    med = weighted_median(log_c, w)
    spread = max(1.4826 * weighted_median(np.abs(log_c - med), w), _SPREAD_FLOORS[1])
    v_med, v_prior = _log_compliance_prior(prob, float(w.sum()), spread)
    centre = (med / v_med + prob.log_c_config / v_prior) / (1.0 / v_med + 1.0 / v_prior)
    lo, hi = STIFFNESS_N_PER_M
    return float(min(max(math.exp(centre), 1.0 / hi), 1.0 / lo))


def _spreads(state: _State, prob: ProbedProblem) -> tuple[float, float, float]:
    """The spreads of l_j (m), ln c_j and δ_j (m, per axis) about their centres in θ,
    each pooled with the config's own (the fused priors it sets), each pick weighing its
    weight in θ."""
    x, theta, var, w = state.x, state.theta, state.hinv_diag, state.omega
    c = np.maximum(x[:, COMPLIANCE], 1e-9)
    nu0 = prob.opts.spread_prior_picks
    return (_spread(x[:, REST_LENGTH], prob.rest_length_centres(theta), var[:, REST_LENGTH],
                    _SPREAD_FLOORS[0], _SPREAD_CEILINGS[0], w,
                    (prob.fused.rest_length_sigma_m, nu0)),
            _spread(np.log(c), np.log(prob.compliance_centres(theta)),
                    var[:, COMPLIANCE] / c**2, _SPREAD_FLOORS[1], _SPREAD_CEILINGS[1], w,
                    (prob.fused.stiffness_rel_sigma, nu0)),
            # δ_j: the grasp's scatter and where the stem leaves the fruit, about the
            # calibrated centre (a lab proxy's few mm, centimetres on hanging fruit)
            _spread(x[:, FRUIT_OFFSET], theta[Theta.fruit][None, :], var[:, FRUIT_OFFSET],
                    _SPREAD_FLOORS[2], _SPREAD_CEILINGS[2], w,
                    (prob.fused.fruit_offset_sigma_m, nu0)))


def _reweigh(state: _State, prob: ProbedProblem) -> None:
    """The picks' weights in θ for the next pass, from `state`'s strains (in place);
    the groups' scales over the picks it kept (all, after the convex stage); at least
    ``min_picks`` (the least-missing) are kept."""
    opts = prob.opts
    omega = pick_weights(state.strain, opts.reject_scale, prob.groups, state.omega > 0)
    if np.count_nonzero(omega > 0) < opts.min_picks:
        keep = np.argsort(-omega, kind="stable")[:opts.min_picks]
        omega[keep] = np.maximum(omega[keep], 1e-3)
    state.omega = omega


#: Passes after the first at most, and the relative change of the spreads and the change
#: of the picks' weights in θ that end them.
_SPREAD_PASSES = 4
_SPREAD_RTOL = 0.1
_WEIGHT_TOL = 0.05


@dataclass
class _State:
    x: Array             # (m, 14) the picks' unknowns, centred as the fused fit has them
    theta: Array         # (14,)
    weights: Array       # (m,) the probe ties' robust weights (soft-L1)
    omega: Array         # (m,) the picks' weights in θ (Tukey's biweight; 0: left out)
    misses: Array        # (m, 3) the picks' free misses from their probes, m
    strain: Array        # (m,) their squared distances in their covariances
    cov: Array           # (14, 14) θ's covariance (model)
    sandwich: Array      # (14, 14) θ's covariance (picks' scatter)
    hinv_diag: Array     # (m, 14) the picks' own variances given θ
    steps: int


class ProbedProblem:
    """The probed picks as the fused method sees them, with their probes and θ's priors."""

    def __init__(self, windows: list[Window], probes_w: Array, config: Config,
                 opts: CalibrationOptions,
                 overrides: Sequence[tuple[float | None, float | None]] | None = None,
                 groups: Sequence[str] | None = None) -> None:
        self.fused = FusedOptions(**calibrated_options(config, "fused", {}))
        self.opts = opts
        # each pick's group (its outcome) as an integer: its misses' own scale
        self.groups = (np.zeros(len(windows)) if groups is None else
                       np.unique(np.asarray(groups), return_inverse=True)[1].astype(float))
        given = list(overrides) if overrides is not None else [(None, None)] * len(windows)
        # a pick whose trials.csv row gives its k or l is centred on it, as the fit of it
        # is, and does not inform the nominal (NaN: the pick follows θ)
        self.own_compliance = np.array([math.nan if k is None else 1.0 / k for k, _ in given])
        self.own_rest_length = np.array([math.nan if r is None else r for _, r in given])
        stems = [stem_for(config, stiffness=k, rest_length=r) for k, r in given]
        self.ctx, regressors, rot = build(windows, stems, self.fused)
        self.pieces = torque_pieces(self.ctx, regressors, rot)
        self.probe = np.asarray(probes_w, dtype=float) - self.ctx.bins.origin   # centred
        first = steps(self.ctx, self.fused)         # the uncalibrated fit: start and scales
        self.start = first.x.copy()
        self.block_weights = self.ctx.block_use[None, :] / first.scales
        self.m = len(windows)
        # θ's priors: precision and centre (no correction; the config's nominal l; c0
        # has its own, see _centre_compliance)
        prior_diag = np.zeros(N_THETA)
        prior_diag[Theta.fruit] = opts.fruit_sigma_m ** -2
        prior_diag[Theta.torque_block] = opts.correction_sigma ** -2
        prior_diag[Theta.rest_length] = opts.rest_length_sigma_m ** -2
        self.theta_prior = prior_diag
        self.theta_centre = np.zeros(N_THETA)
        self.theta_centre[Theta.rest_length] = config.model.rest_length
        self.log_c_config = -math.log(config.model.stiffness)

    def prior_pieces(self, theta: Array, spreads: tuple[float, float, float]
                     ) -> tuple[Array, Array, Array]:
        """The picks' priors (fused's, with the spreads of l, c and δ) centred on θ:
        weight, mean, one-sided, each per pick."""
        fused = replace(self.fused, rest_length_sigma_m=spreads[0],
                        stiffness_rel_sigma=spreads[1], fruit_offset_sigma_m=spreads[2])
        tpl = prior_template(fused)
        m = self.m
        c0 = self.compliance_centres(theta)
        weight = np.repeat(tpl.weight[None], m, axis=0)
        mean = np.repeat(tpl.mean[None], m, axis=0)
        mean[:, FRUIT_OFFSET] = theta[Theta.fruit]
        mean[:, REST_LENGTH] = self.rest_length_centres(theta)
        mean[:, COMPLIANCE] = c0
        one_sided = np.repeat(tpl.one_sided[None], m, axis=0)
        one_sided[:, :2, 0] /= (c0 * c0)[:, None]
        one_sided[:, 2, 0] /= c0
        return weight, mean, one_sided

    def rest_length_centres(self, theta: Array) -> Array:
        """Each pick's prior centre of l, (m,): its own where given, else θ's l0."""
        own = self.own_rest_length
        return np.where(np.isnan(own), float(theta[Theta.rest_length]), own)

    def compliance_centres(self, theta: Array) -> Array:
        """Each pick's prior centre of c, (m,): its own where given, else θ's c0."""
        own = self.own_compliance
        return np.where(np.isnan(own), float(theta[Theta.compliance]), own)


def shrunk(value: Array, centre: Array, se: Array) -> Array:
    r"""`value` shrunk towards `centre` by its own standard errors `se`, an empirical-Bayes
    posterior mean: with the block's p entries spread about the centre as
    :math:`N(0, \tau^2)` and each estimated with its se, the marginal likelihood's
    :math:`\hat\tau^2 = \max(0, z^2/p - 1)\,\overline{se^2}` gives
    :math:`c + \max(0, 1 - p/z^2)\,(v - c)`, :math:`z^2` the squared distance in
    standard errors. A block its data cannot tell from the centre goes back to it, one
    far outside its noise stays (less p/z² of its move)."""
    p = value.size
    d = value - centre
    z2 = float(((d / np.maximum(se, 1e-300)) ** 2).sum())
    return np.asarray(centre + max(0.0, 1.0 - p / max(z2, 1e-300)) * d)


def _robust_weights(x: Array, probe: Array, sigma: float, c: float) -> Array:
    """Soft-L1 weights of the probes' ties: the fitted r_O's distance from its probe in
    units of the picks' typical one (1.4826 MAD per axis, with the probe's σ), as
    :func:`.predict.miss_weights` weighs the free fits' misses (one group here)."""
    e = x[:, R_O] - probe
    return miss_weights(e, sigma, c, np.zeros(e.shape[0]))[0]


def free_misses(x: Array, probe: Array, normal: Array, tie: Array,
                probe_var: float) -> tuple[Array, Array]:
    r"""Each pick's miss from its probe with the probe's tie taken out, {W}, (m, 3): where
    its data and priors alone put r_O, less the probe (the deletion residual); and its
    squared distance in its own covariance, (m,).

    With the tie :math:`\tfrac12 t\lVert r_O - p\rVert^2` in the pick's normal matrix
    `normal` (`tie` = t, (m,)), the tied miss :math:`e_t` and the free one are related by
    :math:`e_f = (I + tV)\,e_t`, V the free fit's covariance of r_O (the r_O block of the
    inverse of `normal` less the tie): exact for a quadratic objective, one Newton step
    otherwise. The distance is :math:`d^2 = e_f^T(V + \sigma_p^2 I)^{-1}e_f`
    (`probe_var` = :math:`\sigma_p^2`): how hard the probe strains the pick's data. A
    typo strains them by its size over what they know of r_O, whatever the tie did to
    the pick's other unknowns (along the line of action the tie moves r_O at the cost of
    l_j and c_j, and the tied miss alone hides it); a pick whose data barely know where
    r_O is (its free fit far off) is not strained by a good probe, and the probe tells it
    much."""
    free = normal.copy()
    free[:, R_O, R_O] -= tie[:, None, None] * np.eye(3)
    v = np.linalg.inv(free)[:, R_O, R_O]
    e_t = x[:, R_O] - probe
    e_f = e_t + tie[:, None] * np.einsum("mab,mb->ma", v, e_t)
    d2 = np.einsum("ma,ma->m", e_f,
                   np.linalg.solve(v + probe_var * np.eye(3), e_f[..., None])[..., 0])
    return np.asarray(e_f), np.asarray(d2)


#: The median of the χ² distribution with 3 degrees of freedom.
_CHI2_3_MEDIAN = 2.3660


def pick_weights(d2: Array, c: float, groups: Array,
                 kept: NDArray[np.bool_] | None = None) -> Array:
    r"""The picks' weights in θ, (m,): Tukey's biweight of their probes' strains `d2`
    (:func:`free_misses`), :math:`(1 - q^2/c^2)^2` below c and 0 beyond, with
    :math:`q^2 = d^2 / (3\kappa_g)` and :math:`\kappa_g` = the median :math:`d^2` of pick
    j's group (outcome) over that of :math:`\chi^2_3`, at least 1 (the model's own error,
    which the covariances leave out, in the typical pick's units; q is then a per-axis
    RMS, typically 0.9; a probe is never held to better than its own noise): a pick its
    probe strains by many typical strains is left out of θ (its probe a typo, or its
    recording broken: the data cannot tell which, so none of it is trusted). c = 4.685 is
    Tukey's constant for 95 % efficiency on normal residuals. The scales are over the
    picks `kept` (a mask; by default all), so that a pick left out does not widen them."""
    q2 = np.empty(d2.shape[0])
    for g in np.unique(groups):
        sel = groups == g
        typical = sel if kept is None or not np.any(sel & kept) else sel & kept
        kappa = max(float(np.median(d2[typical])) / _CHI2_3_MEDIAN, 1.0)
        q2[sel] = d2[sel] / (3.0 * kappa)
    return np.asarray(np.maximum(0.0, 1.0 - q2 / (c * c)) ** 2)


def rest_from_calibrated_centre(prob: ProbedProblem, x: Array, theta: Array, normal: Array,
                                grad: Array, h_xt: Array, h_tt: Array, g_t: Array) -> None:
    r"""Measure each pick's rest block from the calibrated fruit centre, in place.

    The fused method measures the rest length from the nominal centre r_a0 (the origin),
    :math:`|r_O| - l`, so that a pick's own δ (mostly the stem's exit off the centre) does
    not move it (:mod:`pedloc.solvers.fused.rest`). Δa is not a pick's own: it moves the
    centre itself, and the calibrated config measures from :math:`r_{a0} + R_0\Delta a`.
    Left at r_a0, each pick's l_j absorbs the part of Δa along its stem, its magnitude
    block then pins that part of δ_j to the old centre, and Δa (the δ_j's centre) is
    shrunk towards the config's value by a quarter or so. Here the block's residual is
    :math:`|r_O - R_0\Delta a| - l`: the fused normal equations' rest terms are swapped
    for these, and its couplings in Δa added."""
    w = prob.block_weights[:, REST]
    rot0 = prob.ctx.bins.rot0
    r_o = x[:, R_O]
    # the fused terms, J0 = (r_O/|r_O|, -1) on (r_O, l), r0 = |r_O| - l
    n0 = np.linalg.norm(r_o, axis=1)
    u0 = r_o / np.maximum(n0, 1e-12)[:, None]
    r0 = n0 - x[:, REST_LENGTH]
    v = r_o - np.einsum("mab,b->ma", rot0, theta[Theta.fruit])
    n1 = np.linalg.norm(v, axis=1)
    u1 = v / np.maximum(n1, 1e-12)[:, None]
    r1 = n1 - x[:, REST_LENGTH]
    rest_cols = [*range(R_O.start, R_O.stop), REST_LENGTH]
    j0 = np.concatenate((u0, -np.ones((x.shape[0], 1))), axis=1)
    j1 = np.concatenate((u1, -np.ones((x.shape[0], 1))), axis=1)
    idx = np.ix_(range(x.shape[0]), rest_cols, rest_cols)
    normal[idx] += w[:, None, None] * (j1[:, :, None] * j1[:, None, :]
                                       - j0[:, :, None] * j0[:, None, :])
    grad[:, rest_cols] += w[:, None] * (j1 * r1[:, None] - j0 * r0[:, None])
    # dr1/dΔa = -R0^T u1
    jt = -np.einsum("mab,ma->mb", rot0, u1)
    h_xt[:, rest_cols, Theta.fruit] += w[:, None, None] * j1[:, :, None] * jt[:, None, :]
    h_tt[:, Theta.fruit, Theta.fruit] += w[:, None, None] * jt[:, :, None] * jt[:, None, :]
    g_t[:, Theta.fruit] += w[:, None] * jt * r1[:, None]


def _solve_pass(prob: ProbedProblem, x: Array, theta: Array, spreads: tuple[float, float, float],
                omega: Array) -> _State:
    """Gauss–Newton steps with the picks eliminated (see the module's text); pick j's
    whole objective weighed by `omega` [j] in θ (its own x_j's fit given θ is unchanged:
    its Schur complement and reduced score scale)."""
    ctx, pieces, opts = prob.ctx, prob.pieces, prob.opts
    m = prob.m
    x, theta = x.copy(), theta.copy()
    sigma_p2 = opts.probe_sigma_m ** 2
    w_t = prob.block_weights[:, TORQUE]
    n_steps = 0
    kept = omega > 0
    cov = sandwich = np.eye(N_THETA)
    for it in range(opts.max_steps + 1):
        weights = omega * _robust_weights(x, prob.probe, opts.probe_sigma_m, opts.loss_scale)
        prior_weight, prior_mean, one_sided = prob.prior_pieces(theta, spreads)
        lin = linearise(ctx, x)
        prior_w, prior_g = priors(prior_weight, prior_mean, one_sided, x)
        normal, grad, _ = normal_equations(ctx, lin, prob.block_weights, prior_w, prior_g)
        b = theta[Theta.torque_block]
        grad += w_t[:, None] * (pieces.jx_jb @ b - pieces.eiv_x(b))
        # the probe's tie on r_O
        wp = weights / sigma_p2
        e = x[:, R_O] - prob.probe
        normal[:, R_O, R_O] += wp[:, None, None] * np.eye(3)
        grad[:, R_O] += wp[:, None] * e
        # the couplings to θ: the priors' centres and the torque block's B
        h_xt = np.zeros((m, 14, N_THETA))
        h_tt = np.zeros((m, N_THETA, N_THETA))
        g_t = np.zeros((m, N_THETA))
        for k in range(3):
            h_xt[:, FRUIT_OFFSET.start + k, Theta.fruit.start + k] = -prior_w[:, FRUIT_OFFSET.start + k]
            h_tt[:, Theta.fruit.start + k, Theta.fruit.start + k] = prior_w[:, FRUIT_OFFSET.start + k]
        follows = np.isnan(prob.own_rest_length)   # l_j's centre is θ's l0
        h_xt[:, REST_LENGTH, Theta.rest_length] = -prior_w[:, REST_LENGTH] * follows
        h_tt[:, Theta.rest_length, Theta.rest_length] = prior_w[:, REST_LENGTH] * follows
        g_t[:, Theta.rest_length] = -prior_g[:, REST_LENGTH] * follows
        # (c0 is not stepped: see _centre_compliance; its row and column stay empty)
        g_t[:, Theta.fruit] = -prior_g[:, FRUIT_OFFSET]
        h_xt[:, :, Theta.torque_block] = w_t[:, None, None] * pieces.jx_jb
        h_tt[:, Theta.torque_block, Theta.torque_block] = w_t[:, None, None] * pieces.jb_jb
        g_t[:, Theta.torque_block] = w_t[:, None] * (pieces.gradient_b(x, b)
                                                     - pieces.eiv_b(x, b))
        rest_from_calibrated_centre(prob, x, theta, normal, grad, h_xt, h_tt, g_t)
        # eliminate the picks: H_jj^-1 [g_j, H_jθ]
        sol = solve(normal, np.concatenate((grad[:, :, None], h_xt), axis=2))
        hinv_g, hinv_h = sol[:, :, 0], sol[:, :, 1:]
        h_tx = h_xt.transpose(0, 2, 1)
        schur_j = h_tt - h_tx @ hinv_h
        score_j = g_t - (h_tx @ hinv_g[..., None])[..., 0]     # pick j's reduced gradient
        score_j = omega[:, None] * score_j
        schur = (omega[:, None, None] * schur_j).sum(axis=0) + np.diag(prob.theta_prior)
        schur[Theta.compliance, Theta.compliance] = 1.0
        score = score_j.sum(axis=0) + prob.theta_prior * (theta - prob.theta_centre)
        cov = np.asarray(np.linalg.pinv(schur, hermitian=True))
        # the picks' scatter about their mean score (at a MAP the mean is the prior's
        # pull, not scatter), over the picks θ keeps
        centred = (score_j - score_j[kept].mean(axis=0))[kept]
        sandwich = cov @ (centred.T @ centred) @ cov
        if it == opts.max_steps:
            break
        d_theta = -cov @ score
        dx = -(hinv_g + (hinv_h @ d_theta[:, None])[..., 0])
        # caps: r_O per pick, Δa
        scale = min(1.0, _MAX_STEP_M[0] / max(float(np.abs(dx[:, R_O]).max()), 1e-300),
                    _MAX_STEP_M[1] / max(float(np.abs(d_theta[Theta.fruit]).max()), 1e-300))
        x += scale * dx
        theta += scale * d_theta
        n_steps += 1
        if (scale == 1.0 and float(d_theta @ schur @ d_theta) < _THETA_TOL
                and float(np.abs(dx[:, R_O]).max()) < _STEP_TOL_M):
            break
    hinv_diag = np.diagonal(np.linalg.inv(normal), axis1=1, axis2=2)
    misses, strain = free_misses(x, prob.probe, normal, weights / sigma_p2, sigma_p2)
    return _State(x=x, theta=theta, weights=weights, omega=omega, misses=misses,
                  strain=strain, cov=cov, sandwich=sandwich, hinv_diag=hinv_diag,
                  steps=n_steps)


def calibrate_windows(windows: list[Window], probes_w: Array, names: list[str],
                      config: Config, *,
                      options: CalibrationOptions | None = None,
                      groups: Sequence[str] | None = None,
                      overrides: Sequence[tuple[float | None, float | None]] | None = None,
                      ) -> Calibration:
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
        correction, nominal k and l and the fused priors it sets are the starting point).
    options : CalibrationOptions, optional
        The settings; by default ``CalibrationOptions()``.
    groups : sequence of str, optional
        Each pick's group, its outcome: the free fits' misses are weighed by their own
        group's spread (:mod:`.predict`); by default one group.
    overrides : sequence of (float or None, float or None), optional
        Each pick's own (stiffness N/m, rest length m) from its row of ``trials.csv``,
        None where it has none: such a pick's l (k) is centred on its own, as the fit of
        it is, and does not inform the nominal l0 (k0). By default none.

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
    prob = ProbedProblem(list(windows), np.asarray(probes_w, dtype=float).reshape(m, 3), config,
                         opts, overrides, groups)
    theta = np.zeros(N_THETA)
    theta[Theta.rest_length] = config.model.rest_length
    theta[Theta.compliance] = 1.0 / config.model.stiffness
    # the convex stage: every pick in, the ties soft-L1
    state = _solve_pass(prob, prob.start, theta,
                        (*_BROAD_SPREADS, prob.fused.fruit_offset_sigma_m), np.ones(m))
    # then the redescending one: the picks weighed by their probes' strains from there on;
    # the spreads of the picks' own l_j, c_j and δ_j; then the hierarchical model with
    # those spreads, until they settle
    _reweigh(state, prob)
    state.theta[Theta.compliance] = _centre_compliance(state, prob)
    spreads = _spreads(state, prob)
    steps_taken = state.steps
    for _ in range(_SPREAD_PASSES):
        state = _solve_pass(prob, state.x, state.theta, spreads, state.omega)
        used = state.omega
        _reweigh(state, prob)
        state.theta[Theta.compliance] = _centre_compliance(state, prob)
        steps_taken += state.steps
        new = _spreads(state, prob)
        settled = (all(abs(a - b) <= _SPREAD_RTOL * b for a, b in zip(new, spreads, strict=True))
                   and float(np.abs(state.omega - used).max()) <= _WEIGHT_TOL)
        spreads = new
        if settled:
            break
    final = _solve_pass(prob, state.x, state.theta, spreads, state.omega)
    steps_taken += final.steps
    m_kept = int(np.count_nonzero(final.omega > 0))
    sigma_l, sigma_k, sigma_d = spreads
    # c0's standard error: the median's, 1.2533 sigma / sqrt(m) in logs, with its prior
    v_med, v_prior = _log_compliance_prior(prob, float(final.omega.sum()), sigma_k)
    final.cov[Theta.compliance, Theta.compliance] = (
        float(final.theta[Theta.compliance]) ** 2 / (1.0 / v_med + 1.0 / v_prior))
    final.sandwich[Theta.compliance, Theta.compliance] = 0.0
    var = np.maximum(np.diag(final.cov),
                     np.diag(final.sandwich) * m_kept / max(m_kept - 1, 1))
    # a posterior is no wider than its prior (the sandwich of a few picks can be)
    has_prior = prob.theta_prior > 0
    var[has_prior] = np.minimum(var[has_prior], 1.0 / prob.theta_prior[has_prior])
    se = np.sqrt(np.maximum(var, 0.0))
    theta = final.theta.copy()
    fits = 0
    if opts.shrink:
        for block in (Theta.torque_block, Theta.fruit):
            theta[block] = shrunk(theta[block], prob.theta_centre[block], se[block])
    if opts.refine_nominal:
        lo, hi = STIFFNESS_N_PER_M
        nominal = refine_nominal(
            list(windows), np.asarray(probes_w, dtype=float).reshape(m, 3), prob.fused,
            theta, (sigma_l, sigma_k, sigma_d), config_rest_length=config.model.rest_length,
            config_compliance=1.0 / config.model.stiffness,
            rest_length_sigma_m=opts.rest_length_sigma_m,
            stiffness_log_sigma=opts.stiffness_log_sigma, probe_sigma_m=opts.probe_sigma_m,
            loss_scale=opts.loss_scale, compliance_limits=(1.0 / hi, 1.0 / lo),
            own=(prob.own_rest_length, prob.own_compliance), groups=prob.groups,
            pick_weights=final.omega)
        theta[Theta.rest_length], theta[Theta.compliance] = (nominal.rest_length,
                                                             nominal.compliance)
        se[Theta.rest_length], se[Theta.compliance] = (nominal.rest_length_se,
                                                       nominal.compliance_se)
        fits = nominal.fits
    if opts.shrink:
        theta[Theta.rest_length] = float(shrunk(
            np.array([theta[Theta.rest_length]]),
            np.array([config.model.rest_length]), np.array([se[Theta.rest_length]]))[0])
        c0 = float(theta[Theta.compliance])
        theta[Theta.compliance] = math.exp(float(shrunk(
            np.array([math.log(c0)]), np.array([prob.log_c_config]),
            np.array([float(se[Theta.compliance]) / c0]))[0]))
        se[Theta.compliance] *= float(theta[Theta.compliance]) / c0
    # the spreads written are a new pick's about the calibrated centres: the picks'
    # spread and the centre's own uncertainty, σ² + se²
    sigma_l = min(math.hypot(sigma_l, float(se[Theta.rest_length])), _SPREAD_CEILINGS[0])
    sigma_k = min(math.hypot(sigma_k, float(se[Theta.compliance])
                             / float(theta[Theta.compliance])), _SPREAD_CEILINGS[1])
    sigma_d = min(math.hypot(sigma_d, float(np.sqrt(np.mean(se[Theta.fruit] ** 2)))),
                  _SPREAD_CEILINGS[2])
    increment = np.eye(6)
    increment[3:, :3] = theta[Theta.torque_block].reshape(3, 3)
    correction_se = np.zeros((6, 6))
    correction_se[3:, :3] = se[Theta.torque_block].reshape(3, 3)
    c0 = float(theta[Theta.compliance])
    k0 = 1.0 / c0
    rest_length = min(max(float(theta[Theta.rest_length]), REST_LENGTH_M[0]), REST_LENGTH_M[1])
    spread_se = 1.0 / math.sqrt(2.0 * max(float(final.omega.sum()) + opts.spread_prior_picks
                                          - 1, 1))
    fruit = np.asarray(config.model.fruit_in_sensor, dtype=float)
    return Calibration(
        fruit_in_sensor=fruit + theta[Theta.fruit], fruit_in_sensor_se=se[Theta.fruit],
        wrench_correction=increment @ config.calibration.correction_matrix,
        wrench_correction_se=correction_se,
        rest_length=rest_length,
        rest_length_se=float(se[Theta.rest_length]),
        stiffness=k0, stiffness_se=k0 * k0 * float(se[Theta.compliance]),
        rest_length_sigma_m=sigma_l, rest_length_sigma_se=sigma_l * spread_se,
        stiffness_rel_sigma=sigma_k, stiffness_rel_sigma_se=sigma_k * spread_se,
        fruit_offset_sigma_m=sigma_d, fruit_offset_sigma_se=sigma_d * spread_se,
        picks=tuple(names), weights=final.omega,
        probe_offset_m=np.linalg.norm(final.misses, axis=1),
        scales=prob.block_weights, iterations=steps_taken, batch_fits=fits,
        elapsed_s=time.perf_counter() - started)
