"""The pedloc command: fit on a pick, JSON keys, one-line errors, exit codes."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from pedloc.cli import main
from pedloc.io import read_dataset

from .conftest import EXAMPLES

SPEC_KEYS = {"x", "y", "z", "final_mse", "runtime_s", "n_samples", "iterations", "converged",
             "status"}


def _fit_json(capsys, pick, config, *extra):
    code = main(["fit", str(pick), "--config", str(config), "--json", *extra])
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_fit_paper_recovers_noiseless_pick(capsys, tiny_dataset):
    ds = read_dataset(tiny_dataset)
    for trial in ds.trials:
        code, rec = _fit_json(capsys, ds.pick_path(trial), tiny_dataset / "dataset.toml",
                              "--method", "paper")
        assert code == 0
        assert rec.keys() >= SPEC_KEYS
        assert rec["status"] == "ok"
        err = np.linalg.norm(np.array([rec["x"], rec["y"], rec["z"]]) - trial.probe_w)
        assert err < 1e-3, f"{trial.name}: {err * 1000:.3f} mm"
        assert rec["final_mse"] < 1e-3


def test_fit_prints_a_readable_summary(capsys, tiny_dataset):
    code = main(["fit", str(tiny_dataset / "picks" / "p0.csv"), "--config",
                 str(tiny_dataset / "dataset.toml"), "--method", "paper"])
    out = capsys.readouterr().out
    assert code == 0
    for word in ("r_O in {W}", "r_O in {S0}", "final MSE", "window", "iterations", "runtime",
                 "status"):
        assert word in out


@pytest.mark.parametrize("name", ["pick_002.csv", "pick_003.csv", "pick_008.csv"])
def test_fit_example_pose_picks(capsys, name):
    code, rec = _fit_json(capsys, EXAMPLES / "picks" / name, EXAMPLES / "dataset.toml",
                          "--method", "paper")
    assert code == 0
    assert rec["status"] == "ok"
    assert 100 < rec["n_samples"] < 2000


def _one_line_error(capsys, argv, code_expected=1):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == code_expected
    assert err.count("\n") == 0, err
    assert "Traceback" not in err
    return err


def test_fit_bad_inputs_one_line(capsys, tmp_path, tiny_dataset):
    cfg = str(tiny_dataset / "dataset.toml")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,fx\n0,1\n")
    err = _one_line_error(capsys, ["fit", str(bad), "--config", cfg])
    assert "bad.csv: missing columns" in err
    err = _one_line_error(capsys, ["fit", str(tmp_path / "none.csv"), "--config", cfg])
    assert "none.csv: no such file" in err
    err = _one_line_error(capsys, ["fit", str(bad), "--config", str(tmp_path / "x.toml")], 2)
    assert "x.toml: no such file" in err


def test_fit_threshold_not_reached_json(capsys, tmp_path, tiny_dataset):
    text = (tiny_dataset / "dataset.toml").read_text().replace("tension_threshold = 5.0",
                                                               "tension_threshold = 200.0")
    (tmp_path / "high.toml").write_text(text)
    code = main(["fit", str(tiny_dataset / "picks" / "p0.csv"), "--config",
                 str(tmp_path / "high.toml"), "--json"])
    captured = capsys.readouterr()
    assert code == 1
    rec = json.loads(captured.out)
    assert rec["status"] == "threshold_not_reached"
    assert rec["x"] is None


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "pedloc.cli", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.startswith("pedloc ")


def test_the_version_is_defined_once():
    """The build reads the version from the attribute pyproject.toml names; the package
    and the CLI report that same one."""
    import importlib
    import tomllib
    from pathlib import Path

    import pedloc

    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml")
                              .read_text(encoding="utf-8"))
    assert "version" not in pyproject["project"]
    assert pyproject["project"]["dynamic"] == ["version"]
    module, _, attr = pyproject["tool"]["setuptools"]["dynamic"]["version"]["attr"].rpartition(".")
    __version__ = getattr(importlib.import_module(module), attr)
    assert pedloc.__version__ == __version__
    out = subprocess.run([sys.executable, "-m", "pedloc.cli", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"pedloc {__version__}"


def test_fit_takes_the_rows_overrides_and_the_flags_over_them(capsys, tiny_dataset):
    """A row of trials.csv sets the pick's pull start, k and l over dataset.toml; a flag
    beats the row; `pedloc fit` and `evaluate_dataset` read the row alike."""
    from pedloc import localize, read_config
    from pedloc.evaluate import evaluate_dataset

    csv = tiny_dataset / "trials.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0] + ",pull_start,stiffness,rest_length",
                              lines[1] + ",0.3,500,0.07", lines[2] + ",,,"]) + "\n")
    ds = read_dataset(tiny_dataset)
    config = read_config(tiny_dataset / "dataset.toml")
    pick = ds.pick_path(ds.trials[0])
    row = localize(pick, config, method="paper", pull_start_s=0.3, stiffness=500.0,
                   rest_length=0.07)
    plain = localize(pick, config, method="paper")
    assert row.window.pull_start_given
    assert not plain.window.pull_start_given
    assert np.linalg.norm(row.position_w - plain.position_w) > 1e-3   # l moved it
    _, rec = _fit_json(capsys, pick, tiny_dataset / "dataset.toml", "--method", "paper")
    np.testing.assert_allclose([rec["x"], rec["y"], rec["z"]], row.position_w, atol=1e-9)
    _, flagged = _fit_json(capsys, pick, tiny_dataset / "dataset.toml", "--method", "paper",
                           "--rest-length", "0.08")
    beaten = localize(pick, config, method="paper", pull_start_s=0.3, stiffness=500.0,
                      rest_length=0.08)
    np.testing.assert_allclose([flagged["x"], flagged["y"], flagged["z"]], beaten.position_w,
                               atol=1e-9)
    evaluated = evaluate_dataset(ds, method="paper", progress=False).results[0].estimate
    assert evaluated is not None
    np.testing.assert_allclose(evaluated.position_w, row.position_w, atol=1e-9)


class _ClosedPipe:
    """A stdout whose reader went away after the first line (``pedloc ... | head -1``)."""

    def __init__(self) -> None:
        self.lines = 0

    def write(self, text: str) -> int:
        if self.lines >= 1:
            raise BrokenPipeError(32, "Broken pipe")
        self.lines += text.count("\n")
        return len(text)

    def flush(self) -> None:
        pass


def test_a_closed_pipe_ends_the_command_quietly(capsys, monkeypatch):
    """`pedloc replay --json | head -1`: exit 141 as a SIGPIPE'd tool does, no traceback."""
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    code = main(["replay", str(EXAMPLES / "picks" / "pick_003.csv"), "--config",
                 str(EXAMPLES / "dataset.toml"), "--json"])
    assert code == 141
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(("change", "flags", "match"), [
    ("tension_threshold = 5.0", (), r"\[signal\] tension_threshold: expected a number"),
    ("stiffness = 632.0", (), r"\[model\] stiffness: missing \(required\)"),
    (None, ("--stiffness", "-5"), r"--stiffness: expected a number"),
])
def test_fit_json_prints_one_object_for_a_bad_config(capsys, tmp_path, tiny_dataset,
                                                     change, flags, match):
    """A script reading `fit --json` gets its object, with the status, for a bad
    dataset.toml or option too (exit 2, the one-line error on stderr)."""
    text = (tiny_dataset / "dataset.toml").read_text()
    if change is not None:
        assert change in text
        text = text.replace(change, 'tension_threshold = "5"' if "tension" in change else "")
    (tmp_path / "bad.toml").write_text(text)
    code = main(["fit", str(tiny_dataset / "picks" / "p0.csv"), "--config",
                 str(tmp_path / "bad.toml"), "--json", *flags])
    captured = capsys.readouterr()
    assert code == 2
    rec = json.loads(captured.out)
    assert rec.keys() >= SPEC_KEYS
    assert rec["status"] == "bad_config"
    assert rec["x"] is None
    assert re.search(match, rec["message"])
    assert captured.err.count("\n") == 1
    assert re.search(match, captured.err)


