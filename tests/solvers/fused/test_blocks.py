"""Each residual block of the fused method, written as its formula reads, against the fast
sufficient-statistic path the fit runs on: chi-squares, J^T W r and J^T W J (against
finite differences of the plain residuals), and the errors-in-variables terms."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import TypedDict, Unpack

import numpy as np
import pytest

from pedloc.solvers import FusedOptions
from pedloc.solvers.fused import direction, magnitude, priors, rest, torque
from pedloc.solvers.fused.context import Context, prepare
from pedloc.solvers.fused.gauss_newton import block_normals, linearise
from pedloc.solvers.fused.layout import (
    COMPLIANCE,
    DIRECTION,
    FRUIT_OFFSET,
    GRAVITY_SHIFT,
    LINE_DRIFT,
    LINE_SHIFT,
    MAGNITUDE,
    N_PARAMS,
    R_O,
    REST,
    REST_LENGTH,
    STEM_END,
    TORQUE,
)

from ..synthetic import R_O as TRUE_R_O
from ..synthetic import STEM, make_window, stem_direction


class Moments(TypedDict, total=False):
    """The torque block's end-moment options."""

    end_bending_sigma_nm_rad: float
    end_friction_sigma_nm: float


class SetupOptions(Moments, total=False):
    """The options the tests below set on :class:`FusedOptions`."""

    eiv_curvature: float


class Noise(TypedDict):
    """The sensor noise of the picks below."""

    force_noise_n: float
    torque_noise_nm: float


NOISY: Noise = {"force_noise_n": 0.05, "torque_noise_nm": 0.003}
#: The torque block's end-moment nuisances on (PHYSICS.md's magnitudes).
MOMENTS: Moments = {"end_bending_sigma_nm_rad": 0.3, "end_friction_sigma_nm": 0.05}
WITH_AND_WITHOUT_MOMENTS = pytest.mark.parametrize("moments", [{}, MOMENTS])


def _setup(angle: float, seed: int = 0,
           **options: Unpack[SetupOptions]) -> tuple[Context, np.ndarray]:
    """A noisy pick's context and a point off the start in every parameter."""
    window = make_window(angle_deg=angle, rng=np.random.default_rng(seed), **NOISY)
    ctx = prepare([window], [STEM], FusedOptions(**options))
    x = ctx.start.copy()
    x[0, R_O] += [0.003, -0.002, 0.001]
    x[0, FRUIT_OFFSET] = [0.002, -0.001, 0.003]
    x[0, REST_LENGTH] = 0.077
    x[0, COMPLIANCE] = 1 / 600
    x[0, STEM_END] = 0.01
    x[0, GRAVITY_SHIFT] = 0.004
    x[0, LINE_DRIFT] = [0.001, 0.002, -0.001]
    x[0, LINE_SHIFT] = 0.002
    return ctx, x


