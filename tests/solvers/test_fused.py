"""The fused method: its parts, its uncertainty, its quality flag, its Jacobians, the
errors-in-variables correction and the smoothness of the answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pedloc.solvers.fused as fused
from pedloc.errors import ConfigError
from pedloc.model import mse
from pedloc.solvers import METHODS, FusedOptions
from pedloc.solvers.fused_signal import flatten
from pedloc.solvers.fused_spring import paper_mse, paper_terms

from .synthetic import R_O, STEM, make_window, stem_direction

METHOD = METHODS["fused"]
#: Every prior fixed: the covariance then holds the sensor noise alone.
NOISE_ONLY = dict(fruit_offset_sigma_m=0.0, rest_length_sigma_m=0.0, rest_sigma_m=0.0,
                  stem_end_offset_sigma_m=0.0, gravity_shift_sigma_m=0.0,
                  line_drift_sigma_m=0.0, line_shift_sigma_m=0.0, stiffness_rel_sigma=0.0,
                  compliance_sigma_ratio=0.0)


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0])
def test_each_part_recovers_attachment_on_ideal_data(angle: float) -> None:
    est = METHOD.fit(make_window(angle_deg=angle), STEM)
    for name, where in est.details["parts"].items():
        assert np.linalg.norm(where - R_O) < 1e-3, name


@pytest.mark.parametrize("angle", [0.0, 60.0, 90.0])
def test_torque_part_when_stem_ends_on_the_surface(angle: float) -> None:
    window = make_window(angle_deg=angle, stem_end_m=0.035)   # lines miss the fruit centre
    est = METHOD.fit(window, STEM)
    assert np.linalg.norm(est.details["parts"]["torque"] - R_O) < 1e-3
    # the fused estimate also weighs the centre-anchored force lines (a few mm off here)
    assert np.linalg.norm(est.position_w - R_O) < 1e-2


@pytest.mark.parametrize("angle", [0.0, 60.0, 90.0])
def test_torque_part_when_fruit_sits_off_its_place(angle: float) -> None:
    offset = np.array([0.005, -0.004, 0.003])
    est = METHOD.fit(make_window(angle_deg=angle, fruit_offset_s=offset), STEM)
    err = est.details["parts"]["torque"] - R_O
    u = stem_direction()
    # the lines pin r_O across the stem; along it the rest length knows only the fruit's place
    assert np.linalg.norm(err - (err @ u) * u) < 2e-3
    assert abs(err @ u) <= np.linalg.norm(offset) + 1e-3


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0])
def test_covariance_matches_spread_over_noise_draws(angle: float) -> None:
    rng = np.random.default_rng(11)
    windows = [make_window(angle_deg=angle, force_noise_n=0.05, torque_noise_nm=0.003, rng=rng)
               for _ in range(200)]
    ests = METHOD.fit_batch(windows, [STEM] * len(windows), **NOISE_ONLY)
    x = np.array([e.position_w for e in ests])
    spread = np.trace(np.cov(x.T))
    predicted = np.mean([np.trace(e.covariance_w) for e in ests])
    assert 1 / 1.5 < predicted / spread < 1.5
    assert np.linalg.norm(x.mean(axis=0) - R_O) < 1e-3


def test_torque_and_direction_share_the_force_noise() -> None:
    """Alone, each block's covariance matches its spread; together they are correlated,
    and the sandwich with their scores' cross-covariance keeps the fused one honest."""
    rng = np.random.default_rng(3)
    windows = [make_window(angle_deg=0.0, force_noise_n=0.05, torque_noise_nm=0.003, rng=rng)
               for _ in range(200)]
    ratios = {}
    for blocks in [("torque", "rest"), ("direction", "rest"), ("torque", "direction", "rest")]:
        ests = METHOD.fit_batch(windows, [STEM] * len(windows), **NOISE_ONLY, blocks=blocks)
        x = np.array([e.position_w for e in ests])
        ratios[blocks] = np.mean([np.trace(e.covariance_w) for e in ests]) / np.trace(np.cov(x.T))
    assert all(1 / 1.5 < r < 1.5 for r in ratios.values()), ratios


