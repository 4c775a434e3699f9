"""Evaluating datasets: every pick once, one batch fit, bad picks isolated, atomic output."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import pedloc.plots
from pedloc.errors import ConfigError, DataError
from pedloc.evaluate import ESTIMATE_COLUMNS, evaluate_dataset, write_evaluation
from pedloc.solvers import METHODS
from pedloc.solvers.paper import PaperMethod

from ..conftest import EXAMPLES
from .conftest import BROKEN_STATUS

SPEC_COLUMNS = ["trial", "outcome", "method", "x", "y", "z", "final_mse", "loc_err_cm",
                "orient_err_deg", "runtime_s", "n_samples", "iterations", "converged", "status"]
FIT_COLUMNS = ["x", "y", "z", "final_mse", "loc_err_cm", "orient_err_deg", "runtime_s",
               "iterations", "converged", "radius95_cm", "quality", "restarts"]
POSE_CSV_PICKS = ("pick_002", "pick_003", "pick_008")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _leftovers(parent: Path, name: str) -> list[Path]:
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


def test_example_dataset_end_to_end(tmp_path):
    ev = evaluate_dataset(EXAMPLES, method="paper", progress=False)
    assert [r.trial.name for r in ev.results] == [f"pick_{i:03d}" for i in range(1, 10)]
    by_name = {r.trial.name: r for r in ev.results}
    for name in POSE_CSV_PICKS:
        assert by_name[name].status == "ok", by_name[name].message
    assert all(r.status == "ok" for r in ev.results), [r.message for r in ev.results]

    out = write_evaluation(ev, tmp_path / "eval")
    rows = _rows(out / "estimates.csv")
    assert list(rows[0])[: len(SPEC_COLUMNS)] == SPEC_COLUMNS
    assert list(rows[0]) == list(ESTIMATE_COLUMNS)
    assert [r["trial"] for r in rows] == [t.name for t in ev.dataset.trials]
    for row in rows:
        if row["status"] != "ok":
            assert all(row[c] == "" for c in FIT_COLUMNS)
            continue
        assert row["method"] == "paper"
        assert row["converged"] in ("true", "false")
        assert int(row["n_samples"]) > 10
        assert float(row["loc_err_cm"]) < 20.0
        assert 0.0 <= float(row["orient_err_deg"]) <= 180.0
        assert float(row["window_end_s"]) > float(row["window_start_s"])
        assert row["radius95_cm"] == ""
        assert row["quality"] == ""

    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "paper"
    assert summary["n_trials"] == 9
    assert sum(summary["status_counts"].values()) == 9
    assert summary["paper"]["success"]["loc_err_cm"]["median"] == 3.8
    assert {"optimization_path.png", "attachment_points.png", "error_vs_mse.png",
            "runtimes.png"} <= set(summary["figures"])
    assert summary["example_trial"] in by_name


def test_summary_matches_the_estimates(tmp_path):
    from scipy import stats

    ev = evaluate_dataset(EXAMPLES, method="paper", progress=False)
    out = write_evaluation(ev, tmp_path / "eval", figures=False)
    rows = [r for r in _rows(out / "estimates.csv") if r["status"] == "ok"]
    summary = json.loads((out / "summary.json").read_text())
    for outcome in ("success", "failed"):
        mine = [r for r in rows if r["outcome"] == outcome]
        for metric in ("final_mse", "loc_err_cm", "orient_err_deg", "runtime_s"):
            v = np.array([float(r[metric]) for r in mine])
            got = summary[outcome][metric]
            q1, q3 = np.percentile(v, [25, 75])
            assert got["n"] == v.size
            assert got["median"] == pytest.approx(np.median(v), rel=1e-12)
            assert got["iqr"] == pytest.approx(q3 - q1, rel=1e-12)
            assert got["mean"] == pytest.approx(v.mean(), rel=1e-12)
            assert got["std"] == pytest.approx(v.std(ddof=1), rel=1e-12)
    for metric in ("loc_err_cm", "final_mse"):
        a = [float(r[metric]) for r in rows if r["outcome"] == "success"]
        b = [float(r[metric]) for r in rows if r["outcome"] == "failed"]
        ref = stats.ttest_ind(a, b, equal_var=True)
        assert summary["t_tests"][metric]["t"] == pytest.approx(ref.statistic, rel=1e-12)
        assert summary["t_tests"][metric]["p"] == pytest.approx(ref.pvalue, rel=1e-12)


def test_noiseless_picks_are_recovered_and_scored(good_dataset):
    ev = evaluate_dataset(good_dataset, method="paper", progress=False)
    assert [r.status for r in ev.results] == ["ok", "ok", "ok"]
    for r in ev.results:
        # a scored result holds its estimate and both errors
        assert r.loc_err_cm is not None
        assert r.orient_err_deg is not None
        assert r.estimate is not None
        assert r.trial.probe_w is not None
        assert r.loc_err_cm < 0.1  # 1 mm
        assert r.orient_err_deg < 1.0
        probe, est = r.trial.probe_w, r.estimate
        assert r.loc_err_cm == pytest.approx(np.linalg.norm(est.position_w - probe) * 100)


def test_ideal_simulated_dataset_is_recovered_to_a_millimetre(tmp_path):
    from pedloc.simulate import simulate_dataset

    simulate_dataset(tmp_path / "sim", n_success=4, n_failed=2, seed=7, ideal=True,
                     progress=False)
    ev = evaluate_dataset(tmp_path / "sim", method="paper", progress=False)
    assert len(ev.results) == 6
    assert [r.outcome for r in ev.results].count("failed") == 2
    for r in ev.results:
        assert r.status == "ok", r.message
        assert r.loc_err_cm is not None
        assert r.loc_err_cm < 0.1, f"{r.trial.name}: {r.loc_err_cm:.3f} cm"


def test_broken_picks_get_their_status_and_the_rest_still_run(broken_dataset, tmp_path):
    seen = []
    ev = evaluate_dataset(broken_dataset, method="paper", progress=False,
                          on_problem=lambda r: seen.append(r.trial.name))
    status = {r.trial.name: r.status for r in ev.results}
    assert status == BROKEN_STATUS
    assert seen == [n for n, s in BROKEN_STATUS.items() if s != "ok"]
    for r in ev.results:
        assert "\n" not in r.message
        if r.status != "ok":
            assert r.message
            assert r.estimate is None
    unprobed = next(r for r in ev.results if r.trial.name == "unprobed")
    assert unprobed.ok
    assert not unprobed.scored
    assert unprobed.loc_err_cm is None

    out = write_evaluation(ev, tmp_path / "eval")
    rows = {r["trial"]: r for r in _rows(out / "estimates.csv")}
    assert list(rows) == list(BROKEN_STATUS)
    for name, row in rows.items():
        assert row["status"] == BROKEN_STATUS[name]
        if BROKEN_STATUS[name] != "ok":
            assert all(row[c] == "" for c in FIT_COLUMNS)
            assert row["method"] == "paper"
            assert row["message"]
    assert rows["unprobed"]["x"]
    assert rows["unprobed"]["loc_err_cm"] == ""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status_counts"] == {"ok": 3, "unreadable": 2, "missing_stream": 1,
                                        "no_still_segment": 1, "outside_dataset": 1,
                                        "threshold_not_reached": 1}
    assert summary["success"]["localised"] == 2
    assert summary["success"]["scored"] == 1
    # one value per outcome: no spread and no t-test
    assert summary["success"]["loc_err_cm"]["std"] is None
    assert summary["t_tests"]["loc_err_cm"]["p"] is None


def test_all_windows_go_through_one_batch(monkeypatch, good_dataset):
    calls = []
    original = PaperMethod.fit_batch

    def spy(self, windows, stems, **options):
        calls.append(len(windows))
        return original(self, windows, stems, **options)

    monkeypatch.setattr(PaperMethod, "fit_batch", spy)
    evaluate_dataset(good_dataset, method="paper", progress=False)
    assert calls == [3]


def test_a_failing_batch_is_refitted_pick_by_pick(monkeypatch, good_dataset):
    original = PaperMethod.fit

    def boom(self, windows, stems, **options):
        raise RuntimeError("batch path broken")

    def fit(self, window, stem, **options):
        if window.n_samples == bad_n:
            raise FloatingPointError("diverged")
        return original(self, window, stem, **options)

    first = evaluate_dataset(good_dataset, method="paper", progress=False)
    assert first.results[1].window is not None
    bad_n = first.results[1].window.n_samples
    monkeypatch.setattr(PaperMethod, "fit_batch", boom)
    monkeypatch.setattr(PaperMethod, "fit", fit)
    ev = evaluate_dataset(good_dataset, method="paper", progress=False)
    assert [r.status for r in ev.results] == ["ok", "fit_failed", "ok"]
    assert "FloatingPointError: diverged" in ev.results[1].message
    assert ev.results[1].window is not None


def test_unusable_dataset_raises():
    with pytest.raises(DataError, match="not a dataset folder"):
        evaluate_dataset("/nonexistent/dataset")


def test_unknown_method_raises(good_dataset):
    with pytest.raises(ConfigError, match="unknown method 'nope'"):
        evaluate_dataset(good_dataset, method="nope")


def test_interrupted_fit_leaves_nothing(monkeypatch, good_dataset, tmp_path):
    from pedloc.cli import main

    original = PaperMethod.fit
    calls = []

    def fit(self, window, stem, **options):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(self, window, stem, **options)

    monkeypatch.setattr(PaperMethod, "fit", fit)
    out = tmp_path / "results"
    assert main(["evaluate", str(good_dataset), "--out", str(out), "--method", "paper",
                 "--no-progress"]) == 130
    assert not out.exists()
    assert _leftovers(tmp_path, "results") == []


def test_interrupted_write_keeps_the_previous_output(monkeypatch, good_dataset, tmp_path):
    ev = evaluate_dataset(good_dataset, method="paper", progress=False)
    out = write_evaluation(ev, tmp_path / "results", figures=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(evaluation, folder, **_):
        (Path(folder) / "attachment_points.png").write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(pedloc.plots, "write_figures", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_evaluation(ev, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _leftovers(tmp_path, "results") == []


def test_output_replaces_an_earlier_evaluation_only(good_dataset, tmp_path):
    ev = evaluate_dataset(good_dataset, method="paper", progress=False)
    out = tmp_path / "results"
    write_evaluation(ev, out, figures=False)
    write_evaluation(ev, out, figures=False)  # pedloc's own output is replaced
    assert (out / "estimates.csv").is_file()
    assert _leftovers(tmp_path, "results") == []
    (out / "stale.txt").write_text("from an earlier run")  # but not beside a user's file
    with pytest.raises(ConfigError, match=r"holds stale\.txt, which pedloc did not write"):
        write_evaluation(ev, out, figures=False)
    assert (out / "stale.txt").exists()

    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(ConfigError, match="is not a pedloc output"):
        write_evaluation(ev, precious, figures=False)
    assert (precious / "thesis.tex").read_text() == "do not delete"
    with pytest.raises(ConfigError, match="would replace"):
        write_evaluation(ev, good_dataset.parent, figures=False)
    (tmp_path / "a_file").write_text("")
    with pytest.raises(ConfigError, match="not a folder"):
        write_evaluation(ev, tmp_path / "a_file", figures=False)


def test_every_registered_method_evaluates(good_dataset):
    for name in METHODS:
        ev = evaluate_dataset(good_dataset, method=name, progress=False)
        assert all(r.ok for r in ev.results), name
        assert all(r.estimate is not None and r.estimate.runtime_s >= 0 for r in ev.results)


def test_bad_trial_row_gets_its_status_and_the_rest_run(good_dataset, tmp_path, capsys):
    from pedloc.cli import main

    text = (good_dataset / "trials.csv").read_text().splitlines()
    cells = text[1].split(",")
    cells[2] = "escaped"
    text[1] = ",".join(cells)
    (good_dataset / "trials.csv").write_text("\n".join(text) + "\n")
    out = tmp_path / "results"
    assert main(["evaluate", str(good_dataset), "--out", str(out), "--method", "paper",
                 "--no-progress", "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "invalid_trial" in err
    assert "column outcome: unknown label 'escaped'" in err
    rows = list(csv.DictReader((out / "estimates.csv").open()))
    assert rows[0]["status"] == "invalid_trial"
    assert rows[0]["x"] == ""
    assert all(r["status"] == "ok" for r in rows[1:])


@pytest.mark.parametrize("mode", ["batch", "stream", "cv"])
def test_bad_rows_of_trials_csv_are_invalid_trial_in_every_mode(tmp_path: Path, mode: str) -> None:
    """A repeated trial name and an unknown outcome are `invalid_trial` rows, whatever the
    mode, and the good row whose name is repeated keeps its own result (`--cv` keyed its
    results by name, so one row overwrote the other; `--stream` called them unreadable)."""
    import shutil

    from pedloc.evaluate.cv import evaluate_cv
    from pedloc.evaluate.stream import evaluate_stream
    from pedloc.io import read_dataset

    root = tmp_path / "ds"
    shutil.copytree(EXAMPLES, root)
    with (root / "trials.csv").open("a") as fh:
        fh.write("pick_003,picks/pick_008.csv,success,0.5,0.0,0.5\n"
                 "odd,picks/pick_008.csv,maybe,,,\n")
    ds = read_dataset(root, strict=False)
    if mode == "batch":
        ev = evaluate_dataset(ds, progress=False)
    elif mode == "stream":
        ev = evaluate_stream(ds)
    else:
        ev = evaluate_cv(ds, 2, learning_curve=False)
    assert [r.trial.row for r in ev.results] == [t.row for t in ds.trials]
    assert [r.status for r in ev.results] == ["ok"] * 9 + ["invalid_trial"] * 2
    assert "repeats row" in ev.results[9].message
    assert "unknown label 'maybe'" in ev.results[10].message
    original = next(r for r in ev.results if r.trial.name == "pick_003")
    assert original.estimate is not None
    assert original.trial.file == "picks/pick_003.csv"
