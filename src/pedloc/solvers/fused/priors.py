r"""The priors of ``--method fused``: what is known of the nuisances before the pick.

* :math:`\delta \sim N(0, \sigma_\delta^2 I)` (``fruit_offset_sigma_m``: 12 mm, the stem's
  exit from its cavity; :mod:`.rest`);
* :math:`l \sim N(l_0, \sigma_l^2)` (``rest_length_sigma_m``: 1 cm);
* :math:`c` one-sided: σ = 15 % of :math:`1/k` on the stiff side (k known to ~15 %,
  ``stiffness_rel_sigma``) but weak on the soft side (grasp and branch only add
  compliance; ``compliance_sigma_ratio``);
* :math:`\rho \sim N(\rho_0, (3\,\text{cm})^2)` (``stem_end_offset_m``,
  ``stem_end_offset_sigma_m``);
* :math:`s` one-sided: 1 mm below 0, ``gravity_shift_sigma_m`` above;
* :math:`o \sim N(0, (3\,\text{mm})^2 I)`; :math:`t \sim N(0, (3\,\text{cm})^2)`.

A one-sided prior switches sides smoothly, its weight a logistic blend over a quarter of
the stiff side's σ, evaluated at the current x and held for the step:
:math:`w = w_\text{lo} + (w_\text{hi} - w_\text{lo})\,S(r / \text{width})`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._typing import Array
from .layout import (
    FRUIT_OFFSET,
    LINE_DRIFT,
    LINE_SHIFT,
    N_PARAMS,
    ONE_SIDED,
    REST_LENGTH,
    STEM_END,
)
from .options import FusedOptions

__all__ = ["PriorTemplate", "prior_template", "priors", "residuals"]

#: Width of the one-sided priors' switch, in units of their stiff-side σ.
_SIDE_WIDTH = 0.25
#: σ of the gravity shift's stiff side (below 0), m.
_GRAVITY_BELOW_M = 1e-3


@dataclass(frozen=True)
class PriorTemplate:
    """The priors' pick-independent entries (the nominal l and c are filled per pick).

    Attributes
    ----------
    weight, mean : ndarray, shape (14,)
        1/σ² and the mean of each two-sided prior (0 where none, or one-sided).
    one_sided : ndarray, shape (3, 2)
        Per one-sided parameter (c per unit nominal compliance, s): the mean of its two
        weights, half their difference, 1 / (2 width) of the switch.
    """

    weight: Array
    mean: Array
    one_sided: Array


def _sigma_weight(sigma: float) -> float:
    return float(max(sigma, 1e-6) ** -2)


def prior_template(opts: FusedOptions) -> PriorTemplate:
    """The priors of `opts` (their pick-independent entries)."""
    weight = np.zeros(N_PARAMS)
    weight[FRUIT_OFFSET] = _sigma_weight(opts.fruit_offset_sigma_m)
    weight[REST_LENGTH] = _sigma_weight(opts.rest_length_sigma_m)
    weight[STEM_END] = _sigma_weight(opts.stem_end_offset_sigma_m)
    weight[LINE_DRIFT] = _sigma_weight(opts.line_drift_sigma_m)
    weight[LINE_SHIFT] = _sigma_weight(opts.line_shift_sigma_m)
    mean = np.zeros(N_PARAMS)
    mean[STEM_END] = opts.stem_end_offset_m
    # the one-sided priors (c, per unit nominal compliance c0, and s): stiff or below
    # weight lo, soft or above weight hi, width of the switch
    stiff_sigma = max(opts.stiffness_rel_sigma, 1e-6)
    lo = np.array([stiff_sigma**-2, _GRAVITY_BELOW_M**-2])
    hi = np.array([_sigma_weight(opts.compliance_sigma_ratio),
                   _sigma_weight(opts.gravity_shift_sigma_m)])
    width = _SIDE_WIDTH * np.array([stiff_sigma, _GRAVITY_BELOW_M])
    # w = lo + (hi - lo) S(r / width) = (lo + hi) / 2 + (hi - lo) / 2 tanh(r / (2 width))
    one_sided = np.stack((0.5 * (lo + hi), 0.5 * (hi - lo), 0.5 / width))
    for a in (weight, mean, one_sided):
        a.setflags(write=False)
    return PriorTemplate(weight=weight, mean=mean, one_sided=one_sided)


def priors(weight: Array, mean: Array, one_sided: Array, x: Array) -> tuple[Array, Array]:
    """The priors' weights (diagonal, (m, 14)) and J^T W r (m, 14) at `x`.

    ``weight``, ``mean`` and ``one_sided`` are the per-pick priors (the context's
    ``prior_weight``, ``prior_mean``, ``one_sided``); the one-sided weights are evaluated
    at `x` and held for the step.
    """
    w = weight.copy()
    # r = x - mu
    r = x - mean
    sided = w[:, ONE_SIDED]                                # a view
    # w = mid + half tanh(r / (2 width))
    np.multiply(np.tanh(r[:, ONE_SIDED] * one_sided[:, 2]), one_sided[:, 1], out=sided)
    sided += one_sided[:, 0]
    return w, w * r


def residuals(x: Array, weight: Array, mean: Array, one_sided: Array) -> Array:
    """The priors' whitened residuals sqrt(w) (x - μ), (m, 14), with the one-sided
    weights at `x` (the oracle of :func:`priors`: ``w r`` there is ``sqrt(w)`` times
    these)."""
    w, _ = priors(weight, mean, one_sided, x)
    return np.asarray(np.sqrt(w) * (x - mean))
