r"""The rest-length block of ``--method fused``, and the stem's fruit end.

At the pull's start, before any slip, the stem is at rest: the distance from the fruit
centre to r_O is the rest length (SPEC.md's l),

.. math::
    r_R = |r_O - r_{a,0}| - l,

with a model-error scale of its own (``rest_sigma_m``; r_a0, the nominal centre, is the
origin of the fit's coordinates).

The stem's fruit end, extrapolated to the pull's start, is the nominal centre plus the
end's offset :math:`\delta` (in {S}) plus :math:`\rho` along the stem at rest: with
:math:`v_0 = r_O - R_0\delta` and :math:`\hat b = v_0/|v_0|`, the end's offset from
r_O is what the direction and magnitude blocks see, :math:`z = v_0 - \rho\,\hat b`.

Why the rest length is measured from the nominal centre, not from :math:`R_0\delta`
-------------------------------------------------------------------------------------
:math:`\delta` carries two things: the fruit's own offset in the hand (the grasp's
scatter, a few mm) and, far larger, where the stem leaves the fruit — from a cavity off
the centre–r_O line, :math:`R\sin\beta` = 5–20 mm across it (PHYSICS.md §2), which moves
the force's line of action but not the fruit's centre. Were the rest length tied to
:math:`|r_O - r_{a,0} - R_0\delta|`, the cavity's offset, taken up by :math:`\delta`,
would move the sphere :math:`|r_O - c| = l` by as much and with it r_O: along the
torque lines, which fix r_O poorly along themselves, by about :math:`|\delta|\,l/s`
(:math:`s` the distance along the line from its point nearest the centre). Measured from
the nominal centre, the grasp's few mm of scatter become an error of l, inside l's
prior of 1 cm (1–2 cm from fruit to fruit), and :math:`\delta`'s prior can be as wide as
the cavity's offset (``fruit_offset_sigma_m``, 12 mm per axis).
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
    """|r_O - r_a0| - l, (m,), m (unscaled: the block's scale is its σ²; `ctx` for the
    blocks' common signature)."""
    return np.asarray(np.linalg.norm(x[:, R_O], axis=1) - x[:, REST_LENGTH])
