r"""What stays fixed over the Gauss–Newton steps of ``--method fused``: the weights held
at the closed-form start, the start itself, and the torque and direction blocks'
sufficient statistics.

Closed-form start
-----------------
The direction and magnitude blocks with the nominal k and l put r_O, sample by sample,
at :math:`r_{O,i} \approx r_{a,i} + (l + |F_i|/k)\,u_i`. The start is their weighted
mean: across :math:`u_i` with the direction's weight
:math:`|F_i|^2 / (\sigma_{F,i}^2 L_i^2)`, along it with the magnitude's, shrunk by the
direction's uncertainty (a point is off by :math:`L\theta^2/2` where its direction is off
by :math:`\theta`); :math:`L_i = l + |F_i|/k`.

Sufficient statistics
---------------------
(Per bin.) The per-bin weights (T's lever, D's stem length) are evaluated once, at the
start, and held. T is then a quadratic in :math:`y = (r_T, o)` and D a quadratic in the
stem end :math:`z = r_O - R_0\delta - \rho\hat b`: their chi-squares and gradients come
from small matrices summed over the bins once (one product of a weights-by-bins matrix
with a bins-by-features one, then one product with a constant map that lays the sums out
as the blocks' matrices). :mod:`.torque` and :mod:`.direction` write the same blocks as
the formulas read (their ``residuals``), which is what the tests hold these matrices to.

Errors in variables
-------------------
T and D multiply the unknowns by the measured, noisy force, and the plain least squares
of noisy lines is biased: the noise's own contribution to :math:`E[\chi^2]` grows with
the lever, so it pulls the lines' meeting point along them (towards the sensor, by
centimetres), and likewise the direction block's towards the fruit. Those contributions
are known (``errors_in_variables`` in :mod:`.torque` and :mod:`.direction`; the white
:math:`\sigma_F` measured, not floored, so a noiseless recording gets none). Their
gradients are subtracted from the blocks' gradients; their normal matrices take
``eiv_curvature`` (½) of the correction, since the fully corrected curvature can turn
indefinite along nearly parallel lines, and the covariance is a sandwich anyway
(:mod:`.uncertainty`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._typing import Array
from ...model import StemModel
from ...window import Window
from .arrays import TINY, cross_rolled, dot, matvec, sigmoid, solve, vecdot
from .bins import Packed, bin_samples, pack
from .layout import (
    BLOCKS,
    COMPLIANCE,
    GRAVITY_SHIFT,
    LINE_DRIFT,
    LINE_SHIFT,
    N_PARAMS,
    R_O,
    REST_LENGTH,
)
from .options import FusedOptions
from .priors import PriorTemplate, prior_template
from .signal import flatten, sample_noise

__all__ = ["Context", "build_context", "prepare"]

#: Residuals per raw sample of the torque, direction and magnitude blocks.
_DIMS = np.array([3.0, 2.0, 1.0])
#: Width of the smooth tension-only hinge, in units of the elongation noise c0 σ_F.
_HINGE_WIDTH = 1.0
#: The smooth "taut" gate: |F| / σ_F,i at which a bin counts as half taut, and its slope.
_TAUT_AT, _TAUT_SLOPE = 3.0, 2.0
#: Full 3x3 from the 6 upper entries (xx, xy, xz, yy, yz, zz), and each entry's place.
_SYM6 = [0, 1, 2, 1, 3, 4, 2, 4, 5]
_SYM6_MAP = np.eye(6)[:, _SYM6]
_DIAG6 = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
#: y = torque_map x: the constant entries (r_O and o; s and t along up and ubar per pick)
_TORQUE_MAP = np.zeros((6, N_PARAMS))
_TORQUE_MAP[:3, R_O] = np.eye(3)
_TORQUE_MAP[3:, LINE_DRIFT] = np.eye(3)


@dataclass
class Context:
    """One group of picks, as every Gauss–Newton step sees it (weights held at the start).

    Attributes, per pick (m) and bin (n); "form" is a quadratic form whose value is a
    block's chi-square, "gradient map" a matrix whose product with the same affine
    coordinates is its errors-in-variables corrected J^T W r.
    """

    bins: Packed
    force_norm: Array          # (m, n) |F|
    phi: Array                 # (m, n) |F| / max |F|: how far into the pull (line drift)
    up: Array                  # (3,) unit vector against gravity
    line_direction: Array      # (m, 3) ubar, the torque lines' mean direction
    torque_weight: Array       # (m, n) w_T = 1 / (sigma_tau^2 + sigma_F^2 |lever|^2)
    direction_weight: Array    # (m, n) w_D / |F|^2 = 1 / (sigma_F^2 |d|^2)
    taut: Array                # (m, n) smooth 0..1: |F| well above noise (cannot be slack)
    slack: Array               # (m, n) 1 - taut
    magnitude_sqrt_weight: Array   # (m, n) sqrt(mask / sigma_F,i^2): M's weight times c
    magnitude_force: Array     # (m, n) magnitude_sqrt_weight |F|
    inv_hinge_width: Array     # (m, 1) 1 / width of the tension-only hinge, 1/m
    torque_map: Array          # (m, 6, 14) y = torque_map x = (r_O + s up + t ubar, o)
    torque_form: Array         # (m, 7, 7) chi2_T = (1, y) . form . (1, y)
    torque_gradient_map: Array  # (m, 6, 7) its corrected half-gradient in y, of (1, y)
    torque_normal: Array       # (m, 14, 14) its normal matrix in x
    direction_form: Array      # (m, 4, 4) chi2_D = (z, 1) . form . (z, 1)
    direction_gradient_map: Array  # (m, 3, 4) its corrected half-gradient in z, of (z, 1)
    direction_normal: Array    # (m, 3, 3) its normal matrix in z
    joint_forms: Array         # (m, 2, 10, 10) both forms over u = (1, y, z)
    joint_gradient_map: Array  # (m, 9, 10) both gradient maps, of u
    score_cross: Array         # (m, 6, 3) cross-covariance of the T (y) and D (z) scores
    nominal_compliance: Array  # (m,) 1/k
    prior_weight: Array        # (m, 14) the two-sided priors' 1/sigma^2
    prior_mean: Array          # (m, 14)
    one_sided: Array           # (m, 3, 2) one-sided priors (c, s), see priors.priors
    block_use: Array           # (4,) 1 for the blocks in use
    all_used: bool             # every block in use
    residual_counts: Array     # (m, 3) residuals per data block (raw samples)
    within_counts: Array       # (m, 3) of those, the scatter inside the bins
    n_samples: Array           # (m,) raw samples
    start: Array               # (m, 14) the closed-form start (centred coordinates)
    force_sigma: Array         # (m,) sigma_F (floored)
    torque_sigma: Array        # (m,) sigma_tau (floored)
    moment_regressors: Array   # (m, 3, 4, n) W_i: the end moments' shapes (see _end_moments)
    moment_prior: Array        # (4,) their priors' 1/sigma^2


def _sym3(s6: Array) -> Array:
    """Symmetric 3x3 matrices from their 6 upper entries (xx, xy, xz, yy, yz, zz)."""
    return np.asarray((s6 @ _SYM6_MAP).reshape(*s6.shape[:-1], 3, 3))


def _outer6(a: Array, out: Array) -> None:
    """The 6 upper entries of a_i a_i^T per bin, a (m, 3, n), into out (m, 6, n)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    np.multiply(a0, a0, out=out[:, 0])
    np.multiply(a0, a1, out=out[:, 1])
    np.multiply(a0, a2, out=out[:, 2])
    np.multiply(a1, a1, out=out[:, 3])
    np.multiply(a1, a2, out=out[:, 4])
    np.multiply(a2, a2, out=out[:, 5])