def test_fit_takes_its_row_even_when_another_row_of_trials_csv_is_bad(capsys, tiny_dataset):
    """A NaN probe on another row made `fit` drop this pick's pull_start silently (the
    strict read of trials.csv failed as a whole), so fit and evaluate disagreed."""
    csv = tiny_dataset / "trials.csv"
    lines = csv.read_text().splitlines()
    first = lines[1].split(",")
    first[3] = "nan"
    csv.write_text("\n".join([lines[0] + ",pull_start", ",".join(first) + ",",
                              lines[2] + ",0.3", *(line + "," for line in lines[3:])]) + "\n")
    pick = tiny_dataset / lines[2].split(",")[1]
    _, rec = _fit_json(capsys, pick, tiny_dataset / "dataset.toml", "--method", "paper")
    assert rec["window"]["pull_start_given"] is True
    assert rec["window"]["start_s"] == pytest.approx(0.3, abs=0.01)


def test_fit_says_when_its_own_row_of_trials_csv_is_bad(capsys, tiny_dataset):
    csv = tiny_dataset / "trials.csv"
    lines = csv.read_text().splitlines()
    first = lines[1].split(",")
    first[3] = "nan"
    csv.write_text("\n".join([lines[0] + ",pull_start", ",".join(first) + ",0.3",
                              *(line + "," for line in lines[2:])]) + "\n")
    code = main(["fit", str(tiny_dataset / first[1]), "--config",
                 str(tiny_dataset / "dataset.toml"), "--json", "--method", "paper"])
    captured = capsys.readouterr()
    assert code == 0
    assert json.loads(captured.out)["window"]["pull_start_given"] is False
    assert captured.err == (f"pedloc: warning: {csv}: row 2: column probe_x: expected a finite "
                            "number, found 'nan': the row's pull_start, stiffness and "
                            "rest_length are not used\n")


