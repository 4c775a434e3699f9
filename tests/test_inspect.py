"""pedloc inspect: the report and its figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pedloc.cli import main
from pedloc.config import read_config
from pedloc.inspect import describe_pick, format_report

from .conftest import EXAMPLES


def test_inspect_csv_pick(tmp_path, capsys):
    fig = tmp_path / "f.png"
    code = main(["inspect", str(EXAMPLES / "picks" / "pick_003.csv"), "--config",
                 str(EXAMPLES / "dataset.toml"), "--figure", str(fig)])
    out = capsys.readouterr().out
    assert code == 0
    for word in ("form      csv", "wrench", "pose", "peak |F|", "window    t =", "r_a0"):
        assert word in out
    assert fig.stat().st_size > 10_000


def test_inspect_reports_missing_window(tmp_path, tiny_dataset):
    cfg_text = (tiny_dataset / "dataset.toml").read_text().replace("tension_threshold = 5.0",
                                                                   "tension_threshold = 200.0")
    (tmp_path / "d.toml").write_text(cfg_text)
    report = describe_pick(tiny_dataset / "picks" / "p0.csv", read_config(tmp_path / "d.toml"))
    assert report.window is None
    assert report.window_status == "threshold_not_reached"
    assert "window    none: threshold_not_reached" in format_report(report)


def test_inspect_describes_every_example_kind(capsys):
    from pedloc.io import read_dataset

    ds = read_dataset(EXAMPLES)
    forms = set()
    for trial in ds.trials:
        report = describe_pick(ds.pick_path(trial), ds.config)
        text = format_report(report)
        assert report.window is not None, trial.name
        assert "window    t =" in text
        forms.add(report.form)
        kinds = {s.kind for s in report.pick.streams}
        if report.form != "csv":
            assert "geometry_msgs/msg/WrenchStamped" in kinds
            assert kinds & {"geometry_msgs/msg/TransformStamped", "geometry_msgs/msg/PoseStamped",
                            "sensor_msgs/msg/JointState"}
            assert " Hz " in text
    assert forms == {"csv", "ros2 bag", "ros1 bag"}


def test_the_default_figure_is_named_after_the_pick_also_when_it_is_the_working_folder(
        tmp_path, monkeypatch):
    """`pedloc inspect .` inside a bag folder names the figure after that folder, not a
    hidden `.inspect.png`."""
    from pedloc.inspect import figure_path

    bag = tmp_path / "pick_001"
    bag.mkdir()
    monkeypatch.chdir(bag)
    assert figure_path(None, ".") == Path("pick_001.inspect.png")
    (bag / "sub").mkdir()
    monkeypatch.chdir(bag / "sub")
    assert figure_path(None, "..") == Path("pick_001.inspect.png")


def test_a_figure_under_a_file_is_refused_as_such(tmp_path):
    from pedloc.errors import ConfigError
    from pedloc.inspect import figure_path

    (tmp_path / "notes.txt").write_text("keep")
    with pytest.raises(ConfigError, match=r"^--figure .*: .*notes\.txt is not a folder$"):
        figure_path(str(tmp_path / "notes.txt" / "f.png"), "pick.csv")
    with pytest.raises(ConfigError, match=r"^--figure .*: folder .*nowhere does not exist$"):
        figure_path(str(tmp_path / "nowhere" / "f.png"), "pick.csv")


@pytest.mark.parametrize("threshold", [5.0, 200.0])
def test_the_figure_shows_the_threshold_the_window_ends_at(tmp_path, tiny_dataset, monkeypatch,
                                                           threshold):
    """The window ends where |F| first reaches the threshold; without the threshold drawn
    a reader cannot see why it ends there (or why there is no window)."""
    from pedloc.inspect import plot_pick

    from . import figure_checks

    cfg_text = (tiny_dataset / "dataset.toml").read_text().replace(
        "tension_threshold = 5.0", f"tension_threshold = {threshold}")
    (tmp_path / "d.toml").write_text(cfg_text)
    report = describe_pick(tiny_dataset / "picks" / "p0.csv", read_config(tmp_path / "d.toml"))
    assert (report.window is None) == (threshold > 100)
    with figure_checks.capture(monkeypatch) as figures:
        plot_pick(report, tmp_path / "f.png")
    fig = figures[0]
    force_axes = fig.axes[0]
    lines = [line for line in force_axes.get_lines()
             if str(line.get_label()).startswith("tension")]
    assert [line.get_label() for line in lines] == [f"tension threshold {threshold:g} N"]
    assert np.asarray(lines[0].get_ydata()).tolist() == [threshold, threshold]
    assert figure_checks.problems(fig) == []
