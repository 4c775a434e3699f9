"""An evaluation as files and text: ``estimates.csv``, ``summary.json``, Table I.

``summary.json`` holds, per outcome, Table I's median / IQR / mean / std (ddof = 1) / n of
final MSE, localization error, orientation error and runtime; the Student t-tests of
successes against failures on localization error and on final MSE; the counts by status;
the method; and the paper's own numbers for comparison, in the same shape as ours::

    summary["success"]["loc_err_cm"]["median"]      # ours: cm
    summary["paper"]["success"]["loc_err_cm"]["median"]   # the paper's: 3.8
    summary["t_tests"]["final_mse"]["p"]
    summary["status_counts"]["ok"]

Each outcome (``success``, ``failed``) also holds ``trials``, ``localised`` and ``scored``
counts, runtime statistics without outliers, the mean localization error of the picks
below the median MSE, iterations, window sizes and (when rated) quality. Numbers that do
not exist (a std of one value, a t-test of fewer than two per outcome) are ``null``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..io import OUTCOMES
from ..provenance import provenance
from ..records import estimate_fields, window_fields
from .metrics import METRICS, PAPER, describe, student_t_test
from .results import Evaluation, PickResult

__all__ = [
    "ESTIMATE_COLUMNS",
    "csv_cell",
    "estimate_row",
    "format_method_comparison",
    "format_paper_comparison",
    "format_table",
    "json_ready",
    "summarize",
    "write_estimates_csv",
    "write_summary_json",
]

#: ``estimates.csv``'s columns: SPEC.md's, then the extras.
ESTIMATE_COLUMNS: tuple[str, ...] = (
    "trial", "outcome", "method", "x", "y", "z", "final_mse", "loc_err_cm", "orient_err_deg",
    "runtime_s", "n_samples", "iterations", "converged", "status",
    "radius95_cm", "quality", "restarts", "x_s0", "y_s0", "z_s0", "a0_x", "a0_y", "a0_z",
    "window_start_s", "window_end_s", "window_duration_s",
    "dir_x", "dir_y", "dir_z", "dir_x_s0", "dir_y_s0", "dir_z_s0", "dir_radius95_deg",
    "message",
)

#: The rule that marks a runtime as an outlier in the supplementary runtime statistics.
RUNTIME_OUTLIER_RULE = "runtime above Q3 + 3 IQR (Tukey's far fence) of its outcome"

_OUTCOME_TITLES = {"success": "Successes", "failed": "Failures"}


def csv_cell(value: float | int | None) -> str:
    """A number as an ``estimates.csv`` cell: empty for None or non-finite, bools as
    ``true``/``false``."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    v = float(value)
    return repr(v) if math.isfinite(v) else ""


#: The columns of a pick's fit, empty unless the pick is ``ok`` (SPEC.md).
_FIT_COLUMNS = ("x", "y", "z", "x_s0", "y_s0", "z_s0", "final_mse", "runtime_s", "iterations",
                "restarts", "converged", "radius95_cm", "quality",
                "dir_x", "dir_y", "dir_z", "dir_x_s0", "dir_y_s0", "dir_z_s0", "dir_radius95_deg")


def estimate_row(result: PickResult) -> dict[str, str]:
    """One ``estimates.csv`` row: empty cells where a value does not apply (the estimate's
    coordinates and fit columns of a pick that is not ``ok``, SPEC.md)."""
    est, win = result.estimate, result.window
    row = dict.fromkeys(ESTIMATE_COLUMNS, "")
    row.update(trial=result.trial.name, outcome=result.outcome, method=result.method,
               status=result.status, message=result.message)
    if win is not None:
        row.update({k: csv_cell(v) for k, v in window_fields(win).items()})
    if est is not None and result.ok:
        fields = estimate_fields(est)
        row.update({k: csv_cell(fields[k]) for k in _FIT_COLUMNS},
                   loc_err_cm=csv_cell(result.loc_err_cm),
                   orient_err_deg=csv_cell(result.orient_err_deg))
    return row


def write_estimates_csv(evaluation: Evaluation, path: str | Path, *,
                        extra_columns: Sequence[str] = (),
                        extra_cells: Callable[[PickResult], Mapping[str, str]] | None = None,
                        ) -> Path:
    """Write ``estimates.csv``: one row per trial, in ``trials.csv`` order.

    `extra_columns` follow :data:`ESTIMATE_COLUMNS`, filled by `extra_cells` (one result's
    cells by column; ``evaluate --stream`` adds its streaming figures this way). An
    evaluation cross-validated by ``evaluate --cv K`` adds ``fold`` (1 to K), the fold each
    pick was held out in.
    """
    path = Path(path)
    columns = [*ESTIMATE_COLUMNS, *extra_columns]
    folds = None if evaluation.cv is None else evaluation.cv["folds"]
    if folds is not None:
        columns.append("fold")
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for result in evaluation.results:
            row = estimate_row(result)
            if extra_columns:
                row.update(dict.fromkeys(extra_columns, ""))
                if extra_cells is not None:
                    row.update(extra_cells(result))
            if folds is not None:
                row["fold"] = str(folds[result.trial.name] + 1)
            writer.writerow(row)
    return path