def test_default_covariance_holds_the_priors() -> None:
    """With the priors on, the uncertainty covers the fruit's place and l (a few mm)."""
    est = METHOD.fit(make_window(angle_deg=0.0, force_noise_n=0.05, torque_noise_nm=0.003,
                                 rng=np.random.default_rng(2)), STEM)
    sigma_along = np.sqrt(stem_direction() @ est.covariance_w @ stem_direction())
    assert 0.002 < sigma_along < 0.02
    widened = est.details["covariance_widened_w"]
    assert np.linalg.eigvalsh(widened - est.covariance_w).min() >= -1e-15
    assert est.radius95_cm == pytest.approx(
        100 * np.sqrt(fused.CHI2_3_95 * np.linalg.eigvalsh(widened)[-1]))
    # quality is P(|e| < 5 cm) under the same widened covariance (bound, chi2_3)
    assert est.quality == pytest.approx(fused.chi2_3_cdf(
        0.05**2 / np.linalg.eigvalsh(widened)[-1]) * (1 - np.exp(-est.window.n_samples / 20)))


def test_parts_that_disagree_widen_the_radius() -> None:
    """Torque lines through a point 3 cm off the one the force points at: the parts
    disagree far beyond their noise, and the 95 % radius grows to cover the error."""
    window = make_window(angle_deg=30.0, force_noise_n=0.05, torque_noise_nm=0.003,
                         rng=np.random.default_rng(4))
    est = METHOD.fit(window, STEM)
    shift = 0.03 * np.cross(stem_direction(), [0.0, 0.0, 1.0])
    shift *= 0.03 / np.linalg.norm(shift)
    bent = dataclasses.replace(window, torque_w=window.torque_w + np.cross(shift, window.force_w))
    off = METHOD.fit(bent, STEM)
    assert off.details["parts_disagreement"] > 5 * est.details["parts_disagreement"]
    fit_radius = 100 * np.sqrt(fused.CHI2_3_95 * np.linalg.eigvalsh(off.covariance_w)[-1])
    error_cm = 100 * np.linalg.norm(off.position_w - R_O)
    assert off.radius95_cm > max(2 * fit_radius, error_cm)
    assert off.quality < est.quality


def test_converged_says_whether_the_cap_cut_the_fit_short() -> None:
    """Converged: the last step was small against the estimate's uncertainty. Parts that
    disagree start the fit far from its optimum; one step is then not enough, a few are."""
    window = make_window(angle_deg=30.0, force_noise_n=0.05, torque_noise_nm=0.003,
                         rng=np.random.default_rng(4))
    est = METHOD.fit(window, STEM)
    assert est.converged
    assert est.message == "converged"
    shift = 0.03 * np.cross(stem_direction(), [0.0, 0.0, 1.0])
    bent = dataclasses.replace(window, torque_w=window.torque_w + np.cross(
        0.03 * shift / np.linalg.norm(shift), window.force_w))
    short = METHOD.fit(bent, STEM, max_iterations=1)
    sigma = np.sqrt(np.linalg.eigvalsh(short.covariance_w)[-1])
    assert short.details["last_step_m"] > 0.5 * sigma
    assert not short.converged
    assert short.message.startswith("stopped at the cap of 1 Gauss–Newton step;")
    longer = METHOD.fit(bent, STEM, max_iterations=5)
    assert longer.converged
    assert longer.details["last_step_m"] < 0.5 * np.sqrt(
        np.linalg.eigvalsh(longer.covariance_w)[-1])


