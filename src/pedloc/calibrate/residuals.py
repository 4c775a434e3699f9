r"""The calibration's model: the default method's physics over many probed picks at once.

The dataset-wide unknowns θ are shared by every pick:

* :math:`\Delta a` (3): the correction of ``fruit_in_sensor``, in {S}, m;
* :math:`E` (6 x 6): the wrench correction beyond the one already applied,
  :math:`W = (I + E)\,W_\text{window}` with :math:`W = (F, \tau)` in {S} (the window's
  wrench is tared; the tare is a mean, linear, so correcting the tared wrench is
  correcting the recording). Only its force columns are estimated, the force-to-force
  and force-to-torque blocks (18 entries): the stem's wrench on the hand is a force
  through the stem's end on the fruit, so :math:`\tau \approx a \times F` and a
  torque-to-torque (torque-to-force) error :math:`D\tau = D[a]_\times F` is the same,
  to the data, as a force-to-torque (force-to-force) one. The torque columns stay as
  they were, and what of a sensor's torque-to-torque error the data see is reported in
  the force-to-torque block as :math:`B + D[a]_\times`;
* :math:`l_0`, :math:`\ln k_0`: the nominal rest length and stiffness;
* :math:`\rho_0`: how far along the stem its end on the fruit lies from the centre (the
  fused method's ``stem_end_offset_m``; 0 for a stem at the centre, the radius at the
  surface), the same on every pick: the direction and magnitude blocks see the point
  :math:`a + \Delta a + \delta_j + \rho_0 \hat b_j` and the stem's own rest length
  :math:`l_j - \rho_0` (:math:`\hat b_j` the stem's direction at rest in {S}, from the
  probe, held).

Each probed pick j has its own :math:`r_{O,j}` (3), :math:`l_j` and :math:`\ln k_j`,
and two nuisances the fused method also has in some form: the offset :math:`o_j` of the
torque lines' meeting point from :math:`r_O` (prior σ :data:`LINE_OFFSET_SIGMA_M`) and the
offset :math:`\delta_j` of the stem's end on the fruit from the (corrected) centre
(prior σ :data:`FRUIT_POINT_SIGMA_M`): scattering from pick to pick about zero, they keep
one pick's model error out of θ, whose corrections are what all picks share.
The residuals mirror the fused method's data blocks (:data:`pedloc.solvers.fused.layout.BLOCKS`,
in that order), written on the bins of each window (means of consecutive samples):

* ``torque`` — the lines of action run through :math:`r_O`:
  :math:`\tau_S - r_{T,S} \times F_S` in {S} (N m), :math:`r_{T,S} = R^T(r_O + o_j - p)`;
* ``direction`` — the fruit lies on that line:
  :math:`F_S \times d_S / |d_S|` (N), :math:`d_S = r_{O,S} - (a + \Delta a + \delta_j)`;
* ``magnitude`` — the spring law along the stem: :math:`|d_S| - l_j - |F_S|/k_j` (m);
* ``rest`` — the stem at rest at the window's first sample: :math:`|d_{S,0}| - l_j` (m);

plus the probe, :math:`(r_{O,j} - r_{\text{probe},j})/\sigma_\text{probe}`, the
hierarchical priors :math:`(l_j - l_0)/\sigma_l` and :math:`(\ln k_j - \ln k_0)/\sigma_k`
(whose σ are the spreads the calibration reports), and weak priors pulling :math:`E` and
:math:`\Delta a` towards no correction. The nuisances the fused method adds to this
physics per pick (the fruit's own offset, the stem's end, the lines' shifts) are left
out: they scatter from pick to pick about zero and enter the block scales instead.

Each block's residuals are divided by its scale (re-estimated from the residuals,
:func:`block_scales`) times :math:`\sqrt{n_\text{bins}/n_\text{eff}}`, so that one pick's
bins — whose errors are mostly the pick's own model error, correlated along the pull —
count as :data:`EFFECTIVE_SAMPLES` independent ones.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix

from .._typing import Array
from ..solvers.fused.layout import BLOCKS
from ..window import Window

__all__ = ["EFFECTIVE_SAMPLES", "N_GLOBAL", "N_LOCAL", "CalibrationData", "Layout",
           "Priors", "block_scales", "calibration_data", "jacobian", "residuals",
           "robust_rows", "rows_per_pick"]


#: Bins per window (means of consecutive samples).
MAX_BINS = 12
#: How many independent observations one pick's bins of one block count as.
EFFECTIVE_SAMPLES = 4.0
#: θ: Δa (3), E's force columns (6 x 3, row-major), l0, ln k0, ρ0.
N_GLOBAL = 3 + 18 + 2 + 1
#: Per pick: r_O (3, relative to the probe), l_j, ln k_j, the torque lines' offset o_j
#: (3, {W}) and the fruit point's offset delta_j (3, {S}).
N_LOCAL = 11
#: Prior σ of o_j (m): the lines' meeting point off r_O (a giving grasp's shifting weight,
#: bending at the node, slip: the fused method's gravity, drift and line shifts).
LINE_OFFSET_SIGMA_M = 0.01
#: Prior σ of delta_j (m): the stem's end on the fruit off its centre, pick to pick (the
#: fused method's fruit offset and stem end).
FRUIT_POINT_SIGMA_M = 0.005


class Layout:
    """Where each unknown sits in the parameter vector (globals first, then per pick)."""

    fruit = slice(0, 3)
    correction = slice(3, 21)
    rest_length = 21
    log_stiffness = 22
    stem_end = 23


LAYOUT = Layout()


@dataclass(frozen=True)
class CalibrationData:
    """The probed picks' windows, binned and padded to one shape (m picks, n bins).

    Attributes
    ----------
    force_s, torque_s : ndarray, shape (m, n, 3)
        Tared wrench in {S} per bin (N, N m about {S}'s origin), 0 in padding.
    rot : ndarray, shape (m, n, 3, 3)
        {S} in {W} per bin.
    pos : ndarray, shape (m, n, 3)
        {S}'s origin in {W} per bin, m.
    mask : ndarray, shape (m, n)
        1 for a bin, 0 for padding.
    rot0, pos0 : ndarray, shape (m, 3, 3), (m, 3)
        The pose of {S} at each window's first sample.
    probe_w : ndarray, shape (m, 3)
        The probed attachment points, m.
    fruit_in_sensor : ndarray, shape (3,)
        The configuration's fruit centre in {S}, m (the windows' own).
    stem_s : ndarray, shape (m, 3)
        The stem's direction at rest in {S0}, from the fruit centre to the probe.
    """

    force_s: Array
    torque_s: Array
    rot: Array
    pos: Array
    mask: Array
    rot0: Array
    pos0: Array
    probe_w: Array
    fruit_in_sensor: Array
    stem_s: Array

    @property
    def n_picks(self) -> int:
        """Picks."""
        return int(self.mask.shape[0])

    @property
    def n_bins(self) -> Array:
        """Bins per pick, shape (m,)."""
        return np.asarray(self.mask.sum(axis=1))


@dataclass(frozen=True)
class Priors:
    """The σ of the calibration's priors and its fixed scales.

    Attributes
    ----------
    probe_sigma_m : float
        The probe's noise per axis, m.
    rest_sigma_m : float
        The rest-length condition's model error, m.
    rest_length_sigma_m, stiffness_rel_sigma : float
        The spreads of l_j about l0 (m) and of ln k_j about ln k0.
    correction_sigma : float
        Prior σ of each entry of E about 0 (SI units).
    fruit_sigma_m : float
        Prior σ of Δa per axis about 0, m.
    scales : ndarray, shape (3,)
        The torque (N m), direction (N) and magnitude (m) blocks' scales.
    """

    probe_sigma_m: float
    rest_sigma_m: float
    rest_length_sigma_m: float
    stiffness_rel_sigma: float
    correction_sigma: float
    fruit_sigma_m: float
    scales: Array


def _bin(x: Array, n_bins: int) -> Array:
    """Means of `n_bins` runs of consecutive rows of `x` (n, ...)."""
    edges = np.linspace(0, x.shape[0], n_bins + 1).round().astype(int)
    return np.stack([x[a:b].mean(axis=0) for a, b in itertools.pairwise(edges)])


def calibration_data(windows: list[Window], probes_w: Array, *,
                     max_bins: int = MAX_BINS) -> CalibrationData:
    """Bin and stack the windows of the probed picks (same ``fruit_in_sensor`` in all)."""
    m = len(windows)
    f = np.zeros((m, max_bins, 3))
    tau = np.zeros((m, max_bins, 3))
    rot = np.tile(np.eye(3), (m, max_bins, 1, 1))
    pos = np.zeros((m, max_bins, 3))
    mask = np.zeros((m, max_bins))
    for j, w in enumerate(windows):
        n = min(max_bins, w.n_samples)
        r, p = w.sensor2world_rot, w.sensor2world_pos
        # back to {S}: F_S = R^T F_W, tau_S = R^T (tau_W - p x F_W)
        f_s = np.einsum("nji,nj->ni", r, w.force_w)
        t_s = np.einsum("nji,nj->ni", r, w.torque_w - np.cross(p, w.force_w))
        f[j, :n] = _bin(f_s, n)
        tau[j, :n] = _bin(t_s, n)
        rb = _bin(r, n)
        u, _, vt = np.linalg.svd(rb)             # the nearest rotation to the bin's mean
        rot[j, :n] = u @ vt
        pos[j, :n] = _bin(p, n)
        mask[j, :n] = 1.0
    rot0 = np.stack([w.sensor2world_rot[0] for w in windows])
    pos0 = np.stack([w.sensor2world_pos[0] for w in windows])
    probe = np.asarray(probes_w, dtype=float).reshape(m, 3)
    fruit = np.asarray(windows[0].fruit_in_sensor, dtype=float)
    stem = np.einsum("mji,mj->mi", rot0, probe - pos0) - fruit
    stem /= np.maximum(np.linalg.norm(stem, axis=1, keepdims=True), 1e-12)
    return CalibrationData(force_s=f, torque_s=tau, rot=rot, pos=pos, mask=mask, rot0=rot0,
                           pos0=pos0, probe_w=probe, fruit_in_sensor=fruit, stem_s=stem)


def _unpack(x: Array, m: int) -> tuple[Array, Array, float, float, Array, Array, Array,
                                       Array, Array, float]:
    g = x[:N_GLOBAL]
    local = x[N_GLOBAL:].reshape(m, N_LOCAL)
    e = np.zeros((6, 6))
    e[:, :3] = g[LAYOUT.correction].reshape(6, 3)
    return (g[LAYOUT.fruit], e, float(g[LAYOUT.rest_length]),
            float(g[LAYOUT.log_stiffness]), local[:, :3], local[:, 3], local[:, 4],
            local[:, 5:8], local[:, 8:11], float(g[LAYOUT.stem_end]))


def block_residuals(x: Array, data: CalibrationData) -> dict[str, Array]:
    """The unscaled residuals per block at `x`: ``torque``, ``direction`` (m, n, 3),
    ``magnitude`` (m, n), ``rest`` (m,); padding bins 0."""
    m = data.n_picks
    delta_a, e, _, _, offset, l_j, logk_j, line, point, rho = _unpack(x, m)
    r_o = data.probe_w + offset                                          # (m, 3)
    wrench = np.concatenate((data.force_s, data.torque_s), axis=2)
    wrench = wrench + wrench @ e.T
    f, tau = wrench[..., :3], wrench[..., 3:]
    r_o_s = np.einsum("mnji,mnj->mni", data.rot, r_o[:, None, :] - data.pos)
    r_t_s = np.einsum("mnji,mnj->mni", data.rot, (r_o + line)[:, None, :] - data.pos)
    fruit = data.fruit_in_sensor + delta_a + point                       # (m, 3)
    d = r_o_s - (fruit + rho * data.stem_s)[:, None, :]
    nd = np.sqrt((d * d).sum(axis=2) + 1e-18)
    torque = (tau - np.cross(r_t_s, f)) * data.mask[..., None]
    direction = np.cross(f, d) / nd[..., None] * data.mask[..., None]
    fn = np.sqrt((f * f).sum(axis=2))
    magnitude = (nd - (l_j - rho)[:, None] - fn * np.exp(-logk_j)[:, None]) * data.mask
    d0 = np.einsum("mji,mj->mi", data.rot0, r_o - data.pos0) - fruit
    rest = np.linalg.norm(d0, axis=1) - l_j
    return {BLOCKS[0]: torque, BLOCKS[1]: direction, BLOCKS[2]: magnitude, BLOCKS[3]: rest}


def _bin_weight(data: CalibrationData) -> Array:
    """1 / sqrt(n_bins / n_eff) per pick, (m,)."""
    return np.asarray(1.0 / np.sqrt(np.maximum(data.n_bins / EFFECTIVE_SAMPLES, 1.0)))


def _skew(v: Array) -> Array:
    """[v]x per row of (..., 3): [v]x w = v x w, (..., 3, 3)."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _correction_sigmas(priors: Priors) -> Array:
    """Prior σ of E's force columns (6 x 3, row-major): the force-to-force block's is
    :data:`FORCE_CROSS_TALK_SIGMA` (its lines are the forces' own directions, which the
    fruit's place in the hand and the stem's end can also turn), the force-to-torque
    block's ``correction_sigma``."""
    out = np.full(18, priors.correction_sigma)
    out[:9] = FORCE_CROSS_TALK_SIGMA
    return out


