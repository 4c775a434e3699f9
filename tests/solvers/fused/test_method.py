"""The fused method through its public API: its parts, its uncertainty, its quality flag,
its cost and the smoothness of the answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pedloc
from pedloc.errors import ConfigError
from pedloc.model import mse
from pedloc.solvers import METHODS, CheckedMethod, Estimate, FusedOptions
from pedloc.solvers.fused import CHI2_3_95, chi2_3_cdf
from pedloc.solvers.fused.signal import flatten
from pedloc.solvers.fused.spring import paper_mse, paper_terms
from pedloc.solvers.fused.uncertainty import psd_sandwich, widen

from ..synthetic import R_O, STEM, make_window, stem_direction

METHOD = METHODS["fused"]
#: Every prior fixed: the covariance then holds the sensor noise alone.
NOISE_ONLY = dict(fruit_offset_sigma_m=0.0, rest_length_sigma_m=0.0, rest_sigma_m=0.0,
                  stem_end_offset_sigma_m=0.0, gravity_shift_sigma_m=0.0,
                  line_drift_sigma_m=0.0, line_shift_sigma_m=0.0, stiffness_rel_sigma=0.0,
                  compliance_sigma_ratio=0.0, end_friction_sigma_nm=0.0)


def _covariance(est: Estimate) -> np.ndarray:
    assert est.covariance_w is not None, "the fused method always reports a covariance"
    return est.covariance_w


def _quality(est: Estimate) -> float:
    assert est.quality is not None, "the fused method always reports a quality"
    return est.quality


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
    predicted = np.mean([np.trace(_covariance(e)) for e in ests])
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
        ratios[blocks] = np.mean([np.trace(_covariance(e)) for e in ests]) / np.trace(np.cov(x.T))
    assert all(1 / 1.5 < r < 1.5 for r in ratios.values()), ratios


def test_default_covariance_holds_the_priors() -> None:
    """With the priors on, the uncertainty covers the fruit's place and l (a few mm)."""
    est = METHOD.fit(make_window(angle_deg=0.0, force_noise_n=0.05, torque_noise_nm=0.003,
                                 rng=np.random.default_rng(2)), STEM)
    sigma_along = np.sqrt(stem_direction() @ _covariance(est) @ stem_direction())
    assert 0.002 < sigma_along < 0.02
    widened = est.details["covariance_widened_w"]
    assert np.linalg.eigvalsh(widened - est.covariance_w).min() >= -1e-15
    assert est.radius95_cm == pytest.approx(
        100 * np.sqrt(CHI2_3_95 * np.linalg.eigvalsh(widened)[-1]))
    # quality is P(|e| < 5 cm) under the same widened covariance (bound, chi2_3)
    assert est.quality == pytest.approx(chi2_3_cdf(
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
    fit_radius = 100 * np.sqrt(CHI2_3_95 * np.linalg.eigvalsh(_covariance(off))[-1])
    error_cm = 100 * np.linalg.norm(off.position_w - R_O)
    assert off.radius95_cm > max(2 * fit_radius, error_cm)
    assert _quality(off) < _quality(est)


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
    sigma = np.sqrt(np.linalg.eigvalsh(_covariance(short))[-1])
    assert short.details["last_step_m"] > 0.5 * sigma
    assert not short.converged
    assert short.message.startswith("stopped at the cap of 1 Gauss–Newton step;")
    longer = METHOD.fit(bent, STEM, max_iterations=5)
    assert longer.converged
    assert longer.details["last_step_m"] < 0.5 * np.sqrt(
        np.linalg.eigvalsh(_covariance(longer))[-1])


def test_batch_and_single_agree_to_1e9() -> None:
    rng = np.random.default_rng(5)
    windows = [make_window(angle_deg=a, n=n, force_noise_n=0.07, torque_noise_nm=0.003, rng=rng)
               for a, n in ((0.0, 90), (30.0, 300), (60.0, 180), (90.0, 240), (75.0, 120))]
    batch = METHOD.fit_batch(windows, [STEM] * len(windows))
    for w, b in zip(windows, batch, strict=True):
        s = METHOD.fit(w, STEM)
        np.testing.assert_allclose(b.position_w, s.position_w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.position_s0, s.position_s0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(_covariance(b), _covariance(s), rtol=1e-6, atol=1e-15)
        assert b.quality == pytest.approx(s.quality, abs=1e-9)
        # the MSE is steep in r_O: 1e-9 m of rounding (padded bins sum in another order,
        # through the end moments' 4x4 solve) moves it by a few 1e-9 of itself
        assert b.final_mse == pytest.approx(s.final_mse, rel=1e-8)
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
    assert _quality(est) > 0.9


def test_force_that_barely_changes_is_located_within_its_radius() -> None:
    """A force that barely changes (constant along the stem): the torque lines and the
    direction still point at r_O, and the 95 % radius covers the error. (No end moment:
    at 0.08 N one of 0.02 N m would move the lines by 25 cm, and the radius says so.)"""
    for seed in (4, 5):
        window = make_window(angle_deg=45.0, constant_force_n=0.08, force_noise_n=0.05,
                             torque_noise_nm=0.003, rng=np.random.default_rng(seed))
        est = METHOD.fit(window, STEM, end_friction_sigma_nm=0.0)
        error_cm = 100 * np.linalg.norm(est.position_w - R_O)
        assert est.radius95_cm is not None
        assert error_cm < est.radius95_cm < 5.0


def test_tiny_window_is_flagged() -> None:
    window = make_window(angle_deg=45.0, n=4, force_noise_n=0.05, torque_noise_nm=0.003,
                         rng=np.random.default_rng(4))
    est = METHOD.fit(window, STEM)
    assert _quality(est) < 0.5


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


def test_options_given_as_lists_fit_as_the_tuples() -> None:
    """A caller's lists (from JSON, a script) are the same options as the tuples: equal,
    hashable (the constant maps are cached by value) and fitting the same."""
    window = make_window(angle_deg=30.0)
    listed = FusedOptions(blocks=["torque", "magnitude", "rest"],  # type: ignore[arg-type]
                          gravity_w=[0, 0, -9.80665])  # type: ignore[arg-type]
    tupled = FusedOptions(blocks=("torque", "magnitude", "rest"))
    assert listed == tupled
    assert hash(listed) == hash(tupled)
    assert FusedOptions(blocks="torque").blocks == ("torque",)  # type: ignore[arg-type]
    a = METHOD.fit(window, STEM, blocks=["torque", "magnitude", "rest"])
    b = METHOD.fit(window, STEM, blocks=("torque", "magnitude", "rest"))
    np.testing.assert_array_equal(a.position_w, b.position_w)


def test_bad_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="blocks"):
        FusedOptions(blocks=("torque", "psychic"))
    with pytest.raises(ConfigError, match="blocks"):
        FusedOptions(blocks=3)  # type: ignore[arg-type]  # not a sequence, on purpose
    with pytest.raises(ConfigError, match="hand_mass_kg"):
        FusedOptions(hand_mass_kg=-1.0)
    with pytest.raises(ConfigError, match="max_iterations"):
        FusedOptions(max_iterations=0)
    with pytest.raises(ConfigError, match="gravity_w"):
        FusedOptions(gravity_w=(0.0, 0.0))  # type: ignore[arg-type]  # two on purpose
    with pytest.raises(ConfigError, match="gravity_w"):
        FusedOptions(gravity_w=(0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="gravity_w"):
        FusedOptions(gravity_w=("down", 0.0, 0.0))  # type: ignore[arg-type]  # on purpose
    with pytest.raises(ConfigError, match=r"max_bins = 96\.5: expected a non-negative integer"):
        FusedOptions(max_bins=96.5)  # type: ignore[arg-type]  # a float on purpose
    with pytest.raises(ConfigError, match="scale_iterations"):
        FusedOptions(scale_iterations=2.0)  # type: ignore[arg-type]  # a float on purpose
    with pytest.raises(ConfigError, match="hand_mass_kg"):
        FusedOptions(hand_mass_kg=True)
    # numpy integers pass the check, though the annotation names int alone
    numpy_int = FusedOptions(max_bins=np.int64(64), hand_mass_kg=1)  # type: ignore[arg-type]
    assert numpy_int.max_bins == 64


def test_cost_is_the_minimised_objective() -> None:
    """``cost`` is the fit's own objective (the last step's), not the paper's MSE, and
    the same in a batch as alone."""
    window = make_window(angle_deg=30.0, force_noise_n=0.05, torque_noise_nm=0.003,
                         rng=np.random.default_rng(6))
    est = pedloc.localize_many([window], [STEM])[0]
    assert est.cost != est.final_mse
    assert est.cost > 0
    # with every block's noise at its measured level, the objective is about half the
    # residuals' count (3 + 2 + 1 per sample, scaled to unit variance)
    assert est.cost < 3 * window.n_samples
    batch = METHOD.fit_batch([window, make_window(angle_deg=60.0)], [STEM, STEM])
    assert batch[0].cost == pytest.approx(est.cost, rel=1e-9)
    assert METHODS["paper"].fit(window, STEM).cost == METHODS["paper"].fit(window, STEM).final_mse


def test_the_registry_and_the_package_path_are_one_method() -> None:
    from pedloc.solvers.fused import FusedMethod

    # the registry holds every method behind the one checked front door
    checked = METHODS["fused"]
    assert isinstance(checked, CheckedMethod)
    assert isinstance(checked.method, FusedMethod)
    assert FusedOptions is pedloc.solvers.FusedOptions


def test_only_the_excess_disagreement_widens_the_covariance() -> None:
    """By hand: Sigma = (1 cm)^2 I, Delta = 1 cm along x. At D^2 = 1 (the parts' covariances
    explain it) the covariance stays the fit's to within the smooth corners; at D^2 = 30 it
    is scaled by 10 (the Birge ratio D^2 / 3) plus 27/30 of Delta Delta^T."""
    cov = np.repeat((1e-4 * np.eye(3))[None], 2, axis=0)
    diff = np.array([[0.01, 0.0, 0.0]] * 2)
    out = widen(cov, diff, np.array([1.0, 30.0]))
    # smooth max(1, 1/3) = 1 + (sqrt(4/9 + 1/16) - 2/3) / 2; smooth max(0, -2) / 1 likewise
    low_inflate = 1.0 + 0.5 * (np.sqrt((2 / 3) ** 2 + 0.25**2) - 2 / 3)
    low_share = 0.5 * (np.sqrt(4.0 + 0.75**2) - 2.0)
    np.testing.assert_allclose(out[0], 1e-4 * (low_inflate * np.eye(3)
                                               + low_share * np.diag([1.0, 0.0, 0.0])))
    assert low_inflate < 1.03
    assert low_share < 0.07
    inflate = 1.0 + 0.5 * (9.0 + np.sqrt(81.0 + 0.25**2))
    share = 0.5 * (27.0 + np.sqrt(27.0**2 + 0.75**2)) / 30.0
    np.testing.assert_allclose(out[1], 1e-4 * (inflate * np.eye(3)
                                               + share * np.diag([1.0, 0.0, 0.0])))
    assert abs(inflate - 10.0) < 1e-2
    assert abs(share - 0.9) < 1e-3


def test_the_cross_term_only_adds_variance() -> None:
    """By hand: Sigma_0 = diag(4, 1, 1), K = diag(-8, 1, 0) whitens to X = diag(-2, 1, 0);
    its negative eigenvalue is dropped, so Sigma = diag(4, 2, 1) (Sigma_0 + K would have
    a variance of -4). A K that only adds variance is kept whole, in any orientation."""
    base = np.diag([4.0, 1.0, 1.0])[None]
    np.testing.assert_allclose(psd_sandwich(base, np.diag([-8.0, 1.0, 0.0])[None])[0],
                               np.diag([4.0, 2.0, 1.0]), atol=1e-12)
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 5, 3, 3))
    base, cross = a @ a.transpose(0, 2, 1) + np.eye(3), b @ b.transpose(0, 2, 1)
    np.testing.assert_allclose(psd_sandwich(base, cross), base + cross, atol=1e-12)
    # an indefinite K: the result is Sigma_0 plus a positive semi-definite term
    mixed = cross - 3.0 * np.eye(3)
    out = psd_sandwich(base, mixed)
    assert np.linalg.eigvalsh(out - base).min() >= -1e-12
    assert np.linalg.eigvalsh(base + mixed).min() < 0 < np.linalg.eigvalsh(out).min()


def test_covariance_is_positive_definite_on_real_tree_picks(tmp_path) -> None:
    """Orchard-preset picks (seed 2) on which the sandwich with the whole cross term had a
    negative variance: every reported covariance is positive definite, never below the
    fit's H^-1 in any direction, and the widened one holds it."""
    from pedloc.api import localize_many, trial_inputs, trial_window
    from pedloc.io import read_dataset
    from pedloc.simulate import simulate_dataset
    from pedloc.simulate.params import preset_params

    simulate_dataset(tmp_path / "orchard", n_success=4, n_failed=2, seed=2,
                     params=preset_params("orchard"), progress=False)
    ds = read_dataset(tmp_path / "orchard")
    inputs = [(trial_window(pick, ds.config, trial), stem)
              for trial in ds.trials for pick, stem in [trial_inputs(ds, trial)]]
    for est in localize_many([w for w, _ in inputs], [s for _, s in inputs]):
        cov = _covariance(est)
        assert np.linalg.eigvalsh(cov).min() > 0
        assert np.linalg.eigvalsh(est.details["covariance_widened_w"] - cov).min() >= -1e-15


def test_a_sample_missing_from_an_example_pull_barely_moves_the_estimate() -> None:
    """One sample missing from the pull of a recorded pick (a lost message, or a spike left
    out as saturated) is a gap in the stamps, not a jolt of the hand. Read as a jolt, it
    took the weight of the twenty samples about it and moved this pick's estimate by
    13 mm; what is left is the bins' partition, one sample shorter (about 3 mm here)."""
    from ...conftest import EXAMPLES

    config = pedloc.read_config(EXAMPLES / "dataset.toml")
    pick = pedloc.read_pick(EXAMPLES / "picks" / "pick_003.csv", config)
    keep = np.delete(np.arange(pick.stamp_s.size), 299)        # mid-pull
    gapped = dataclasses.replace(
        pick, stamp_s=pick.stamp_s[keep], force_s=pick.force_s[keep],
        torque_s=pick.torque_s[keep], sensor2world_rot=pick.sensor2world_rot[keep],
        sensor2world_pos=pick.sensor2world_pos[keep])
    full, missing = (pedloc.localize(p, config, method="fused") for p in (pick, gapped))
    assert missing.window.n_samples == full.window.n_samples - 1
    assert np.linalg.norm(missing.position_w - full.position_w) < 5e-3
