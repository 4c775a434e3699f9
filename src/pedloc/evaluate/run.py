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
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..api import calibrated_options, stem_for, window_for
from ..errors import PedlocError, describe_os_error
from ..io import Dataset, Trial, read_dataset, read_pick
from ..io.atomic import atomic_folder, check_interrupted, check_output_folder
from ..model import StemModel
from ..solvers import DEFAULT_METHOD, Estimate, get_method
from ..window import Window
from .metrics import localization_error_cm, orientation_error_deg

__all__ = [
    "Evaluation",
    "PickResult",
    "check_output_dir",
    "evaluate_dataset",
    "failed_result",
    "scored_result",
    "write_evaluation",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PickResult:
    """What the evaluation found for one trial.

    Attributes
    ----------
    trial : Trial
        The row of ``trials.csv``.
    method : str
        The method that was run.
    status : str
        ``"ok"``, or why the pick has no estimate (the error's ``status``:
        ``unreadable``, ``missing_stream``, ``outside_dataset``,
        ``threshold_not_reached``, ``window_too_short``, ``no_still_segment``, ...).
    message : str
        One line: the error, or the solver's last word.
    window : Window or None
        The pull window, when the pick could be read and windowed.
    estimate : Estimate or None
        The estimate, when the fit succeeded.
    loc_err_cm : float or None
        |r_O,est − r_O,probe|, cm, for a localised pick with a probe.
    orient_err_deg : float or None
        Angle between probe − r_a0 and estimate − r_a0, degrees, likewise.
    """

    trial: Trial
    method: str
    status: str
    message: str = ""
    window: Window | None = None
    estimate: Estimate | None = None
    loc_err_cm: float | None = None
    orient_err_deg: float | None = None

    @property
    def ok(self) -> bool:
        """Whether the pick was localised."""
        return self.estimate is not None and self.status == "ok"

    @property
    def scored(self) -> bool:
        """Whether the pick was localised and has a probe to score against."""
        return self.ok and self.loc_err_cm is not None

    @property
    def outcome(self) -> str:
        """The trial's outcome, ``"success"`` or ``"failed"``."""
        return self.trial.outcome

    @property
    def probe_s0(self) -> Array | None:
        """The probed attachment point in {S0}, m, shape (3,) (None without probe or window)."""
        if self.trial.probe_w is None or self.window is None:
            return None
        return self.window.world_to_s0(self.trial.probe_w)


@dataclass(frozen=True)
class Evaluation:
    """A whole dataset's evaluation with one method.

    Attributes
    ----------
    dataset : Dataset
        The dataset evaluated.
    method : str
        The method's registry name.
    results : tuple of PickResult
        One per trial, in ``trials.csv`` order.
    options : mapping
        The method options used.
    elapsed_s : float
        Wall-clock time of the whole evaluation (reading, windowing, fitting), s.
    fit_elapsed_s : float
        Wall-clock time of the batch fit, s.
    cv : mapping or None
        Set by ``evaluate --cv K`` (:func:`pedloc.evaluate.cv.evaluate_cv`): ``k``, each
        trial's ``fold`` by name, each fold's calibration, the learning curve.
    """

    dataset: Dataset
    method: str
    results: tuple[PickResult, ...]
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    elapsed_s: float = 0.0
    fit_elapsed_s: float = 0.0
    cv: Mapping[str, Any] | None = None

    def by_outcome(self, outcome: str) -> list[PickResult]:
        """The results of the trials labelled `outcome`."""
        return [r for r in self.results if r.outcome == outcome]

    def status_counts(self) -> dict[str, int]:
        """How many picks have each status, ``ok`` first, then by count."""
        counts: dict[str, int] = {}
        for r in self.results:
            counts[r.status] = counts.get(r.status, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: (kv[0] != "ok", -kv[1], kv[0])))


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
                window = window_for(pick, config, pull_start_s=trial.pull_start_s)
                stem = stem_for(config, stiffness=trial.stiffness, rest_length=trial.rest_length)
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
                     figures: bool = True) -> Path:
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

    Returns
    -------
    Path
        `out_dir`.

    Raises
    ------
    ConfigError
        If `out_dir` exists and may not be replaced (see :func:`check_output_dir`).
    """
    from . import report

    out = Path(out_dir)
    with atomic_folder(out, protect=(evaluation.dataset.root,)) as tmp:
        drawn: dict[str, str] = {}
        example: str | None = None
        if figures:
            from .. import plots

            drawn, example = plots.write_figures(evaluation, tmp)
            if evaluation.cv is not None and "learning_curve" in evaluation.cv:
                from .cv import plot_learning_curve

                plot_learning_curve(evaluation, tmp / "learning_curve.png")
                drawn["learning_curve.png"] = ("held and failed median localization error "
                                               "against the labelled picks calibrated on, "
                                               "cross-validated")
        report.write_estimates_csv(evaluation, tmp / "estimates.csv")
        report.write_summary_json(evaluation, tmp / "summary.json", figures=drawn,
                                  example_trial=example)
    return out


