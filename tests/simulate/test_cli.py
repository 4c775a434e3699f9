"""``pedloc simulate``: options, exit codes, the documented defaults."""

from __future__ import annotations

import argparse
import re
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest

import pedloc.simulate.params as params_mod
from pedloc.simulate import DEFAULTS, SimParams
from pedloc.simulate.cli import add_arguments, params_from_args, run
from pedloc.simulate.params import option_name

from ..conftest import REPO_ROOT


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pedloc simulate")
    add_arguments(parser)
    return parser


def test_every_parameter_is_an_option_and_documented() -> None:
    """One option per SimParams field, each in the module docstring's table of defaults."""
    parser = _parser()
    usage = parser.format_usage()                 # every option, none abbreviated
    doc = params_mod.__doc__ or ""
    for f in fields(SimParams):
        flag = f"--{option_name(f.name)}"
        assert re.search(rf"{flag}(?![\w-])", usage), f"{flag} is not an option"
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
    (["--success", "1", "--failed", "0", "--palm-azimuth-deg", "0", "inf"],
     "--palm-azimuth-deg: expected finite numbers, found 0 inf (inf means rigid only for the "
     "branch, grasp and slip options)"),
    (["--tree-x-m", "0.5", "inf"], "--tree-x-m: expected finite numbers, found 0.5 inf (inf "
     "means rigid only for the branch, grasp and slip options)"),
    (["--nominal-rest-length-m", "0.6"], "--nominal-rest-length-m: expected a number from "
     "0.005 to 0.5 m, found 0.6"),
    (["--nominal-fruit-in-sensor-m", "0", "0", "0.6"], "--nominal-fruit-in-sensor-m: expected a "
     "point within 0.5 m of the sensor, found [0.0, 0.0, 0.6] (0.6 m away)"),
    (["--pull-distance-m", "inf"], "--pull-distance-m: expected finite numbers, found inf "
     "(inf means rigid only for the branch, grasp and slip options)"),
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


def test_demo_with_the_paper_proxy_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """``pedloc demo --preset paper_proxy`` simulates on the preset (its parameters in the
    dataset's simulation.toml) and prints the paper comparison."""
    import pedloc.demo
    from pedloc.cli import main
    from pedloc.simulate.params import PRESETS

    real = pedloc.demo.run_demo

    def small(out_dir: str, **kw: Any) -> object:
        return real(out_dir, n_success=3, n_failed=2, figures=False, **kw)

    monkeypatch.setattr(pedloc.demo, "run_demo", small)
    out = tmp_path / "demo"
    assert main(["demo", "--preset", "paper_proxy", "--no-progress", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "preset paper_proxy" in text
    assert "Table I, ours (paper) vs the paper" in text
    written = tomllib.loads((out / "dataset" / "simulation.toml").read_text())["params"]
    for name, value in PRESETS["paper_proxy"].items():
        assert written[name] == (list(value) if isinstance(value, tuple) else value), name
    assert len(list((out / "dataset" / "picks").iterdir())) == 5


def _readme_orchard_options() -> set[str]:
    """The options of the README's ``--preset orchard`` table, as SimParams fields."""
    readme = (REPO_ROOT / "README.md").read_text()
    table = readme.split("| option | orchard | source (PHYSICS.md) |", 1)[1].split("\n\n", 1)[0]
    names: set[str] = set()
    for row in table.splitlines()[2:]:
        first = row.split("|")[1]
        names |= {flag.strip("`- ").replace("-", "_") for flag in first.split(",")}
    return names


def test_orchard_preset_sets_every_option_of_its_readme_table() -> None:
    """Each option the README lists for --preset orchard is in PRESETS["orchard"] and the
    preset's parameters carry its value, away from the reference default (so the effect
    is on); and the preset maps nothing the table leaves out."""
    from pedloc.simulate.params import PRESETS, preset_params

    listed = _readme_orchard_options()
    assert len(listed) >= 16
    assert listed == set(PRESETS["orchard"])
    params = preset_params("orchard")
    for name in listed:
        value = PRESETS["orchard"][name]
        assert getattr(params, name) == value, name
        if name != "fruit_radius_m":  # listed for its source; the reference's range already
            assert value != DEFAULTS[name].default, name
    # every real-tree effect (off in the reference dataset) is on
    for name in ("cavity_angle_deg", "stem_length_m", "stem_stiffness_n_m",
                 "node_bending_nm_rad", "node_friction_nm", "cavity_bending_nm_rad",
                 "cavity_friction_nm", "branch_stiffness_across_n_m",
                 "branch_stiffness_along_n_m", "stick_slip_slide_m", "stick_slip_step_n"):
        assert max(getattr(params, name)) > 0 == max(DEFAULTS[name].default), name
    assert params.grasp_offset_m > 0 == DEFAULTS["grasp_offset_m"].default
    assert params.sensor_crosstalk > 0 == DEFAULTS["sensor_crosstalk"].default


def test_options_beside_a_preset_override_it() -> None:
    """--preset orchard with --cavity-angle-deg and --sensor-crosstalk given: those two
    take the command line's values, every other preset entry stays."""
    from pedloc.simulate.params import PRESETS

    args = _parser().parse_args(["--out", "x", "--preset", "orchard", "--cavity-angle-deg",
                                 "5", "10", "--sensor-crosstalk", "0", "--fruit-mass-kg",
                                 "0.1", "0.2"])
    p = params_from_args(args)
    assert p.cavity_angle_deg == (5.0, 10.0)
    assert p.sensor_crosstalk == 0.0
    assert p.fruit_mass_kg == (0.1, 0.2)
    for name, value in PRESETS["orchard"].items():
        if name not in ("cavity_angle_deg", "sensor_crosstalk"):
            assert getattr(p, name) == value, name
