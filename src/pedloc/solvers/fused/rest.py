r"""The rest-length block of ``--method fused``, and the stem's fruit end.

At the pull's start, before any slip, the stem is at rest: the distance from the fruit
centre to r_O is the rest length,

.. math::
    r_R = |r_O - r_{a,0} - R_0\delta| - l,

with a model-error scale of its own (``rest_sigma_m``; r_a0 is the origin of the fit's
coordinates).

The stem's fruit end, extrapolated to the pull's start, is the nominal centre plus the
fruit's offset plus :math:`\rho` along the stem at rest: with
:math:`v_0 = r_O - R_0\delta` and :math:`\hat b = v_0/|v_0|`, the end's offset from
r_O is what the direction and magnitude blocks see, :math:`z = v_0 - \rho\,\hat b`.
"""

from __future__ import annotations

import numpy as np

from ..._typing import Array
from .arrays import matvec
from .context import Context
from .layout import FRUIT_OFFSET, R_O, REST_LENGTH, STEM_END

__all__ = ["residuals", "stem_end"]


def stem_end(x: Array, ctx: Context) -> Array:
    """z = v0 - rho b, v0 = r_O - R0 delta, (m, 3) (centred on r_a0)."""
    v0 = x[:, R_O] - matvec(ctx.bins.rot0, x[:, FRUIT_OFFSET])
    b = v0 / np.linalg.norm(v0, axis=1, keepdims=True)
    return np.asarray(v0 - x[:, STEM_END, None] * b)


def residuals(x: Array, ctx: Context) -> Array:
    """|r_O - r_a0 - R0 delta| - l, (m,), m (unscaled: the block's scale is its σ²)."""
    v0 = x[:, R_O] - matvec(ctx.bins.rot0, x[:, FRUIT_OFFSET])
    return np.asarray(np.linalg.norm(v0, axis=1) - x[:, REST_LENGTH])