#: Prior σ of ρ0 about 0, m (the fused method's ``stem_end_offset_sigma_m``).
STEM_END_SIGMA_M = 0.03
#: Prior σ of the force-to-force entries of E: a sensor's cross-talk, ~1 % of reading.
FORCE_CROSS_TALK_SIGMA = 0.01


def _global_priors(x: Array, priors: Priors) -> Array:
    e = x[LAYOUT.correction]
    return np.concatenate((x[LAYOUT.fruit] / priors.fruit_sigma_m,
                           [x[LAYOUT.stem_end] / STEM_END_SIGMA_M],
                           e / _correction_sigmas(priors),
                           [e[GAIN_INDEX].sum() / (priors.correction_sigma * GAIN_SIGMA_RATIO)]))


#: The force-to-force diagonal in E's force columns (6 x 3, row-major).
GAIN_INDEX = [0, 4, 8]
#: A common gain of the whole wrench (force and the torque it makes, a x F) moves no line
#: and is the same to the data as a different k: the trace of the force-to-force block is
#: held at 0 by a prior this many times tighter than the entries' own, and k takes it.
GAIN_SIGMA_RATIO = 0.01
#: Rows of θ's priors: Δa (3), ρ0 (1), E's force columns (18), the common gain (1).
N_GLOBAL_PRIOR_ROWS = 23


