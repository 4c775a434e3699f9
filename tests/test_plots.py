"""The evaluation's figures: drawn, named after what they show, non-empty PNGs."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from pedloc import plots
from pedloc.evaluate import evaluate_dataset, example_fit

from . import figure_checks
from .conftest import EXAMPLES

PNG = b"\x89PNG\r\n\x1a\n"
PAPER_FIGURES = {"optimization_path.png", "attachment_points.png", "error_vs_mse.png",
                 "runtimes.png"}


@pytest.fixture(scope="module")
def example_evaluation():
    return evaluate_dataset(EXAMPLES, method="paper", progress=False)


def _is_png(path) -> bool:
    data = path.read_bytes()
    return data.startswith(PNG) and len(data) > 10_000


def test_figures_of_the_example_dataset(example_evaluation, tmp_path):
    written, example = plots.write_figures(example_evaluation, tmp_path,
                                           example=example_fit(example_evaluation))
    assert set(written) == PAPER_FIGURES  # the paper rates no quality
    assert {p.name for p in tmp_path.iterdir()} == PAPER_FIGURES
    for name in written:
        assert _is_png(tmp_path / name), name
    assert example in {r.trial.name for r in example_evaluation.results}


def test_example_is_the_success_nearest_the_median_error(example_evaluation):
    chosen = plots.choose_example(example_evaluation.results)
    succ = [r for r in example_evaluation.results if r.scored and r.outcome == "success"]
    median = np.median([r.loc_err_cm for r in succ])
    assert chosen is not None
    assert chosen.outcome == "success"
    assert abs(chosen.loc_err_cm - median) == min(abs(r.loc_err_cm - median) for r in succ)
    assert plots.choose_example([]) is None


def _as_other_method(evaluation, *, quality: bool):
    """The evaluation as if another method had run: no iterate path, perhaps a quality."""
    results = []
    for i, r in enumerate(evaluation.results):
        if r.estimate is not None:
            est = dataclasses.replace(r.estimate, method="other", path_w=np.zeros((0, 3)),
                                      cost_path=np.zeros(0),
                                      quality=(i % 5) / 4 if quality else None)
            r = dataclasses.replace(r, estimate=est, method="other")
        results.append(r)
    return dataclasses.replace(evaluation, method="other", results=tuple(results))


def test_quality_figure_and_paper_refit_for_another_method(example_evaluation, tmp_path):
    other = _as_other_method(example_evaluation, quality=True)
    shown = example_fit(other)
    assert shown is not None
    assert shown[1].method == "paper"        # refitted: the other method has no path
    assert shown[1].path_w.size
    written, _ = plots.write_figures(other, tmp_path, example=shown)
    assert set(written) == PAPER_FIGURES | {"quality_vs_error.png"}
    for name in written:
        assert _is_png(tmp_path / name), name


def test_figures_with_nothing_localised(example_evaluation, tmp_path):
    empty = dataclasses.replace(example_evaluation, results=tuple(
        dataclasses.replace(r, status="unreadable", estimate=None, window=None,
                            loc_err_cm=None, orient_err_deg=None)
        for r in example_evaluation.results))
    assert example_fit(empty) is None
    written, example = plots.write_figures(empty, tmp_path, example=example_fit(empty))
    assert example is None
    assert set(written) == PAPER_FIGURES - {"optimization_path.png"}
    for name in written:
        assert (tmp_path / name).read_bytes().startswith(PNG)


def _curve(fold_mean: float, overall: float) -> dict:
    """A learning curve as ``evaluate --cv`` records it; the failed fold medians missing."""
    points = [{"labelled_picks": n, "all_but_fold": n == 12.0,
               "success_median_loc_err_cm_mean": m, "success_median_loc_err_cm_std": 0.2,
               "failed_median_loc_err_cm_mean": None, "failed_median_loc_err_cm_std": None}
              for n, m in ((5.0, 2.0), (12.0, 1.5))]
    return {"points": points, "sizes": [5, 10, 20, 40],
            "uncalibrated": {"success_median_loc_err_cm": overall,
                             "success_median_loc_err_cm_fold_mean": fold_mean,
                             "success_median_loc_err_cm_fold_std": 0.5,
                             "failed_median_loc_err_cm": None,
                             "failed_median_loc_err_cm_fold_mean": None,
                             "failed_median_loc_err_cm_fold_std": None}}


def test_learning_curve_baseline_is_the_folds_uncalibrated_median():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    plots.draw_learning_curve(ax, _curve(fold_mean=3.2, overall=2.7), k=3)
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert len(dashed) == 1                          # the failed grasps have no baseline
    assert np.asarray(dashed[0].get_ydata()).tolist() == [3.2, 3.2]  # the folds' mean, not 2.7
    assert "3-fold" in ax.get_title()
    assert ax.get_xlabel().endswith("[picks]")
    assert ax.get_ylabel().endswith("[cm]")
    labels = set(ax.get_legend_handles_labels()[1])
    # named as the other figures name outcomes; no entry for the failed line, not drawn
    assert labels == {"success, uncalibrated", "success, calibrated"}
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    assert ticks == ["5", "12\n(all but\nthe fold)"]


def test_learning_curve_figure(example_evaluation, tmp_path, monkeypatch):
    assert plots.plot_learning_curve(example_evaluation, tmp_path / "lc.png") is None
    cv = {"k": 2, "learning_curve": _curve(fold_mean=3.2, overall=2.7)}
    with_cv = dataclasses.replace(example_evaluation, cv=cv)
    with figure_checks.capture(monkeypatch) as figures:
        out = plots.plot_learning_curve(with_cv, tmp_path / "lc.png")
    assert out == tmp_path / "lc.png"
    assert _is_png(out)
    assert figure_checks.problems(figures[0]) == []


def test_learning_curve_with_no_scored_fold_says_so():
    from matplotlib.figure import Figure

    curve = _curve(fold_mean=float("nan"), overall=float("nan"))
    for p in curve["points"]:
        p["success_median_loc_err_cm_mean"] = None
    ax = Figure().add_subplot()
    plots.draw_learning_curve(ax, curve, k=3)
    assert ax.get_legend() is None
    assert [t.get_text() for t in ax.texts] == ["no fold has a scored pick"]


# ---------------------------------------------------------------------------------------
# what a reader needs, checked without eyes (tests/figure_checks.py)


def _relabelled(evaluation, outcome: str):
    return dataclasses.replace(evaluation, results=tuple(
        dataclasses.replace(r, trial=dataclasses.replace(r.trial, outcome=outcome))
        for r in evaluation.results))


def _edge_cases(evaluation):
    """Evaluations a figure must still read on: name → evaluation."""
    results = evaluation.results
    not_fitted = tuple(dataclasses.replace(r, status="non_finite", estimate=None,
                                           loc_err_cm=None, orient_err_deg=None)
                       for r in results)
    unscored = tuple(dataclasses.replace(r, trial=dataclasses.replace(r.trial, probe_w=None),
                                         loc_err_cm=None, orient_err_deg=None)
                     for r in results)
    nan_errors = tuple(dataclasses.replace(r, loc_err_cm=float("nan"),
                                           orient_err_deg=float("nan")) if k % 2 else r
                       for k, r in enumerate(results))
    shared = tuple(dataclasses.replace(r, estimate=dataclasses.replace(r.estimate, runtime_s=2e-3))
                   if r.estimate is not None else r for r in results)
    best = min((r for r in results if r.scored), key=lambda r: r.estimate.final_mse)
    top = 1.5 * max(r.loc_err_cm for r in results if r.scored)
    corner = tuple(dataclasses.replace(r, loc_err_cm=top) if r is best else r for r in results)
    return {
        "as run": evaluation,
        "one batch time": dataclasses.replace(evaluation, results=shared),
        "lowest MSE, largest error": dataclasses.replace(evaluation, results=corner),
        "one pick": dataclasses.replace(evaluation, results=results[:1]),
        "all failed": _relabelled(evaluation, "failed"),
        "all held": _relabelled(evaluation, "success"),
        "windowed, none fitted": dataclasses.replace(evaluation, results=not_fitted),
        "none scored": dataclasses.replace(evaluation, results=unscored),
        "NaN errors": dataclasses.replace(evaluation, results=nan_errors),
        "other method": _as_other_method(evaluation, quality=True),
    }


@pytest.mark.parametrize("case", ["as run", "one batch time", "lowest MSE, largest error",
                                  "one pick", "all failed", "all held",
                                  "windowed, none fitted", "none scored", "NaN errors",
                                  "other method"])
def test_every_figure_reads_without_eyes(example_evaluation, tmp_path, monkeypatch, case):
    """Titled, both axes labelled with units, a legend where series are several and not
    over the data, something said where nothing is shown; nothing raises."""
    evaluation = _edge_cases(example_evaluation)[case]
    with figure_checks.capture(monkeypatch) as figures:
        written, _ = plots.write_figures(evaluation, tmp_path, example=example_fit(evaluation))
    assert len(figures) == len(written)
    for name, fig in zip(written, figures, strict=True):
        assert figure_checks.problems(fig) == [], name


def test_runtime_figure_says_when_every_pick_shows_one_batch_time(example_evaluation, tmp_path,
                                                                  monkeypatch):
    """A batch method's runtime per pick is the batch's time over its picks: one bar of
    equal values, which the title says rather than leaving the reader to wonder."""
    cases = _edge_cases(example_evaluation)
    with figure_checks.capture(monkeypatch) as figures:
        plots.plot_runtimes(cases["one batch time"], tmp_path / "shared.png")
        plots.plot_runtimes(cases["as run"], tmp_path / "own.png")
    n = sum(r.ok for r in example_evaluation.results)
    shared, own = (fig.axes[0].get_title() for fig in figures)
    assert f"every pick shows 2 ms: the batch's time over its {n} picks" in shared
    assert "batch" not in own
    # the failed bars stand on the held ones: a reader must not read them from zero
    assert figures[1].axes[0].get_ylabel() == "picks (bars stacked by outcome)"


def test_cost_legend_leaves_a_late_spike_visible(example_evaluation, tmp_path, monkeypatch):
    """SLSQP's line search can spike the cost near the end (seen on simulated picks): the
    legend of the cost panel goes where there is no data."""
    example = example_fit(example_evaluation)
    assert example is not None
    shown, est = example
    cost = np.geomspace(1e3, 1.0, 40)
    cost[-4] = 1e7
    est = dataclasses.replace(est, cost_path=cost, final_mse=1.0)
    with figure_checks.capture(monkeypatch) as figures:
        plots.plot_optimization_path(est, tmp_path / "path.png", probe_w=shown.trial.probe_w)
    assert figure_checks.problems(figures[0]) == []


_STOP: dict[str, Any] = {"method": "fused", "radii_cm": (1.0, 2.0, 5.0), "threshold_n": 5.0,
         "thresholds_n": (1.0, 3.0, 5.0, 8.0)}


def test_stream_stop_figure_reads_without_eyes(tmp_path, monkeypatch):
    """The stop time falls with R to the lower right, where the legend once sat; it now
    sits below the axes, and both panels carry units in brackets and a title."""
    with figure_checks.capture(monkeypatch) as figures:
        plots.plot_stream_stop(tmp_path / "stop.png", median_err_cm=(0.7, 0.8, 1.1),
                               median_stop_s=(0.6, 0.45, 0.28), median_threshold_s=0.6,
                               err_by_method={"paper": (8.5, 1.9, 1.9, 1.0),
                                              "fused": (8.4, 0.9, 0.7, 0.5)}, **_STOP)
    assert _is_png(tmp_path / "stop.png")
    assert figure_checks.problems(figures[0]) == []
    assert figures[0].get_suptitle()


def test_stream_stop_figure_without_a_scored_pick(tmp_path, monkeypatch):
    nan = float("nan")
    with figure_checks.capture(monkeypatch) as figures:
        plots.plot_stream_stop(tmp_path / "stop.png", median_err_cm=(nan,) * 3,
                               median_stop_s=(nan,) * 3, median_threshold_s=nan,
                               err_by_method={"paper": (nan,) * 4}, **_STOP)
    fig = figures[0]
    assert figure_checks.problems(fig) == []
    said = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert said.count("no scored pick: no error to show") == 2


def test_iterate_legend_and_note_stay_off_the_paths(example_evaluation, tmp_path, monkeypatch):
    """SLSQP's path can cross every corner of the view (seen on a validation pick, where
    the 'best' corner was over the probe): the legend and the note on iterates outside the
    view sit below the panels, over no data."""
    example = example_fit(example_evaluation)
    assert example is not None
    shown, est = example
    far = np.vstack([est.path_w[:1], est.path_w[:1] + [[5.0, 5.0, 5.0]], est.path_w[1:]])
    est = dataclasses.replace(est, path_w=far, cost_path=np.r_[est.cost_path[:1],
                                                               1e6, est.cost_path[1:]])
    with figure_checks.capture(monkeypatch) as figures:
        plots.plot_optimization_path(est, tmp_path / "path.png", probe_w=shown.trial.probe_w)
    fig = figures[0]
    fig.canvas.draw()
    axes_xy, axes_xz = fig.axes[:2]
    legend = axes_xy.get_legend()
    assert legend is not None
    assert legend.get_window_extent().y1 <= axes_xy.get_window_extent().y0
    notes = [t for t in axes_xz.texts if "outside both views" in t.get_text()]
    assert len(notes) == 1
    assert notes[0].get_window_extent().y1 <= axes_xz.get_window_extent().y0
    assert not axes_xy.texts