def _values(results: Iterable[PickResult], metric: str) -> list[float]:
    out = []
    for r in results:
        est = r.estimate
        if est is None or not r.ok:
            continue
        if metric == "final_mse":
            out.append(float(est.final_mse))
        elif metric == "runtime_s":
            out.append(float(est.runtime_s))
        elif metric == "loc_err_cm" and r.loc_err_cm is not None:
            out.append(r.loc_err_cm)
        elif metric == "orient_err_deg" and r.orient_err_deg is not None:
            out.append(r.orient_err_deg)
        elif metric == "quality" and est.quality is not None:
            out.append(float(est.quality))
        elif metric == "iterations":
            out.append(float(est.iterations))
    return out


def _runtime_without_outliers(runtimes: Sequence[float]) -> dict[str, Any]:
    v = np.asarray(runtimes, dtype=float)
    if v.size < 4:
        keep = v
    else:
        q1, q3 = np.quantile(v, [0.25, 0.75])
        keep = v[v <= q3 + 3.0 * (q3 - q1)]
    return {**describe(keep).as_dict(), "n_excluded": int(v.size - keep.size),
            "rule": RUNTIME_OUTLIER_RULE}


def _outcome_summary(results: Sequence[PickResult]) -> dict[str, Any]:
    ok = [r for r in results if r.ok]
    scored = [r for r in ok if r.scored]
    mse = np.array([r.estimate.final_mse for r in scored if r.estimate is not None])
    loc = np.array([r.loc_err_cm for r in scored], dtype=float)
    below = loc[mse < np.median(mse)] if mse.size else loc[:0]
    iters = _values(ok, "iterations")
    windows = [r.window for r in ok if r.window is not None]
    quality = _values(ok, "quality")
    return {
        "trials": len(results),
        "localised": len(ok),
        "scored": len(scored),
        **{m: describe(_values(ok, m)).as_dict() for m in METRICS},
        "runtime_s_without_outliers": _runtime_without_outliers(_values(ok, "runtime_s")),
        "loc_err_cm_mean_below_median_mse": float(below.mean()) if below.size else None,
        "iterations": {"median": float(np.median(iters)) if iters else None,
                       "max": int(max(iters)) if iters else None},
        "window": {
            "mean_samples": float(np.mean([w.n_samples for w in windows])) if windows else None,
            "mean_duration_s": (float(np.mean([w.duration_s for w in windows]))
                                if windows else None),
        },
        "quality": describe(quality).as_dict() if quality else None,
    }


def summarize(evaluation: Evaluation, *, figures: Mapping[str, str] | None = None,
              example_trial: str | None = None) -> dict[str, Any]:
    """``summary.json``'s content (JSON-ready: NaN becomes ``None``).

    Parameters
    ----------
    evaluation : Evaluation
    figures : mapping, optional
        File name → what the figure shows.
    example_trial : str, optional
        The trial shown in ``optimization_path.png``.
    """
    per_outcome = {o: _outcome_summary(evaluation.by_outcome(o)) for o in OUTCOMES}
    ok = [r for r in evaluation.results if r.ok]
    tests = {}
    for metric in ("loc_err_cm", "final_mse"):
        succ = _values([r for r in ok if r.outcome == "success"], metric)
        fail = _values([r for r in ok if r.outcome == "failed"], metric)
        t = student_t_test(succ, fail)
        tests[metric] = {"t": t.t, "p": t.p, "df": t.df, "n_success": t.n_a, "n_failed": t.n_b,
                         "test": "two-sample Student t-test (scipy.stats.ttest_ind, "
                                 "equal_var=True), successes vs failures"}
    summary = {
        "method": evaluation.method,
        "dataset": str(evaluation.dataset.root),
        "n_trials": len(evaluation.results),
        "status_counts": evaluation.status_counts(),
        "units": {m: unit for m, (_, unit) in METRICS.items()},
        "statistics": "median, iqr = Q3 - Q1 (numpy linear quantiles), mean, "
                      "std (ddof = 1), n",
        **per_outcome,
        "t_tests": tests,
        "elapsed_s": evaluation.elapsed_s,
        "fit_elapsed_s": evaluation.fit_elapsed_s,
        "options": dict(evaluation.options),
        "example_trial": example_trial,
        "figures": dict(figures or {}),
        "paper": PAPER,
        "provenance": provenance(method=evaluation.method, options=evaluation.options,
                                 config=evaluation.dataset.config),
    }
    if evaluation.cv is not None:        # evaluate --cv K: Table I above is cross-validated
        summary["cv"] = evaluation.cv["k"]
        summary["cv_detail"] = {k: v for k, v in evaluation.cv.items() if k not in ("k",
                                                                                   "folds")}
    return json_ready(summary)