def test_batch_and_single_agree_to_1e9() -> None:
    rng = np.random.default_rng(5)
    windows = [make_window(angle_deg=a, n=n, force_noise_n=0.07, torque_noise_nm=0.003, rng=rng)
               for a, n in ((0.0, 90), (30.0, 300), (60.0, 180), (90.0, 240), (75.0, 120))]
    batch = METHOD.fit_batch(windows, [STEM] * len(windows))
    for w, b in zip(windows, batch, strict=True):
        s = METHOD.fit(w, STEM)
        np.testing.assert_allclose(b.position_w, s.position_w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.position_s0, s.position_s0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.covariance_w, s.covariance_w, rtol=1e-6, atol=1e-15)
        assert b.quality == pytest.approx(s.quality, abs=1e-9)
        assert b.final_mse == pytest.approx(s.final_mse, rel=1e-9)
        np.testing.assert_allclose(b.details["parts"]["spring"], s.details["parts"]["spring"],
                                   rtol=0, atol=1e-9)


def test_answer_is_a_smooth_function_of_the_data() -> None:
    """Rounding-sized changes of every input move the estimate by as little (no switch,
    no accepted-or-rejected step, no median jumps)."""
    rng = np.random.default_rng(8)
    window = make_window(angle_deg=40.0, force_noise_n=0.05, torque_noise_nm=0.003, rng=rng)
    base = METHOD.fit(window, STEM).position_w
    for seed in range(5):
        jitter = np.random.default_rng(seed)

        def nudge(a: np.ndarray, jitter: np.random.Generator = jitter) -> np.ndarray:
            return a * (1.0 + 1e-9 * jitter.standard_normal(a.shape))

        moved = dataclasses.replace(
            window, force_w=nudge(window.force_w), torque_w=nudge(window.torque_w),
            fruit_w=nudge(window.fruit_w), sensor2world_pos=nudge(window.sensor2world_pos),
            stamp_s=nudge(window.stamp_s))
        assert np.linalg.norm(METHOD.fit(moved, STEM).position_w - base) < 1e-6


def test_good_pick_gets_high_quality() -> None:
    est = METHOD.fit(make_window(angle_deg=45.0, force_noise_n=0.05, torque_noise_nm=0.003,
                                 rng=np.random.default_rng(1)), STEM)
    assert est.quality > 0.9


def test_force_that_barely_changes_is_flagged() -> None:
    window = make_window(angle_deg=45.0, constant_force_n=0.08, force_noise_n=0.05,
                         torque_noise_nm=0.003, rng=np.random.default_rng(4))
    est = METHOD.fit(window, STEM)
    assert est.quality < 0.5 or np.linalg.norm(est.position_w - R_O) < 0.05


def test_tiny_window_is_flagged() -> None:
    window = make_window(angle_deg=45.0, n=4, force_noise_n=0.05, torque_noise_nm=0.003,
                         rng=np.random.default_rng(4))
    est = METHOD.fit(window, STEM)
    assert est.quality < 0.5


def _context(window_kwargs: dict, **options: object) -> tuple[fused._Context, np.ndarray]:
    opts = FusedOptions(**options)
    ctx = fused._context(fused._packed([make_window(**window_kwargs)], [STEM], opts), opts)
    x = np.zeros((1, fused._NX))
    x[0, :3] = ctx.x0[0, :3] + [0.003, -0.002, 0.001]
    x[0, 3:6] = [0.002, -0.001, 0.003]
    x[0, 6:10] = [0.077, 1 / 600, 0.01, 0.004]
    x[0, 10:14] = [0.001, 0.002, -0.001, 0.002]
    return ctx, x


