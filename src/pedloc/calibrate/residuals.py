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
  the same few millimetres off on every pick. Unlike a pick's own :math:`\delta_j` it
  moves the centre the rest block measures from, :math:`|r_O - R_0\Delta a| - l` (as
  the calibrated config will: see :mod:`.fit`);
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
from ..solvers.fused.layout import GRAVITY_SHIFT, LINE_DRIFT, LINE_SHIFT, N_PARAMS, R_O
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


#: alpha(B) = L vec(B), B row-major: the axial vector of B - B^T,
#: (B32 - B23, B13 - B31, B21 - B12).
_AXIAL = np.zeros((3, 9))
_AXIAL[0, 7], _AXIAL[0, 5] = 1.0, -1.0
_AXIAL[1, 2], _AXIAL[1, 6] = 1.0, -1.0
_AXIAL[2, 3], _AXIAL[2, 1] = 1.0, -1.0


@dataclass(frozen=True)
class TorquePieces:
    r"""The torque block's constant linear pieces per pick, over its whitened rows
    (end moments profiled out, their prior rows included), before the block scale, and
    its errors-in-variables term in B.

    Errors in variables: the force's noise :math:`\epsilon_i` enters a bin's residual as
    :math:`([p_i - r_{T,i}]_	imes + R_iBR_i^T)\,\epsilon_i`, so
    :math:`E_T = \sum_i w_{T,i}\sigma_i^2\,\lVert[p_i - r_{T,i}]_	imes + R_iBR_i^T
Vert_F^2
    = E_T^	ext{fused} + \sum_i w_{T,i}\sigma_i^2\,(2(p_i - r_{T,i})\cdot R_ilpha(B) +
    \lVert B
Vert_F^2)`, :math:`lpha(B)` the axial vector of :math:`B - B^T`. With
    r_O held at the probe, that is all the plain least squares' bias has left to pull:
    uncorrected it shifts B's lines towards the sensor, by centimetres. The fused
    method's gradients carry :math:`E_T^	ext{fused}`'s; these its part in B (its
    curvature is left out of the normal matrix, which only makes the steps shorter).

    Attributes
    ----------
    jb_jb : ndarray, shape (m, 9, 9)
        :math:`J_B^T J_B`.
    jx_jb : ndarray, shape (m, 14, 9)
        :math:`J_x^T J_B`.
    jb_r0 : ndarray, shape (m, 9)
        :math:`J_B^T r_0`, :math:`r_0` the rows at x = 0, B = 0.
    noise_rot, noise_rot_phi : ndarray, shape (m, 3, 3)
        :math:`\sum_i w_{T,i}\sigma_i^2 R_i` and the same times :math:`\phi_i`.
    noise_pos : ndarray, shape (m, 3)
        :math:`\sum_i w_{T,i}\sigma_i^2 R_i^T p_i`.
    noise_sum : ndarray, shape (m,)
        :math:`\sum_i w_{T,i}\sigma_i^2`.
    point_map : ndarray, shape (m, 3, 14)
        The meeting point's constant part in x, :math:`r_O + s\,\hat z_\uparrow +
        t\,\bar u` (its drift o has the weights with :math:`\phi_i`).
    """

    jb_jb: Array
    jx_jb: Array
    jb_r0: Array
    noise_rot: Array
    noise_rot_phi: Array
    noise_pos: Array
    noise_sum: Array
    point_map: Array

    def gradient_b(self, x: Array, b: Array) -> Array:
        """:math:`J_B^T r(x, B)` per pick, (m, 9), b (9,)."""
        return np.asarray(self.jb_r0 + np.einsum("mkb,mk->mb", self.jx_jb, x)
                          + self.jb_jb @ b)

    def eiv_b(self, x: Array, b: Array) -> Array:
        """Half the gradient of E_T in B per pick, (m, 9)."""
        point = np.einsum("mak,mk->ma", self.point_map, x)
        drift = x[:, LINE_DRIFT]
        lever = (self.noise_pos - np.einsum("mab,ma->mb", self.noise_rot, point)
                 - np.einsum("mab,ma->mb", self.noise_rot_phi, drift))
        return np.asarray(lever @ _AXIAL + self.noise_sum[:, None] * b[None, :])

    def eiv_x(self, b: Array) -> Array:
        """The part of half the gradient of E_T in x that B adds, (m, 14)."""
        alpha = _AXIAL @ b
        out = -np.einsum("mak,ma->mk", self.point_map, self.noise_rot @ alpha)
        out[:, LINE_DRIFT] -= self.noise_rot_phi @ alpha
        return np.asarray(out)

    def eiv_total(self, x: Array, b: Array, ctx: Context, rot: Array) -> Array:
        """:math:`E_T` per pick as the formula reads, (m,) (the oracle of the two
        above; `rot` the bins' rotations, (m, 3, 3, n))."""
        point = torque.meeting_points(x, ctx)                     # (m, 3, n)
        lever = ctx.bins.pos - point
        a = np.einsum("maki,kl,mbli->mabi", rot, b.reshape(3, 3), rot)
        lx = np.zeros_like(a)
        lx[:, 0, 1], lx[:, 0, 2] = -lever[:, 2], lever[:, 1]
        lx[:, 1, 0], lx[:, 1, 2] = lever[:, 2], -lever[:, 0]
        lx[:, 2, 0], lx[:, 2, 1] = -lever[:, 1], lever[:, 0]
        norm2 = ((lx + a) ** 2).sum(axis=(1, 2))
        return np.asarray((ctx.torque_weight * ctx.bins.white_f * norm2).sum(axis=1))


