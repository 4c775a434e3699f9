"""``[calibration]`` in dataset.toml, the wrench correction's place in the window, and
``pedloc calibrate`` / ``evaluate --cv`` on small simulated datasets with known errors."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pedloc.api import window_for
from pedloc.config import config_from_mapping, read_config
from pedloc.errors import ConfigError
from pedloc.io import read_dataset, read_pick
from pedloc.simulate.generate import simulate_dataset
from pedloc.simulate.params import SimParams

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
