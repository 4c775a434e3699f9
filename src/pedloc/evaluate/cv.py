"""``pedloc evaluate --cv K``: every pick localised under a calibration that never saw it.

The trials are dealt into K folds, each outcome on its own (so every fold holds held and
failed grasps in the dataset's proportion), in ``trials.csv`` order: deterministic. For
each fold, ``pedloc calibrate`` is fitted to the probed picks of the other folds, and the
fold's picks are windowed and localised under that calibration; Table I is then the
cross-validated one. The learning curve repeats the fold's calibration on the first 5,
10, 20, 40 of the other folds' probed picks (again dealt by outcome) and records the
fold's held and failed median errors: mean and spread over the folds, against the
number of labelled picks used; the uncalibrated medians are given for all picks and,
like for like with the curve, per fold (mean and spread over the folds).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..api import calibrated_options, stem_for, window_for
from ..calibrate import (
    CalibrationOptions,
    ProbedPicks,
    calibrate_windows,
    probed_picks,
    starting_config,
)
from ..config import Config
from ..errors import ConfigError, PedlocError
from ..io import Dataset, Trial, read_dataset, read_pick
from ..io.atomic import check_interrupted
from ..solvers import DEFAULT_METHOD, get_method
from .run import Evaluation, PickResult, _fit_all, failed_result, scored_result

__all__ = ["LEARNING_CURVE_SIZES", "cv_folds", "evaluate_cv"]

#: Labelled picks per calibration on the learning curve (and then all but the fold).
LEARNING_CURVE_SIZES = (5, 10, 20, 40)


def cv_folds(trials: Sequence[Trial], k: int) -> list[int]:
    """Each trial's fold, 0 .. k-1: dealt round-robin per outcome in the trials' order,
    each outcome's deal going on where the one before it (in order of first appearance)
    stopped, so that the folds' sizes, not only each outcome's, differ by at most one."""
    counts = Counter(t.outcome for t in trials)   # in order of first appearance
    start, total = {}, 0
    for outcome, n in counts.items():
        start[outcome] = total
        total += n
    folds = [0] * len(trials)
    seen: dict[str, int] = {}
    for i, trial in enumerate(trials):
        n = seen.get(trial.outcome, 0)
        folds[i] = (start[trial.outcome] + n) % k
        seen[trial.outcome] = n + 1
    return folds


def _dealt(trials: Sequence[Trial]) -> list[str]:
    """Trial names interleaved by outcome in proportion (the first n keep the mix)."""
    by: dict[str, list[str]] = {}
    for t in trials:
        by.setdefault(t.outcome, []).append(t.name)
    order: list[tuple[float, int, str]] = []
    for rank, names in enumerate(by.values()):
        order += [((i + 0.5) / len(names), rank, n) for i, n in enumerate(names)]
    return [n for _, _, n in sorted(order)]


def _localise(dataset: Dataset, config: Config, trials: Sequence[Trial], method: str,
              options: dict[str, Any], cache: dict[str, Any]) -> list[PickResult]:
    """Window and fit `trials` under `config` (picks read once, through `cache`)."""
    solver = get_method(method)
    opts = calibrated_options(config, method, options)
    out: list[PickResult | None] = [None] * len(trials)
    pending = []
    for i, trial in enumerate(trials):
        try:
            path = dataset.pick_path(trial)  # an invalid row is refused here, cached or not
            pick = cache.get(trial.name)
            if pick is None:
                pick = cache[trial.name] = read_pick(path, config)
            window = window_for(pick, config, pull_start_s=trial.pull_start_s)
            stem = stem_for(config, stiffness=trial.stiffness, rest_length=trial.rest_length)
        except Exception as exc:  # one bad pick must not stop the others
            out[i] = failed_result(trial, method, exc, stage="read")
        else:
            pending.append((i, window, stem))
    fitted = _fit_all(solver, [w for _, w, _ in pending], [s for _, _, s in pending], opts)
    for (i, window, _), est in zip(pending, fitted, strict=True):
        out[i] = (failed_result(trials[i], method, est, stage="fit", window=window)
                  if isinstance(est, BaseException) else scored_result(trials[i], method, est))
    return [r for r in out if r is not None]


def _medians(results: Sequence[PickResult]) -> dict[str, float]:
    out = {}
    for outcome in ("success", "failed"):
        errs = [float(r.loc_err_cm) for r in results
                if r.scored and r.loc_err_cm is not None and r.outcome == outcome]
        out[outcome] = float(np.median(errs)) if errs else float("nan")
    return out


def _calibrate(probed: ProbedPicks, names: Sequence[str], config: Config,
               options: CalibrationOptions) -> Config:
    sub = probed.subset(names)
    probes = np.array([t.probe_w for t in sub.trials], dtype=float).reshape(-1, 3)
    cal = calibrate_windows(list(sub.windows), probes, list(names), config, options=options,
                            groups=[t.outcome for t in sub.trials],
                            overrides=[(t.stiffness, t.rest_length) for t in sub.trials])
    return cal.apply(config)


def evaluate_cv(
    dataset: Dataset | str | Path,
    k: int,
    *,
    method: str = DEFAULT_METHOD,
    learning_curve: bool = True,
    calibration: CalibrationOptions | None = None,
    on_problem: Callable[[PickResult], None] | None = None,
    **options: Any,
) -> Evaluation:
    """Cross-validated evaluation: each fold localised under a calibration of the others.

    Returns
    -------
    Evaluation
        Its ``cv`` holds ``k``, each trial's ``fold`` (by name), each fold's calibrated
        values and, with `learning_curve`, the curve (see the module's text).

    Raises
    ------
    ConfigError
        If `k` < 2 or above the trials of the largest outcome (a fold would be empty), or
        a fold's other folds hold too few probed picks to calibrate on.
    """
    started = time.perf_counter()
    if not isinstance(dataset, Dataset):
        dataset = read_dataset(dataset, strict=False)
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise ConfigError(f"--cv: expected a number of folds of at least 2, found {k!r}")
    calibration = calibration or CalibrationOptions()
    # a calibrated config is cross-validated from what it started from: calibrating on
    # top of it would fold the held-out picks' evidence back in
    config = starting_config(dataset.config, cv=True)
    dataset = replace(dataset, config=config)
    trials = dataset.trials
    per_outcome = Counter(t.outcome for t in trials)
    if k > max(per_outcome.values(), default=0):  # else a fold holds out no trial at all
        counts = ", ".join(f"{n} {o}" for o, n in sorted(per_outcome.items()))
        raise ConfigError(f"--cv {k}: more folds than the trials of any one outcome "
                          f"({counts or 'no trials'}); some folds would hold out nothing")
    folds = cv_folds(trials, k)
    fold_of: dict[str, int] = {}  # by name; a repeated name (an invalid row) keeps the first's
    for t, f in zip(trials, folds, strict=True):
        fold_of.setdefault(t.name, f)
    probed = probed_picks(dataset, config)
    cache: dict[str, Any] = {t.name: p for t, p in zip(probed.trials, probed.picks, strict=True)}
    results: dict[int, PickResult] = {}  # by row: names repeat in a bad trials.csv
    per_fold: list[dict[str, Any]] = []
    curve: dict[str, list[list[float]]] = {"success": [], "failed": [], "n": []}
    for fold in range(k):
        check_interrupted()
        train = [t for t in probed.trials if fold_of[t.name] != fold]
        held = [i for i, f in enumerate(folds) if f == fold]
        test = [trials[i] for i in held]
        try:
            calibrated = _calibrate(probed, [t.name for t in train], config, calibration)
        except PedlocError as exc:
            raise ConfigError(f"--cv {k}: fold {fold + 1}: {exc}") from None
        for i, r in zip(held, _localise(dataset, calibrated, test, method, options, cache),
                        strict=True):
            results[i] = r
        per_fold.append({"fold": fold, "calibrated_on": len(train),
                         "fruit_in_sensor": list(calibrated.model.fruit_in_sensor),
                         "rest_length": calibrated.model.rest_length,
                         "stiffness": calibrated.model.stiffness,
                         **calibrated.calibration.fused_options()})
        if not learning_curve:
            continue
        order = _dealt(train)
        sizes = [n for n in LEARNING_CURVE_SIZES if n < len(order)] + [len(order)]
        row: dict[str, list[float]] = {"success": [], "failed": [], "n": []}
        for n in sizes:
            if n == len(order):
                fold_results = [results[i] for i in held]
            else:
                try:
                    cfg_n = _calibrate(probed, order[:n], config, calibration)
                except PedlocError:
                    cfg_n = None
                fold_results = ([] if cfg_n is None else
                                _localise(dataset, cfg_n, test, method, options, cache))
            med = _medians(fold_results)
            row["n"].append(float(n))
            row["success"].append(med["success"])
            row["failed"].append(med["failed"])
        for key in curve:
            curve[key].append(row[key])
    done = tuple(results[i] for i in range(len(trials)))
    if on_problem is not None:
        for r in done:
            if not r.ok:
                on_problem(r)
    cv: dict[str, Any] = {"k": k, "folds": fold_of, "calibrations": per_fold,
                          "stratified_by": "outcome"}
    if learning_curve:
        raw = _localise(dataset, config, list(trials), method, options, cache)
        uncalibrated = _medians(raw)
        # each fold's own uncalibrated medians, like for like with the curve's points
        # (a mean of fold medians is not the median of all picks)
        per_fold_raw = [_medians([r for r, g in zip(raw, folds, strict=True) if g == f])
                        for f in range(k)]
        cv["learning_curve"] = _curve_summary(curve, uncalibrated, per_fold_raw)
    return Evaluation(dataset=dataset, method=method, results=done,
                      options=MappingProxyType(calibrated_options(config, method, options)),
                      elapsed_s=time.perf_counter() - started, cv=MappingProxyType(cv))


def _curve_summary(curve: dict[str, list[list[float]]], uncalibrated: dict[str, float],
                   per_fold_raw: list[dict[str, float]]) -> dict[str, Any]:
    """Mean and spread over folds per size (the last size is "all but the fold"), and the
    uncalibrated medians: of all picks, and each fold's, mean and spread over folds."""
    width = min(len(r) for r in curve["n"])
    # every fold has the same sizes but the last, all but the fold (about the same)
    points = []
    for j in range(width):
        last = j == width - 1
        col = {key: np.array([r[-1] if last else r[j] for r in curve[key]]) for key in curve}
        points.append({
            "labelled_picks": float(np.mean(col["n"])),
            "all_but_fold": last,
            **{f"{o}_median_loc_err_cm_mean": _nanmean(col[o]) for o in ("success", "failed")},
            **{f"{o}_median_loc_err_cm_std": _nanstd(col[o]) for o in ("success", "failed")},
        })
    fold_raw = {o: np.array([f[o] for f in per_fold_raw]) for o in ("success", "failed")}
    return {"points": points,
            "uncalibrated": {
                **{f"{o}_median_loc_err_cm": v for o, v in uncalibrated.items()},
                **{f"{o}_median_loc_err_cm_fold_mean": _nanmean(fold_raw[o])
                   for o in ("success", "failed")},
                **{f"{o}_median_loc_err_cm_fold_std": _nanstd(fold_raw[o])
                   for o in ("success", "failed")}},
            "sizes": list(LEARNING_CURVE_SIZES)}


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _nanstd(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1)) if x.size > 1 else float("nan")
