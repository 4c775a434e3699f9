"""The dataset writer: SPEC.md's format, round trips through pedloc's reader, atomicity."""

from __future__ import annotations

import csv
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

import pedloc
from pedloc.errors import ConfigError
from pedloc.frames import quat_to_matrix
from pedloc.io.csv_pick import POSE_COLUMNS
from pedloc.simulate import SimResult, simulate_dataset, simulate_picks
from pedloc.simulate import formats as formats_mod
from pedloc.simulate.writer import write_dataset

RTOL = 5e-9  # %.9g


def test_files_round_trip_through_the_reader(default_dataset: tuple[Path, SimResult]) -> None:
    """read_dataset / read_pick give back the simulated arrays to the CSV's precision."""
    path, result = default_dataset
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # dataset.toml holds no key pedloc does not know
        ds = pedloc.read_dataset(path)
    m = ds.config.model
    assert (m.stiffness, m.rest_length, tuple(m.fruit_in_sensor)) == (632.0, 0.08, (0.0, 0.0, 0.12))
    assert ds.config.signal.tension_threshold == 5.0
    assert ds.config.signal.force_sign == 1
    assert ds.config.robot.model == "ur5e"
    assert tuple(ds.config.robot.flange_to_sensor) == (0.0, 0.0, 0.0375, 0.0, 0.0, 0.0)
    assert [t.name for t in ds.trials] == [p.trial for p in result.picks]
    for trial, sim in zip(ds.trials[::10], result.picks[::10], strict=True):
        assert trial.outcome == sim.outcome
        assert trial.file == f"picks/{sim.trial}.csv"
        assert trial.probe_w is not None
        np.testing.assert_allclose(trial.probe_w, sim.probe_w, rtol=RTOL)
        pick = pedloc.read_pick(ds.pick_path(trial), ds.config)
        np.testing.assert_allclose(pick.stamp_s, sim.stamps_s, rtol=RTOL, atol=1e-15)
        np.testing.assert_allclose(pick.force_s, sim.force_s, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(pick.torque_s, sim.torque_s, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(pick.sensor2world_pos, sim.sensor2world_pos, rtol=RTOL)
        np.testing.assert_allclose(pick.sensor2world_rot, quat_to_matrix(sim.sensor2world_quat),
                                   atol=1e-8)


def test_layout_and_truth(default_dataset: tuple[Path, SimResult]) -> None:
    """The folder holds SPEC.md's files, truth.csv and simulation.toml, nothing else."""
    path, result = default_dataset
    assert sorted(p.name for p in path.iterdir()) == [
        ".pedloc-manifest.json", "dataset.toml", "picks", "simulation.toml", "trials.csv", "truth.csv"]
    assert len(list((path / "picks").iterdir())) == 105
    with (path / "picks" / "pick_001.csv").open() as fh:
        assert next(csv.reader(fh)) == list(POSE_COLUMNS)
    with (path / "trials.csv").open() as fh:
        assert next(csv.reader(fh)) == ["trial", "file", "outcome", "probe_x", "probe_y", "probe_z"]
    with (path / "truth.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["trial"] for r in rows] == [p.trial for p in result.picks]
    for row, sim in zip(rows[:5], result.picks[:5], strict=True):
        for axis, v in zip("xyz", sim.truth.r_o_w, strict=True):
            assert float(row[f"r_o_w_{axis}"]) == pytest.approx(v, rel=RTOL)
        assert float(row["stiffness_n_m"]) == pytest.approx(sim.truth.stiffness_n_m, rel=RTOL)
        assert float(row["grasp_stiffness_n_m"]) == pytest.approx(sim.truth.grasp_stiffness_n_m,
                                                                  rel=RTOL)
        assert row["stem_at_surface"] == "true"
    sim_toml = tomllib.loads((path / "simulation.toml").read_text())
    assert sim_toml["run"]["seed"] == 0
    assert sim_toml["run"]["n_failed"] == 35
    assert sim_toml["params"]["nominal_stiffness_n_m"] == 632.0


def test_ideal_truth_writes_inf_for_rigid(tmp_path: Path) -> None:
    """Rigid elements are written as inf and read back as such."""
    simulate_dataset(tmp_path / "d", n_success=1, n_failed=1, seed=0, ideal=True, progress=False)
    with (tmp_path / "d" / "truth.csv").open() as fh:
        row = next(csv.DictReader(fh))
    assert math.isinf(float(row["grasp_stiffness_n_m"]))
    assert math.isinf(float(row["branch_stiffness_n_m"]))
    params = tomllib.loads((tmp_path / "d" / "simulation.toml").read_text())["params"]
    assert params["branch_stiffness_n_m"] == [math.inf, math.inf]
    assert tomllib.loads((tmp_path / "d" / "simulation.toml").read_text())["run"]["ideal"] is True


def test_an_error_leaves_nothing_half_written(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure while writing removes the temporary folder; the target never appears."""
    calls = []

    def fail_second(pick: object, path: object) -> None:
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        real(pick, path)  # type: ignore[arg-type]

    real = formats_mod.write_pick_csv
    monkeypatch.setattr(formats_mod, "write_pick_csv", fail_second)
    with pytest.raises(OSError, match="No space left"):
        simulate_dataset(tmp_path / "out", n_success=2, n_failed=1, seed=0, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_existing_folder_needs_overwrite(tmp_path: Path) -> None:
    """An existing target is refused, or replaced whole with overwrite=True."""
    out = tmp_path / "ds"
    result = simulate_picks(n_success=1, n_failed=1, seed=0, progress=False)
    write_dataset(result, out)
    (out / "stale.txt").write_text("old")
    with pytest.raises(ConfigError, match=r"already exists \(use --overwrite to replace it\)"):
        write_dataset(result, out)
    with pytest.raises(ConfigError, match="already exists"):
        simulate_dataset(out, n_success=1, n_failed=0, progress=False)
    with pytest.raises(ConfigError, match=r"holds stale\.txt, which pedloc did not write"):
        write_dataset(result, out, overwrite=True)
    (out / "stale.txt").unlink()
    write_dataset(result, out, overwrite=True)
    assert (out / "dataset.toml").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a folder"):
        write_dataset(result, tmp_path / "file", overwrite=True)