@dataclass(frozen=True)
class _Template:
    """Per-option constants (cached per options value)."""

    priors: PriorTemplate
    block_use: Array
    up: Array
    stats_rows: NDArray[np.intp]
    stats_map: Array


#: Per-option constants, keyed by the options' value: every fit with the same options
#: (a calibrated config's spreads make a new, equal object per call) shares them, since
#: building them costs about half a fit.
_TEMPLATES: dict[FusedOptions, _Template] = {}


def _template(opts: FusedOptions) -> _Template:
    hit = _TEMPLATES.get(opts)
    if hit is not None:
        return hit
    if len(_TEMPLATES) > 64:
        _TEMPLATES.clear()
    use = np.array([name in opts.blocks for name in BLOCKS], dtype=float)
    up = -np.asarray(opts.gravity_w, dtype=float)
    up = up / max(float(np.linalg.norm(up)), TINY)
    full = _stats_map(opts.eiv_curvature)
    # only the sums the blocks use: their rows of the map
    rows = np.flatnonzero(np.any(full != 0, axis=1))
    out = _Template(priors=prior_template(opts), block_use=use, up=up, stats_rows=rows,
                    stats_map=full[rows])
    for a in (use, up, out.stats_rows, out.stats_map):
        a.setflags(write=False)
    _TEMPLATES[opts] = out
    return out