def torque_rows(x: Array, ctx: Context) -> Array:
    """The torque block's whitened rows at `x` (m, 14), (m, 3 n + 4): the lines'
    residuals with the best end moments and those moments' prior (fused's
    ``torque.residuals`` and ``torque.moment_residuals``)."""
    m = x.shape[0]
    return np.concatenate((torque.residuals(x, ctx).reshape(m, -1),
                           torque.moment_residuals(x, ctx)), axis=1)


def correction_regressors(windows: list[Window], bins: Bins, n: int) -> tuple[Array, Array]:
    """:math:`G` per bin, (m, 3, 9, n): the change of each bin's mean torque in {W} per
    entry of B (row-major), binned as the fused method bins the samples (`bins`) and
    padded to `n` bins as it packs them; and the bins' mean rotations {S} in {W},
    (m, 3, 3, n)."""
    per = []
    for w in windows:
        rot = w.sensor2world_rot
        f_s = np.einsum("nji,nj->ni", rot, w.force_w)              # F_S = R^T F_W
        g = np.einsum("nak,nl->akln", rot, f_s).reshape(27, -1)
        per.append(np.concatenate((g, rot.reshape(-1, 9).T), axis=0))
    means = bins.means(np.concatenate(per, axis=1))                 # (36, B)
    nb = bins.n_bins
    idx = bins.offsets[:, None] + np.minimum(np.arange(n), (nb - 1)[:, None])
    m = len(windows)
    packed = means[:, idx]                                          # (36, m, n)
    return (np.asarray(packed[:27].reshape(3, 9, m, n).transpose(2, 0, 1, 3)),
            np.asarray(packed[27:].reshape(3, 3, m, n).transpose(2, 0, 1, 3)))


def torque_pieces(ctx: Context, regressors: Array, rot: Array) -> TorquePieces:
    """The torque block's Jacobians in B and in x (constant: the block is affine in the
    torque data and in x), the products the normal equations need, and the sums of its
    errors-in-variables term in B (`rot`: the bins' rotations)."""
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
    noise = ctx.torque_weight * ctx.bins.white_f                       # (m, n)
    point_map = np.zeros((m, 3, N_PARAMS))
    point_map[:, :, R_O] = np.eye(3)
    point_map[:, :, GRAVITY_SHIFT] = ctx.up
    point_map[:, :, LINE_SHIFT] = ctx.line_direction
    return TorquePieces(
        jb_jb=jb_t @ jb, jx_jb=jx.transpose(0, 2, 1) @ jb,
        jb_r0=(jb_t @ r0[..., None])[..., 0],
        noise_rot=np.einsum("mn,mabn->mab", noise, rot),
        noise_rot_phi=np.einsum("mn,mabn->mab", noise * ctx.phi, rot),
        noise_pos=np.einsum("mn,mabn,man->mb", noise, rot, ctx.bins.pos),
        noise_sum=noise.sum(axis=1), point_map=point_map)


def build(windows: list[Window], stems: list[StemModel],
          opts: FusedOptions) -> tuple[Context, Array, Array]:
    """The fused method's context of the probed picks as one group (padded to the longest
    window), the B regressors and the rotations per bin (:func:`correction_regressors`)."""
    flat = flatten(windows, stems)
    noise = sample_noise(flat, opts)
    bins, means, var = bin_samples(flat, noise, opts.max_bins)
    ctx = build_context(pack(flat, bins, means, var, noise.sigma, range(len(windows))), opts)
    return (ctx, *correction_regressors(windows, bins, ctx.bins.shape[1]))