def _blocks(ctx: Context, x: np.ndarray) -> dict[int, Callable[[np.ndarray], np.ndarray]]:
    """Each block's whitened residual vector of one pick, as a function of x (14,)."""
    def flat(f: Callable[[np.ndarray, Context], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        return lambda xi: np.ravel(f(xi[None], ctx))

    def torque_block(xi: np.ndarray) -> np.ndarray:      # the lines, then the moments' prior
        return np.concatenate((np.ravel(torque.residuals(xi[None], ctx)),
                               np.ravel(torque.moment_residuals(xi[None], ctx))))

    return {TORQUE: torque_block, DIRECTION: flat(direction.residuals),
            MAGNITUDE: lambda xi: np.ravel(magnitude.residuals(xi[None], ctx, weights_x=x)),
            REST: flat(rest.residuals)}


def _jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-7
              ) -> np.ndarray:
    cols = []
    for k in range(N_PARAMS):
        step = np.zeros(N_PARAMS)
        step[k] = eps
        cols.append((f(x + step) - f(x - step)) / (2 * eps))
    return np.array(cols).T


def _gradient(f: Callable[[np.ndarray], float], x: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    out = np.empty(N_PARAMS)
    for k in range(N_PARAMS):
        step = np.zeros(N_PARAMS)
        step[k] = eps
        out[k] = (f(x + step) - f(x - step)) / (2 * eps)
    return out


@WITH_AND_WITHOUT_MOMENTS
@pytest.mark.parametrize("angle", [10.0, 70.0])
def test_chi_squares_are_the_plain_residuals(angle: float, moments: Moments) -> None:
    ctx, x = _setup(angle, **moments)
    chi2 = linearise(ctx, x).chi2[0]
    for block, f in _blocks(ctx, x).items():
        r = f(x[0])
        assert chi2[block] == pytest.approx(r @ r, rel=1e-9, abs=1e-12), block


@WITH_AND_WITHOUT_MOMENTS
@pytest.mark.parametrize("angle", [10.0, 70.0])
def test_gauss_newton_normals_match_finite_differences(angle: float, moments: Moments) -> None:
    """J^T W J and J^T W r of every block are those of the plain residuals' Jacobian
    (with no errors-in-variables curvature; their gradient correction is the next test's)."""
    ctx, x = _setup(angle, eiv_curvature=0.0, **moments)
    h, g = block_normals(ctx, linearise(ctx, x))
    for block, f in _blocks(ctx, x).items():
        jac = _jacobian(f, x[0])
        r = f(x[0])
        scale = max(np.abs(h[0, block]).max(), 1e-12)
        np.testing.assert_allclose(h[0, block], jac.T @ jac, rtol=0, atol=1e-6 * scale)
        if block in (MAGNITUDE, REST):
            gscale = max(np.abs(g[0, block]).max(), 1e-12)
            np.testing.assert_allclose(g[0, block], jac.T @ r, rtol=0, atol=1e-6 * gscale)


@WITH_AND_WITHOUT_MOMENTS
@pytest.mark.parametrize("angle", [10.0, 70.0])
def test_gradients_are_corrected_by_the_errors_in_variables_terms(angle: float,
                                                                  moments: Moments) -> None:
    """The torque and direction blocks' J^T W r is half the gradient of chi2 - E."""
    ctx, x = _setup(angle, **moments)
    _, g = block_normals(ctx, linearise(ctx, x))
    blocks = _blocks(ctx, x)
    for block, module in ((TORQUE, torque), (DIRECTION, direction)):
        f = blocks[block]

        def corrected(xi: np.ndarray, f: Callable = f, module: ModuleType = module) -> float:
            r = f(xi)
            return float(r @ r - module.errors_in_variables(xi[None], ctx)[0])

        expected = 0.5 * _gradient(corrected, x[0])
        scale = np.abs(expected).max()
        np.testing.assert_allclose(g[0, block], expected, rtol=0, atol=1e-6 * scale)
        # the correction is there, and small next to the gradient's scale
        raw = _jacobian(f, x[0]).T @ f(x[0])
        assert 0 < np.abs(g[0, block] - raw).max() < 0.5 * np.abs(raw).max()


def test_torque_curvature_takes_its_share_of_the_correction() -> None:
    """eiv_curvature = 1: the torque block's normal matrix is half the Hessian of
    chi2 - E (both quadratic in x)."""
    ctx, x = _setup(40.0, eiv_curvature=1.0)
    h, _ = block_normals(ctx, linearise(ctx, x))
    f = _blocks(ctx, x)[TORQUE]
    jac = _jacobian(f, x[0])
    eps = 1e-4
    hess_e = np.array([(_gradient(lambda xi: float(torque.errors_in_variables(xi[None], ctx)[0]),
                                  x[0] + eps * e)
                        - _gradient(lambda xi: float(torque.errors_in_variables(xi[None], ctx)[0]),
                                    x[0] - eps * e)) / (2 * eps) for e in np.eye(N_PARAMS)])
    expected = jac.T @ jac - 0.5 * hess_e
    np.testing.assert_allclose(h[0, TORQUE], expected, rtol=0,
                               atol=1e-6 * np.abs(h[0, TORQUE]).max())


def test_priors_are_their_plain_residuals() -> None:
    ctx, x = _setup(30.0)
    weight, gradient = priors.priors(ctx.prior_weight, ctx.prior_mean, ctx.one_sided, x)
    r = priors.residuals(x, ctx.prior_weight, ctx.prior_mean, ctx.one_sided)
    np.testing.assert_allclose(gradient, np.sqrt(weight) * r, rtol=1e-12, atol=0)
    # a one-sided prior: stiffer than nominal weighs (1/0.15)^2 per c0^2, softer 1/10^2
    c0 = ctx.nominal_compliance[0]
    for c, sigma in ((0.5 * c0, 0.15), (2.0 * c0, 10.0)):
        xc = x.copy()
        xc[0, COMPLIANCE] = c
        w, _ = priors.priors(ctx.prior_weight, ctx.prior_mean, ctx.one_sided, xc)
        assert w[0, COMPLIANCE] * c0**2 == pytest.approx(sigma**-2, rel=1e-3)


def test_blocks_vanish_at_the_truth_of_noiseless_data() -> None:
    """Torque, direction and rest residuals are zero at the true r_O of an exact pull
    (the stem ending at the fruit centre, the fruit at its nominal place)."""
    window = make_window(angle_deg=50.0)
    ctx = prepare([window], [STEM], FusedOptions(max_bins=0))
    x = ctx.start.copy()
    x[0, R_O] = TRUE_R_O - window.fruit_w[0]
    x[0, FRUIT_OFFSET] = 0.0
    x[0, REST_LENGTH] = STEM.rest_length
    x[0, STEM_END] = 0.0
    x[0, [GRAVITY_SHIFT, LINE_SHIFT]] = 0.0
    x[0, LINE_DRIFT] = 0.0
    scale = np.abs(window.torque_w).max() * np.sqrt(ctx.torque_weight.max())
    assert np.abs(torque.residuals(x, ctx)).max() < 1e-9 * scale
    assert np.abs(direction.residuals(x, ctx)).max() < 1e-9
    assert abs(rest.residuals(x, ctx)[0]) < 1e-12


def test_errors_in_variables_correction_removes_the_lines_bias() -> None:
    """With noisy forces the torque lines' plain least squares pulls r_O along the lines
    towards the sensor; the corrected gradient has no such mean at the truth."""
    rng = np.random.default_rng(21)
    raw, corrected = [], []
    for _ in range(150):
        window = make_window(angle_deg=0.0, force_noise_n=0.1, torque_noise_nm=0.003, rng=rng)
        ctx = prepare([window], [STEM])
        x = ctx.start.copy()
        x[0, R_O] = TRUE_R_O - window.fruit_w[0]
        g = block_normals(ctx, linearise(ctx, x))[1][0, TORQUE, R_O]

        def eiv(xi: np.ndarray, c: Context = ctx) -> float:
            return float(torque.errors_in_variables(xi[None], c)[0])

        bias = 0.5 * _gradient(eiv, x[0])[R_O]
        corrected.append(g)
        raw.append(g + bias)
    u = stem_direction()
    along_raw, along_cor = np.array(raw) @ u, np.array(corrected) @ u
    z_raw = abs(along_raw.mean()) / (along_raw.std() / np.sqrt(along_raw.size))
    z_cor = abs(along_cor.mean()) / (along_cor.std() / np.sqrt(along_cor.size))
    assert z_raw > 5.0
    assert z_cor < 3.0


def test_rest_length_is_measured_from_the_nominal_centre() -> None:
    """By hand: r_O 5 cm from r_a0 (3-4-5 in x, y), l = 4.5 cm: the rest residual is 5 mm
    whatever the stem end's offset delta, and its gradient is r_O / |r_O| with nothing in
    delta (the offset moves the stem's end, not the fruit's centre)."""
    ctx, x = _setup(30.0)
    x[0, R_O] = [0.03, 0.04, 0.0]
    x[0, REST_LENGTH] = 0.045
    for offset in ([0.0, 0.0, 0.0], [0.01, -0.02, 0.005]):
        x[0, FRUIT_OFFSET] = offset
        assert rest.residuals(x, ctx)[0] == pytest.approx(0.005, abs=1e-15)
        lin = linearise(ctx, x)
        assert lin.rest_residual[0] == pytest.approx(0.005, abs=1e-12)
        np.testing.assert_allclose(lin.stem_map[0, 5, R_O], [0.6, 0.8, 0.0], atol=1e-12)
        np.testing.assert_array_equal(lin.stem_map[0, 5, FRUIT_OFFSET], 0.0)
        assert lin.stem_map[0, 5, REST_LENGTH] == -1.0