@pytest.mark.parametrize("command", ["fit", "inspect"])
@pytest.mark.parametrize("value", ["nan", "inf"])
def test_a_pull_start_that_is_not_finite_is_a_usage_error(capsys, tiny_dataset, command, value):
    """It was taken to the window and came back as the pick's `no_still_segment`."""
    with pytest.raises(SystemExit) as exc:
        main([command, str(tiny_dataset / "picks" / "p0.csv"), "--config",
              str(tiny_dataset / "dataset.toml"), "--pull-start", value,
              *(["--no-figure"] if command == "inspect" else [])])
    assert exc.value.code == 2
    assert (f"argument --pull-start: expected a finite number, got '{value}'"
            in capsys.readouterr().err)


def test_fit_with_a_config_elsewhere_takes_the_picks_row_from_its_dataset(
        capsys, tmp_path, tiny_dataset):
    """`fit --config calibrated.toml` (a config written outside the dataset) used no row
    of the dataset's trials.csv, so it disagreed with `evaluate --config` on every pick
    whose row gives pull_start, stiffness or rest_length."""
    csv = tiny_dataset / "trials.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0] + ",pull_start", lines[1] + ",0.3",
                              *(line + "," for line in lines[2:])]) + "\n")
    elsewhere = tmp_path / "elsewhere" / "calibrated.toml"
    elsewhere.parent.mkdir()
    elsewhere.write_text((tiny_dataset / "dataset.toml").read_text())
    pick = tiny_dataset / lines[1].split(",")[1]
    _, rec = _fit_json(capsys, pick, elsewhere, "--method", "paper")
    _, beside = _fit_json(capsys, pick, tiny_dataset / "dataset.toml", "--method", "paper")
    assert rec["window"]["pull_start_given"] is True
    assert rec["x"] == beside["x"]


@pytest.mark.parametrize("option", ["--wrench-topic", "--pose-topic", "--tf-child"])
def test_an_empty_topic_or_frame_name_is_a_usage_error(capsys, option):
    """`--wrench-topic ""` (an unset shell variable) was taken as the topic named "" and
    reported as "topic : not in the bag"; it is refused as [ros] refuses it in dataset.toml."""
    pick = EXAMPLES / "picks" / "pick_004.bag"
    with pytest.raises(SystemExit) as info:
        main(["fit", str(pick), "--config", str(EXAMPLES / "dataset.toml"), option, " "])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == f"pedloc fit: error: argument {option}: expected a topic or frame name, got ' '"
