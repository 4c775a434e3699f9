"""``[calibration]`` in dataset.toml, the wrench correction's place in the window, and
``pedloc calibrate`` / ``evaluate --cv`` on small simulated datasets with known errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pedloc.api import window_for
from pedloc.calibrate import Calibration, CalibrationOptions, ProbedPicks, calibrate_dataset
from pedloc.calibrate import residuals as model
from pedloc.cli import main
from pedloc.config import config_from_mapping, read_config
from pedloc.errors import ConfigError
from pedloc.evaluate.cv import cv_folds, evaluate_cv
from pedloc.io import read_dataset, read_pick
from pedloc.simulate.generate import simulate_dataset
from pedloc.simulate.params import SimParams
from pedloc.solvers.fused.options import FusedOptions

MODEL = {"stiffness": 632.0, "rest_length": 0.08, "fruit_in_sensor": [0.0, 0.0, 0.12]}


def _quiet_params(**changes: object) -> SimParams:
    """The ideal simulator (exact model) with a little sensor noise and the given changes."""
    given: dict[str, object] = {"force_noise_n": (0.01, 0.01),
                                "torque_noise_nm": (0.0005, 0.0005), **changes}
    return dataclasses.replace(SimParams().idealised(), **given)  # type: ignore[arg-type]


def _drawn_matrix(root: Path) -> np.ndarray:
    with open(root / "simulation.toml", "rb") as fh:
        return np.asarray(tomllib.load(fh)["drawn"]["sensor_matrix"], dtype=float)


# --- [calibration] in dataset.toml ------------------------------------------------------

def test_calibration_section_is_read() -> None:
    c = np.eye(6)
    c[3, 1] = 0.01
    cfg = config_from_mapping({"model": MODEL, "calibration": {
        "wrench_correction": c.ravel().tolist(), "rest_length_sigma_m": 0.004,
        "stiffness_rel_sigma": 0.2}})
    assert np.array_equal(cfg.calibration.correction_matrix, c)
    assert cfg.calibration.fused_options() == {"rest_length_sigma_m": 0.004,
                                               "stiffness_rel_sigma": 0.2}
    rows = config_from_mapping({"model": MODEL, "calibration": {
        "wrench_correction": c.tolist()}})
    assert np.array_equal(rows.calibration.correction_matrix, c)


def test_no_calibration_section_is_the_identity() -> None:
    cfg = config_from_mapping({"model": MODEL})
    assert np.array_equal(cfg.calibration.correction_matrix, np.eye(6))
    assert cfg.calibration.fused_options() == {}


@pytest.mark.parametrize(("table", "match"), [
    ({"wrench_correction": [1.0] * 35}, r"\[calibration\] wrench_correction: expected a 6x6"),
    ({"wrench_correction": (np.eye(6) * 3).ravel().tolist()},
     r"wrench_correction: expected a correction within 0.5 of the identity per entry, found "
     r"an entry 2 off"),
    ({"wrench_correction": [[1.0] * 6] * 5 + [[1.0] * 5 + ["x"]]},
     r"wrench_correction\[5\]\[5\]: expected a number"),
    ({"rest_length_sigma_m": 5.0}, r"rest_length_sigma_m: expected a number from 0 to 0.1 m"),
    ({"stiffness_rel_sigma": -0.1}, r"stiffness_rel_sigma: expected a number from 0 to 2"),
])
def test_bad_calibration_is_refused(table: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        config_from_mapping({"model": MODEL, "calibration": table}, source="d.toml")


def test_the_inverse_of_the_sensor_matrix_gives_the_clean_window(tmp_path: Path) -> None:
    # the same picks recorded through an exact sensor and through M (W_recorded = M W_true):
    # with C = M^-1 in [calibration] the corrupted pick's window is the clean one
    clean = tmp_path / "clean"
    mixed = tmp_path / "mixed"
    simulate_dataset(clean, n_success=2, n_failed=0, seed=3, params=_quiet_params(
        force_noise_n=(0.0, 0.0), torque_noise_nm=(0.0, 0.0)), progress=False)
    simulate_dataset(mixed, n_success=2, n_failed=0, seed=3, params=_quiet_params(
        force_noise_n=(0.0, 0.0), torque_noise_nm=(0.0, 0.0), sensor_crosstalk=0.01),
        progress=False)
    m = _drawn_matrix(mixed)
    assert np.abs(m - np.eye(6)).max() > 0.005
    ds_clean, ds_mixed = read_dataset(clean), read_dataset(mixed)
    corrected = dataclasses.replace(ds_mixed.config, calibration=dataclasses.replace(
        ds_mixed.config.calibration, wrench_correction=tuple(np.linalg.inv(m).ravel())))
    for trial in ds_clean.trials:
        want = window_for(read_pick(ds_clean.pick_path(trial), ds_clean.config), ds_clean.config)
        pick = read_pick(ds_mixed.pick_path(trial), ds_mixed.config)
        got = window_for(pick, corrected)
        raw = window_for(pick, ds_mixed.config)
        assert (got.start_index, got.end_index) == (want.start_index, want.end_index)
        np.testing.assert_allclose(got.force_w, want.force_w, atol=1e-6)
        np.testing.assert_allclose(got.torque_w, want.torque_w, atol=1e-6)
        # and the uncorrected one is measurably off (the test could fail)
        assert np.abs(raw.torque_w[-1] - want.torque_w[-1]).max() > 1e-3 * 0.5


def test_the_correction_is_read_from_dataset_toml(tmp_path: Path) -> None:
    path = tmp_path / "dataset.toml"
    c = np.eye(6)
    c[4, 0] = -0.02
    path.write_text("[model]\nstiffness = 632.0\nrest_length = 0.08\n"
                    "fruit_in_sensor = [0.0, 0.0, 0.12]\n[calibration]\n"
                    f"wrench_correction = {c.ravel().tolist()}\n")
    assert read_config(path).calibration.correction_matrix[4, 0] == -0.02


# --- pedloc calibrate on a dataset with known systematic errors ---------------------------

#: The error of the configuration's fruit_in_sensor the calibration must find, m.
FRUIT_ERROR_M = np.array([0.004, -0.002, 0.003])
TRUE_FRUIT_M = np.array([0.0, 0.0, 0.12])


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def identifiable_torque_block(c: np.ndarray, point: np.ndarray) -> np.ndarray:
    """What the calibration can see of a true correction C with its force-to-force block
    held at the identity: the force-to-torque block the torque lines through `point` (in
    {S}) see, the torque columns folded in through tau = point x F and the force-to-force
    error through -[point]x (see pedloc.calibrate.residuals), (3, 3)."""
    eff = c[:, :3] + (c[:, 3:] - np.vstack((np.zeros((3, 3)), np.eye(3)))) @ _skew(point)
    return np.asarray(eff[3:] - _skew(point) @ (eff[:3] - np.eye(3)))


def _known_errors_dataset(root: Path, *, seed: int = 1, n_success: int = 14,
                          n_failed: int = 6) -> Path:
    """An exact-model dataset recorded through a 1 % cross-talk sensor, whose
    dataset.toml puts the fruit FRUIT_ERROR_M from where it is."""
    simulate_dataset(root, n_success=n_success, n_failed=n_failed, seed=seed,
                     params=_quiet_params(sensor_crosstalk=0.01), progress=False)
    wrong = np.round(TRUE_FRUIT_M - FRUIT_ERROR_M, 6)
    toml = root / "dataset.toml"
    text = toml.read_text()
    assert "fruit_in_sensor = [0.0, 0.0, 0.12]" in text
    toml.write_text(text.replace("fruit_in_sensor = [0.0, 0.0, 0.12]",
                                 f"fruit_in_sensor = {wrong.tolist()}"))
    return root


@pytest.fixture(scope="module")
def known_errors(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _known_errors_dataset(tmp_path_factory.mktemp("calib") / "known")


@pytest.fixture(scope="module")
def calibrated(known_errors: Path) -> tuple[Calibration, ProbedPicks]:
    return calibrate_dataset(read_dataset(known_errors))


def test_fruit_in_sensor_error_is_recovered_within_3_se(
        calibrated: tuple[Calibration, ProbedPicks]) -> None:
    cal, _ = calibrated
    z = (cal.fruit_in_sensor - TRUE_FRUIT_M) / cal.fruit_in_sensor_se
    assert np.all(np.abs(z) < 3.0), z
    assert np.all(cal.fruit_in_sensor_se < 0.0015)      # and the test has teeth: 4 mm off


def test_cross_talk_is_recovered_within_3_se(known_errors: Path,
                                             calibrated: tuple[Calibration, ProbedPicks]) -> None:
    cal, _ = calibrated
    want = identifiable_torque_block(np.linalg.inv(_drawn_matrix(known_errors)), TRUE_FRUIT_M)
    got = cal.wrench_correction[3:, :3]
    se = cal.wrench_correction_se[3:, :3]
    z = (got - want) / se
    assert np.all(np.abs(z) < 3.0), z
    # the force-to-torque block is what moves the torque lines: well determined, and the
    # cross-talk is far beyond its errors (the test has teeth)
    assert np.all(se < 0.004)
    assert np.abs(want).max() > 5 * se.max()
    # the force-to-force block and the torque columns are kept as they were (identity)
    np.testing.assert_array_equal(cal.wrench_correction[:3], np.eye(6)[:3])
    np.testing.assert_array_equal(cal.wrench_correction[:, 3:], np.eye(6)[:, 3:])


def test_shrinkage_by_the_standard_errors_by_hand() -> None:
    from pedloc.calibrate.fit import shrunk

    se = np.array([1.0, 1.0, 2.0])
    centre = np.array([1.0, 0.0, 0.0])
    # z² = 3² + 4² + 0 = 25 in its own se, p = 3: 1 - 3/25 = 0.88 of the move is kept
    np.testing.assert_allclose(shrunk(np.array([4.0, 4.0, 0.0]), centre, se),
                               [1.0 + 3.0 * 0.88, 4.0 * 0.88, 0.0])
    # z² = 0.25 + 0.25 + 1 < p: the data cannot tell it from the centre
    np.testing.assert_allclose(shrunk(np.array([1.5, 0.5, 2.0]), centre, se), centre)
    # one entry 4 se out: 1 - 1/16 of it kept; 0.9 se out: none
    np.testing.assert_allclose(shrunk(np.array([0.08]), np.array([0.0]), np.array([0.02])),
                               [0.08 * 15 / 16])
    np.testing.assert_allclose(shrunk(np.array([0.018]), np.array([0.0]), np.array([0.02])),
                               [0.0])


def test_a_clean_sensor_is_left_at_the_identity_and_a_crossed_one_is_not(
        tmp_path: Path, known_errors: Path) -> None:
    # the reference physics has no cross-talk: the force-to-torque block the calibration
    # estimates on it is noise about its model's error, and shrinks back to none; the
    # known 1 % cross-talk stands far outside its noise and stays (within 3 se: above)
    root = tmp_path / "clean"
    simulate_dataset(root, n_success=8, n_failed=4, seed=2, progress=False)
    cal, _ = calibrate_dataset(read_dataset(root))
    np.testing.assert_allclose(cal.wrench_correction, np.eye(6), atol=1e-12)
    crossed, _ = calibrate_dataset(read_dataset(known_errors))
    assert np.abs(crossed.wrench_correction[3:, :3]).max() > 0.005


def test_a_handful_of_clean_picks_keeps_the_config_within_its_prior(
        tmp_path: Path) -> None:
    # the reference physics (nothing systematic wrong: no cross-talk, the grasp where
    # dataset.toml says, the nominal l and k the simulator's) and 6 probed picks: the
    # calibration moves θ only as far as their evidence outweighs the prior
    from pedloc.calibrate import CalibrationOptions

    root = tmp_path / "clean"
    simulate_dataset(root, n_success=4, n_failed=2, seed=3, progress=False)
    ds = read_dataset(root)
    opts = CalibrationOptions()
    cal, _ = calibrate_dataset(ds, options=opts)
    # each prior loosened on its own, in the joint fit alone (a MAP is monotone in its own
    # penalty's weight; with l0 and the fruit's shift along the stems correlated,
    # loosening several at once need not move each one farther; the shrinkage and the
    # nominal's refit on the free fits come after it)
    joint = dataclasses.replace(opts, shrink=False, refine_nominal=False)
    tied, _ = calibrate_dataset(ds, options=joint)
    free_l, _ = calibrate_dataset(ds, options=dataclasses.replace(joint,
                                                                  rest_length_sigma_m=10.0))
    free_k, _ = calibrate_dataset(ds, options=dataclasses.replace(joint,
                                                                  stiffness_log_sigma=10.0))
    model_cfg = ds.config.model
    # each value inside its prior's 95 % range about the config (k too, though the
    # reference chain's effective k is below the config's 632 N/m: the branch's
    # compliance in series), and its se no wider than the prior
    assert np.all(np.abs(cal.fruit_in_sensor - np.asarray(model_cfg.fruit_in_sensor))
                  < 2 * opts.fruit_sigma_m)
    assert np.all(cal.fruit_in_sensor_se <= opts.fruit_sigma_m)
    assert abs(cal.rest_length - model_cfg.rest_length) < 2 * opts.rest_length_sigma_m
    assert cal.rest_length_se <= opts.rest_length_sigma_m
    assert abs(np.log(cal.stiffness / model_cfg.stiffness)) < 2 * opts.stiffness_log_sigma
    assert cal.stiffness_se / cal.stiffness <= opts.stiffness_log_sigma
    assert np.all(np.abs(cal.wrench_correction[3:, :3]) < 2 * opts.correction_sigma)
    assert np.all(cal.wrench_correction_se[3:, :3] <= opts.correction_sigma)
    # the prior pulls: the nominal k and l no farther from the config than without it
    assert (abs(np.log(tied.stiffness / model_cfg.stiffness))
            <= abs(np.log(free_k.stiffness / model_cfg.stiffness)) + 1e-9)
    assert (abs(tied.rest_length - model_cfg.rest_length)
            <= abs(free_l.rest_length - model_cfg.rest_length) + 1e-6)
    # the written spreads are pooled with the config's own (4 picks' worth against 6):
    # at least sqrt(4/10) of the fused method's 1 cm and 15 %, whatever 6 picks showed
    fused = FusedOptions()
    floor = np.sqrt(opts.spread_prior_picks / (opts.spread_prior_picks + 6))
    assert cal.rest_length_sigma_m >= floor * fused.rest_length_sigma_m
    assert cal.stiffness_rel_sigma >= floor * fused.stiffness_rel_sigma


def test_the_correction_regressors_are_the_correction_applied_to_the_recording(
        known_errors: Path) -> None:
    # a force-to-torque correction B in [calibration] changes each bin's torque in {W} by
    # G vec(B): the same windows cut under C = [[I, 0], [B, I]] give the model's bins
    from pedloc.api import stem_for
    from pedloc.solvers.fused import FusedOptions

    ds = read_dataset(known_errors)
    b = np.array([[0.0, 0.02, -0.01], [-0.015, 0.0, 0.03], [0.01, -0.02, 0.005]])
    c = np.eye(6)
    c[3:, :3] = b
    corrected = dataclasses.replace(ds.config, calibration=dataclasses.replace(
        ds.config.calibration, wrench_correction=tuple(c.ravel())))
    trials = ds.trials[:3]
    picks = [read_pick(ds.pick_path(t), ds.config) for t in trials]
    plain = [window_for(p, ds.config) for p in picks]
    moved = [window_for(p, corrected) for p in picks]
    assert [w.n_samples for w in plain] == [w.n_samples for w in moved]
    opts = FusedOptions()
    stems = [stem_for(ds.config)] * 3
    ctx, g, _ = model.build(plain, stems, opts)
    ctx_b, _, _ = model.build(moved, stems, opts)
    predicted = ctx.bins.torque + np.einsum("makn,k->man", g, b.ravel())
    change = ctx_b.bins.torque - ctx.bins.torque
    assert np.abs(change).max() > 1e-3                  # B moves the torque measurably
    np.testing.assert_allclose(predicted, ctx_b.bins.torque, atol=1e-6 * np.abs(change).max()
                               + 1e-9)


def test_the_nominals_refit_sees_the_windows_and_the_fit_the_calibrated_config_makes(
        known_errors: Path) -> None:
    # corrected_window is the window the calibrated config cuts (fruit_in_sensor moved by
    # Δa, the force-to-torque block B added to C), and free_fits is the fused method's own
    # batch fit of those windows under the calibrated l0, k0 and spreads
    from pedloc.api import localize_many, stem_for
    from pedloc.calibrate.predict import corrected_window, free_fits
    from pedloc.solvers.fused import FusedOptions

    ds = read_dataset(known_errors)
    shift = np.array([0.002, -0.003, 0.004])
    b = np.array([[0.0, 0.02, -0.01], [-0.015, 0.0, 0.03], [0.01, -0.02, 0.005]])
    c = np.eye(6)
    c[3:, :3] = b
    model_cfg = ds.config.model
    calibrated_cfg = dataclasses.replace(
        ds.config,
        model=dataclasses.replace(model_cfg, stiffness=500.0, rest_length=0.075,
                                  fruit_in_sensor=tuple(np.asarray(
                                      model_cfg.fruit_in_sensor) + shift)),
        calibration=dataclasses.replace(ds.config.calibration, wrench_correction=tuple(c.ravel()),
                                        rest_length_sigma_m=0.006, stiffness_rel_sigma=0.3,
                                        fruit_offset_sigma_m=0.02))
    picks = [read_pick(ds.pick_path(t), ds.config) for t in ds.trials[:4]]
    plain = [window_for(p, ds.config) for p in picks]
    want = [window_for(p, calibrated_cfg) for p in picks]
    for w0, w1 in zip(plain, want, strict=True):
        got = corrected_window(w0, shift, b)
        assert got.n_samples == w1.n_samples
        np.testing.assert_allclose(got.fruit_w, w1.fruit_w, atol=1e-12)
        np.testing.assert_allclose(got.fruit_in_sensor, w1.fruit_in_sensor, atol=1e-12)
        np.testing.assert_allclose(got.force_w, w1.force_w, atol=1e-9)
        np.testing.assert_allclose(got.torque_w, w1.torque_w, atol=1e-9)
    theta = np.zeros(model.N_THETA)
    theta[model.Theta.fruit] = shift
    theta[model.Theta.torque_block] = b.ravel()
    theta[model.Theta.rest_length] = 0.075
    theta[model.Theta.compliance] = 1.0 / 500.0
    opts: dict[str, Any] = dict(calibrated_cfg.calibration.fused_options())
    r_o = free_fits(plain, FusedOptions(), theta, (opts["rest_length_sigma_m"],
                                                   opts["stiffness_rel_sigma"],
                                                   opts["fruit_offset_sigma_m"]))
    ests = localize_many(want, [stem_for(calibrated_cfg)] * len(want), **opts)
    np.testing.assert_allclose(r_o, np.array([e.position_w for e in ests]), atol=1e-7)


def test_the_torque_pieces_match_the_fused_blocks_finite_differences(
        known_errors: Path, calibrated: tuple[Calibration, ProbedPicks]) -> None:
    # J_B' r(x, B) from the constant pieces against fused's own torque rows, with the
    # Jacobian in B by differences of the rows at shifted torque data
    from pedloc.api import stem_for
    from pedloc.solvers.fused import FusedOptions

    _, probed = calibrated
    windows = list(probed.windows[:3])
    stems = [stem_for(read_dataset(known_errors).config)] * 3
    ctx, g, rot = model.build(windows, stems, FusedOptions())
    pieces = model.torque_pieces(ctx, g, rot)
    rng = np.random.default_rng(0)
    x = ctx.start + 0.003 * rng.standard_normal(ctx.start.shape)
    b = 0.01 * rng.standard_normal(9)

    def rows(bb: np.ndarray) -> np.ndarray:
        shifted = dataclasses.replace(ctx, bins=dataclasses.replace(
            ctx.bins, torque=ctx.bins.torque + np.einsum("makn,k->man", g, bb)))
        return model.torque_rows(x, shifted)

    r = rows(b)
    h = 1e-4
    jb = np.stack([(rows(b + h * np.eye(9)[k]) - rows(b - h * np.eye(9)[k])) / (2 * h)
                   for k in range(9)], axis=2)
    want = np.einsum("mrk,mr->mk", jb, r)
    np.testing.assert_allclose(pieces.gradient_b(x, b), want,
                               rtol=1e-6, atol=1e-9 * np.abs(want).max())
    np.testing.assert_allclose(pieces.jb_jb, jb.transpose(0, 2, 1) @ jb, rtol=1e-6,
                               atol=1e-9 * np.abs(pieces.jb_jb).max())
    # the errors-in-variables term: fused's own at B = 0, and its gradients in B and in x
    # (the part B adds) against differences of the formula
    from pedloc.solvers.fused import torque

    np.testing.assert_allclose(pieces.eiv_total(x, np.zeros(9), ctx, rot),
                               torque.errors_in_variables(x, ctx), rtol=1e-9)
    e_total = pieces.eiv_total
    grad_b = np.stack([(e_total(x, b + h * np.eye(9)[k], ctx, rot)
                        - e_total(x, b - h * np.eye(9)[k], ctx, rot)) / (4 * h)
                       for k in range(9)], axis=1)
    np.testing.assert_allclose(pieces.eiv_b(x, b), grad_b, rtol=1e-5,
                               atol=1e-8 * np.abs(grad_b).max())
    hx = 1e-6

    def b_part(xx: np.ndarray) -> np.ndarray:
        return np.asarray(e_total(xx, b, ctx, rot) - e_total(xx, np.zeros(9), ctx, rot))

    grad_x = np.stack([(b_part(x + hx * np.eye(14)[k]) - b_part(x - hx * np.eye(14)[k]))
                       / (4 * hx) for k in range(14)], axis=1)
    assert np.abs(grad_x).max() > 0
    np.testing.assert_allclose(pieces.eiv_x(b), grad_x, rtol=1e-4,
                               atol=1e-6 * np.abs(grad_x).max())


def test_a_probe_typo_is_down_weighted_and_cannot_drag_it(tmp_path: Path,
                                                          known_errors: Path) -> None:
    ds = read_dataset(known_errors)
    probe = ds.trials[2].probe_w
    assert probe is not None, "the known-errors set probes every trial"
    bad = dataclasses.replace(ds.trials[2], probe_w=probe + [0.05, 0.0, 0.0])
    typo = dataclasses.replace(ds, trials=(*ds.trials[:2], bad, *ds.trials[3:]))
    cal, _ = calibrate_dataset(typo)
    assert [name for name, _, _ in cal.down_weighted()] == [bad.name]
    # and it did not move from the clean calibration (whose own distance from the truth
    # is the recovery test's): taken at face value the typo drags fruit_in_sensor by
    # 3 mm (and widens its se, so a z against the truth alone would not tell)
    clean, _ = calibrate_dataset(ds)
    drag = (cal.fruit_in_sensor - clean.fruit_in_sensor) / clean.fruit_in_sensor_se
    assert np.all(np.abs(drag) < 1.5), drag
    assert np.abs(cal.fruit_in_sensor - clean.fruit_in_sensor).max() < 0.001


def test_a_broken_pick_is_down_weighted_and_cannot_drag_it(known_errors: Path) -> None:
    # a pick whose recording is another pick's (a mislabelled file): its data put r_O
    # where that other stem was, centimetres from its own probe
    ds = read_dataset(known_errors)
    other = ds.trials[9]
    broken = dataclasses.replace(ds.trials[4], file=other.file)
    assert broken.probe_w is not None, "every trial is probed"
    assert other.probe_w is not None, "every trial is probed"
    assert np.linalg.norm(broken.probe_w - other.probe_w) > 0.02
    mixed = dataclasses.replace(ds, trials=(*ds.trials[:4], broken, *ds.trials[5:]))
    cal, _ = calibrate_dataset(mixed)
    assert broken.name in [name for name, _, _ in cal.down_weighted()]
    # taken at face value it drags fruit_in_sensor by 10 mm; measured against the clean
    # calibration, as the probe typo is
    clean, _ = calibrate_dataset(ds)
    drag = (cal.fruit_in_sensor - clean.fruit_in_sensor) / clean.fruit_in_sensor_se
    assert np.all(np.abs(drag) < 1.5), drag
    assert np.abs(cal.fruit_in_sensor - clean.fruit_in_sensor).max() < 0.001


def _theta_blocks(cal: Calibration) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every calibrated value with its standard error, by block."""
    def one(v: float, se: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([v]), np.array([se])

    return {"fruit_in_sensor": (cal.fruit_in_sensor, cal.fruit_in_sensor_se),
            "rest_length": one(cal.rest_length, cal.rest_length_se),
            "stiffness": one(cal.stiffness, cal.stiffness_se),
            "force_to_torque": (cal.wrench_correction[3:, :3].ravel(),
                                cal.wrench_correction_se[3:, :3].ravel()),
            "rest_length_sigma": one(cal.rest_length_sigma_m, cal.rest_length_sigma_se),
            "stiffness_rel_sigma": one(cal.stiffness_rel_sigma, cal.stiffness_rel_sigma_se),
            "fruit_offset_sigma": one(cal.fruit_offset_sigma_m, cal.fruit_offset_sigma_se)}


def _drag_in_se(cal: Calibration, ref: Calibration) -> dict[str, float]:
    """How far each block of `cal` lies from `ref`'s, in `ref`'s standard errors (max)."""
    got, want = _theta_blocks(cal), _theta_blocks(ref)
    return {k: float(np.max(np.abs(got[k][0] - want[k][0]) / want[k][1])) for k in want}


@pytest.fixture(scope="module")
def without_one(known_errors: Path) -> tuple[ProbedPicks, Calibration]:
    """The known-errors set's probed picks, and its calibration without its third."""
    from pedloc.calibrate import probed_picks

    probed = probed_picks(read_dataset(known_errors))
    names = [t.name for t in probed.trials]
    cal, _ = calibrate_dataset(read_dataset(known_errors),
                               probed=probed.subset(names[:2] + names[3:]))
    return probed, cal


@pytest.mark.parametrize("case", ["typo_3cm", "typo_30cm", "broken"])
def test_a_probe_typo_or_a_broken_pick_is_left_out_of_every_calibrated_value(
        known_errors: Path, without_one: tuple[ProbedPicks, Calibration], case: str) -> None:
    # one pick of 20 whose probe is 3 or 30 cm off, or whose recording is another pick's:
    # every calibrated value (the fruit's correction, l, k, the force-to-torque block,
    # the spreads) stays within half its se of the calibration without that pick. The
    # soft-L1 tie alone bounded its pull but kept it: 3 cm moved fruit_in_sensor by
    # 0.8 se, 30 cm by 1.4 se and rest_length_sigma by 15 se (the tie pulls r_O along
    # the stem at the cost of the pick's own l), the broken pick l by 2 se
    probed, without = without_one
    trials, windows = list(probed.trials), list(probed.windows)
    probe = trials[2].probe_w
    assert probe is not None, "the known-errors set probes every trial"
    if case == "broken":
        windows[2] = windows[9]
    else:
        shift = 0.03 if case == "typo_3cm" else 0.3
        trials[2] = dataclasses.replace(trials[2], probe_w=probe + shift * np.array(
            [0.0, 0.6, 0.8]))
    spoilt = dataclasses.replace(probed, trials=tuple(trials), windows=tuple(windows))
    cal, _ = calibrate_dataset(read_dataset(known_errors), probed=spoilt)
    assert [name for name, _, _ in cal.down_weighted()] == [trials[2].name]
    if case != "typo_3cm":  # 3 cm along the stem's line is 1.5 of the typical strain
        assert cal.weights[2] == 0.0
        assert cal.probe_offset_m[2] > 0.2    # the probe from where the data put r_O
    drag = _drag_in_se(cal, without)
    assert max(drag.values()) < 0.5, drag


def test_the_free_miss_is_the_fit_without_the_tie_on_a_quadratic() -> None:
    # a pick's objective 1/2 (x - x_f)^T A (x - x_f) plus the tie t/2 |r_O - p|^2: the
    # tied optimum's miss, put through the deletion formula, is the free optimum's
    from pedloc.calibrate.fit import free_misses

    rng = np.random.default_rng(4)
    m, t, probe_var = 3, 2.5e5, 4e-6
    q = rng.normal(size=(m, 14, 14))
    a = q @ q.transpose(0, 2, 1) * 1e3 + 10.0 * np.eye(14)
    x_free = rng.normal(scale=0.02, size=(m, 14))
    probe = x_free[:, :3] + rng.normal(scale=0.05, size=(m, 3))
    tied = a.copy()
    tied[:, :3, :3] += t * np.eye(3)
    rhs = np.einsum("mab,mb->ma", a, x_free)
    rhs[:, :3] += t * probe
    x_tied = np.linalg.solve(tied, rhs[..., None])[..., 0]
    assert np.abs(x_tied[:, :3] - probe).max() < 0.01        # the tie won
    e, d2 = free_misses(x_tied, probe, tied, np.full(m, t), probe_var)
    np.testing.assert_allclose(e, x_free[:, :3] - probe, rtol=1e-6, atol=1e-9)
    v = np.linalg.inv(a)[:, :3, :3] + probe_var * np.eye(3)
    np.testing.assert_allclose(
        d2, [ej @ np.linalg.solve(vj, ej) for ej, vj in zip(e, v, strict=True)], rtol=1e-6)


def test_weighted_median_and_the_biweight_by_hand() -> None:
    from pedloc.calibrate.fit import pick_weights, weighted_median

    x = np.array([3.0, 1.0, 2.0, 10.0])
    assert weighted_median(x, np.ones(4)) == 2.5                 # numpy's median
    assert weighted_median(x, np.array([1.0, 1.0, 1.0, 0.0])) == 2.0   # left out
    assert weighted_median(x[:, None] * [1.0, 1.0], np.ones(4)) == 2.5
    # strains of 4 picks in one group: median 2.366 (kappa 1), so q^2 = d2 / 3; with
    # c = 3: (1 - q^2/9)^2, and 0 beyond
    d2 = np.array([0.0, 2.366, 2.366, 27.0 * 0.9])
    np.testing.assert_allclose(pick_weights(d2, 3.0, np.zeros(4)),
                               [1.0, (1 - 2.366 / 27) ** 2, (1 - 2.366 / 27) ** 2, 0.01],
                               rtol=1e-3)
    assert pick_weights(np.array([1.0, 2.366, 2.366, 30.0]), 3.0, np.zeros(4))[3] == 0.0
    # a group whose typical strain is 4 times the covariances' is scaled by it
    np.testing.assert_allclose(pick_weights(d2 * 4, 3.0, np.zeros(4)),
                               pick_weights(d2, 3.0, np.zeros(4)), rtol=1e-3)


def test_the_nominals_jackknife_is_the_leave_one_out_fits_on_a_linear_model() -> None:
    # least squares in 2 unknowns over 5 picks, a prior in A: each pick's leave-one-out
    # fit moves the estimate by exactly (A - A_j)^-1 s_j, s_j its score at the full fit
    from pedloc.calibrate.predict import _jackknife

    rng = np.random.default_rng(5)
    jac = rng.normal(size=(5, 3, 2))
    e0 = rng.normal(size=(5, 3))
    prior = np.diag([0.5, 2.0])
    a_j = jac.transpose(0, 2, 1) @ jac
    b_j = -np.einsum("mka,mk->ma", jac, e0)           # misses e0 + J phi, phi at 0 a priori
    a = a_j.sum(axis=0) + prior
    phi = np.linalg.solve(a, b_j.sum(axis=0))
    score = np.einsum("mab,b->ma", a_j, phi) - b_j
    left_out = np.array([np.linalg.solve(a - a_j[j], b_j.sum(axis=0) - b_j[j]) - phi
                         for j in range(5)])
    np.testing.assert_allclose(_jackknife(a, a_j, score), left_out.T @ left_out * 4 / 5,
                               rtol=1e-10)
    # and it is wider than the plain sandwich, which reads the few picks' scatter as less
    a_inv = np.linalg.inv(a)
    plain = a_inv @ (score.T @ score) @ a_inv
    assert np.all(np.diag(_jackknife(a, a_j, score)) > np.diag(plain))


def test_calibrate_writes_a_complete_config_that_fit_reads(
        tmp_path: Path, known_errors: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", str(known_errors), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "fruit_in_sensor x" in printed
    assert "C[Tx,Fy]" in printed
    assert f"wrote {out}" in printed
    text = out.read_text()
    assert text.startswith("# written by pedloc calibrate")
    cfg = read_config(out)
    original = read_config(known_errors / "dataset.toml")
    assert cfg.signal == original.signal
    assert cfg.robot == original.robot
    assert cfg.ros == original.ros
    np.testing.assert_allclose(cfg.model.fruit_in_sensor, TRUE_FRUIT_M, atol=0.0015)
    assert cfg.calibration.rest_length_sigma_m is not None
    assert cfg.calibration.stiffness_rel_sigma is not None
    assert "# m; se [" in text
    assert "was [-0.004, 0.002, 0.117]" in text
    # and it is used: evaluate --config scores better than the dataset's own config
    raw_dir, cal_dir = tmp_path / "raw", tmp_path / "cal"
    assert main(["evaluate", str(known_errors), "--out", str(raw_dir), "--no-figures",
                 "--no-progress"]) == 0
    assert main(["evaluate", str(known_errors), "--config", str(out), "--out", str(cal_dir),
                 "--no-figures", "--no-progress"]) == 0
    capsys.readouterr()
    raw = json.loads((raw_dir / "summary.json").read_text())
    cal = json.loads((cal_dir / "summary.json").read_text())

    def held_median(summary: dict[str, object]) -> float:
        return float(summary["success"]["loc_err_cm"]["median"])  # type: ignore[index]

    assert held_median(cal) < 0.5 * held_median(raw)
    # run again: a file pedloc wrote is replaced
    assert main(["calibrate", str(known_errors), "--out", str(out)]) == 0
    assert "already calibrated" not in capsys.readouterr().err
    # calibrating the same picks from the calibrated file starts from what it started
    # from ([calibration.prior]), so it gives the same file, not their evidence twice
    again = tmp_path / "again.toml"
    assert main(["calibrate", str(known_errors), "--config", str(out), "--out",
                 str(again)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert f"{out} is calibrated: starting from the values its calibration started from" \
        in captured.out
    assert read_config(again) == dataclasses.replace(read_config(out), path=again)
    assert re.search(r"^stiffness +632 ", captured.out, re.M)  # "before": the original k
    # a calibrated file that does not say what it started from is said to count them twice
    legacy = tmp_path / "legacy.toml"
    legacy.write_text(text.split("[calibration.prior]")[0])
    assert read_config(legacy).calibration.prior is None
    assert main(["calibrate", str(known_errors), "--config", str(legacy), "--out",
                 str(tmp_path / "twice.toml")]) == 0
    err = capsys.readouterr().err
    assert f"pedloc: warning: {legacy}: already calibrated ([calibration] is set)" in err
    assert "counts their evidence twice" in err


def test_the_stem_ends_spread_is_learnt_and_becomes_the_fused_prior(
        tmp_path: Path, calibrated: tuple[Calibration, ProbedPicks]) -> None:
    """Where the stem leaves the fruit on the centre line (the exact model), the spread of
    its end about the calibrated centre comes out well below the fused method's 12 mm
    default; where it leaves a cavity 15-47 degrees off the fruit's axis, from a 35-40 mm
    fruit on a 15-40 mm stem (the orchard's geometry: the stem's line passes centimetres
    from the centre), well above it. Either is written to [calibration] and read back as
    the fused prior."""
    default = FusedOptions().fruit_offset_sigma_m
    on_line = calibrated[0].fruit_offset_sigma_m
    assert on_line < 0.6 * default
    root = tmp_path / "off_line"
    simulate_dataset(root, n_success=14, n_failed=0, seed=3, progress=False,
                     params=_quiet_params(stem_at_surface=True, cavity_angle_deg=(15.0, 47.0),
                                          stem_length_m=(0.015, 0.04),
                                          fruit_radius_m=(0.035, 0.04)))
    cal, _ = calibrate_dataset(read_dataset(root))
    assert cal.fruit_offset_sigma_m > 1.5 * default
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", str(root), "--out", str(out)]) == 0
    assert read_config(out).calibration.fused_options()["fruit_offset_sigma_m"] == (
        pytest.approx(cal.fruit_offset_sigma_m, rel=1e-5))


def test_calibrate_refuses_a_file_it_did_not_write(tmp_path: Path, known_errors: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine.toml"
    out.write_text("# my notes\n")
    assert main(["calibrate", str(known_errors), "--out", str(out)]) == 2
    assert "was not written by pedloc calibrate; refusing to replace it" in capsys.readouterr().err
    assert out.read_text() == "# my notes\n"
    assert main(["calibrate", str(known_errors), "--out",
                 str(known_errors / "dataset.toml")]) == 2
    assert "is the configuration being calibrated" in capsys.readouterr().err


# --- evaluate --cv K ----------------------------------------------------------------------

def test_folds_are_dealt_per_outcome_and_deterministic(known_errors: Path) -> None:
    trials = read_dataset(known_errors).trials
    folds = cv_folds(trials, 3)
    assert folds == cv_folds(trials, 3)
    for f in range(3):
        outcomes = {t.outcome for t, g in zip(trials, folds, strict=True) if g == f}
        assert outcomes == {"success", "failed"}
    sizes = [folds.count(f) for f in range(3)]
    assert max(sizes) - min(sizes) <= 1


def test_folds_are_as_equal_as_each_outcomes_deal_allows() -> None:
    """12 held and 6 failed grasps in 5 folds: each outcome's counts differ by at most
    one, and so do the folds' (both deals began at fold 1: 5, 4, 3, 3, 3)."""
    from pedloc.io.dataset import Trial

    trials = [Trial(name=f"p{i}", file=f"p{i}.csv", outcome="failed" if i % 3 == 2
                    else "success", probe_w=None) for i in range(18)]
    folds = cv_folds(trials, 5)
    for outcome in ("success", "failed"):
        per = [sum(1 for t, g in zip(trials, folds, strict=True)
                   if g == f and t.outcome == outcome) for f in range(5)]
        assert max(per) - min(per) <= 1, outcome
    assert sorted(folds.count(f) for f in range(5)) == [3, 3, 4, 4, 4]
    assert folds == cv_folds(trials, 5)


def test_evaluate_cv_is_cross_validated_and_beats_uncalibrated(
        tmp_path: Path, known_errors: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cv"
    assert main(["evaluate", str(known_errors), "--cv", "2", "--out", str(out),
                 "--no-progress"]) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cv"] == 2
    detail = summary["cv_detail"]
    trials = read_dataset(known_errors).trials
    folds = cv_folds(trials, 2)
    # each fold's calibration saw only the other fold's probed picks
    assert [c["calibrated_on"] for c in detail["calibrations"]] == [
        folds.count(1), folds.count(0)]
    with open(out / "estimates.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["fold"]) - 1 for r in rows] == folds
    curve = detail["learning_curve"]
    assert [p["labelled_picks"] for p in curve["points"]] == [5.0, 10.0]
    assert curve["points"][-1]["all_but_fold"] is True
    held = summary["success"]["loc_err_cm"]["median"]
    assert held == pytest.approx(curve["points"][-1]["success_median_loc_err_cm_mean"],
                                 rel=0.5)
    assert held < 0.5 * curve["uncalibrated"]["success_median_loc_err_cm"]
    assert (out / "learning_curve.png").stat().st_size > 0
    assert "learning_curve.png" in summary["figures"]


def test_cv_from_a_calibrated_config_holds_its_folds_out(
        tmp_path: Path, known_errors: Path, calibrated: tuple[Calibration, ProbedPicks]) -> None:
    """A config calibrated on every pick, cross-validated: each fold calibrates from what
    it started from, as from the original, not on top of the held-out picks' evidence."""
    cal, _ = calibrated
    dataset = read_dataset(known_errors)
    from_cal = dataclasses.replace(dataset, config=cal.apply(dataset.config))
    assert from_cal.config.model != dataset.config.model
    own = evaluate_cv(dataset, 2, learning_curve=False)
    again = evaluate_cv(from_cal, 2, learning_curve=False)
    assert [r.loc_err_cm for r in again.results] == [r.loc_err_cm for r in own.results]
    # on top of it (no prior recorded), with a warning: the held-out folds leak in
    legacy = dataclasses.replace(from_cal, config=dataclasses.replace(
        from_cal.config, calibration=dataclasses.replace(from_cal.config.calibration,
                                                         prior=None)))
    with pytest.warns(UserWarning, match="the held-out folds are not held out"):
        leaked = evaluate_cv(legacy, 2, learning_curve=False)
    assert [r.loc_err_cm for r in leaked.results] != [r.loc_err_cm for r in own.results]


def test_cv_needs_two_folds(known_errors: Path, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", str(known_errors), "--cv", "1", "--out", str(tmp_path / "o"),
                 "--no-figures", "--no-progress"]) == 2
    assert "--cv: expected a number of folds of at least 2, found 1" in capsys.readouterr().err


def test_cv_refuses_folds_that_would_hold_out_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Folds are dealt per outcome: with 6 successes and 3 failures a 7th fold would be
    empty (calibrated on everything, scoring nothing, yet counted in the curve)."""
    from .conftest import EXAMPLES

    out = tmp_path / "o"
    assert main(["evaluate", str(EXAMPLES), "--cv", "7", "--out", str(out), "--no-figures",
                 "--no-progress"]) == 2
    assert ("--cv 7: more folds than the trials of any one outcome (3 failed, 6 success); "
            "some folds would hold out nothing") in capsys.readouterr().err
    assert not out.exists()


def test_the_rest_block_is_measured_from_the_calibrated_centre() -> None:
    # the calibration's rest residual |r_O - R0 Δa| - l (r_a0 the origin) in place of the
    # fused |r_O| - l: the terms it adds against the residual's finite differences
    from types import SimpleNamespace

    from pedloc.calibrate.fit import rest_from_calibrated_centre
    from pedloc.solvers.fused.layout import R_O, REST, REST_LENGTH

    rng = np.random.default_rng(4)
    m = 3
    rot0 = np.stack([np.linalg.qr(rng.standard_normal((3, 3)))[0] for _ in range(m)])
    weights = np.ones((m, 4))
    weights[:, REST] = [2.0, 5.0, 0.5]
    prob = SimpleNamespace(block_weights=weights, ctx=SimpleNamespace(
        bins=SimpleNamespace(rot0=rot0)))
    x = 0.003 * rng.standard_normal((m, 14))
    x[:, R_O] += [[0.0, 0.0, 0.09], [0.02, -0.05, 0.06], [-0.07, 0.01, 0.04]]
    x[:, REST_LENGTH] = 0.08
    theta = np.zeros(model.N_THETA)
    theta[model.Theta.fruit] = [0.004, -0.002, 0.003]

    def added(xx: np.ndarray, th: np.ndarray) -> tuple[np.ndarray, ...]:
        out = (np.zeros((m, 14, 14)), np.zeros((m, 14)), np.zeros((m, 14, model.N_THETA)),
               np.zeros((m, model.N_THETA, model.N_THETA)), np.zeros((m, model.N_THETA)))
        rest_from_calibrated_centre(prob, xx, th, *out)  # type: ignore[arg-type]
        return out

    def r1(xx: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.norm(xx[:, R_O] - rot0 @ a, axis=1) - xx[:, REST_LENGTH])

    def energy(xx: np.ndarray, a: np.ndarray) -> np.ndarray:
        r0 = np.linalg.norm(xx[:, R_O], axis=1) - xx[:, REST_LENGTH]
        return np.asarray(0.5 * weights[:, REST] * (r1(xx, a) ** 2 - r0**2))

    normal, grad, h_xt, h_tt, g_t = added(x, theta)
    a = theta[model.Theta.fruit]
    h = 1e-7
    # gradients: the energy's in x and in Δa
    gx = np.stack([(energy(x + h * np.eye(14)[k], a) - energy(x - h * np.eye(14)[k], a))
                   / (2 * h) for k in range(14)], axis=1)
    ga = np.stack([(energy(x, a + h * np.eye(3)[k]) - energy(x, a - h * np.eye(3)[k]))
                   / (2 * h) for k in range(3)], axis=1)
    np.testing.assert_allclose(grad, gx, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(g_t[:, model.Theta.fruit], ga, rtol=1e-5, atol=1e-12)
    assert np.abs(ga).max() > 0
    # Gauss-Newton blocks: w J^T J of r1, in (x, Δa), less the fused w J0^T J0 in x
    jx = np.stack([(r1(x + h * np.eye(14)[k], a) - r1(x - h * np.eye(14)[k], a)) / (2 * h)
                   for k in range(14)], axis=1)
    ja = np.stack([(r1(x, a + h * np.eye(3)[k]) - r1(x, a - h * np.eye(3)[k])) / (2 * h)
                   for k in range(3)], axis=1)
    w = weights[:, REST, None, None]
    np.testing.assert_allclose(h_xt[:, :, model.Theta.fruit],
                               w * jx[:, :, None] * ja[:, None, :], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(h_tt[:, model.Theta.fruit, model.Theta.fruit],
                               w * ja[:, :, None] * ja[:, None, :], rtol=1e-5, atol=1e-9)
    normal0, grad0, *_ = added(x, np.zeros(model.N_THETA))
    # at Δa = 0 it is the fused block: nothing added in x
    np.testing.assert_allclose(normal0, 0.0, atol=1e-12)
    np.testing.assert_allclose(grad0, 0.0, atol=1e-15)
    assert np.abs(normal).max() > 0
    # a hand case: r_O 9 cm out along R0's z, the centre moved 1 cm towards it: the stem
    # of l = 8 cm is at rest from the calibrated centre (r1 = 0), 1 cm short from r_a0
    # (r0 = 0.01, J0 = (0, 0, 1; -1) on (r_O; l)): the fused gradient is taken back
    x[:] = 0.0
    x[:, R_O] = [0.0, 0.0, 0.09]
    x[:, REST_LENGTH] = 0.08
    weights[:] = 1.0
    rot0[:] = np.eye(3)
    theta[model.Theta.fruit] = [0.0, 0.0, 0.01]
    _, grad, _, _, g_t = added(x, theta)
    np.testing.assert_allclose(grad[:, R_O], [[0.0, 0.0, -0.01]] * m, atol=1e-15)
    np.testing.assert_allclose(grad[:, REST_LENGTH], 0.01, atol=1e-15)
    np.testing.assert_allclose(g_t, 0.0, atol=1e-15)


def test_calibrate_says_why_each_row_was_left_out(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A probe that is NaN is a bad row (as `evaluate` reports it), not a missing probe;
    and the reasons are printed even when too few picks are left to calibrate on."""
    from .conftest import EXAMPLES

    root = tmp_path / "ds"
    root.mkdir()
    (root / "dataset.toml").write_text((EXAMPLES / "dataset.toml").read_text())
    (root / "picks").mkdir()
    with (EXAMPLES / "trials.csv").open(newline="") as fh:
        csv_rows = [r for r in csv.DictReader(fh) if r["file"].endswith(".csv")][:2]
    for row in csv_rows:
        (root / row["file"]).write_bytes((EXAMPLES / row["file"]).read_bytes())
    csv_rows[0]["probe_x"] = "nan"
    csv_rows[1]["probe_x"] = csv_rows[1]["probe_y"] = csv_rows[1]["probe_z"] = ""
    with (root / "trials.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(csv_rows[0]))
        writer.writeheader()
        writer.writerows(csv_rows)
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(root), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    first, second = csv_rows[0]["trial"], csv_rows[1]["trial"]
    assert (f"skipped {first}: invalid_trial: {root / 'trials.csv'}: row 2: column probe_x: "
            "expected a finite number, found 'nan'") in captured.out
    assert f"skipped {second}: no probe" in captured.out
    assert "0 probed pick(s) could be windowed, need at least 3" in captured.err
    assert not out.exists()


def test_calibrate_keeps_what_other_software_wrote_into_dataset_toml(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Keys and sections pedloc ignores (with a warning) are copied into the calibrated
    file as they were, whatever their TOML type: a date, a sub-table, a quoted key."""
    from .conftest import EXAMPLES

    root = tmp_path / "ds"
    root.mkdir()
    (root / "trials.csv").write_bytes((EXAMPLES / "trials.csv").read_bytes())
    shutil.copytree(EXAMPLES / "picks", root / "picks")
    extra = ('recorded = 2024-05-01T10:00:00Z\nnote = "row 3 \\u007f \U0001f600"\n'
             '[ros.rig]\narm = {id = 7, tags = ["a", "b"]}\n'
             '[logger]\n"a.b" = 1.5\nstart = 07:32:00\n')
    (root / "dataset.toml").write_text('\ufeffschema = 2\n'  # and a BOM, as Notepad writes
                                       + (EXAMPLES / "dataset.toml").read_text() + extra,
                                       encoding="utf-8")
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(root), "--out", str(out)]) == 0
    assert "[logger]: unknown section, ignored" in capsys.readouterr().err
    before = tomllib.loads((root / "dataset.toml").read_text(encoding="utf-8-sig"))
    after = tomllib.loads(out.read_text(encoding="utf-8"))
    for key in ("schema", "signal", "robot", "ros", "logger"):
        assert after[key] == before[key], key


def test_calibrate_refuses_an_out_it_cannot_write_before_calibrating(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An --out under a file is one line, before any pick is read (it was a traceback of
    the clean-up's own NotADirectoryError, after the calibration)."""
    import pedloc.calibrate.cli as calibrate_cli

    from .conftest import EXAMPLES

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("calibrated although --out cannot be written")

    monkeypatch.setattr(calibrate_cli, "probed_picks", never)
    (tmp_path / "notes.txt").write_text("keep")
    out = tmp_path / "notes.txt" / "cal.toml"
    assert main(["calibrate", str(EXAMPLES), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"pedloc: error: --out: cannot write {out}: "
                                       f"{tmp_path / 'notes.txt'} is not a folder\n")
    assert (tmp_path / "notes.txt").read_text() == "keep"


def test_a_failed_write_leaves_no_temporary_file(tmp_path: Path) -> None:
    from pedloc.calibrate.write import write_calibrated

    (tmp_path / "notes.txt").write_text("keep")
    with pytest.raises(ConfigError, match=r"^--out: cannot write .*cal\.toml: .* is not a folder$"):
        write_calibrated("x = 1\n", tmp_path / "notes.txt" / "cal.toml")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_evaluate_cv_says_so_on_the_terminal_with_its_learning_curve(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A --cv run's Table I reads as cross-validated, not as an in-sample one, and prints
    the learning curve that summary.json holds (held-out folds' medians per size)."""
    from .conftest import EXAMPLES

    out = tmp_path / "cv"
    assert main(["evaluate", str(EXAMPLES), "--cv", "3", "--out", str(out), "--no-figures",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "· 3-fold cross-validated (each pick under a calibration that never saw it)" in printed
    curve = json.loads((out / "summary.json").read_text())["cv_detail"]["learning_curve"]
    last = curve["points"][-1]
    assert last["all_but_fold"] is True
    n = last["labelled_picks"]
    label = f"{n:.0f}" if float(n).is_integer() else f"{n:.1f}"
    row = next(line for line in printed.splitlines() if "(all but the fold)" in line)
    assert row.split()[0] == label
    assert f"{last['success_median_loc_err_cm_mean']:.3g}" in row
    assert "uncalibrated" in printed.split("Learning curve")[1]
    plain = tmp_path / "plain"
    assert main(["evaluate", str(EXAMPLES), "--out", str(plain), "--no-figures",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "cross-validated" not in printed
    assert "Learning curve" not in printed


def _correction_rows(text: str) -> list[str]:
    lines = text.splitlines()
    start = lines.index("wrench_correction = [") + 1
    return lines[start:lines.index("]", start)]


def test_every_calibrated_value_is_written_with_its_se_and_former_value(
        known_errors: Path, calibrated: tuple[Calibration, ProbedPicks]) -> None:
    """The spreads and the estimated entries of C carry what they were, as [model]'s do:
    the fused method's defaults for a config without them, the config's own on a second
    calibration; and the table shows the same befores (it showed "-")."""
    from pedloc.calibrate.write import calibrated_toml, moved_table

    cal, _ = calibrated
    config = read_config(known_errors / "dataset.toml")
    text = calibrated_toml(config, cal, source="known")
    lines = {line.split(" = ")[0]: line for line in text.splitlines() if " = " in line}
    defaults = FusedOptions()
    for key in ("rest_length_sigma_m", "stiffness_rel_sigma", "fruit_offset_sigma_m"):
        assert "; se " in lines[key]
        assert f"; was {getattr(defaults, key):g} (" in lines[key]
    rows = _correction_rows(text)
    assert all("; was [0.0, 0.0, 0.0]" in r for r in rows[3:])
    table = {line.split("  ")[0].strip(): line.split() for line in
             moved_table(config, cal).splitlines()[1:-1]}
    assert float(table["rest_length_sigma"][1]) == pytest.approx(
        defaults.rest_length_sigma_m * 1e3)
    assert float(table["stiffness_rel_sigma"][1]) == pytest.approx(
        defaults.stiffness_rel_sigma * 100)
    # what it started from is written as [calibration.prior] and reads back as it was
    again = config_from_mapping(tomllib.loads(text))
    assert again.uncalibrated().model == config.model
    assert again.uncalibrated().calibration == config.calibration
    # calibrating from the calibrated file itself (not its prior): its values are the befores
    text2 = calibrated_toml(again, cal, source="known")
    sigma = next(line for line in text2.splitlines() if line.startswith("stiffness_rel_sigma"))
    assert f"; was {again.calibration.stiffness_rel_sigma:g} (" in sigma
    c = again.calibration.correction_matrix
    assert c[3:, :3].any()  # the known cross-talk: a former C that is not the identity
    rows = _correction_rows(text2)
    for i in range(3, 6):
        was = ", ".join(repr(float(f"{v:.8g}")) for v in c[i, :3])
        assert rows[i].endswith(f"; was [{was}]")
    # and its prior says so, its C (not the identity) included, read back as written
    written = config_from_mapping(tomllib.loads(text2)).calibration.prior
    assert written is not None
    assert written.wrench_correction == again.calibration.wrench_correction
    assert written.stiffness_rel_sigma == again.calibration.stiffness_rel_sigma
    assert written.stiffness == again.model.stiffness


def test_an_unmoved_value_shows_no_rounding_noise_as_its_move() -> None:
    """k shrunk back to the config's comes back through exp and logs a few ulps off it:
    its move was shown as 2.27e-13 N/m."""
    from pedloc.calibrate.write import moved_table

    config = config_from_mapping({"model": {"stiffness": 632.0, "rest_length": 0.08,
                                            "fruit_in_sensor": [0.0, 0.0, 0.12]}})
    k = 632.0000000000002   # what calibrating on 3 picks wrote into the table
    cal = Calibration(
        fruit_in_sensor=np.array([0.0, 0.0, 0.12]), fruit_in_sensor_se=np.full(3, 1e-3),
        wrench_correction=np.eye(6), wrench_correction_se=np.zeros((6, 6)),
        rest_length=0.08, rest_length_se=1e-3, stiffness=k,
        stiffness_se=30.0, rest_length_sigma_m=0.01, rest_length_sigma_se=1e-3,
        stiffness_rel_sigma=0.15, stiffness_rel_sigma_se=0.02, fruit_offset_sigma_m=0.012,
        fruit_offset_sigma_se=1e-3, picks=("a",), weights=np.ones(1),
        probe_offset_m=np.zeros(1), scales=np.ones((1, 4)), iterations=1, batch_fits=0,
        elapsed_s=0.0)
    row = next(line for line in moved_table(config, cal).splitlines()
               if line.startswith("stiffness "))
    assert row.split()[1:4] == ["632", "632", "0"]


def test_calibrate_takes_the_topics_fit_and_evaluate_take_and_writes_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Bags recorded on other topics than dataset.toml's: calibrate takes --wrench-topic
    as fit and evaluate do (it refused the option), and the file it writes reads them."""
    root = tmp_path / "bags"
    simulate_dataset(root, n_success=3, n_failed=1, seed=5, params=_quiet_params(),
                     progress=False, formats=("sqlite3-pose",))
    toml = root / "dataset.toml"
    text = toml.read_text()
    toml.write_text(text.replace('wrench_topic = "/force_torque_sensor_broadcaster/wrench"',
                                 'wrench_topic = "/ft/wrench"'))
    assert 'wrench_topic = "/ft/wrench"' in toml.read_text()
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(root), "--out", str(out)]) == 2
    assert "topic /ft/wrench: not in the bag" in capsys.readouterr().out
    assert main(["calibrate", str(root), "--out", str(out),
                 "--wrench-topic", "/force_torque_sensor_broadcaster/wrench"]) == 0
    assert "calibrated on 4 probed pick(s)" in capsys.readouterr().out
    cfg = read_config(out)
    assert cfg.ros.wrench_topic == "/force_torque_sensor_broadcaster/wrench"
    assert cfg.ros.pose_topic == read_config(toml).ros.pose_topic
    pick = sorted((root / "picks").iterdir())[0]
    assert main(["fit", str(pick), "--config", str(out)]) == 0


def test_a_picks_own_rest_length_or_stiffness_in_trials_csv_is_its_own(
        tmp_path: Path, known_errors: Path) -> None:
    """trials.csv's rest_length and stiffness columns set one pick's l and k, in
    calibrate as in evaluate: such a pick is centred on its own and does not inform the
    nominal (calibrate ignored the columns, so a nominal no pick used was fitted to them)."""
    root = tmp_path / "own"
    shutil.copytree(known_errors, root)
    toml = root / "dataset.toml"
    text = toml.read_text()
    assert "rest_length = 0.08 " in text
    toml.write_text(text.replace("rest_length = 0.08 ", "rest_length = 0.065 "))
    with open(root / "truth.csv", newline="") as fh:
        truth = {r["trial"]: r for r in csv.DictReader(fh)}
    with open(root / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))

    def calibrate_with(columns: dict[str, str]) -> Calibration:
        for r in rows:
            for col, key in columns.items():
                r[col] = truth[r["trial"]][key]
        with open(root / "trials.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        return calibrate_dataset(read_dataset(root))[0]

    plain = calibrate_with({})
    assert plain.rest_length > 0.075   # the picks' l (about 8 cm) moves the nominal
    own_l = calibrate_with({"rest_length": "rest_length_m"})
    assert own_l.rest_length == pytest.approx(0.065)   # no pick follows it
    assert own_l.rest_length_se == pytest.approx(CalibrationOptions().rest_length_sigma_m)
    own_k = calibrate_with({"stiffness": "series_stiffness_n_m"})
    assert own_k.stiffness == pytest.approx(read_config(toml).model.stiffness)


def test_a_calibration_far_beyond_its_priors_is_said(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One held and three failed grasps of the reference physics (seed 11): the joint fit
    runs along l and the fruit's centre together, 10 cm off with a 5 mm prior, while the
    standard errors it reports stay at the priors'; the command says so."""
    root = tmp_path / "few"
    simulate_dataset(root, n_success=1, n_failed=3, seed=11, progress=False)
    out = tmp_path / "few.toml"
    assert main(["calibrate", str(root), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "pedloc: warning: calibrate: " in err
    assert re.search(r"fruit_in_sensor z moved -\d+ mm \(\d+x its prior's 5 mm\)", err)
    assert "on 4 probed pick(s) (3 failed, 1 success)" in err
    assert out.exists()  # said, not refused: a config can be that wrong


def test_a_calibration_within_its_priors_says_nothing(
        calibrated: tuple[Calibration, ProbedPicks], known_errors: Path) -> None:
    from pedloc.calibrate.write import implausible_moves

    cal, _ = calibrated
    config = read_config(known_errors / "dataset.toml")
    assert implausible_moves(config, cal, CalibrationOptions()) == []
    far = dataclasses.replace(cal, rest_length=config.model.rest_length + 0.05,
                              stiffness=config.model.stiffness * 5.0)
    said = implausible_moves(config, far, CalibrationOptions())
    assert said == ["rest_length moved +50 mm (5x its prior's 10 mm)",
                    "stiffness moved by a factor 5 (4x its prior's 0.4 in logs)"]
