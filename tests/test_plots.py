"""The evaluation's figures: drawn, named after what they show, non-empty PNGs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pedloc import plots
from pedloc.evaluate import evaluate_dataset, example_fit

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
    assert labels == {"held, uncalibrated", "held, calibrated", "failed, calibrated"}


def test_learning_curve_figure(example_evaluation, tmp_path):
    assert plots.plot_learning_curve(example_evaluation, tmp_path / "lc.png") is None
    cv = {"k": 2, "learning_curve": _curve(fold_mean=3.2, overall=2.7)}
    with_cv = dataclasses.replace(example_evaluation, cv=cv)
    out = plots.plot_learning_curve(with_cv, tmp_path / "lc.png")
    assert out == tmp_path / "lc.png"
    assert _is_png(out)
