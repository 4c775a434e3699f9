"""``pedloc evaluate``: the table on stdout, one line per bad pick, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pedloc.cli import main

from .conftest import BROKEN_STATUS


def test_evaluate_prints_table_i_and_writes_the_folder(capsys, good_dataset, tmp_path):
    out = tmp_path / "results"
    assert main(["evaluate", str(good_dataset), "--out", str(out), "--method", "paper",
                 "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "Table I" in captured.out
    assert "Localization error [cm]" in captured.out
    assert "Student t-tests" in captured.out
    assert captured.err == ""
    assert {p.name for p in out.iterdir()} == {"estimates.csv", "summary.json",
                                               ".pedloc-manifest.json"}
    assert json.loads((out / "summary.json").read_text())["n_trials"] == 3


def test_bad_picks_are_one_line_each_and_exit_zero(capsys, broken_dataset, tmp_path):
    out = tmp_path / "results"
    assert main(["evaluate", str(broken_dataset), "--out", str(out), "--no-figures"]) == 0
    err = capsys.readouterr().err.splitlines()
    bad = [n for n, s in BROKEN_STATUS.items() if s != "ok"]
    assert len(err) == len(bad)
    for line, name in zip(err, bad, strict=True):
        assert line.startswith(f"pedloc: warning: {name}: {BROKEN_STATUS[name]}: ")


def test_topic_overrides_are_accepted(good_dataset, tmp_path):
    assert main(["evaluate", str(good_dataset), "--out", str(tmp_path / "r"), "--no-figures",
                 "--wrench-topic", "/ft", "--pose-topic", "/pose"]) == 0


@pytest.mark.parametrize(("break_it", "code", "message"), [
    (lambda root: (root / "trials.csv").unlink(), 1, "trials.csv: no such file"),
    (lambda root: (root / "dataset.toml").write_text("[model\n"), 2, "dataset.toml"),
    (lambda root: (root / "trials.csv").write_text("trial,file\nx,y\n"), 1,
     "missing columns outcome"),
    (lambda root: (root / "trials.csv").write_text(
        "trial,file,outcome,probe_x,probe_y,probe_z\n"), 1,
     "trials.csv: no trials (a header and no rows)"),
])
def test_unusable_dataset_exits_non_zero_with_one_line(capsys, good_dataset, tmp_path,
                                                       break_it, code, message):
    break_it(good_dataset)
    out = tmp_path / "results"
    assert main(["evaluate", str(good_dataset), "--out", str(out)]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("pedloc: error: ")
    assert message in err[0]
    assert not out.exists()


def test_missing_dataset_folder(capsys, tmp_path):
    assert main(["evaluate", str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 1
    assert "not a dataset folder" in capsys.readouterr().err


def test_refuses_to_replace_a_foreign_folder_before_working(capsys, good_dataset, tmp_path):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    assert main(["evaluate", str(good_dataset), "--out", str(foreign)]) == 2
    assert "refusing to replace it" in capsys.readouterr().err
    assert (foreign / "notes.txt").read_text() == "keep"


def test_unknown_method_is_a_usage_error(capsys, good_dataset, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(good_dataset), "--out", str(tmp_path / "r"), "--method", "nope"])
    assert exc.value.code == 2


def test_stream_figure_is_part_of_the_output_so_a_rerun_replaces_it(
        capsys, good_dataset, tmp_path, monkeypatch):
    """`--stream` drew stream_stop.png into DIR after its manifest was written, so the
    next `evaluate --out DIR` refused DIR as holding a file pedloc did not write."""
    import pedloc.evaluate.stream as stream

    drawn = []

    def quick_figure(dataset, path, *, method):  # the real one sweeps R and the threshold
        drawn.append(path)
        Path(path).write_bytes(b"\x89PNG stand-in")
        return Path(path)

    monkeypatch.setattr(stream, "stream_figure", quick_figure)
    out = tmp_path / "results"
    for _ in range(2):
        assert main(["evaluate", str(good_dataset), "--out", str(out), "--stream",
                     "--method", "paper", "--no-progress"]) == 0
    capsys.readouterr()
    assert len(drawn) == 2
    manifest = json.loads((out / ".pedloc-manifest.json").read_text())
    assert "stream_stop.png" in manifest["files"]
    assert "stream_stop.png" in json.loads((out / "summary.json").read_text())["figures"]


def test_an_output_never_replaces_a_simulated_dataset(capsys, good_dataset, tmp_path):
    """A dataset pedloc simulated is pedloc's own output by its manifest, and
    `evaluate --out` (or replay's) replaced it, the dataset gone; only `simulate
    --overwrite` may."""
    from pedloc.simulate import simulate_dataset

    sim = tmp_path / "sim"
    simulate_dataset(sim, n_success=1, n_failed=0, seed=0, progress=False)
    before = sorted(p.relative_to(sim) for p in sim.rglob("*"))
    assert main(["evaluate", str(good_dataset), "--out", str(sim), "--no-figures"]) == 2
    assert capsys.readouterr().err == (f"pedloc: error: --out {sim}: is a dataset (pedloc "
                                       "simulate wrote it); refusing to replace it: choose "
                                       "another --out\n")
    pick = next((good_dataset / "picks").iterdir())
    assert main(["replay", str(pick), "--config", str(good_dataset / "dataset.toml"),
                 "--out", str(sim)]) == 2
    assert "is a dataset" in capsys.readouterr().err
    assert sorted(p.relative_to(sim) for p in sim.rglob("*")) == before
    assert main(["simulate", "--out", str(sim), "--overwrite", "--success", "1", "--failed",
                 "0", "--seed", "1", "--no-progress"]) == 0


def test_stream_refuses_a_stop_radius_with_the_papers_method(capsys, good_dataset, tmp_path):
    out = tmp_path / "r"
    assert main(["evaluate", str(good_dataset), "--out", str(out), "--stream", "--method",
                 "paper", "--stop-radius-cm", "5", "--no-figures"]) == 2
    assert "--stop-radius-cm: the paper's method gives no running estimate" in (
        capsys.readouterr().err)
    assert not out.exists()
