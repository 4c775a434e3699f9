"""``pedloc simulate``: options, exit codes, the documented defaults."""

from __future__ import annotations

import argparse
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

import pedloc.simulate.params as params_mod
from pedloc.simulate import DEFAULTS, SimParams
from pedloc.simulate.cli import add_arguments, params_from_args, run
from pedloc.simulate.params import option_name


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pedloc simulate")
    add_arguments(parser)
    return parser


def test_every_parameter_is_an_option_and_documented() -> None:
    """One option per SimParams field, each in the module docstring's table of defaults."""
    parser = _parser()
    flags = {a for action in parser._actions for a in action.option_strings}
    doc = params_mod.__doc__ or ""
    for f in fields(SimParams):
        assert f"--{option_name(f.name)}" in flags
        assert f.name in doc, f"{f.name} missing from the defaults table"
        assert DEFAULTS[f.name].default == f.default
    args = parser.parse_args(["--out", "x"])
    assert params_from_args(args) == SimParams()


def test_options_override_defaults() -> None:
    """Ranges take LO HI, inf makes an element rigid, booleans have --no- forms."""
    args = _parser().parse_args([
        "--out", "x", "--branch-stiffness-n-m", "inf", "inf", "--no-stem-at-surface",
        "--nominal-stiffness-n-m", "700", "--nominal-fruit-in-sensor-m", "0", "0.01", "0.13"])
    p = params_from_args(args)
    assert p.branch_stiffness_n_m == (float("inf"), float("inf"))
    assert p.stem_at_surface is False
    assert p.nominal_stiffness_n_m == 700.0
    assert p.nominal_fruit_in_sensor_m == (0.0, 0.01, 0.13)


def test_run_writes_a_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The pedloc command's simulate sub-command writes the folder and says so on one line."""
    from pedloc.cli import main

    out = tmp_path / "ds"
    code = main(["simulate", "--out", str(out), "--success", "2", "--failed", "1", "--seed", "3",
                 "--no-progress", "--nominal-rest-length-m", "0.085"])
    assert code == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("wrote 3 picks (2 success, 1 failed, seed 3) to ")
    toml = tomllib.loads((out / "dataset.toml").read_text())
    assert toml["model"]["rest_length"] == 0.085
    assert len(list((out / "picks").iterdir())) == 3


def test_ideal_flag(tmp_path: Path) -> None:
    """--ideal writes an ideal dataset."""
    args = _parser().parse_args(["--out", str(tmp_path / "i"), "--ideal", "--success", "1",
                                 "--failed", "0", "--no-progress"])
    assert run(args) == 0
    assert tomllib.loads((tmp_path / "i" / "simulation.toml").read_text())["run"]["ideal"] is True


@pytest.mark.parametrize(("argv", "message"), [
    (["--fruit-mass-kg", "0.3", "0.2"], "--fruit-mass-kg: low 0.3 is above high 0.2"),
    (["--success", "-2"], "--success: expected a non-negative integer, found -2"),
])
def test_bad_options_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    """A bad option is one line on stderr and exit status 2; nothing is written."""
    from pedloc.cli import main

    code = main(["simulate", "--out", str(tmp_path / "x"), "--no-progress", *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err == f"pedloc: error: {message}"
    assert not (tmp_path / "x").exists()


def test_unwritable_target_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A folder that cannot be created is refused before any work (one line, exit 2)."""
    from pedloc.cli import main

    (tmp_path / "file").write_text("x")
    assert main(["simulate", "--out", str(tmp_path / "file" / "sub"), "--success", "1",
                 "--failed", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pedloc: error: --out ")
    assert "cannot write there" in err
