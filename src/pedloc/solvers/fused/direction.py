r"""The force-direction block of ``--method fused``.

The stem is a two-force member: it pulls the fruit along itself, so :math:`r_O` lies on
the line through the stem's fruit end along :math:`u_i = F_i/|F_i|`:

.. math::
    r_{D,i} = \sqrt{w_{D,i}}\,(I - u_iu_i^T)\,d_i, \qquad d_i = z - r_{a,i},

:math:`z` the stem's fruit end extrapolated to the pull's start (:mod:`.rest`). Its noise
per axis is the direction's, :math:`\sigma_{F,i}/|F_i|`, times the stem's length
:math:`|d_i|`: :math:`w_{D,i} = |F_i|^2/(\sigma_{F,i}^2|d_i|^2)` (held at the start;
early, small forces weigh little). It leans on the fruit's place in the hand, not on k.
Errors in variables: the direction's noise adds
:math:`E_D = \sum_i \kappa_i(|d_i|^2 + (u_i\cdot d_i)^2)`,
:math:`\kappa_i = w_{D,i}\sigma_F^2/|F_i|^2`, to :math:`E[\chi^2_D]`.

The fit reads the block through its sufficient statistics (:mod:`.context`); the
functions here write it as the formula reads.
"""

from __future__ import annotations

import numpy as np

from ..._typing import Array
from .arrays import dot
from .context import Context
from .rest import stem_end

__all__ = ["errors_in_variables", "residuals"]


def _stems(x: Array, ctx: Context) -> tuple[Array, Array]:
    """d_i = z - r_a,i (m, 3, n) and u_i (m, 3, n)."""
    force = ctx.bins.force
    u = force / np.maximum(np.linalg.norm(force, axis=1, keepdims=True), 1e-300)
    return stem_end(x, ctx)[:, :, None] - ctx.bins.fruit, u


def residuals(x: Array, ctx: Context) -> Array:
    """sqrt(w_D) (I - u u^T) d_i, (m, 3, n)."""
    d, u = _stems(x, ctx)
    across = d - dot(u, d)[:, None] * u
    # sqrt(w_D) = |F| / (sigma_F |d|)
    sqrt_w = np.sqrt(ctx.direction_weight) * np.linalg.norm(ctx.bins.force, axis=1)
    return np.asarray(sqrt_w[:, None] * across)


def errors_in_variables(x: Array, ctx: Context) -> Array:
    """E_D = sum_i kappa_i (|d_i|^2 + (u_i.d_i)^2), kappa_i = w_D sigma_F^2 / |F|^2, (m,)."""
    d, u = _stems(x, ctx)
    kappa = ctx.direction_weight * ctx.bins.white_f
    return np.asarray((kappa * (dot(d, d) + dot(u, d) ** 2)).sum(axis=1))
