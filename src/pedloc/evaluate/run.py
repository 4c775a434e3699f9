"""Evaluate a dataset the way the paper does: localise every pick, score, write it out.

:func:`evaluate_dataset` reads each pick once, windows it, fits all windows with the
method's batch path and scores the estimates against the probe; :func:`write_evaluation`
writes ``estimates.csv``, ``summary.json`` and the figures into a temporary sibling of
the output folder and renames it into place only when everything is written.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .. import plots
from ..api import calibrated_options, trial_stem, trial_window
from ..errors import PedlocError, describe_os_error
from ..io import Dataset, Trial, read_dataset, read_pick
from ..io.atomic import atomic_folder, check_interrupted, check_output_folder
from ..model import StemModel
from ..solvers import DEFAULT_METHOD, Estimate, get_method
from ..window import Window
from . import report
from .metrics import localization_error_cm, orientation_error_deg
from .results import Evaluation, PickResult

__all__ = [
    "Evaluation",
    "PickResult",
    "check_output_dir",
    "evaluate_dataset",
    "example_fit",
    "failed_result",
    "scored_result",
    "write_evaluation",
]

def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def failed_result(trial: Trial, method: str, exc: BaseException, *, stage: str,
             window: Window | None = None) -> PickResult:
    """The result of a pick stopped by `exc` while `stage` (``read`` or ``fit``) ran."""
    if isinstance(exc, PedlocError):
        status, message = exc.status, str(exc)
    elif stage == "read" and isinstance(exc, ImportError):
        status = "unreadable"
        message = f"{trial.file}: no reader for this recording form is installed ({exc})"
    elif isinstance(exc, OSError):
        status = "unreadable"
        message = f"{trial.file}: cannot be read ({describe_os_error(exc)})"
    elif stage == "read":
        status, message = "unreadable", f"{trial.file}: {type(exc).__name__}: {exc}"
    else:
        status, message = "fit_failed", f"{trial.file}: {type(exc).__name__}: {exc}"
    return PickResult(trial=trial, method=method, status=status, message=_one_line(message),
                      window=window)


def scored_result(trial: Trial, method: str, est: Estimate) -> PickResult:
    """The result of a pick localised as `est`, scored against its probe when it has one."""
    loc = orient = None
    if trial.probe_w is not None and est.status == "ok":
        loc = float(localization_error_cm(est.position_w, trial.probe_w))
        orient = float(orientation_error_deg(est.position_w, trial.probe_w, est.fruit0_w))
    return PickResult(trial=trial, method=method, status=est.status,
                      message=_one_line(est.message), window=est.window, estimate=est,
                      loc_err_cm=loc, orient_err_deg=orient)


def _progress_bar(total: int, progress: bool | None, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="pick", file=sys.stderr, leave=False,
                delay=0.5, dynamic_ncols=True,
                disable=None if progress is None else not progress)


@contextlib.contextmanager
def _heartbeat(bar: Any, *, since: float, every_s: float = 0.25) -> Iterator[None]:
    """Redraw `bar` while a long call runs, so that its clock ticks during the batch fit
    (once the run has taken longer than the bar's delay)."""
    if getattr(bar, "disable", True):
        yield
        return
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(every_s):
            if time.perf_counter() - since >= bar.delay:
                bar.refresh()

    thread = threading.Thread(target=beat, name="pedloc-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def evaluate_dataset(
    dataset: Dataset | str | Path,
    *,
    method: str = DEFAULT_METHOD,
    progress: bool | None = None,
    on_problem: Callable[[PickResult], None] | None = None,
    **options: Any,
) -> Evaluation:
    """Localise and score every pick of a dataset.

    Each pick is read once and windowed; then all windows are fitted with one call of the
    method's ``fit_batch`` (so a method with a fast batch path uses it, and each estimate's
    ``runtime_s`` is what the method reports). A pick that cannot be read, windowed or
    fitted gets the error's ``status`` and the others still run.

    Parameters
    ----------
    dataset : Dataset or path
        A dataset, or its folder.
    method : str
        A registered method (``pedloc.solvers.METHODS``).
    progress : bool, optional
        Show a progress bar on stderr; by default, only when stderr is a terminal (and
        only once the run has taken longer than half a second).
    on_problem : callable, optional
        Called with each pick's result as soon as it is known not to be ``ok``.
    **options
        The method's own options.

    Returns
    -------
    Evaluation

    Raises
    ------
    PedlocError
        If the dataset itself is unusable (``dataset.toml`` or ``trials.csv`` missing or
        malformed), or `method` is unknown (``ConfigError``).
    """
    started = time.perf_counter()
    if not isinstance(dataset, Dataset):
        dataset = read_dataset(dataset, strict=False)
    solver = get_method(method)
    config = dataset.config
    options = calibrated_options(config, method, options)
    trials = dataset.trials
    results: list[PickResult | None] = [None] * len(trials)

    def problem(result: PickResult) -> PickResult:
        if on_problem is not None:
            on_problem(result)
        return result

    pending: list[tuple[int, Window, StemModel]] = []
    bar = _progress_bar(len(trials), progress, f"reading ({method})")
    try:
        for i, trial in enumerate(trials):
            try:
                pick = read_pick(dataset.pick_path(trial), config)
                window = trial_window(pick, config, trial)
                stem = trial_stem(config, trial)
            except Exception as exc:  # one bad pick must not stop the others
                results[i] = problem(failed_result(trial, method, exc, stage="read"))
            else:
                pending.append((i, window, stem))
            check_interrupted()
            bar.update(1)
        bar.set_description(f"fitting {len(pending)} window(s) in one batch ({method})")
        bar.reset(total=len(pending))
        fit_started = time.perf_counter()
        with _heartbeat(bar, since=started):
            estimates = _fit_all(solver, [w for _, w, _ in pending],
                                 [s for _, _, s in pending], options)
        fit_elapsed = time.perf_counter() - fit_started
        check_interrupted()
        bar.update(len(pending))
    finally:
        bar.close()
    for (i, window, _), fitted in zip(pending, estimates, strict=True):
        trial = trials[i]
        if isinstance(fitted, BaseException):
            results[i] = problem(failed_result(trial, method, fitted, stage="fit", window=window))
        else:
            result = scored_result(trial, method, fitted)
            results[i] = result if result.ok else problem(result)
    done = tuple(r for r in results if r is not None)
    return Evaluation(dataset=dataset, method=method, results=done,
                      options=MappingProxyType(dict(options)),
                      elapsed_s=time.perf_counter() - started, fit_elapsed_s=fit_elapsed)


def _fit_all(solver: Any, windows: list[Window], stems: list[StemModel],
             options: Mapping[str, Any]) -> list[Estimate | Exception]:
    """Fit all windows in one batch; if the batch fails, fit one at a time to isolate it."""
    if not windows:
        return []
    try:
        batch = list(solver.fit_batch(windows, stems, **options))
    except Exception:  # find the culprit(s) below
        batch = []
    else:
        if len(batch) == len(windows):
            return batch
    out: list[Estimate | Exception] = []
    for window, stem in zip(windows, stems, strict=True):
        check_interrupted()
        try:
            out.append(solver.fit(window, stem, **options))
        except Exception as exc:  # this pick's failure only
            out.append(exc)
    return out


def check_output_dir(out_dir: str | Path, *, protect: tuple[Path, ...] = ()) -> Path:
    """Check that `out_dir` may be written (created, or replaced as pedloc's own output).

    See :func:`pedloc.io.atomic.check_output_folder`: an existing folder is replaced
    only if it is empty or holds nothing but the files its manifest lists, and never if
    it is, holds or lies inside a `protect`ed path (the dataset).

    Raises
    ------
    ConfigError
        With the reason, naming the folder.
    """
    return check_output_folder(out_dir, protect=protect)


def write_evaluation(evaluation: Evaluation, out_dir: str | Path, *,
                     figures: bool = True, extra_columns: Sequence[str] = (),
                     extra_cells: Callable[[PickResult], Mapping[str, str]] | None = None,
                     extra_figures: Callable[[Path], Mapping[str, str]] | None = None,
                     ) -> Path:
    """Write ``estimates.csv``, ``summary.json`` and the figures into `out_dir`.

    Everything is written into a temporary sibling folder first, which replaces
    `out_dir` only once complete; on an error or ``KeyboardInterrupt`` the temporary
    folder is removed and an existing `out_dir` is left as it was.

    Parameters
    ----------
    evaluation : Evaluation
    out_dir : path
        The output folder; its parent is created if needed.
    figures : bool
        Also draw the PNG figures.
    extra_columns, extra_cells
        Columns ``estimates.csv`` gains, and one result's cells in them (see
        :func:`pedloc.evaluate.report.write_estimates_csv`).
    extra_figures : callable, optional
        With `figures`: draws more figures into the folder being written (its argument)
        and returns each one's file name and what it shows (``evaluate --stream`` draws
        ``stream_stop.png`` so), so that they are part of the output and its manifest.

    Returns
    -------
    Path
        `out_dir`.

    Raises
    ------
    ConfigError
        If `out_dir` exists and may not be replaced (see :func:`check_output_dir`).
    """
    out = Path(out_dir)
    with atomic_folder(out, protect=(evaluation.dataset.root,)) as tmp:
        drawn: dict[str, str] = {}
        example: str | None = None
        if figures:
            drawn, example = plots.write_figures(evaluation, tmp,
                                                 example=example_fit(evaluation))
            if evaluation.cv is not None and "learning_curve" in evaluation.cv:
                plots.plot_learning_curve(evaluation, tmp / "learning_curve.png")
                drawn["learning_curve.png"] = ("held and failed median localization error "
                                               "against the labelled picks calibrated on, "
                                               "cross-validated")
            if extra_figures is not None:
                drawn.update(extra_figures(tmp))
        report.write_estimates_csv(evaluation, tmp / "estimates.csv",
                                   extra_columns=extra_columns, extra_cells=extra_cells)
        report.write_summary_json(evaluation, tmp / "summary.json", figures=drawn,
                                  example_trial=example)
    return out


def example_fit(evaluation: Evaluation) -> tuple[PickResult, Estimate] | None:
    """The pick ``optimization_path.png`` shows (:func:`pedloc.plots.choose_example`) and
    its fit with the paper's method, whose iterate path the figure draws: the pick's own
    estimate when the paper's method made it, else its window refitted (None when there
    is no such pick, or that fit fails)."""
    example = plots.choose_example(evaluation.results)
    if example is None or example.estimate is None:
        return None
    est = example.estimate
    if est.method == "paper" and est.path_w.size:
        return example, est
    try:
        refit = get_method("paper").fit(est.window, est.stem)
    except Exception:  # the figure is a courtesy; the evaluation stands without it
        return None
    return (example, refit) if isinstance(refit, Estimate) else None