def _raw_torque_direction(ctx: fused._Context, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The torque and direction blocks' uncorrected J^T W r in x (from their chi2 forms)."""
    y1 = np.concatenate(([1.0], ctx.tmap[0] @ x[0]))
    v0 = x[0, :3] - ctx.p.rot0[0] @ x[0, 3:6]                 # the stem's fruit end z
    z1 = np.concatenate((v0 - x[0, 8] * v0 / np.linalg.norm(v0), [1.0]))
    g_t = (ctx.q_t[0, 1:] @ y1) @ ctx.tmap[0]
    g_d = fused._linearise(ctx, x).e6[0, :3].T @ (ctx.q_d[0, :3] @ z1)
    return g_t, g_d


def test_joint_forms_are_the_blocks_forms() -> None:
    # q_u, g_u: the torque and direction forms over u = (1, y, z) in one
    ctx, x = _context(dict(angle_deg=40.0, force_noise_n=0.05, torque_noise_nm=0.003))
    u = np.random.default_rng(7).normal(size=10)
    u[0] = 1.0
    y1, z1 = u[:7], np.concatenate((u[7:], [1.0]))
    np.testing.assert_allclose(u @ ctx.q_u[0, 0] @ u, y1 @ ctx.q_t[0] @ y1, rtol=1e-12)
    np.testing.assert_allclose(u @ ctx.q_u[0, 1] @ u, z1 @ ctx.q_d[0] @ z1, rtol=1e-12)
    np.testing.assert_allclose(ctx.g_u[0] @ u, np.concatenate((ctx.g_t[0] @ y1, ctx.g_d[0] @ z1)),
                               rtol=1e-12)


@pytest.mark.parametrize("angle", [10.0, 70.0])
def test_gradients_match_finite_differences(angle: float) -> None:
    """J^T W r is half the gradient of each block's chi2 (weights held); the torque and
    direction blocks' fitted gradients differ from theirs by the errors-in-variables term."""
    ctx, x = _context(dict(angle_deg=angle, force_noise_n=0.05, torque_noise_nm=0.003,
                           rng=np.random.default_rng(0)))
    _, g = fused._blocks(ctx, fused._linearise(ctx, x))
    g_raw = np.array(g[0])
    g_raw[0], g_raw[1] = _raw_torque_direction(ctx, x)
    eps = 1e-7
    for block in range(4):
        fd = np.empty(fused._NX)
        for k in range(fused._NX):
            xp, xm = x.copy(), x.copy()
            xp[0, k] += eps
            xm[0, k] -= eps
            cp = fused._linearise(ctx, xp, weights_x=x).chi2[0, block]
            cm = fused._linearise(ctx, xm, weights_x=x).chi2[0, block]
            fd[k] = (cp - cm) / (4 * eps)
        scale = max(np.max(np.abs(g_raw[block])), 1e-12)
        np.testing.assert_allclose(fd, g_raw[block], rtol=0, atol=1e-6 * scale)
    # the correction is there, and small next to the gradient's scale
    for block in (0, 1):
        gap = np.max(np.abs(g[0, block] - g_raw[block]))
        assert 0 < gap < 0.5 * np.max(np.abs(g_raw[block]))


def test_gauss_newton_matrix_matches_finite_differences() -> None:
    """At an exact solution (zero residuals, no noise) J^T W J is the derivative of J^T W r
    (every sample: a bin's mean is exact to second order in its motion only)."""
    opts = FusedOptions(max_bins=0)
    ctx = fused._context(fused._packed([make_window(angle_deg=50.0, stem_end_m=0.02)], [STEM],
                                       opts), opts)
    ctx.taut[:] = 1.0       # (a taut stem: off the tension-only hinge's bend at rest)
    ctx.slack[:] = 0.0
    x = np.zeros((1, fused._NX))
    x[0, :3] = R_O - ctx.p.origin[0]
    x[0, 6:9] = [STEM.rest_length, 1 / STEM.stiffness, 0.02]
    h, _ = fused._blocks(ctx, fused._linearise(ctx, x))
    # zero, but for the rounding of the chi-squares' quadratic forms (sums of ~1e6)
    scale = np.abs(ctx.q_u[0]).max()
    assert np.all(fused._linearise(ctx, x).chi2[0] < 1e-13 * scale)
    eps = 1e-7
    for block in range(4):
        fd = np.empty((fused._NX, fused._NX))
        for k in range(fused._NX):
            xp, xm = x.copy(), x.copy()
            xp[0, k] += eps
            xm[0, k] -= eps
            gp = fused._blocks(ctx, fused._linearise(ctx, xp, weights_x=x))[1]
            gm = fused._blocks(ctx, fused._linearise(ctx, xm, weights_x=x))[1]
            fd[:, k] = (gp[0, block] - gm[0, block]) / (2 * eps)
        scale = max(np.max(np.abs(h[0, block])), 1e-12)
        np.testing.assert_allclose(fd, h[0, block], rtol=0, atol=1e-5 * scale)


def test_errors_in_variables_correction_removes_the_lines_bias() -> None:
    """With noisy forces the torque lines' plain least squares pulls r_O along the lines
    towards the sensor; the corrected gradient has no such mean at the truth."""
    rng = np.random.default_rng(21)
    raw, corrected = [], []
    for _ in range(150):
        window = make_window(angle_deg=0.0, force_noise_n=0.1, torque_noise_nm=0.003, rng=rng)
        ctx = fused._context(fused._packed([window], [STEM], FusedOptions()), FusedOptions())
        x = ctx.x0.copy()
        x[0, :3] = R_O - ctx.p.origin[0]
        y1 = np.concatenate(([1.0], ctx.tmap[0] @ x[0]))
        raw.append(ctx.q_t[0, 1:4] @ y1)
        corrected.append(ctx.g_t[0, :3] @ y1)
    u = stem_direction()
    along_raw, along_cor = np.array(raw) @ u, np.array(corrected) @ u
    z_raw = abs(along_raw.mean()) / (along_raw.std() / np.sqrt(along_raw.size))
    z_cor = abs(along_cor.mean()) / (along_cor.std() / np.sqrt(along_cor.size))
    assert z_raw > 5.0
    assert z_cor < 3.0


def test_final_mse_and_spring_part_are_the_papers() -> None:
    window = make_window(angle_deg=30.0, force_noise_n=0.1, torque_noise_nm=0.003,
                         rng=np.random.default_rng(9))
    est = METHOD.fit(window, STEM)
    assert est.final_mse == pytest.approx(mse(est.position_w, window.fruit_w, window.force_w,
                                              STEM), rel=1e-9)
    spring = est.details["parts"]["spring"]
    assert est.details["spring_mse"] == pytest.approx(
        mse(spring, window.fruit_w, window.force_w, STEM), rel=1e-9)
    dist = np.linalg.norm(spring - window.fruit_w, axis=1)
    assert np.all(dist >= STEM.rest_length - 1e-12)
    assert est.details["spring_iterations"] == 1


def test_spring_part_is_moved_out_of_a_slack_stem() -> None:
    """A start inside the rest length is moved along the force until every sample is taut."""
    window = make_window(angle_deg=30.0)
    flat = flatten([window], [STEM])
    inside = (R_O - 0.004 * stem_direction())[None, None]
    moved, _ = paper_mse(paper_terms(flat), inside, taut=0)
    dist = np.linalg.norm(moved[0, 0] - window.fruit_w, axis=1)
    assert np.all(dist >= STEM.rest_length)
    assert dist.min() < STEM.rest_length + 1e-3


def test_bad_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="blocks"):
        FusedOptions(blocks=("torque", "psychic"))
    with pytest.raises(ConfigError, match="hand_mass_kg"):
        FusedOptions(hand_mass_kg=-1.0)
    with pytest.raises(ConfigError, match="max_iterations"):
        FusedOptions(max_iterations=0)
    with pytest.raises(ConfigError, match=r"max_bins = 96\.5: expected a non-negative integer"):
        FusedOptions(max_bins=96.5)
    with pytest.raises(ConfigError, match="scale_iterations"):
        FusedOptions(scale_iterations=2.0)
    with pytest.raises(ConfigError, match="hand_mass_kg"):
        FusedOptions(hand_mass_kg=True)
    assert FusedOptions(max_bins=np.int64(64), hand_mass_kg=1).max_bins == 64
