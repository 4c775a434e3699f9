r"""The calibration's model: the default method's own blocks over many probed picks at once.

Each probed pick j keeps the fused method's unknowns :math:`x_j` (14:
:math:`r_O, \delta, l, c, \rho, s, o, t`, :mod:`pedloc.solvers.fused.layout`), its data
blocks (torque lines with the end moments profiled out, force direction, magnitude,
rest; their held weights, errors-in-variables terms and the block scales its own fit
found) and its priors, all read from :mod:`pedloc.solvers.fused` itself
(``build_context``, ``linearise``, ``normal_equations``, ``priors``, the torque block's
``residuals``): what that method fits, this fits, and a change there is a change here.
On top, the dataset-wide unknowns θ shared by every pick:

* :math:`\Delta a` (3): the correction of ``fruit_in_sensor``, in {S}, m. It is the mean
  of the picks' fruit offsets :math:`\delta_j` (their prior's centre): a grasp that sits
  the same few millimetres off on every pick;
* :math:`l_0`, :math:`c_0 = 1/k_0`: the nominal rest length and compliance, the centres
  of the picks' priors on :math:`l_j` and :math:`c_j` (whose σ are the spreads the
  calibration reports);
* :math:`B` (3 x 3): the wrench correction's force-to-torque block,
  :math:`\tau_S \leftarrow \tau_S + B\,F_S` (N m per N = m), the part of a sensor's
  cross-talk that moves the torque lines (:math:`B = -[\Delta r]_\times` shifts every line
  by :math:`\Delta r` in {S}). The force-to-force block is held at the identity: a gain
  or cross-talk of the force is, to the data, the same as the picks' own compliance, fruit
  offset and stem end, and fitted it soaks up the grasp's model error (a smaller force
  that then misses the tension threshold). A torque-to-torque error :math:`D` acts on
  :math:`\tau \approx a \times F` as the force-to-torque one :math:`D[a]_\times` and is
  reported in :math:`B`; a force-to-force one :math:`A` seen through the lines as
  :math:`-[r_O]_\times A`.

The picks' probes tie :math:`r_{O,j}` with the probe's noise; a robust (soft-L1) weight
on that tie keeps a probe typo or a broken pick from dragging θ (see :mod:`.fit`).

In {W} the correction adds, per raw sample i, :math:`\Delta\tau_{W,i} = R_i B R_i^T F_{W,i}`
(a couple: the same about any point), linear in B: :math:`G_i\,\mathrm{vec}(B)` with
:math:`G_i[a, 3k + l] = R_i[a, k]\,F_{S,i}[l]`. The torque block's whitened residuals
(end moments profiled, their prior included) are affine in the torque data and in
:math:`x_j`, so their Jacobians in B and in :math:`x_j` are constant and exact; the
model keeps the few products of them the normal equations need.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._typing import Array
from ..model import StemModel
from ..solvers.fused import torque
from ..solvers.fused.bins import Bins, bin_samples, pack
from ..solvers.fused.context import Context, build_context
from ..solvers.fused.layout import N_PARAMS
from ..solvers.fused.options import FusedOptions
from ..solvers.fused.signal import flatten, sample_noise
from ..window import Window

__all__ = ["N_THETA", "Theta", "TorquePieces", "build", "correction_regressors",
           "torque_pieces", "torque_rows"]

#: θ: Δa (3), l0, c0, B (3 x 3, row-major).
N_THETA = 14


class Theta:
    """Where each dataset-wide unknown sits in θ."""

    fruit = slice(0, 3)
    rest_length = 3
    compliance = 4
    torque_block = slice(5, 14)


@dataclass(frozen=True)
class TorquePieces:
    """The torque block's constant linear pieces per pick, over its whitened rows
    (end moments profiled out, their prior rows included), before the block scale.

    Attributes
    ----------
    jb_jb : ndarray, shape (m, 9, 9)
        :math:`J_B^T J_B`.
    jx_jb : ndarray, shape (m, 14, 9)
        :math:`J_x^T J_B`.
    jb_r0 : ndarray, shape (m, 9)
        :math:`J_B^T r_0`, :math:`r_0` the rows at x = 0, B = 0.
    """

    jb_jb: Array
    jx_jb: Array
    jb_r0: Array

    def gradient_b(self, x: Array, b: Array) -> Array:
        """:math:`J_B^T r(x, B)` per pick, (m, 9), b (9,)."""
        return np.asarray(self.jb_r0 + np.einsum("mkb,mk->mb", self.jx_jb, x)
                          + self.jb_jb @ b)


def torque_rows(x: Array, ctx: Context) -> Array:
    """The torque block's whitened rows at `x` (m, 14), (m, 3 n + 4): the lines'
    residuals with the best end moments and those moments' prior (fused's
    ``torque.residuals`` and ``torque.moment_residuals``)."""
    m = x.shape[0]
    return np.concatenate((torque.residuals(x, ctx).reshape(m, -1),
                           torque.moment_residuals(x, ctx)), axis=1)


def correction_regressors(windows: list[Window], bins: Bins, n: int) -> Array:
    """:math:`G` per bin, (m, 3, 9, n): the change of each bin's mean torque in {W} per
    entry of B (row-major), binned as the fused method bins the samples (`bins`) and
    padded to `n` bins as it packs them."""
    per = []
    for w in windows:
        rot = w.sensor2world_rot
        f_s = np.einsum("nji,nj->ni", rot, w.force_w)              # F_S = R^T F_W
        per.append(np.einsum("nak,nl->akln", rot, f_s).reshape(27, -1))
    means = bins.means(np.concatenate(per, axis=1))                 # (27, B)
    nb = bins.n_bins
    idx = bins.offsets[:, None] + np.minimum(np.arange(n), (nb - 1)[:, None])
    return np.asarray(means[:, idx].reshape(3, 9, len(windows), n).transpose(2, 0, 1, 3))


def torque_pieces(ctx: Context, regressors: Array) -> TorquePieces:
    """The torque block's Jacobians in B and in x (constant: the block is affine in the
    torque data and in x) and the products the normal equations need."""
    m = ctx.start.shape[0]
    zero = np.zeros((m, N_PARAMS))
    r0 = torque_rows(zero, ctx)
    empty = dataclasses.replace(ctx, bins=dataclasses.replace(
        ctx.bins, torque=np.zeros_like(ctx.bins.torque)))
    jx = np.stack([torque_rows(np.broadcast_to(np.eye(N_PARAMS)[k], (m, N_PARAMS)).copy(),
                               empty) for k in range(N_PARAMS)], axis=2)
    jb = np.stack([torque_rows(zero, dataclasses.replace(ctx, bins=dataclasses.replace(
        ctx.bins, torque=np.ascontiguousarray(regressors[:, :, k]))))
        for k in range(9)], axis=2)
    jb_t = jb.transpose(0, 2, 1)
    return TorquePieces(jb_jb=jb_t @ jb, jx_jb=jx.transpose(0, 2, 1) @ jb,
                        jb_r0=(jb_t @ r0[..., None])[..., 0])


def build(windows: list[Window], stems: list[StemModel],
          opts: FusedOptions) -> tuple[Context, Array]:
    """The fused method's context of the probed picks as one group (padded to the longest
    window), and the B regressors per bin (:func:`correction_regressors`)."""
    flat = flatten(windows, stems)
    noise = sample_noise(flat, opts)
    bins, means, var = bin_samples(flat, noise, opts.max_bins)
    ctx = build_context(pack(flat, bins, means, var, noise.sigma, range(len(windows))), opts)
    return ctx, correction_regressors(windows, bins, ctx.bins.shape[1])
