r"""The paper's displacement–force model inside ``--method fused``: its MSE, and the stem's
tension for the ``spring`` part.

The paper fits :math:`F_i = k(\lVert d_i\rVert - l)\,\hat d_i`, :math:`d_i = r - r_{a,i}`,
subject to the stem's tension :math:`\lVert d_i\rVert \ge l` at every sample. The fused
method's direction and magnitude blocks are that residual split into its components
across and along the stem; with the fruit at its nominal place and k, l nominal (the
closed-form start) they *are* the paper's model, so the ``spring`` part is one
Gauss–Newton step of those blocks in r_O from the start (:func:`spring_start`), a hard cap on
work. Tension is then kept by construction: the point moves along the mean force just
far enough that every sample is taut (the larger root of a quadratic per sample; no move
where all are taut already).

The MSE is over every raw sample (SPEC.md's ``final_mse``), one pass over the samples of
all picks at once (:func:`pedloc.model.mse_batch`, next to the model it measures).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..._typing import Array
from ...model import mse_batch
from .arrays import TINY, matvec, solve
from .signal import Flat

__all__ = ["PaperTerms", "paper_mse", "paper_terms", "spring_start"]

#: How far past the tension boundary a moved point lands, m.
_PUSH_M = 1e-4


@dataclass
class PaperTerms:
    """What the paper's residual needs that does not depend on r (the raw samples of m
    picks, end to end)."""

    flat: Flat
    nf2sum: Array      # (m,) sum |F|^2

    @cached_property
    def fbar(self) -> Array:
        """(m, 3) unit mean force (along which a slack point is moved)."""
        fsum = self.flat.sums(self.flat.force).T
        return np.asarray(fsum / np.maximum(np.sqrt((fsum * fsum).sum(axis=1)),
                                            TINY)[:, None])


def paper_terms(flat: Flat) -> PaperTerms:
    """The point-independent parts of the paper's residual over every raw sample."""
    if flat.running is not None:      # summed as the samples came
        return PaperTerms(flat=flat, nf2sum=np.array([flat.running.force_sq]))
    f = flat.force
    return PaperTerms(flat=flat, nf2sum=flat.sums(np.einsum("kn,kn->n", f, f)))


def paper_mse(pt: PaperTerms, points: Array, *, taut: int | None = None
              ) -> tuple[Array, Array]:
    """The paper's MSE (1/n) Σ‖F_i − k(|d_i| − l)d̂_i‖² at q points per pick, (m, q), N²
    (:func:`pedloc.model.mse_batch`); `points` (m, q, 3) in {W}.

    With ``taut = j``, point j is first moved along the mean force until every sample is
    taut (``|r - r_a,i| >= l``); the (possibly moved) points are returned too.
    """
    flat = pt.flat
    if taut is not None:
        points = _taut(pt, points, taut)
    return points, mse_batch(points, flat.fruit, flat.force, flat.counts, flat.k0, flat.l0,
                             force_sq_sums=pt.nf2sum)


def _taut(pt: PaperTerms, points: Array, j: int) -> Array:
    """`points` with point j of each pick moved along its mean force just past the larger
    root of |d_i + t f|^2 = l^2 over the slack samples (unchanged where all are taut)."""
    flat = pt.flat
    cnt = flat.counts
    single = cnt.size == 1

    def per_sample(a: Array) -> Array:          # (..., m) -> (..., N)
        return a if single else np.repeat(a, cnt, axis=-1)

    d = per_sample(points[:, j].T) - flat.fruit                        # (3, N) r - r_a,i
    ll = per_sample(flat.l0)
    slack = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - ll * ll
    neg = slack < 0.0
    if not neg.any():
        return points
    fb = per_sample(pt.fbar.T)                                        # (3, N)
    dfb = fb[0] * d[0] + fb[1] * d[1] + fb[2] * d[2]
    root = np.sqrt(np.maximum(dfb * dfb - slack, 0.0)) - dfb
    t = np.maximum(flat.maxima(np.where(neg, root, -np.inf)) + _PUSH_M, 0.0)
    points = points.copy()
    points[:, j] += t[:, None] * pt.fbar
    return points


def spring_start(stem_end_jacobian: Array, magnitude_gram: Array, direction_normal: Array,
                 block_weights: Array, magnitude_gradient: Array, direction_gradient: Array,
                 start_w: Array) -> Array:
    """The spring part before tension, in {W}, (m, 3): the paper's model from the
    closed-form start (the direction and magnitude blocks there, where the fruit sits at
    its nominal place and k, l are nominal), one Gauss–Newton step in r_O.

    Parameters
    ----------
    stem_end_jacobian : ndarray, shape (m, 3, 3)
        ∂z/∂r_O at the start (z the stem's fruit end).
    magnitude_gram, direction_normal : ndarray, shape (m, 3, 3)
        The magnitude block's J^T W J and the direction block's normal matrix, in z.
    block_weights : ndarray, shape (m, 4)
        1 / scale² per block, at the first step.
    magnitude_gradient, direction_gradient : ndarray, shape (m, 3)
        Their J^T W r in z.
    start_w : ndarray, shape (m, 3)
        The closed-form start in {W}.
    """
    # K = J_M' W_M J_M / s_M^2 + N_D / s_D^2 (in z), g likewise
    normal = (magnitude_gram * block_weights[:, 2, None, None]
              + direction_normal * block_weights[:, 1, None, None])
    gradient = (magnitude_gradient * block_weights[:, 2, None]
                + direction_gradient * block_weights[:, 1, None])
    jac_t = stem_end_jacobian.transpose(0, 2, 1)
    # r_O = r_O,start - (J' K J)^-1 J' g
    return np.asarray(start_w - solve(jac_t @ normal @ stem_end_jacobian + 1e-12 * np.eye(3),
                                      matvec(jac_t, gradient)[..., None])[..., 0])
