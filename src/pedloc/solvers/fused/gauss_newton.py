r"""The Gauss–Newton steps of ``--method fused`` and the block scales.

Block scales (variance components)
----------------------------------
Each data block b gets a scale :math:`s_b^2` estimated from its own residuals at the
current point, Förstner's variance-component estimate
:math:`\chi^2_b / (n_b - \mathrm{tr}(H^{-1}H_b))` (:math:`H^{-1}` from the previous step;
none at the first), shrunk toward a pessimistic prior (``scale_prior_dof``
pseudo-samples at ``scale_prior``², so a tiny window cannot claim a perfect fit), never
below 1 (the noise floor). The chi-squares count raw samples: a bin's chi-square is its
samples' less their scatter about its mean, which is white noise at the measured level,
so its expectation is added back. M is judged at its own best :math:`(l-\rho, c)` with
the rest of x held (nominal k and l are priors: a misfit they alone cause is no evidence
of a noisy block), and its scale is multiplied by :math:`(1+\varrho_M)/(1-\varrho_M)`,
:math:`\varrho_M` the lag-1 autocorrelation of those residuals: structured residuals
(slip bending the displacement–force curve) count as fewer independent samples. T's and
D's structured errors are the nuisances' job (o, t, s; δ, ρ). The scales are
re-estimated at each of the first ``scale_iterations`` steps, so a block that disagrees
with the others in a structured way hands its weight over to them.

Steps
-----
From the closed-form start (:mod:`.context`), ``max_iterations`` (2) plain Gauss–Newton
steps on all blocks and priors, every pick the same number, each step's length in
:math:`r_O` capped smoothly at ``max_step_m``; the last ``model_steps`` (1) take M from
the previous linearisation's linear model rather than a new pass over the bins (its
nonlinearity is small by then). Every step is a smooth function of the data (no
accepted-or-rejected steps, no per-sample switches, no medians), so recordings of the
same pick that differ by rounding or by how their poses were sampled give the same
answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._typing import Array
from .arrays import TINY, diagonal, matvec, solve, vecdot
from .context import Context
from .layout import (
    COMPLIANCE,
    DIRECTION,
    FRUIT_OFFSET,
    MAGNITUDE,
    N_PARAMS,
    R_O,
    REST,
    REST_LENGTH,
    STEM_END,
    TORQUE,
)
from .magnitude import linear_model
from .options import FusedOptions
from .priors import priors

__all__ = ["Linearisation", "Step", "block_normals", "linearise", "normal_equations",
           "objective", "rescale", "steps"]

_EYE2 = np.eye(2)
_EYE3 = np.eye(3)
_EYE_X = np.eye(N_PARAMS)
#: Residual degrees of freedom the profiled nuisances take (magnitude block: l - rho, c).
_PROFILED = np.array([0.0, 0.0, 2.0])
#: The magnitude block's linear-model coordinates where it was evaluated: (0, 1).
_AT_MODEL_POINT = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
#: The constant entries of the map from x to (z, -(l - rho), -c, rest residual).
_STEM_MAP = np.zeros((6, N_PARAMS))
_STEM_MAP[3, REST_LENGTH], _STEM_MAP[3, STEM_END] = -1.0, 1.0
_STEM_MAP[4, COMPLIANCE], _STEM_MAP[5, REST_LENGTH] = -1.0, -1.0


@dataclass
class Linearisation:
    """The data blocks linearised at one point.

    The direction, magnitude and rest blocks map to x through ``stem_map`` (m, 6, 14):
    rows ∂z/∂x (z: the stem's fruit end, extrapolated to sample 0), -∂(l - rho)/∂x,
    -∂c/∂x and the rest residual's gradient; the torque block through the context's
    ``torque_map``.

    The magnitude block is held as its linear model at the point ``model_point``
    v0 = (z, -(l - rho), -c) where it was evaluated over the bins: whitened residuals
    :math:`r(w) = V^T w`, :math:`w = (v - v_0, 1)`, whose chi-square and lag-1 sum are the
    quadratic forms ``w.gram6.w`` and ``w.lag6.w`` (``gram6`` = V V^T, ``lag6`` the
    symmetric lag-1 products).
    """

    stem_map: Array        # (m, 6, 14)
    gram6: Array           # (m, 6, 6) magnitude block: V V^T
    lag6: Array            # (m, 6, 6) its lag-1 products
    model_coords: Array    # (m, 6) w = (v - v0, 1) at this point
    model_point: Array     # (m, 5) v0, where it was evaluated over the bins
    grad_magnitude: Array  # (m, 5) its J^T W r in v at this point
    grad_direction: Array  # (m, 3) direction block's J^T W r in z (corrected)
    grad_torque: Array     # (m, 6) torque block's J^T W r in y (corrected)
    rest_residual: Array   # (m,)
    chi2: Array            # (m, 4)

    @property
    def gram(self) -> Array:
        """(m, 5, 5) the magnitude block's J^T W J in v."""
        return self.gram6[:, :5, :5]


def _coordinates(ctx: Context, x: Array) -> tuple[Array, Array, Array, Array]:
    """(1, y, z, -(l - rho), -c, 1) at `x` (m, 13), and v0 = r_O - R0 delta, |v0|, b."""
    m = x.shape[0]
    stem_length, rho = x[:, REST_LENGTH], x[:, STEM_END]
    # the stem's fruit end: nominal centre + offset + rho along the rest direction
    v0 = x[:, R_O] - matvec(ctx.bins.rot0, x[:, FRUIT_OFFSET])    # r_a0 is the origin
    len0 = np.sqrt(vecdot(v0, v0) + 1e-18)
    b = v0 / len0[:, None]
    coords = np.empty((m, 13))
    coords[:, 0] = 1.0
    # y = T x
    coords[:, 1:7] = matvec(ctx.torque_map, x)
    # z = v0 - rho b
    coords[:, 7:10] = v0 - rho[:, None] * b
    coords[:, 10] = rho - stem_length
    coords[:, 11] = -x[:, COMPLIANCE]
    coords[:, 12] = 1.0
    return coords, v0, len0, b


def _centre_distance(x: Array) -> Array:
    """|r_O - r_a0| at `x`, (m,) (r_a0 is the origin): the rest block's length."""
    return np.asarray(np.sqrt(vecdot(x[:, R_O], x[:, R_O]) + 1e-18))


def linearise(ctx: Context, x: Array, *, weights_x: Array | None = None,
              model: Linearisation | None = None) -> Linearisation:
    """Every data block's normal equations at `x`.

    The torque and direction blocks' weights are held at the closed-form start (in
    `ctx`); the magnitude block's compliance scale is evaluated at `weights_x` (by
    default `x`). With `model`, the magnitude block is not re-evaluated over the bins
    but taken from that earlier linearisation's linear model.
    """
    m = x.shape[0]
    rot0 = ctx.bins.rot0
    coords, _, len0, b = _coordinates(ctx, x)
    rho_rel = x[:, STEM_END] / len0
    stem_map = np.empty((m, 6, N_PARAMS))
    stem_map[:] = _STEM_MAP
    jz = stem_map[:, :3, R_O]
    # dz/dr_O = c b b' + (1 - c) I, c = rho / |v0|
    np.multiply((rho_rel[:, None] * b)[:, :, None], b[:, None, :], out=jz)
    jz += (1.0 - rho_rel)[:, None, None] * _EYE3
    stem_map[:, :3, STEM_END] = -b
    # every row's delta columns: minus its r_O columns times the sensor's rotation
    np.negative(stem_map[:, :3, R_O] @ rot0, out=stem_map[:, :3, FRUIT_OFFSET])
    # rest length at the pull's start, from the nominal fruit centre r_a0 (the origin; unit
    # weight, scaled outside): |r_O| - l, gradient r_O / |r_O|, none in delta (rest.py)
    centre = _centre_distance(x)
    np.divide(x[:, R_O], centre[:, None], out=stem_map[:, 5, R_O])
    rest_residual = centre - x[:, REST_LENGTH]
    u = coords[:, None, :10]                             # (1, y, z)
    chi2 = np.empty((m, 4))
    # chi2_T, chi2_D = u' Q u
    chi2[:, :2] = vecdot(matvec(ctx.joint_forms, u), u)
    chi2[:, REST] = rest_residual * rest_residual
    grad_u = matvec(ctx.joint_gradient_map, u[:, 0])

    if model is None:
        compliance = x[:, COMPLIANCE]
        gram6, lag6 = linear_model(ctx, coords[:, 7:10], coords[:, 10], compliance,
                                   compliance if weights_x is None
                                   else weights_x[:, COMPLIANCE])
        model_point = coords[:, 7:12].copy()
        model_coords = _AT_MODEL_POINT[None].repeat(m, axis=0)
    else:
        gram6, lag6, model_point = model.gram6, model.lag6, model.model_point
        model_coords = coords[:, 7:13].copy()
        model_coords[:, :5] -= model_point
    gram_w = matvec(gram6, model_coords)
    chi2[:, MAGNITUDE] = vecdot(gram_w, model_coords)
    return Linearisation(stem_map=stem_map, gram6=gram6, lag6=lag6, model_coords=model_coords,
                         model_point=model_point, grad_magnitude=gram_w[:, :5],
                         grad_direction=grad_u[:, 6:], grad_torque=grad_u[:, :6],
                         rest_residual=rest_residual, chi2=chi2)


def block_normals(ctx: Context, lin: Linearisation) -> tuple[Array, Array]:
    """Each block's normal matrix and J^T W r in x, (m, 4, 14, 14) and (m, 4, 14)."""
    map_t = lin.stem_map.transpose(0, 2, 1)
    stem_end_map, stem_end_t = lin.stem_map[:, :3], map_t[..., :3]
    stem_map5, stem_map5_t = lin.stem_map[:, :5], map_t[..., :5]
    rest_row = lin.stem_map[:, 5]
    h = np.stack((ctx.torque_normal, stem_end_t @ ctx.direction_normal @ stem_end_map,
                  stem_map5_t @ lin.gram @ stem_map5, rest_row[:, :, None] * rest_row[:, None, :]),
                 axis=1)
    g = np.stack(((lin.grad_torque[:, None, :] @ ctx.torque_map)[:, 0],
                  matvec(stem_end_t, lin.grad_direction), matvec(stem_map5_t, lin.grad_magnitude),
                  rest_row * lin.rest_residual[:, None]), axis=1)
    return h, g


def normal_equations(ctx: Context, lin: Linearisation, block_weights: Array,
                     prior_weights: Array, prior_gradient: Array
                     ) -> tuple[Array, Array, tuple[Array, Array, Array, Array]]:
    """Normal equations of the data blocks weighted by `block_weights` (m, 4) plus the
    priors, and their pieces for the parts: the torque block's H and g, then the
    direction, magnitude and rest blocks' together."""
    m = block_weights.shape[0]
    # K = blockdiag(N_M / s_M^2 + N_D / s_D^2, 1 / s_R^2) over (z, -(l - rho), -c, rest)
    normal6 = np.zeros((m, 6, 6))
    normal6[:, :5, :5] = lin.gram * block_weights[:, MAGNITUDE, None, None]
    normal6[:, :3, :3] += ctx.direction_normal * block_weights[:, DIRECTION, None, None]
    normal6[:, 5, 5] = block_weights[:, REST]
    gradient6 = np.empty((m, 6))
    gradient6[:, :5] = lin.grad_magnitude * block_weights[:, MAGNITUDE, None]
    gradient6[:, :3] += lin.grad_direction * block_weights[:, DIRECTION, None]
    gradient6[:, 5] = lin.rest_residual * block_weights[:, REST]
    map_t = lin.stem_map.transpose(0, 2, 1)
    # H_DMR = E' K E, g_DMR = E' gamma
    h_dmr = map_t @ normal6 @ lin.stem_map
    g_dmr = matvec(map_t, gradient6)
    h_t = ctx.torque_normal * block_weights[:, TORQUE, None, None]
    g_t = ((lin.grad_torque * block_weights[:, TORQUE, None])[:, None, :] @ ctx.torque_map)[:, 0]
    # H = H_T + H_DMR + diag(w_prior)
    normal = h_dmr + h_t
    diagonal(normal)[:] += prior_weights
    return normal, g_dmr + g_t + prior_gradient, (h_t, g_t, h_dmr, g_dmr)


def rescale(ctx: Context, opts: FusedOptions, hinv: Array | None, lin: Linearisation,
            scales: Array) -> Array:
    """Variance components of the data blocks (priors fixed), (m, 4), given H^-1 (the
    parameters' share tr(H^-1 H_b) of each block's residuals; none without it)."""
    dof = ctx.residual_counts
    if hinv is not None:
        m = hinv.shape[0]
        stem_map5 = lin.stem_map[:, :5]
        hinv_v = stem_map5 @ hinv @ stem_map5.transpose(0, 2, 1)
        share = np.empty((m, 3))
        # tr(H^-1 H_b) per block
        share[:, 0] = vecdot(hinv.reshape(m, -1), ctx.torque_normal.reshape(m, -1))
        share[:, 1] = vecdot(hinv_v[:, :3, :3].reshape(m, -1), ctx.direction_normal.reshape(m, -1))
        share[:, 2] = vecdot(hinv_v.reshape(m, -1), lin.gram.reshape(m, -1))
        share *= ctx.block_use[:3] / scales[:, :3]
        dof = np.maximum(dof - share, 1.0)
    # the magnitude block at its own best (l - rho, c), the rest of x held: nominal k and l
    # are priors, and a residual they alone cause is no evidence of a noisy block
    # (the 2x2 normal equations of those two, with a relative ridge of TINY)
    gram6 = lin.gram6
    ridge = TINY * (gram6[:, 3, 3] + gram6[:, 4, 4] + TINY)
    profiled_normal = gram6[:, 3:5, 3:5] + ridge[:, None, None] * _EYE2
    w = lin.model_coords.copy()
    w[:, 3:5] -= solve(profiled_normal, lin.grad_magnitude[:, 3:5, None])[..., 0]
    chi2 = lin.chi2[:, :3].copy()
    chi2[:, 2] = vecdot(matvec(gram6, w), w)
    # as the raw samples' would be: the scatter of the samples about their bin's mean is
    # white noise at the level measured from those samples
    chi2 += ctx.within_counts
    # structured (autocorrelated) residuals count as fewer samples: (1 + r1) / (1 - r1)
    lag1 = np.minimum(np.maximum(vecdot(matvec(lin.lag6, w), w)
                                 / np.maximum(chi2[:, 2], TINY), 0.0), 0.95)
    fewer = np.empty((lag1.shape[0], 3))
    fewer[:, :2] = 1.0
    fewer[:, 2] = (1.0 + lag1) / (1.0 - lag1)
    prior_dof, prior_scale2 = opts.scale_prior_dof, opts.scale_prior**2
    out = scales.copy()
    pseudo = prior_dof * fewer
    # s_b^2 = (chi2_b + s0^2 nu0) / (n_b - tr(H^-1 H_b) - profiled + nu0), at least 1
    chi2 += prior_scale2 * pseudo
    chi2 /= dof - _PROFILED + pseudo
    np.multiply(np.maximum(chi2, 1.0), fewer, out=out[:, :3])
    return out


def objective(ctx: Context, lin: Linearisation, x: Array, scales: Array,
              prior_weights: Array) -> Array:
    """The objective the last step minimised, at `x`, (m,):
    ½ (Σ_b chi2_b / s_b² + Σ_k w_k (x_k − μ_k)²), the blocks in use with the block scales,
    held weights and prior weights of the last step, the magnitude block from `lin`'s
    linear model and the torque and direction blocks without their errors-in-variables
    terms (which shift only their gradients)."""
    coords = _coordinates(ctx, x)[0]
    u = coords[:, None, :10]
    chi2 = np.empty((x.shape[0], 4))
    # chi2_T, chi2_D = u' Q u
    chi2[:, :2] = vecdot(matvec(ctx.joint_forms, u), u)
    # chi2_M = w' V V' w, w = (v - v0, 1)
    model_coords = coords[:, 7:13]
    model_coords[:, :5] -= lin.model_point
    chi2[:, MAGNITUDE] = vecdot(matvec(lin.gram6, model_coords), model_coords)
    rest = _centre_distance(x) - x[:, REST_LENGTH]
    chi2[:, REST] = rest * rest
    prior_r = x - ctx.prior_mean
    return np.asarray(0.5 * (vecdot(chi2, ctx.block_use / scales)
                             + vecdot(prior_weights * prior_r, prior_r)))


@dataclass
class Step:
    """Where the steps end (centred coordinates), and what the uncertainty needs."""

    x: Array                 # (m, 14) the estimate
    x_lin: Array             # (m, 14) the last linearisation point
    lin: Linearisation       # the last linearisation
    first: Linearisation     # the first one
    first_scales: Array      # (m, 4) its block scales
    scales: Array            # (m, 4) the last step's block scales (incl. autocorrelation)
    prior_weights: Array     # (m, 14) the last step's
    prior_gradient: Array    # (m, 14)
    pieces: tuple[Array, Array, Array, Array]   # see normal_equations
    hinv_ro: Array           # (m, 14, 3) H^-1's r_O columns at the last step
    step_m: Array            # (m,) the last step's length in r_O (before its cap), m


def steps(ctx: Context, opts: FusedOptions) -> Step:
    """``max_iterations`` Gauss–Newton steps from the closed-form start."""
    m = ctx.start.shape[0]
    x = ctx.start
    scales = np.empty((m, 4))
    scales[:, :3] = 1.0
    scales[:, 3] = max(opts.rest_sigma_m, 1e-6) ** 2
    use = ctx.block_use[None, :]
    hinv: Array | None = None      # H^-1 of the last step (its r_O columns at the end)
    length = np.zeros(m)
    lin: Linearisation | None = None
    first: tuple[Linearisation, Array] | None = None
    last = opts.max_iterations - 1
    for it in range(opts.max_iterations):
        x_lin = x
        # the magnitude block is evaluated over the bins at the first steps; the last
        # ones take the previous linearisation's quadratic model
        hold = lin is not None and it >= opts.max_iterations - opts.model_steps
        lin = linearise(ctx, x, model=lin if hold else None)
        prior_w, prior_g = priors(ctx.prior_weight, ctx.prior_mean, ctx.one_sided, x)
        if it < opts.scale_iterations:
            # variance components; the parameters' share of each block's residuals comes
            # from the previous step's H^-1 (none at the start)
            scales = rescale(ctx, opts, hinv, lin, scales)
        # right-hand sides: the gradient, and the identity for H^-1 (the last step needs
        # only its r_O columns, for the covariance)
        rhs = np.empty((m, N_PARAMS, 4 if it == last else N_PARAMS + 1))
        rhs[:, :, 1:] = _EYE_X[:, :3] if it == last else _EYE_X
        normal, rhs[:, :, 0], pieces = normal_equations(ctx, lin, use / scales, prior_w, prior_g)
        if first is None:
            first = (lin, scales)
        # H [dx, H^-1] = [-g, I]
        sol = solve(normal, rhs)
        hinv = sol[:, :, 1:]
        step = -sol[:, :, 0]
        length = np.sqrt(vecdot(step[:, R_O], step[:, R_O]))
        # |dr_O| capped smoothly at max_step_m
        step *= np.minimum(1.0, opts.max_step_m / np.maximum(length, TINY))[:, None]
        x = x + step
    assert hinv is not None
    assert lin is not None
    assert first is not None
    return Step(x=x, x_lin=x_lin, lin=lin, first=first[0], first_scales=first[1],
                scales=scales, prior_weights=prior_w, prior_gradient=prior_g, pieces=pieces,
                hinv_ro=hinv[:, :, :3], step_m=length)
