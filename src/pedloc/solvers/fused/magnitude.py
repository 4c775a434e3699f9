r"""The force-magnitude block of ``--method fused``: the spring law along the stem.

Per bin, with :math:`d_i = z - r_{a,i}` (:math:`z` the stem's fruit end, extrapolated
to the pull's start: :math:`z = r_O - R_0\delta - \rho\hat b`) and the stem's own rest
length :math:`l - \rho`, the stem's elongation against the force:

.. math::
    r_{M,i} = \frac{h_i(|d_i| - (l-\rho)) - c\,|F_i|}{c_w\,\sigma_{F,i}},

noise :math:`c\,\sigma_{F,i}` (:math:`c_w` the compliance where the weight is evaluated,
at least half the nominal). The stem is tension-only, smoothly:
:math:`h_i(e) = e\,(\gamma_i + (1-\gamma_i)\,S(e/\epsilon))` with :math:`S` the
logistic, :math:`\epsilon = \sigma_F/k` (a slack stem carries nothing, within noise) and
:math:`\gamma_i = S(2(|F_i|/\sigma_{F,i} - 3))` (a force well above noise means a taut
stem, whatever the current guess says). Together with the direction block it is the
paper's spring residual split into its components across and along the stem (their force
noise is independent to first order). With :math:`c` free, a soft grasp or branch in
series (a displacement–force slope well below k) changes :math:`c`, not :math:`r_O`;
what a giving grasp corrupts beyond that (slip) shows as residual structure and
down-weights M (its lag-1 autocorrelation, :mod:`.gauss_newton`).

The block is evaluated over the bins once per linearisation as its linear model in
:math:`v = (z, -(l-\rho), -c)`: the whitened Jacobian rows and residuals :math:`V`
(6 x n) give :math:`VV^T` (its normal equations and chi-square) and the lag-1 products,
so its linear model is at hand wherever the next step lands.
"""

from __future__ import annotations

import numpy as np

from ..._typing import Array
from .arrays import dot, sigmoid
from .context import Context
from .layout import COMPLIANCE, REST_LENGTH, STEM_END
from .rest import stem_end

__all__ = ["linear_model", "residuals"]


def linear_model(ctx: Context, z: Array, rest_excess: Array, compliance: Array,
                 weight_compliance: Array) -> tuple[Array, Array]:
    """The block's linear model at v0 = (z, -(l - rho), -c): ``V V^T`` and the
    symmetric lag-1 products, (m, 6, 6) each (V: rows ∂r/∂v (5) and r, whitened)."""
    m, n = ctx.bins.shape
    d = z[:, :, None] - ctx.bins.fruit
    nd = np.sqrt(dot(d, d) + 1e-18)
    ext = nd + rest_excess[:, None]
    scaled = ext * ctx.inv_hinge_width
    s_e = sigmoid(scaled)
    gate = ctx.taut + ctx.slack * s_e
    dh = gate + ctx.slack * scaled * s_e * (1.0 - s_e)            # d(ext * gate) / d ext
    inv_c = (1.0 / np.maximum(weight_compliance, 0.5 * ctx.nominal_compliance))[:, None]
    sqrt_w = ctx.magnitude_sqrt_weight * inv_c
    v = np.empty((m, 6, n))                                       # whitened J rows, r
    # dr/d(-(l - rho)) = h'(e) / (c_w sigma)
    np.multiply(sqrt_w, dh, out=v[:, 3])
    # dr/dz = h'(e) d / |d| / (c_w sigma)
    np.multiply((v[:, 3] / nd)[:, None, :], d, out=v[:, :3])
    # dr/d(-c) = |F| / (c_w sigma)
    np.multiply(ctx.magnitude_force, inv_c, out=v[:, 4])
    # r = (h(e) - c |F|) / (c_w sigma)
    np.multiply(sqrt_w, ext * gate - compliance[:, None] * ctx.force_norm, out=v[:, 5])
    gram = v @ v.transpose(0, 2, 1)                               # (m, 6, 6)
    lag1 = v[:, :, 1:] @ v[:, :, :-1].transpose(0, 2, 1)
    return gram, 0.5 * (lag1 + lag1.transpose(0, 2, 1))


def residuals(x: Array, ctx: Context, *, weights_x: Array | None = None) -> Array:
    """The block's whitened residuals at `x` (m, 14), (m, n), as the formula reads:
    ``(h(|d| - (l - rho)) - c |F|) / (c_w sigma_F,i)``, c_w from `weights_x` (default
    `x`); padding bins 0."""
    z = stem_end(x, ctx)
    d = z[:, :, None] - ctx.bins.fruit
    extension = np.linalg.norm(d, axis=1) - (x[:, REST_LENGTH] - x[:, STEM_END])[:, None]
    eps = 1.0 / ctx.inv_hinge_width
    hinge = extension * (ctx.taut + ctx.slack / (1.0 + np.exp(-extension / eps)))
    c = x[:, COMPLIANCE]
    c_w = (x if weights_x is None else weights_x)[:, COMPLIANCE]
    c_w = np.maximum(c_w, 0.5 * ctx.nominal_compliance)
    sigma_inv = ctx.magnitude_sqrt_weight                          # mask / sigma_F,i
    return np.asarray(sigma_inv * (hinge - c[:, None] * ctx.force_norm) / c_w[:, None])