def residuals(x: Array, data: CalibrationData, priors: Priors) -> Array:
    """All whitened residuals at `x`, per pick then θ's priors (see the module's text).

    Layout: per pick j, its torque (3n), direction (3n), magnitude (n), rest (1), probe
    (3), l_j and ln k_j priors (2), o_j and delta_j priors (6); then the priors of Δa (3),
    E's force columns (18)
    and the common gain (1: see :data:`GAIN_SIGMA_RATIO`).
    """
    m = data.n_picks
    blocks = block_residuals(x, data)
    _, _, l0, logk0, offset, l_j, logk_j, line, point, _ = _unpack(x, m)
    bw = _bin_weight(data)[:, None]
    s_t, s_d, s_m = priors.scales
    per_pick = np.concatenate((
        (blocks[BLOCKS[0]] / s_t).reshape(m, -1) * bw,
        (blocks[BLOCKS[1]] / s_d).reshape(m, -1) * bw,
        blocks[BLOCKS[2]] / s_m * bw,
        (blocks[BLOCKS[3]] / priors.rest_sigma_m)[:, None],
        offset / priors.probe_sigma_m,
        ((l_j - l0) / priors.rest_length_sigma_m)[:, None],
        ((logk_j - logk0) / priors.stiffness_rel_sigma)[:, None],
        line / LINE_OFFSET_SIGMA_M,
        point / FRUIT_POINT_SIGMA_M,
    ), axis=1)
    return np.concatenate((per_pick.ravel(), _global_priors(x, priors)))