#: last two are the torque and direction forms again, over u = (1, y, z) together.
_STATS_SHAPES = ((7, 7), (6, 7), (6, 6), (6, 3), (4, 4), (3, 4), (3, 3), (2, 10, 10), (9, 10))
_STATS_SIZES = tuple(math.prod(shape) for shape in _STATS_SHAPES)
_STATS_SLICES = tuple(zip(np.cumsum((0, *_STATS_SIZES))[:-1].tolist(),
                          np.cumsum(_STATS_SIZES).tolist(), strict=True))
_STATS_LAYOUT = tuple(zip(_STATS_SLICES, _STATS_SHAPES, strict=True))
#: Rows of per-bin weights the sums are formed with: w_T phi^k (k = 0, 1, 2), w_T |tau|^2,
#: w_D, w_D / |F|^2, kappa, kappa / |F|^2, lam, lam / |F|^2, lam phi, lam phi / |F|^2,
#: w_T phi^k sigma_i^2 (k = 0, 1, 2; sigma_i^2 the bin's white force noise).
(_W_T, _W_T_TAU2, _W_D, _W_D_F2, _KAPPA, _KAPPA_F2, _LAM, _LAM_F2, _LAM_PHI, _LAM_PHI_F2,
 _W_T_NOISE) = (0, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
_WEIGHT_ROWS = 15
#: Columns of per-bin features: 1, F F^T (6 upper entries), F, a (the fruit centre),
#: (F.a) F, |a|^2, (F.a)^2, p (the sensor), tau x F.
_ONE, _FF, _F, _A, _FA_F, _AA, _FA2, _P, _TAU_X_F = 0, 1, 7, 10, 13, 16, 17, 18, 21
_FEATURES = 24
#: The blocks' matrices in the order _STATS_SHAPES lays them out.
(_TORQUE_FORM, _TORQUE_GRADIENT, _TORQUE_NORMAL, _SCORE_CROSS, _DIRECTION_FORM,
 _DIRECTION_GRADIENT, _DIRECTION_NORMAL, _JOINT_FORMS, _JOINT_GRADIENT) = range(9)


def _stats_map(beta: float) -> Array:
    """The constant map from the weighted sums S[row, feature] (15 x 24, flattened) to the
    blocks' matrices: ``stats = S @ M``.

    Laid out: the torque chi2 form in (1, y), its corrected half-gradient, its normal
    matrix (uncorrected minus `beta` times the correction), the torque-direction score
    cross-covariance, the direction chi2 form in (z, 1), its corrected half-gradient, its
    normal matrix; then both forms over u = (1, y, z) (the direction's affine 1 is u's
    first entry), and both gradients as one (9, 10) map of u. y = (r_T, o): the torque
    residual of a bin is tau - (r + phi o) x F, so its blocks (a, b) over (r, o) carry
    phi^(a + b).
    """
    coef = np.zeros((_WEIGHT_ROWS * _FEATURES, _STATS_SLICES[-1][1]))

    def ff(i: int, j: int) -> int:                 # the F F^T entry (i, j)
        return _FF + _SYM6[3 * i + j]

    def put(mat: int, i: int, j: int, weight: int, feature: int, value: float) -> None:
        start = _STATS_SLICES[mat][0]
        coef[_FEATURES * weight + feature, start + i * _STATS_SHAPES[mat][1] + j] += value

    for a, b in np.ndindex(2, 2):
        power = a + b                              # phi's power of the (r, o) block (a, b)
        for i, j in np.ndindex(3, 3):
            row, col = 3 * a + i, 3 * b + j
            # |y x F|^2 = y' (|F|^2 I - F F') y: sum w_T phi^k (|F|^2 I - F F')
            terms = [(ff(i, j), -1.0)] + ([(ff(d, d), 1.0) for d in range(3)] if i == j else [])
            for feature, value in terms:
                put(_TORQUE_FORM, 1 + row, 1 + col, _W_T + power, feature, value)
                put(_TORQUE_GRADIENT, row, 1 + col, _W_T + power, feature, value)
                put(_TORQUE_NORMAL, row, col, _W_T + power, feature, value)
            if i == j:
                # errors in variables: 1/2 grad E_T = 2 sum w_T sigma^2 phi^k (r_T - p)
                put(_TORQUE_GRADIENT, row, 1 + col, _W_T_NOISE + power, _ONE, -2.0)
                put(_TORQUE_NORMAL, row, col, _W_T_NOISE + power, _ONE, -2.0 * beta)
    # sum w_T |tau|^2
    put(_TORQUE_FORM, 0, 0, _W_T_TAU2, _ONE, 1.0)
    for a, i in np.ndindex(2, 3):
        # -2 tau.(y x F) = 2 y.(tau x F): sum w_T phi^a tau x F, and its EIV term
        # -2 sum w_T sigma^2 phi^a p
        put(_TORQUE_FORM, 0, 1 + 3 * a + i, _W_T + a, _TAU_X_F + i, 1.0)
        put(_TORQUE_FORM, 1 + 3 * a + i, 0, _W_T + a, _TAU_X_F + i, 1.0)
        put(_TORQUE_GRADIENT, 3 * a + i, 0, _W_T + a, _TAU_X_F + i, 1.0)
        put(_TORQUE_GRADIENT, 3 * a + i, 0, _W_T_NOISE + a, _P + i, 2.0)
    for a, i, j in np.ndindex(2, 3, 3):
        # score cross-covariance: sum lam phi^a (I - u u')
        if i == j:
            put(_SCORE_CROSS, 3 * a + i, j, _LAM + 2 * a, _ONE, 1.0)
        put(_SCORE_CROSS, 3 * a + i, j, _LAM_F2 + 2 * a, ff(i, j), -1.0)
    for i, j in np.ndindex(3, 3):
        # |(I - u u') (z - a)|^2: sum w_D (I - u u') in z; EIV: sum kappa (I + u u')
        for mat in (_DIRECTION_FORM, _DIRECTION_GRADIENT, _DIRECTION_NORMAL):
            if i == j:
                put(mat, i, j, _W_D, _ONE, 1.0)
            put(mat, i, j, _W_D_F2, ff(i, j), -1.0)
        if i == j:
            put(_DIRECTION_GRADIENT, i, j, _KAPPA, _ONE, -1.0)
            put(_DIRECTION_NORMAL, i, j, _KAPPA, _ONE, -beta)
        put(_DIRECTION_GRADIENT, i, j, _KAPPA_F2, ff(i, j), -1.0)
        put(_DIRECTION_NORMAL, i, j, _KAPPA_F2, ff(i, j), -beta)
    for i in range(3):
        # the cross term: -sum w_D (a - (u.a) u); EIV: sum kappa (a + (u.a) u)
        for weight, feature, value in ((_W_D, _A + i, 1.0), (_W_D_F2, _FA_F + i, -1.0)):
            put(_DIRECTION_FORM, i, 3, weight, feature, -value)
            put(_DIRECTION_FORM, 3, i, weight, feature, -value)
            put(_DIRECTION_GRADIENT, i, 3, weight, feature, -value)
        put(_DIRECTION_GRADIENT, i, 3, _KAPPA, _A + i, 1.0)
        put(_DIRECTION_GRADIENT, i, 3, _KAPPA_F2, _FA_F + i, 1.0)
    # sum w_D (|a|^2 - (u.a)^2)
    put(_DIRECTION_FORM, 3, 3, _W_D, _AA, 1.0)
    put(_DIRECTION_FORM, 3, 3, _W_D_F2, _FA2, -1.0)
    # the forms over u = (1, y, z): copies of the entries above
    torque_form, torque_gradient, direction_form, direction_gradient = (
        _STATS_SLICES[i][0] for i in (_TORQUE_FORM, _TORQUE_GRADIENT, _DIRECTION_FORM,
                                      _DIRECTION_GRADIENT))
    joint_forms, joint_gradient = _STATS_SLICES[_JOINT_FORMS][0], _STATS_SLICES[_JOINT_GRADIENT][0]
    in_u = (7, 8, 9, 0)                            # where (z, 1) sits in u
    src, dst = [], []
    for i, j in np.ndindex(7, 7):
        src.append(torque_form + 7 * i + j)
        dst.append(joint_forms + 10 * i + j)
    for i, j in np.ndindex(4, 4):
        src.append(direction_form + 4 * i + j)
        dst.append(joint_forms + 100 + 10 * in_u[i] + in_u[j])
    for i, j in np.ndindex(6, 7):
        src.append(torque_gradient + 7 * i + j)
        dst.append(joint_gradient + 10 * i + j)
    for i, j in np.ndindex(3, 4):
        src.append(direction_gradient + 4 * i + j)
        dst.append(joint_gradient + 10 * (6 + i) + in_u[j])
    coef[:, dst] = coef[:, src]
    return coef


def build_context(p: Packed, opts: FusedOptions) -> Context:
    """Weights (held at the closed-form start), the start, and the torque and direction
    blocks' sufficient statistics with their errors-in-variables terms."""
    m, n = p.shape
    mask = p.mask
    force, torque, fruit, pos = p.force, p.torque, p.fruit, p.pos
    nominal_compliance = 1.0 / p.k0
    rest0 = p.l0
    force_var, torque_var, white_var = p.var_f, p.var_t, p.white_f
    inv_force_var = 1.0 / force_var if mask is None else mask / force_var

    force_norm2 = dot(force, force)
    force_norm = np.sqrt(force_norm2)
    inv_norm = 1.0 / np.maximum(force_norm, TINY)
    inv_norm2 = inv_norm * inv_norm
    # taut = S(2 (|F| / sigma_F,i - 3))
    taut = sigmoid(_TAUT_SLOPE * (np.sqrt(force_norm2 * inv_force_var) - _TAUT_AT))
    # phi_i = |F_i| / max |F|
    phi = force_norm / np.maximum((force_norm if mask is None else force_norm * mask)
                                  .max(axis=1), TINY)[:, None]

    # ---- per-bin features (rows): one product with the weights gives every sum -------
    # (the direction u = F / |F| enters through F and weights over |F|, |F|^2)
    # 0 1, 1-6 F F^T, 7-9 F, 10-12 a, 13-15 (F.a) F, 16 |a|^2, 17 (F.a)^2, 18-20 p,
    # 21-23 tau x F
    feats = np.empty((m, _FEATURES, n))
    force_fruit = dot(force, fruit)
    feats[:, 0] = 1.0
    _outer6(force, feats[:, 1:7])
    feats[:, 7:10] = force
    feats[:, 10:13] = fruit
    np.multiply(force_fruit[:, None, :], force, out=feats[:, 13:16])
    feats[:, 16] = dot(fruit, fruit)
    np.multiply(force_fruit, force_fruit, out=feats[:, 17])
    feats_t = feats.transpose(0, 2, 1)

    # ---- closed-form start: the per-bin points r_a,i + L_i u_i, weighted ---------------
    # L_i = l + c |F_i|
    length0 = rest0[:, None] + force_norm * nominal_compliance[:, None]
    # across u: |F|^2 / (sigma_F^2 L^2); along u: 1 / (c^2 + L^2 sigma_F^2 / |F|^4)
    w_across = force_norm2 * inv_force_var / (length0 * length0)
    w_along = inv_force_var / (nominal_compliance[:, None] ** 2
                               + (length0 * inv_norm2) ** 2 * force_var)
    start_weights = np.empty((m, 3, n))
    np.subtract(w_along, w_across, out=start_weights[:, 0])
    start_weights[:, 0] *= inv_norm2
    start_weights[:, 1] = w_across
    np.multiply(w_along, length0, out=start_weights[:, 2])
    start_weights[:, 2] *= inv_norm
    start_sums = start_weights @ feats_t[:, :, :16]
    # (sum w_across I + (w_along - w_across) u u^T) r = sum ... (a + L u)
    info0 = start_sums[:, 0, 1:7] + (start_sums[:, 1, 0] + 1e-12)[:, None] * _DIAG6
    rhs0 = start_sums[:, 1, 10:13] + start_sums[:, 2, 7:10] + start_sums[:, 0, 13:16]
    r_start = solve(_sym3(info0), rhs0[..., None])[..., 0]

    # ---- torque lines and direction: weights held at the start -------------------------
    # torque: noise sigma_tau^2 + sigma_F^2 |lever|^2 per axis (isotropic: along the lever
    # only torque noise would remain, but torque drift and the fruit's shifting weight are
    # of that size); w_T = 1 / (sigma_tau^2 + sigma_F^2 |r_T - p_i|^2)
    lever = r_start[:, :, None] - pos
    lever2 = dot(lever, lever)
    # End moments (PHYSICS.md §3): the stem's ends carry a moment M (dry friction, bending)
    # besides the tension, so tau_i = r_O x F_i + M_i; a moment of size sigma_M moves a
    # torque line by sigma_M / |F| (1 cm at 5 N for 0.05 N m), which no nuisance of the
    # block absorbs. It enters as a model-error variance of the torque, per axis:
    # w_T = 1 / (sigma_tau^2 + sigma_M^2 + sigma_F^2 |r_T - p_i|^2)
    moment_var = opts.end_moment_sigma_nm ** 2
    torque_model_var = torque_var + moment_var
    w_torque = (1.0 / (torque_model_var + force_var * lever2) if mask is None
                else mask / (torque_model_var + force_var * lever2))
    stem = r_start[:, :, None] - fruit
    stem2 = np.maximum(dot(stem, stem), 1e-18)
    # The same moments tilt the force off the stem: a moment M over the stem's length L_s
    # is a shear V = M / L_s across it (0.05 N m / 25 mm = 2 N), a force error across u
    # that does not shrink with |F|. Its variance adds to the force noise's across u:
    # w_D = |F|^2 / ((sigma_F^2 + sigma_V^2) |d|^2), sigma_V = sigma_M / L_s; with
    # u = F / |F| it enters as w_D / |F|^2
    shear_var = moment_var / max(opts.stem_length_m, 1e-3) ** 2
    w_dir_f = 1.0 / ((force_var + shear_var) * stem2)
    if mask is not None:
        w_dir_f *= mask
    # errors in variables, direction: its noise (sigma_F / |F| across u) adds
    # kappa_i (|d_i|^2 + (u_i.d_i)^2) to E[chi2], kappa_i = w_D,i sigma_F^2 / |F_i|^2
    kappa = white_var * w_dir_f
    # the torque and direction blocks share the force's noise: their scores' cross-
    # covariance is sum_i lam_i [P_i; phi_i P_i], lam_i = s^2 (w_D L / |F|) w_T (F.lever)
    lam = kappa * np.sqrt(stem2) * force_norm * w_torque * dot(force, lever)
    feats[:, 18:21] = pos
    cross_rolled(p.rolled[:, 1], p.rolled[:, 0], out=feats[:, 21:24])
    weights = np.empty((m, _WEIGHT_ROWS, n))    # the rows _stats_map names
    weights[:, 0] = w_torque
    np.multiply(w_torque, phi, out=weights[:, 1])
    np.multiply(weights[:, 1], phi, out=weights[:, 2])
    np.multiply(w_torque, dot(torque, torque), out=weights[:, 3])
    np.multiply(w_dir_f, force_norm2, out=weights[:, 4])
    weights[:, 5] = w_dir_f
    weights[:, 6] = kappa
    np.multiply(kappa, inv_norm2, out=weights[:, 7])
    weights[:, 8] = lam
    np.multiply(lam, inv_norm2, out=weights[:, 9])
    np.multiply(lam, phi, out=weights[:, 10])
    np.multiply(weights[:, 9], phi, out=weights[:, 11])
    np.multiply(weights[:, :3], white_var[:, None], out=weights[:, 12:])
    sums = weights @ feats_t                                           # (m, 15, 24)
    # every block's matrices are linear in those sums: one product with a constant map
    tpl = _template(opts)
    stats = sums.reshape(m, -1)[:, tpl.stats_rows] @ tpl.stats_map
    (torque_form, torque_gradient_map, torque_normal_y, score_cross, direction_form,
     direction_gradient_map, direction_normal, joint_forms, joint_gradient_map) = [
        stats[:, a:b].reshape(m, *shape) for (a, b), shape in _STATS_LAYOUT]
    # ubar: the |F| / sigma_F^2 weighted mean force direction
    ubar = matvec(force, force_norm * inv_force_var)
    ubar /= np.sqrt(vecdot(ubar, ubar) + TINY)[:, None]
    # the end moments, profiled out of the torque block (_end_moments)
    regressors = moment_regressors(r_start, fruit, taut)
    moment_prior = np.array([_sigma_weight(opts.end_bending_sigma_nm_rad)]
                            + 3 * [_sigma_weight(opts.end_friction_sigma_nm)])
    if moment_prior.min() < 1e17:        # both sigmas 0 (off): the block as it was, exactly
        _end_moments(regressors, moment_prior, w_torque, force, torque, phi, torque_form,
                     torque_gradient_map, torque_normal_y, joint_forms, joint_gradient_map)
    torque_map = np.empty((m, 6, N_PARAMS))
    torque_map[:] = _TORQUE_MAP
    torque_map[:, :3, GRAVITY_SHIFT] = tpl.up
    torque_map[:, :3, LINE_SHIFT] = ubar
    # H_T = T' A T
    torque_normal = torque_map.transpose(0, 2, 1) @ torque_normal_y @ torque_map

    # ---- priors and the start -------------------------------------------------------------
    prior_mean = np.empty((m, N_PARAMS))
    prior_mean[:] = tpl.priors.mean
    prior_mean[:, REST_LENGTH] = rest0
    prior_mean[:, COMPLIANCE] = nominal_compliance
    one_sided = np.empty((m, 3, 2))
    one_sided[:] = tpl.priors.one_sided                 # c's entries per unit c0
    one_sided[:, :2, 0] *= (1.0 / (nominal_compliance * nominal_compliance))[:, None]
    one_sided[:, 2, 0] /= nominal_compliance
    start = prior_mean.copy()
    start[:, R_O] = r_start
    sqrt_weight = np.sqrt(inv_force_var)
    n_bins, n_samples = p.n_bins.astype(float), p.n_samples.astype(float)
    return Context(
        bins=p, force_norm=force_norm, phi=phi, up=tpl.up, line_direction=ubar,
        torque_weight=w_torque, direction_weight=w_dir_f, taut=taut, slack=1.0 - taut,
        magnitude_sqrt_weight=sqrt_weight, magnitude_force=sqrt_weight * force_norm,
        inv_hinge_width=1.0 / (_HINGE_WIDTH * nominal_compliance * p.sigma[:, 0])[:, None],
        torque_map=torque_map, torque_form=torque_form,
        torque_gradient_map=torque_gradient_map, torque_normal=torque_normal,
        direction_form=direction_form, direction_gradient_map=direction_gradient_map,
        direction_normal=direction_normal, joint_forms=joint_forms,
        joint_gradient_map=joint_gradient_map, score_cross=score_cross,
        nominal_compliance=nominal_compliance,
        prior_weight=np.repeat(tpl.priors.weight[None], m, axis=0), prior_mean=prior_mean,
        one_sided=one_sided, block_use=tpl.block_use,
        all_used=set(BLOCKS) <= set(opts.blocks),
        residual_counts=n_samples[:, None] * _DIMS,
        within_counts=(n_samples - n_bins)[:, None] * _DIMS,
        n_samples=n_samples, start=start,
        force_sigma=p.sigma[:, 0], torque_sigma=p.sigma[:, 1],
        moment_regressors=regressors, moment_prior=moment_prior)


def _sigma_weight(sigma: float) -> float:
    return float(max(sigma, 1e-9) ** -2)


def moment_regressors(r_start: Array, fruit: Array, taut: Array) -> Array:
    r"""The shapes of the moments at the stem's ends in the torque, per bin, (m, 3, 4, n).

    The torque about r_O is the node's moment, :math:`\tau_i = r_O\times F_i + M_i`
    (PHYSICS.md §3). Two kinds, each linear in its own unknown:

    * bending: the stem's bending stiffness :math:`\kappa` resists its rotation from
      rest, :math:`M_i = \kappa\,(\hat b_0 \times \hat b_i)`, :math:`\hat b_i` the
      direction from the fruit to r_O at bin i (from the start's r_O and the fruit's
      measured path, not from the force, which the moments tilt off the stem): it grows
      as the pull turns the stem;
    * dry friction: a constant moment :math:`m_0` once the stem moves (taut, the smooth
      gate :math:`\gamma_i` of :mod:`.magnitude`), :math:`M_i = \gamma_i m_0`. A shift of
      r_O gives :math:`\delta r \times F_i`, which grows with :math:`|F_i|`, so the two
      are told apart by the rise of the force (the moment shifts the line by
      :math:`|m_0|/|F_i|`, falling off as :math:`1/|F|`).
    """
    m, _, n = fruit.shape
    out = np.zeros((m, 3, 4, n))
    b = r_start[:, :, None] - fruit
    b /= np.maximum(np.sqrt(dot(b, b)), TINY)[:, None, :]
    b0 = b[:, :, 0]
    # b0 x b_i
    out[:, 0, 0] = b0[:, 1, None] * b[:, 2] - b0[:, 2, None] * b[:, 1]
    out[:, 1, 0] = b0[:, 2, None] * b[:, 0] - b0[:, 0, None] * b[:, 2]
    out[:, 2, 0] = b0[:, 0, None] * b[:, 1] - b0[:, 1, None] * b[:, 0]
    for k in range(3):
        out[:, k, 1 + k] = taut
    return out


def _end_moments(regressors: Array, prior: Array, w_torque: Array, force: Array,
                 torque: Array, phi: Array, torque_form: Array, torque_gradient_map: Array,
                 torque_normal_y: Array, joint_forms: Array, joint_gradient_map: Array) -> None:
    r"""Profile the end moments :math:`\mu` (bending, friction; :func:`moment_regressors`)
    out of the torque block, in place.

    With them the block's residual is :math:`r_i = \tau_i - r_{T,i}\times F_i - W_i\mu`
    and the prior :math:`\mu \sim N(0, P^{-1})`. :math:`r_{T,i} \times F_i` is linear in
    :math:`y = (r_T, o)`, so :math:`\sum_i w_{T,i}W_i^T(\tau_i - r_{T,i}\times F_i) =
    a - By` with :math:`a = \sum w_T W_i^T\tau_i` and the rows of :math:`B` over
    :math:`(r, o)`: :math:`\sum w_T (F_i \times W_{ik},\ \phi_i F_i \times W_{ik})`.
    The best :math:`\mu` is :math:`\hat\mu = A(a - By)`, :math:`A = (C + P)^{-1}`,
    :math:`C = \sum w_T W_i^TW_i`, and the profiled chi-square is

    .. math::
        \chi^2_T(y) - (a - By)^T A (a - By),

    a rank-4 update of its form in :math:`(1, y)`: :math:`V = [a, -B]`,
    form :math:`-= V^TAV`; half-gradient map :math:`+= B^TAV`; normal matrix
    :math:`-= B^TAB`. The errors-in-variables terms are left as they were (the moments'
    own regressors carry the force's noise only through its direction).
    """
    wr = regressors * w_torque[:, None, None, :]                    # w_T W_i
    # sums over the bins as products (as every other sum here: the same per pick in a
    # batch as alone)
    c = (wr[:, 0] @ regressors[:, 0].transpose(0, 2, 1)
         + wr[:, 1] @ regressors[:, 1].transpose(0, 2, 1)
         + wr[:, 2] @ regressors[:, 2].transpose(0, 2, 1))
    a = (wr[:, 0] @ torque[:, 0, :, None] + wr[:, 1] @ torque[:, 1, :, None]
         + wr[:, 2] @ torque[:, 2, :, None])[..., 0]
    # F_i x W_ik, (m, 3, 4, n)
    fx = np.empty_like(regressors)
    f0, f1, f2 = force[:, 0, None], force[:, 1, None], force[:, 2, None]
    w0, w1, w2 = regressors[:, 0], regressors[:, 1], regressors[:, 2]
    fx[:, 0] = f1 * w2 - f2 * w1
    fx[:, 1] = f2 * w0 - f0 * w2
    fx[:, 2] = f0 * w1 - f1 * w0
    fxw = fx * w_torque[:, None, None, :]
    b = np.concatenate((fxw.sum(axis=3).transpose(0, 2, 1),
                        (fxw @ phi[:, None, :, None])[..., 0].transpose(0, 2, 1)),
                       axis=2)                                      # (m, 4, 6)
    amat = np.linalg.inv(c + np.diag(prior)[None])
    v = np.concatenate((a[:, :, None], -b), axis=2)                 # (m, 4, 7)
    av = amat @ v
    bt = b.transpose(0, 2, 1)
    torque_form -= v.transpose(0, 2, 1) @ av
    torque_gradient_map += bt @ av
    torque_normal_y -= bt @ (amat @ b)
    joint_forms[:, 0, :7, :7] = torque_form
    joint_gradient_map[:, :6, :7] = torque_gradient_map


def prepare(windows: Sequence[Window], stems: Sequence[StemModel],
            opts: FusedOptions | None = None, **options: Any) -> Context:
    """The context of some windows fitted as one group (their bins in one pack): what the
    blocks' ``residuals`` and the Gauss–Newton steps read."""
    opts = FusedOptions(**options) if opts is None else opts
    flat = flatten(windows, stems)
    noise = sample_noise(flat, opts)
    bins, means, var = bin_samples(flat, noise, opts.max_bins)
    return build_context(pack(flat, bins, means, var, noise.sigma, range(len(windows))), opts)