def json_ready(value: Any) -> Any:
    """`value` with mappings as dicts, sequences as lists, numpy scalars as Python numbers
    and non-finite floats as ``None``."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_summary_json(evaluation: Evaluation, path: str | Path, *,
                       figures: Mapping[str, str] | None = None,
                       example_trial: str | None = None) -> Path:
    """Write ``summary.json`` (see :func:`summarize`)."""
    path = Path(path)
    summary = summarize(evaluation, figures=figures, example_trial=example_trial)
    path.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _fmt(value: Any, digits: int = 3) -> str:
    """A statistic for a table: `digits` significant figures, ``—`` when absent."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    v = float(value)
    if v == 0:
        return "0"
    exponent = math.floor(math.log10(abs(v)))
    if exponent < -3 or exponent >= 6:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{max(0, digits - 1 - exponent)}f}"


def _p(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{float(value):.2g}"


def _label(metric: str) -> str:
    name, unit = METRICS[metric]
    return f"{name} [{unit}]"


def _status_line(summary: Mapping[str, Any]) -> str:
    counts = summary["status_counts"]
    return f"{summary['n_trials']} trials: " + ", ".join(f"{k} {v}" for k, v in counts.items())


def format_table(summary: Mapping[str, Any]) -> str:
    """Table I of one evaluation (its :func:`summarize` output), for a terminal."""
    width = max(len(_label(m)) for m in METRICS)
    title = f"Table I · method {summary['method']} · {summary['dataset']}"
    if summary.get("cv") is not None:  # else a --cv run reads as an in-sample one
        title += (f" · {summary['cv']}-fold cross-validated (each pick under a calibration "
                  "that never saw it)")
    lines = [title, _status_line(summary)]
    for outcome in OUTCOMES:
        o = summary[outcome]
        lines += ["", f"{_OUTCOME_TITLES[outcome]}: {o['trials']} trials, "
                      f"{o['localised']} localised, {o['scored']} scored",
                  f"  {'metric':<{width}}  {'median':>9} {'IQR':>9} {'mean':>9} {'STD':>9} "
                  f"{'n':>4}"]
        for metric in METRICS:
            s = o[metric]
            lines.append(f"  {_label(metric):<{width}}  {_fmt(s['median']):>9} "
                         f"{_fmt(s['iqr']):>9} {_fmt(s['mean']):>9} {_fmt(s['std']):>9} "
                         f"{s['n']:>4}")
        trimmed = o["runtime_s_without_outliers"]
        if trimmed["n_excluded"]:
            lines.append(f"  runtime without {trimmed['n_excluded']} outlier(s): median "
                         f"{_fmt(trimmed['median'])} s, mean {_fmt(trimmed['mean'])} s")
    lines += ["", "Student t-tests, successes vs failures"]
    for metric in ("loc_err_cm", "final_mse"):
        t = summary["t_tests"][metric]
        lines.append(f"  {_label(metric):<{width}}  t = {_fmt(t['t'])}, p = {_p(t['p'])} "
                     f"(n = {t['n_success']} vs {t['n_failed']})")
    curve = summary.get("cv_detail", {}).get("learning_curve")
    if curve is not None:
        lines += _curve_lines(curve, summary["cv"])
    return "\n".join(lines)


def _curve_lines(curve: Mapping[str, Any], k: int) -> list[str]:
    """``evaluate --cv K``'s learning curve: the held-out folds' median localization
    errors, mean ± std over the folds, per number of labelled picks calibrated on (the
    last, all but the fold, is a mean over folds of unequal sizes)."""
    def row(label: str, values: Mapping[str, Any], key: str) -> str:
        cells = [_fmt(values[key.format(o, "mean")]) for o in OUTCOMES]
        cells = [c if c == "—" else f"{c} ± {_fmt(values[key.format(o, 'std')])}"
                 for c, o in zip(cells, OUTCOMES, strict=True)]
        return f"  {label:<24}  " + " ".join(f"{c:>17}" for c in cells)

    lines = ["", f"Learning curve: the held-out folds' median localization error [cm], "
                 f"mean ± std over {k} folds",
             f"  {'labelled picks':<24}  {'successes':>17} {'failures':>17}"]
    for point in curve["points"]:
        n = float(point["labelled_picks"])
        label = f"{n:.0f}" if n.is_integer() else f"{n:.1f}"
        if point["all_but_fold"]:
            label += " (all but the fold)"
        lines.append(row(label, point, "{}_median_loc_err_cm_{}"))
    lines.append(row("uncalibrated", curve["uncalibrated"], "{}_median_loc_err_cm_fold_{}"))
    return lines


def format_paper_comparison(summary: Mapping[str, Any]) -> str:
    """Table I beside the paper's own numbers: ours vs paper, per statistic.

    For failures only what the paper gives: the medians of localization error and final
    MSE, and the t-tests' p-values.
    """
    paper = summary["paper"]
    width = max(len(_label(m)) for m in METRICS)
    stats = ("median", "iqr", "mean", "std")
    head = "".join(f"{name:>17}" for name in ("median", "IQR", "mean", "STD"))
    sub = "".join(f"{'ours':>9}{'paper':>8}" for _ in stats)
    lines = [f"Table I, ours ({summary['method']}) vs the paper"]
    for outcome in OUTCOMES:
        o, p = summary[outcome], paper[outcome]
        metrics = [m for m in METRICS if any(p[m][s] is not None for s in stats)]
        shown = [s for s in stats if any(p[m][s] is not None for m in metrics)]
        lines += ["", f"{_OUTCOME_TITLES[outcome]}: ours n = {o['localised']} localised, "
                      f"{o['scored']} scored; paper n = {p['n']}"]
        if shown == list(stats):
            lines += [f"  {'':<{width}}{head}", f"  {'':<{width}}{sub}"]
        else:
            lines += [f"  {'':<{width}}" + "".join(f"{s:>17}" for s in shown),
                      f"  {'':<{width}}" + "".join(f"{'ours':>9}{'paper':>8}" for _ in shown)]
        for metric in metrics:
            cells = "".join(f"{_fmt(o[metric][s]):>9}{_fmt(p[metric][s]):>8}"
                            for s in shown)
            lines.append(f"  {_label(metric):<{width}}{cells}")
        trimmed = o["runtime_s_without_outliers"]
        if outcome == "success":
            lines.append(f"  runtime without outliers (ours: {trimmed['n_excluded']} above "
                         f"Q3 + 3 IQR; paper: {paper['runtime_outliers_excluded']}): median "
                         f"{_fmt(trimmed['median'])} vs {_fmt(p['runtime_s']['median'])} s, "
                         f"mean {_fmt(trimmed['mean'])} vs {_fmt(p['runtime_s']['mean'])} s")
            lines.append(f"  mean localization error below the median MSE: "
                         f"{_fmt(o['loc_err_cm_mean_below_median_mse'])} vs "
                         f"{_fmt(paper['success_loc_err_cm_mean_below_median_mse'])} cm")
    lines += ["", "Student t-tests, successes vs failures: p ours vs paper"]
    for metric in ("loc_err_cm", "final_mse"):
        t = summary["t_tests"][metric]
        lines.append(f"  {_label(metric):<{width}}  {_p(t['p']):>9} {_p(paper['t_tests'][metric]['p']):>8}"
                     f"   (t = {_fmt(t['t'])}, n = {t['n_success']} vs {t['n_failed']})")
    return "\n".join(lines)


def format_method_comparison(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """Methods side by side: medians per outcome, mean runtime, p-values, picks localised.

    Parameters
    ----------
    summaries : mapping
        Method name → its :func:`summarize` output (same dataset).
    """
    names = list(summaries)
    width = 34
    col = max(12, *(len(n) + 2 for n in names))
    lines = ["Methods compared on the same picks",
             f"  {'':<{width}}" + "".join(f"{n:>{col}}" for n in names)]

    def row(label: str, cells: Iterable[str]) -> None:
        lines.append(f"  {label:<{width}}" + "".join(f"{c:>{col}}" for c in cells))

    for outcome in OUTCOMES:
        lines.append(f"  {_OUTCOME_TITLES[outcome]} (medians)")
        for metric in METRICS:
            stat = "mean" if metric == "runtime_s" else "median"
            label = ("  Runtime [s], mean" if metric == "runtime_s"
                     else f"  {_label(metric)}")
            row(label, (_fmt(s[outcome][metric][stat]) for s in summaries.values()))
        if any(s[outcome]["quality"] for s in summaries.values()):
            row("  Quality (0 poor – 1 good)",
                (_fmt((s[outcome]["quality"] or {}).get("median")) for s in summaries.values()))
        row("  Localised / trials",
            (f"{s[outcome]['localised']}/{s[outcome]['trials']}" for s in summaries.values()))
    for metric in ("loc_err_cm", "final_mse"):
        row(f"t-test p, {METRICS[metric][0]}",
            (_p(s["t_tests"][metric]["p"]) for s in summaries.values()))
    row("Wall-clock fit of all picks [s]", (_fmt(s["fit_elapsed_s"]) for s in summaries.values()))
    return "\n".join(lines)