def robust_rows(m: int, n_bins: int) -> NDArray[np.bool_]:
    """Which rows of :func:`residuals` the robust loss applies to: the data and the probe
    (a probe typo, a broken pick); the priors stay quadratic."""
    rows = rows_per_pick(n_bins)
    per_pick = np.zeros(rows, dtype=bool)
    per_pick[: 7 * n_bins + 4] = True
    return np.concatenate((np.tile(per_pick, m), np.zeros(N_GLOBAL_PRIOR_ROWS, dtype=bool)))


def jacobian(x: Array, data: CalibrationData, priors: Priors) -> csr_matrix:
    """The Jacobian of :func:`residuals` at `x`, analytic, sparse (each pick's rows touch
    θ and that pick's own five unknowns)."""
    m, n = data.mask.shape
    delta_a, e, _, _, offset, l_j, logk_j, line, point, rho = _unpack(x, m)
    r_o = data.probe_w + offset
    w = np.concatenate((data.force_s, data.torque_s), axis=2)             # (m, n, 6)
    wp = w + w @ e.T
    f = wp[..., :3]
    rt = np.swapaxes(data.rot, -1, -2)                                    # dr_S/dr_O
    r_s = np.einsum("mnij,mnj->mni", rt, r_o[:, None, :] - data.pos)
    r_t = np.einsum("mnij,mnj->mni", rt, (r_o + line)[:, None, :] - data.pos)
    fruit = data.fruit_in_sensor + delta_a + point
    d = r_s - (fruit + rho * data.stem_s)[:, None, :]
    nd = np.sqrt((d * d).sum(axis=2) + 1e-18)
    fn = np.sqrt((f * f).sum(axis=2))
    eye = np.broadcast_to(np.eye(3), (m, n, 3, 3))
    zeros = np.zeros((m, n, 3, 3))
    bw = _bin_weight(data)[:, None, None, None] * data.mask[..., None, None]
    s_t, s_d, s_m = priors.scales
    n_cols = N_GLOBAL + N_LOCAL
    cols = np.zeros((m, n, 7, n_cols))        # per bin: torque 3, direction 3, magnitude 1

    def put_e(rows: slice, d_dwp: Array) -> None:
        # dW'_k / dE_kl = W_l, l a force column
        cols[:, :, rows, LAYOUT.correction] = np.einsum(
            "mnik,mnl->mnikl", d_dwp, w[..., :3]).reshape(m, n, -1, 18)

    # torque: tau' - r_T,S x F'
    put_e(slice(0, 3), np.concatenate((-_skew(r_t), eye), axis=3))
    cols[:, :, 0:3, N_GLOBAL:N_GLOBAL + 3] = _skew(f) @ rt
    cols[:, :, 0:3, N_GLOBAL + 5:N_GLOBAL + 8] = cols[:, :, 0:3, N_GLOBAL:N_GLOBAL + 3]
    cols[:, :, 0:3] *= bw / s_t
    # direction: F' x d / |d|
    cross_fd = np.cross(f, d)
    dd = _skew(f) / nd[..., None, None] - np.einsum(
        "mni,mnj->mnij", cross_fd, d) / nd[..., None, None] ** 3
    put_e(slice(3, 6), np.concatenate((-_skew(d) / nd[..., None, None], zeros), axis=3))
    cols[:, :, 3:6, LAYOUT.fruit] = -dd
    cols[:, :, 3:6, N_GLOBAL + 8:N_GLOBAL + 11] = -dd
    cols[:, :, 3:6, LAYOUT.stem_end] = -np.einsum("mnij,mj->mni", dd, data.stem_s)
    cols[:, :, 3:6, N_GLOBAL:N_GLOBAL + 3] = dd @ rt
    cols[:, :, 3:6] *= bw / s_d
    # magnitude: |d| - l_j - |F'| / k_j
    inv_k = np.exp(-logk_j)[:, None]
    unit_d = d / nd[..., None]
    dmf = -(inv_k / np.maximum(fn, 1e-300))[..., None] * f
    put_e(slice(6, 7), np.concatenate((dmf, np.zeros((m, n, 3))), axis=2)[:, :, None, :])
    cols[:, :, 6, LAYOUT.fruit] = -unit_d
    cols[:, :, 6, N_GLOBAL + 8:N_GLOBAL + 11] = -unit_d
    cols[:, :, 6, LAYOUT.stem_end] = 1.0 - np.einsum("mni,mi->mn", unit_d, data.stem_s)
    cols[:, :, 6, N_GLOBAL:N_GLOBAL + 3] = np.einsum("mni,mnij->mnj", unit_d, rt)
    cols[:, :, 6, N_GLOBAL + 3] = -1.0
    cols[:, :, 6, N_GLOBAL + 4] = fn * inv_k
    cols[:, :, 6] *= (bw[..., 0] / s_m)
    # per pick rows: torque (3n), direction (3n), magnitude (n), rest, probe 3, priors 2
    rows = rows_per_pick(n)
    block = np.zeros((m, rows, n_cols))
    block[:, : 3 * n] = cols[:, :, 0:3].reshape(m, 3 * n, n_cols)
    block[:, 3 * n: 6 * n] = cols[:, :, 3:6].reshape(m, 3 * n, n_cols)
    block[:, 6 * n: 7 * n] = cols[:, :, 6]
    d0 = np.einsum("mji,mj->mi", data.rot0, r_o - data.pos0) - fruit
    u0 = d0 / np.linalg.norm(d0, axis=1, keepdims=True)
    r = 7 * n
    block[:, r, LAYOUT.fruit] = -u0 / priors.rest_sigma_m
    block[:, r, N_GLOBAL + 8:N_GLOBAL + 11] = -u0 / priors.rest_sigma_m
    block[:, r, N_GLOBAL:N_GLOBAL + 3] = np.einsum("mi,mji->mj", u0, data.rot0) / priors.rest_sigma_m
    block[:, r, N_GLOBAL + 3] = -1.0 / priors.rest_sigma_m
    for i in range(3):
        block[:, r + 1 + i, N_GLOBAL + i] = 1.0 / priors.probe_sigma_m
    block[:, r + 4, N_GLOBAL + 3] = 1.0 / priors.rest_length_sigma_m
    block[:, r + 4, LAYOUT.rest_length] = -1.0 / priors.rest_length_sigma_m
    block[:, r + 5, N_GLOBAL + 4] = 1.0 / priors.stiffness_rel_sigma
    block[:, r + 5, LAYOUT.log_stiffness] = -1.0 / priors.stiffness_rel_sigma
    for i in range(3):
        block[:, r + 6 + i, N_GLOBAL + 5 + i] = 1.0 / LINE_OFFSET_SIGMA_M
        block[:, r + 9 + i, N_GLOBAL + 8 + i] = 1.0 / FRUIT_POINT_SIGMA_M
    # scatter: global columns 0..40, pick j's own at N_GLOBAL + 5 j
    row_idx = np.broadcast_to((np.arange(m)[:, None] * rows + np.arange(rows))[:, :, None],
                              block.shape)
    col_map = np.concatenate((np.broadcast_to(np.arange(N_GLOBAL), (m, N_GLOBAL)),
                              N_GLOBAL + N_LOCAL * np.arange(m)[:, None] + np.arange(N_LOCAL)),
                             axis=1)
    col_idx = np.broadcast_to(col_map[:, None, :], block.shape)
    keep = block != 0
    g_rows = np.concatenate((m * rows + np.arange(22), np.full(3, m * rows + 22)))
    g_cols = np.concatenate((np.arange(3), [LAYOUT.stem_end], np.arange(3, 21),
                             LAYOUT.correction.start + np.array(GAIN_INDEX)))
    g_vals = np.concatenate((np.full(3, 1.0 / priors.fruit_sigma_m), [1.0 / STEM_END_SIGMA_M],
                             1.0 / _correction_sigmas(priors),
                             np.full(3, 1.0 / (priors.correction_sigma * GAIN_SIGMA_RATIO))))
    shape = (m * rows + N_GLOBAL_PRIOR_ROWS, N_GLOBAL + N_LOCAL * m)
    return coo_matrix((np.concatenate((block[keep], g_vals)),
                       (np.concatenate((row_idx[keep], g_rows)),
                        np.concatenate((col_idx[keep], g_cols)))), shape=shape).tocsr()


def rows_per_pick(n_bins: int) -> int:
    """Residual rows per pick for windows padded to `n_bins`."""
    return 7 * n_bins + 1 + 3 + 2 + 6


def block_scales(x: Array, data: CalibrationData, floors: Array) -> Array:
    """Robust scales of the torque, direction and magnitude blocks at `x` (1.4826 MAD of
    their components about 0), at least `floors`."""
    blocks = block_residuals(x, data)
    keep = data.mask > 0
    out = []
    for name, floor in zip(BLOCKS[:3], floors, strict=True):
        r = blocks[name][keep]
        out.append(max(1.4826 * float(np.median(np.abs(r))), float(floor)))
    return np.asarray(out)
