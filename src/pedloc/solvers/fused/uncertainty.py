r"""The uncertainty of ``--method fused``'s estimate: its covariance, the parts, the
widened covariance behind ``radius95_cm`` and ``quality``, and ``converged``.

``covariance_w`` is the :math:`r_O` block of the sandwich
:math:`H^{-1}(H + C + C^T)H^{-1}` at the last step: :math:`H` the weighted normal matrix
with the estimated scales (the nuisances are marginalised, so it holds the fruit-place,
l and k uncertainty) and :math:`C` the cross-covariance of the T and D scores, which
share the force's noise (:math:`\sum_i \lambda_i[P_i; \phi_iP_i]`,
:math:`\lambda_i = \sigma_F^2 (w_{D,i}|d_i|/|F_i|)\,w_{T,i}\,(F_i\cdot(r_T - p_i))`;
counted as independent, the two would claim about half the variance they have). That is
what noise, the priors and the nuisances leave, right when the model holds.

:math:`C` is formed from the weights held at the start and its :math:`\lambda_i` change
sign with the lever, so it is not bounded by the blocks' own information as a true
cross-covariance is (Cauchy–Schwarz): on picks whose lines barely turn it can take away
more variance than :math:`H^{-1}` has (up to three times, on the orchard preset's picks),
and the sandwich is then indefinite. So only the part of it that *adds* variance is kept
(:func:`psd_sandwich`): in the frame that whitens :math:`[H^{-1}]_{r_O}`, the cross term's
negative eigenvalues are dropped. The covariance is then positive definite and never
smaller than :math:`[H^{-1}]_{r_O}` in any direction.

Where the model does not hold, the two independent parts (torque lines vs
direction/magnitude: one linearised step from the last linearisation with only their
blocks, plus the rest length and the priors) disagree beyond it, so ``radius95_cm`` and
``quality`` use a widened covariance (``details["covariance_widened_w"]``). Only the
disagreement *beyond what the parts' own covariances explain* widens it, so that a pull
whose parts agree within their (shrinking) uncertainty gets an honestly shrinking radius:

* with :math:`\Delta` the difference between the parts and :math:`B` the sum of their
  covariances, :math:`D^2 = \Delta^TB^{-1}\Delta` is :math:`\chi^2_3` (mean 3) when both
  hold; its excess :math:`E = \max(0, D^2 - 3)` (smoothly) is what they do not explain;
* a rank-one bias covariance :math:`S = s^2vv^T` along :math:`v = \Delta/|\Delta|`
  accounts for it where :math:`E` over :math:`D^2` is its share of the squared
  disagreement, :math:`s^2 = |\Delta|^2\,E/D^2` (``disagreement_share`` of it, 1): 0 while
  :math:`D^2 \le 3`, all of :math:`\Delta\Delta^T` once :math:`D^2 \gg 3` (both parts
  may then be off by about :math:`\Delta`);
* the fit's covariance is scaled by :math:`\max(1, D^2/3)` (smoothly): the Birge ratio,
  the factor by which the parts' covariances fall short of their disagreement.

So :math:`\Sigma_w = \Sigma\max(1, D^2/3) + \frac{E}{D^2}\Delta\Delta^T`. ``radius95_cm`` is
:math:`\sqrt{\chi^2_3(0.95)\,\lambda_\max}` of it — a Monte-Carlo-free *upper bound* on
the radius of the 95 % sphere, since :math:`|e|^2 \le \lambda_\max\,\chi^2_3` — and
``quality`` is :math:`P(|e| < 5\,\text{cm})` from the same bound and the :math:`\chi^2_3`
CDF in closed form, so the two never contradict each other. ``quality`` is multiplied by
:math:`1 - e^{-n/20}` (a window of a few samples cannot show the residual structure that
would flag a broken assumption). ``converged`` says whether the last step was short
against the estimate's uncertainty (``tolerance_sigma`` of its largest standard
deviation): where it is not, the cap cut the fit short and the estimate may still be a
step of that size from the objective's optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from ..._typing import Array
from .arrays import TINY, diagonal, eigh, eigvalsh, solve, vecdot
from .context import Context
from .gauss_newton import Step, normal_equations
from .layout import N_PARAMS, R_O, REST, TORQUE
from .options import FusedOptions

__all__ = ["CHI2_3_95", "Uncertainty", "chi2_3_cdf", "direction_radius95_deg",
           "psd_sandwich", "uncertainty", "widen"]

#: The chi-square(3) 95 % quantile.
CHI2_3_95 = 7.814727903251178
#: Width of the smooth max(D^2 / 3 - 1, 0) that inflates the covariance behind quality.
_INFLATE_WIDTH = 0.25
#: Regularisation of the parts' normal matrices (relative to their diagonal).
_PART_RIDGE = 1e-9
_RHS_RO = np.eye(N_PARAMS)[:, :3]


def direction_radius95_deg(stem: Array, covariance: Array) -> Array:
    r"""95 % angular radius of the stem's direction :math:`u = v/|v|`, :math:`v = r_O - r_{a0}`
    (`stem`, (m, 3)), from the covariance of r_O (`covariance`, (m, 3, 3)), degrees.

    Only the error across :math:`u` turns the direction: with
    :math:`P = I - uu^T`, the across part :math:`P\Sigma P` (rank 2) has largest
    eigenvalue :math:`\lambda_\perp`, and the cone's half-angle is
    :math:`\arctan(\sqrt{\chi^2_3(0.95)\,\lambda_\perp}/|v|)`: the cone that holds the
    shadow, across the stem, of the same 95 % ellipsoid
    :math:`e^T\Sigma^{-1}e \le \chi^2_3(0.95)` that ``radius95_cm`` bounds (the shadow of
    that ellipsoid is :math:`e_\perp^T(P\Sigma P)^+e_\perp \le \chi^2_3(0.95)`), so an
    r_O inside the one points inside the other. (With :math:`\chi^2_2`, the across error's
    own 95 % ellipse, the cone held 69 % of the orchard preset's held picks.)
    """
    length = np.sqrt(vecdot(stem, stem))
    u = stem / np.maximum(length, TINY)[:, None]
    across = np.eye(3) - u[:, :, None] * u[:, None, :]
    lam = eigvalsh(across @ covariance @ across)[:, -1]
    return np.asarray(np.degrees(np.arctan2(np.sqrt(CHI2_3_95 * np.maximum(lam, 0.0)),
                                            length)))


def chi2_3_cdf(x: Array) -> Array:
    r"""CDF of the chi-square distribution with 3 degrees of freedom (closed form).

    :math:`P(\chi^2_3 \le x) = \mathrm{erf}(\sqrt{x/2}) - \sqrt{2x/\pi}\,e^{-x/2}`.
    """
    x = np.maximum(np.asarray(x, dtype=float), 0.0)
    return np.asarray(erf(np.sqrt(x / 2.0)) - np.sqrt(2.0 * x / np.pi) * np.exp(-x / 2.0))


@dataclass
class Uncertainty:
    """Per pick (m): the covariances of r_O, its parts, the radius and the quality."""

    covariance: Array        # (m, 3, 3) the fit's (sandwich)
    widened: Array           # (m, 3, 3) widened by the parts' disagreement
    torque_part: Array       # (m, 3) r_O from the torque lines alone (centred)
    direction_magnitude_part: Array   # (m, 3) from direction and magnitude (centred)
    disagreement: Array      # (m,) D, the parts' Mahalanobis distance
    radius95_m: Array        # (m,)
    quality: Array           # (m,)
    converged: NDArray[np.bool_]   # (m,)


def psd_sandwich(base: Array, cross: Array) -> Array:
    r"""`base` + the variance-adding part of `cross` (both (m, 3, 3), symmetric): with
    :math:`\Sigma_0 = U D U^T` (`base`) and :math:`B = U D^{1/2}`, the whitened cross term
    :math:`X = B^{-1} K B^{-T}` keeps its nonnegative eigenvalues only,
    :math:`\Sigma = B (I + X_+) B^T` (module docstring). Positive definite where `base`
    is, and :math:`\succeq \Sigma_0`; equal to :math:`\Sigma_0 + K` where
    :math:`K \succeq 0`."""
    d, u = eigh(base)
    root = u * np.sqrt(np.maximum(d, 0.0))[:, None, :]                  # B = U D^1/2
    inv = u / np.sqrt(np.maximum(d, TINY))[:, None, :]                 # B^-T = U D^-1/2
    x = inv.transpose(0, 2, 1) @ cross @ inv
    mu, v = eigh(0.5 * (x + x.transpose(0, 2, 1)))
    keep = (v * np.maximum(mu, 0.0)[:, None, :]) @ v.transpose(0, 2, 1)
    keep[:, [0, 1, 2], [0, 1, 2]] += 1.0
    out = root @ keep @ root.transpose(0, 2, 1)
    return np.asarray(0.5 * (out + out.transpose(0, 2, 1)))


def widen(cov: Array, diff: Array, maha: Array, share: float = 1.0) -> Array:
    r"""The covariance behind ``radius95_cm`` and ``quality``: the fit's `cov` (m, 3, 3)
    widened by the parts' disagreement `diff` (m, 3) beyond what their covariances
    explain, `maha` (m,) its Mahalanobis square :math:`D^2` under them:
    :math:`\Sigma\max(1, D^2/3) + \text{share}\,\frac{E}{D^2}\Delta\Delta^T`,
    :math:`E = \max(0, D^2 - 3)`, both maxima smooth (module docstring)."""
    # parts that disagree beyond their covariances (D^2 over its chi2_3 mean of 3) say the
    # covariance is too small: scale it by that ratio, smoothly (at least 1)
    birge = maha / 3.0 - 1.0
    inflate = 1.0 + 0.5 * (birge + np.sqrt(birge * birge + _INFLATE_WIDTH**2))
    # only the excess E = max(0, D^2 - 3) of the disagreement over its chi2_3 mean widens
    # it along Delta (a difference the parts' own covariances explain says nothing they do
    # not already say; e.g. torque lines of a force that barely changes, whose end moment
    # then cannot be told from a shift of r_O, are loose, and their covariance says so)
    gap = maha - 3.0
    excess = 0.5 * (gap + np.sqrt(gap * gap + (3.0 * _INFLATE_WIDTH) ** 2))
    along = share * excess / np.maximum(maha, excess + TINY)
    return np.asarray(cov * inflate[:, None, None]
                      + along[:, None, None] * (diff[:, :, None] * diff[:, None, :]))


def uncertainty(ctx: Context, step: Step, opts: FusedOptions) -> Uncertainty:
    """The covariance, the parts, radius95 and quality at the end of `step`."""
    m = step.x.shape[0]
    lin, scales, h_ro = step.lin, step.scales, step.hinv_ro
    use = ctx.block_use
    # the torque and direction blocks share the force's noise: the sandwich
    # H^-1 (H + C + C^T) H^-1 with their scores' cross-covariance C = T' C_TD E_z
    cross = (ctx.torque_map.transpose(0, 2, 1) @ ctx.score_cross @ lin.stem_map[:, :3]) * (
        use[0] * use[1] / np.sqrt(scales[:, 0] * scales[:, 1]))[:, None, None]
    # Sigma = [H^-1]_rO + [H^-1]' (C + C') [H^-1], the cross term's variance-adding part
    base = h_ro[:, R_O]
    cov = psd_sandwich(0.5 * (base + base.transpose(0, 2, 1)),
                       h_ro.transpose(0, 2, 1) @ (cross + cross.transpose(0, 2, 1)) @ h_ro)

    # ---- parts: one linearised step from the last linearisation with only their blocks --
    # (torque + rest + priors; direction + magnitude + rest + priors)
    pieces = step.pieces
    if not ctx.all_used:         # some blocks are off in the fused problem, not in the parts
        pieces = normal_equations(ctx, lin, 1.0 / scales, step.prior_weights,
                                  step.prior_gradient)[2]
    h_t, g_t, h_dmr, g_dmr = pieces
    rest_row = lin.stem_map[:, 5]
    rest_row_w = rest_row / scales[:, REST, None]
    h_parts = np.empty((2 * m, N_PARAMS, N_PARAMS))
    # H_T + J_R' J_R / s_R^2; H_DMR
    np.add(h_t, rest_row_w[:, :, None] * rest_row[:, None, :], out=h_parts[:m])
    h_parts[m:] = h_dmr
    diag = diagonal(h_parts)
    diag[:m] += step.prior_weights
    diag[m:] += step.prior_weights
    diag *= 1.0 + _PART_RIDGE
    rhs = np.empty((2 * m, N_PARAMS, 4))
    rhs[:m, :, 0] = g_t + rest_row_w * lin.rest_residual[:, None] + step.prior_gradient
    rhs[m:, :, 0] = g_dmr + step.prior_gradient
    rhs[:, :, 1:] = _RHS_RO
    sol = solve(h_parts, rhs)
    parts = step.x_lin[:, R_O] - sol[:, R_O, 0].reshape(2, m, 3)
    r_torque, r_dm = parts[TORQUE], parts[1]
    cov_torque, cov_dm = sol[:m, R_O, 1:], sol[m:, R_O, 1:]

    # ---- widened covariance, radius and quality -------------------------------------------
    # Delta = r_T - r_DM; D^2 = Delta' (Sigma_T + Sigma_DM)^-1 Delta
    diff = r_torque - r_dm
    both = cov_torque + cov_dm
    maha = vecdot(diff, solve(both + both.transpose(0, 2, 1), 2.0 * diff[..., None])[..., 0])
    widened = widen(cov, diff, maha, opts.disagreement_share)
    lam_fit, lam = eigvalsh(np.concatenate((cov, widened)))[:, -1].reshape(2, m)
    # radius95 = sqrt(chi2_3(0.95) lambda_max)
    radius95 = np.sqrt(CHI2_3_95 * np.maximum(lam, 0.0))
    # converged: the last step moved r_O by less than a fraction of its own uncertainty
    # (or less than tolerance_m): another would change it by less still
    converged = step.step_m < np.maximum(
        opts.tolerance_m, opts.tolerance_sigma * np.sqrt(np.maximum(lam_fit, 0.0)))
    # quality = P(chi2_3 < bad^2 / lambda_max) (1 - exp(-n / 20)): a few samples cannot
    # show the residual structure that flags a broken assumption
    quality = chi2_3_cdf(opts.bad_error_m**2 / np.maximum(lam, TINY)) * (
        1.0 - np.exp(-ctx.n_samples / max(opts.quality_samples_scale, TINY)))
    return Uncertainty(covariance=cov, widened=widened, torque_part=r_torque,
                       direction_magnitude_part=r_dm,
                       disagreement=np.sqrt(np.maximum(maha, 0.0)), radius95_m=radius95,
                       quality=quality, converged=converged)
