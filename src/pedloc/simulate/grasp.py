r"""The grasp's elastoplastic law: the fruit held by a compliant hand that can slip.

The force the fruit exerts on the hand is :math:`\sigma = K_t (w - w_p)` with slip
:math:`w_p` and accumulated slip :math:`\alpha`; it yields at
:math:`|\sigma - \sigma_0| \le f_y + H \alpha + \Delta f\,S(\alpha/\delta)` about the settled
load :math:`\sigma_0 = m_f g` (radial return, isotropic hardening ``H``; ``S`` the
stick-slip staircase of failed grasps, :func:`_staircase`). ``inf`` stiffness makes the
element rigid. Used by the real-tree equilibrium (:mod:`~pedloc.simulate.tree`); the
reference dataset's equilibrium (:mod:`~pedloc.simulate.equilibrium`) writes the same
return map without the staircase inline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from .physics import _EYE3

__all__ = ["Grasp", "grasp_yield_at_start"]


class _GraspConstants(Protocol):
    """What the return map reads: a :class:`Grasp`, or the real-tree constants that carry
    the same fields (internal)."""

    @property
    def kt(self) -> Array: ...
    @property
    def fy(self) -> Array: ...
    @property
    def h(self) -> Array: ...
    @property
    def sigma0(self) -> Array: ...
    @property
    def rigid_t(self) -> NDArray[np.bool_]: ...


@dataclass
class Grasp:
    """Per-pick grasp constants for the return map, one row per pick: the stiffnesses
    (N/m, N m/rad; rows of a rigid element replaced by 1 and flagged in `rigid_t`,
    `rigid_r`), the yield force ``f_y`` (N), the hardening ``H`` (N/m) and the settled
    load ``sigma0`` (N, (P, 3))."""

    kt: Array  # K_t with rigid rows replaced by 1
    kr: Array  # K_r with rigid rows replaced by 1
    fy: Array
    h: Array
    sigma0: Array
    rigid_t: NDArray[np.bool_]
    rigid_r: NDArray[np.bool_]


#: Fraction of each stick-slip period over which the grasp re-sticks (the rest: a plateau).
_RESTICK = 0.2
_LOCAL_ITERATIONS = 60


def _staircase(alpha: Array, slide: Array, step: Array) -> tuple[Array, Array]:
    r"""The stick-slip hardening :math:`\Delta f\,S(\alpha/\delta)` and its derivative.

    ``S`` is a smooth staircase: flat (a slip plateau) for the first ``1 - _RESTICK`` of
    each period, then a C¹ rise by one (the grasp re-sticks). ``slide = 0``: zero.
    """
    on = slide > 0
    if not on.any():
        zero = np.zeros(np.broadcast(alpha, slide).shape)
        return zero, zero.copy()
    sl = np.where(on, slide, 1.0)
    x = alpha / sl
    k = np.floor(x)
    t = np.clip((x - k - (1.0 - _RESTICK)) / _RESTICK, 0.0, 1.0)
    y = np.where(on, step * (k + t * t * (3.0 - 2.0 * t)), 0.0)
    dy = np.where(on, step * 6.0 * t * (1.0 - t) / (_RESTICK * sl), 0.0)
    return y, dy


def grasp_yield_at_start(grasp: _GraspConstants, alpha: Array, slide: Array,
                         step: Array) -> Array:
    """The grasp's yield at the start of a step, ``f_y + H α + Δf S(α/δ)``, N, (P,)."""
    stair0, _ = _staircase(alpha, slide, step)
    return np.asarray(grasp.fy + grasp.h * alpha + stair0)


def _return_map(
    w: Array, slip: Array, alpha: Array, grasp: _GraspConstants, slide: Array,
    step: Array, yield0: Array | None = None,
) -> tuple[Array, Array, Array, Array]:
    """The grasp's radial return with yield ``f_y + H α + Δf S(α/δ)``: σ, its consistent
    tangent dσ/dw (P, 3, 3), the slip increment Δγ and its direction (P, 3).

    ``yield0``: that yield, when already computed for this step (:func:`grasp_yield_at_start`)."""
    sig_tr = grasp.kt[:, None] * (w - slip)
    s_tr = sig_tr - grasp.sigma0
    s_norm = np.sqrt(np.einsum("ij,ij->i", s_tr, s_tr))
    yield_ = grasp_yield_at_start(grasp, alpha, slide, step) if yield0 is None else yield0
    plastic = (s_norm > yield_) & ~grasp.rigid_t
    excess = np.where(plastic, s_norm - yield_, 0.0)
    dgamma = excess / (grasp.kt + grasp.h)
    slope = grasp.h.copy()
    stairs = np.flatnonzero(plastic & (slide > 0))
    if stairs.size:
        # s_norm - K_t Δγ - Y(α + Δγ) = 0, decreasing in Δγ: safeguarded Newton, on the
        # picks that slip on a staircase only
        tol = 1e-13 * max(1.0, float(s_norm.max()))
        kt, fy, h = grasp.kt[stairs], grasp.fy[stairs], grasp.h[stairs]
        al, sn, sd, sp = alpha[stairs], s_norm[stairs], slide[stairs], step[stairs]
        dg = dgamma[stairs]
        lo, hi = np.zeros_like(dg), excess[stairs] / kt
        for _ in range(_LOCAL_ITERATIONS):
            stair, dstair = _staircase(al + dg, sd, sp)
            f = sn - kt * dg - (fy + h * (al + dg) + stair)
            if np.abs(f).max() <= tol:
                break
            lo = np.where(f > 0, dg, lo)
            hi = np.where(f < 0, dg, hi)
            trial = dg + f / (kt + h + dstair)
            dg = np.where((trial > lo) & (trial < hi), trial, 0.5 * (lo + hi))
        _, dstair = _staircase(al + dg, sd, sp)
        dgamma[stairs] = dg
        slope[stairs] = h + dstair
    s_safe = np.where(s_norm > 0, s_norm, 1.0)
    nhat = s_tr / s_safe[:, None]
    sigma = sig_tr - (grasp.kt * dgamma)[:, None] * nhat
    beta = np.where(plastic, (s_norm - grasp.kt * dgamma) / s_safe, 1.0)
    gamma = np.where(plastic, slope / (grasp.kt + slope), 1.0)
    nn = nhat[:, :, None] * nhat[:, None, :]
    tangent = grasp.kt[:, None, None] * (beta[:, None, None] * (_EYE3 - nn)
                                         + gamma[:, None, None] * nn)
    return sigma, tangent, dgamma, nhat
