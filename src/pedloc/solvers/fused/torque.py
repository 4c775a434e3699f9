r"""The torque block of ``--method fused``: the torque lines.

After taring, the stem's wrench on the hand is a pure force whose line of action runs
through :math:`r_O` (and through the stem's end on the fruit, wherever that is), so
:math:`\tau_{W,i} = r_O \times F_{W,i}`, the residual

.. math::
    r_{T,i} = \sqrt{w_{T,i}}\,(\tau_i - r_{T,i} \times F_i), \qquad
    r_{T,i} = r_O + s\,\hat z_\uparrow + t\,\bar u + \phi_i\,o,

linear in the unknowns, rank 2 per bin (the lines' intersection). The meeting point has
three freedoms of its own: :math:`s` upward (a giving grasp lets the fruit, and its tared
weight, move with the load: the weight's moment :math:`m_f g \times w` with
:math:`w \parallel F` lifts the meeting point), :math:`t` along the lines' mean direction
:math:`\bar u` (nearly parallel lines fix that poorly, and it is what noise on their
directions disturbs most), and :math:`o`, an offset drift over the pull
(:math:`\phi_i = |F_i|/\max|F|`; branch, slip, sensor drift). It does not depend on
where the fruit sits in the hand, on k, l or on a giving grasp; it needs the branch to
hold still (an isotropic branch spring moves :math:`r_O` along the line of action, so the
lines still pass through its rest position) and no other wrench (the hand's inertia
during the speed ramp).

Its noise is torque noise :math:`\sigma_\tau` plus the force noise on the lever
:math:`r_T - p_i` from the sensor; along the lever only torque noise would remain, but
torque drift and the fruit's shifting weight are of that size, so the weight is
isotropic, :math:`w_{T,i} = 1/(\sigma_\tau^2 + \sigma_{F,i}^2|r_T - p_i|^2)` (held at
the start). Errors in variables: the force noise adds
:math:`E_T = \sum_i 2\,w_{T,i}\sigma_F^2\,|r_{T,i} - p_i|^2` to :math:`E[\chi^2_T]`.

The fit reads the block through its sufficient statistics (:mod:`.context`); the
functions here write it as the formula reads.
"""

from __future__ import annotations

import numpy as np

from ..._typing import Array
from .arrays import cross, dot
from .context import Context
from .layout import GRAVITY_SHIFT, LINE_DRIFT, LINE_SHIFT, R_O

__all__ = ["end_moments", "errors_in_variables", "meeting_points", "moment_residuals",
           "residuals"]


def meeting_points(x: Array, ctx: Context) -> Array:
    """r_T,i = r_O + s up + t ubar + phi_i o per bin, (m, 3, n) (centred on r_a0)."""
    point = (x[:, R_O] + x[:, GRAVITY_SHIFT, None] * ctx.up
             + x[:, LINE_SHIFT, None] * ctx.line_direction)
    return np.asarray(point[:, :, None] + ctx.phi[:, None, :] * x[:, LINE_DRIFT, None])


def _line_residuals(x: Array, ctx: Context) -> Array:
    """sqrt(w_T) (tau_i - r_T,i x F_i), (m, 3, n), before the end moments."""
    bins = ctx.bins
    moment = cross(meeting_points(x, ctx), bins.force)
    return np.asarray(np.sqrt(ctx.torque_weight)[:, None] * (bins.torque - moment))


def end_moments(x: Array, ctx: Context) -> Array:
    """The end moments' best values mu at `x` (bending N m/rad, friction N m), (m, 4):
    ``argmin |r - W mu|^2 + mu' P mu`` over the whitened residuals r and shapes W."""
    r = _line_residuals(x, ctx)
    w = np.sqrt(ctx.torque_weight)[:, None, None, :] * ctx.moment_regressors
    normal = np.einsum("mjkn,mjln->mkl", w, w) + np.diag(ctx.moment_prior)[None]
    return np.asarray(np.linalg.solve(normal, np.einsum("mjkn,mjn->mk", w, r)[..., None])[..., 0])


def residuals(x: Array, ctx: Context) -> Array:
    """sqrt(w_T) (tau_i - r_T,i x F_i - W_i mu), (m, 3, n), mu the best end moments
    (:func:`end_moments`); with :func:`moment_residuals` the block's chi-square."""
    mu = end_moments(x, ctx)
    w = np.sqrt(ctx.torque_weight)[:, None, None, :] * ctx.moment_regressors
    return np.asarray(_line_residuals(x, ctx) - np.einsum("mjkn,mk->mjn", w, mu))


def moment_residuals(x: Array, ctx: Context) -> Array:
    """The end moments' prior, whitened, sqrt(P) mu, (m, 4)."""
    return np.asarray(np.sqrt(ctx.moment_prior) * end_moments(x, ctx))


def errors_in_variables(x: Array, ctx: Context) -> Array:
    """E_T = sum_i 2 w_T,i sigma_F^2 |r_T,i - p_i|^2, (m,)."""
    lever = meeting_points(x, ctx) - ctx.bins.pos
    return np.asarray((2.0 * ctx.torque_weight * ctx.bins.white_f * dot(lever, lever)).sum(1))

