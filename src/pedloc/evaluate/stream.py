"""``pedloc evaluate DATASET --stream``: every pick through the streaming localiser.

Each pick is read, then pushed sample by sample through a
:class:`~pedloc.StreamingLocalizer` (each push timed), as a robot would feed it; its
result is the final estimate (at the threshold, or at the early stop with
``--stop-radius-cm``), scored as the batch evaluation scores it. ``estimates.csv`` gains
the columns of :data:`STREAM_COLUMNS`:

``stop_time_s``
    From the pull's first sample to the stopping sample (the threshold's without a stop), s.
``stop_force_n``
    Tared |F| at the stopping sample, N.
``push_us_median``, ``push_us_p99``
    Median and 99th percentile of single pushes up to the final, µs (the p99 is the pushes
    that ran a running estimate).
``push_us_mean``
    The amortised cost: all those pushes' time over their number, µs.
``final_latency_us``
    The push of the stopping sample, its fit included, µs.
``stopped``
    Whether the early stop came before the threshold.

The figure ``stream_stop.png`` shows what a user needs to choose R or the threshold: the
median error and stop time against R, and the median error against the tension threshold
(1–8 N, batch fits) for the paper's and the fused method.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..api import trial_stem, trial_window
from ..frames import matrix_to_quat
from ..io import Dataset, read_pick
from ..solvers import DEFAULT_METHOD, get_method
from ..stream import StreamingLocalizer
from .report import csv_cell
from .run import Evaluation, PickResult, failed_result, scored_result

__all__ = ["STREAM_COLUMNS", "evaluate_stream", "stream_figure"]

STREAM_COLUMNS: tuple[str, ...] = ("stop_time_s", "stop_force_n", "push_us_median", "push_us_p99",
                                   "push_us_mean", "final_latency_us", "stopped")

#: The radii (cm) and thresholds (N) of the figure.
FIGURE_RADII_CM: tuple[float, ...] = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)
FIGURE_THRESHOLDS_N: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)


def _stream_one(dataset: Dataset, trial: Any, method: str,
                stop_radius_cm: float | None) -> tuple[StreamingLocalizer, dict[str, Any]]:
    config = dataset.config
    pick = read_pick(dataset.pick_path(trial), config)
    loc = StreamingLocalizer(config, method, stop_radius_cm=stop_radius_cm,
                             stiffness=trial.stiffness, rest_length=trial.rest_length)
    sign = config.signal.force_sign
    rows = zip(pick.stamp_s.tolist(), (pick.force_s * sign).tolist(),
               (pick.torque_s * sign).tolist(), pick.sensor2world_pos.tolist(),
               matrix_to_quat(pick.sensor2world_rot).tolist(), strict=True)
    times: list[float] = []
    force = float("nan")
    clock = time.perf_counter
    push = loc.push
    for t, f, tau, p, q in rows:
        t0 = clock()
        events = push(t, f, tau, p, q)
        times.append(clock() - t0)
        for e in events:
            if e.kind in ("stop", "threshold"):
                force = e.force_n
        if loc.state == "done":
            break
    loc.finish()
    us = np.asarray(times) * 1e6
    stats: dict[str, Any] = {
        "stop_force_n": force, "push_us_median": float(np.median(us)),
        "push_us_p99": float(np.percentile(us, 99)), "push_us_mean": float(us.mean()),
        "final_latency_us": float(us[-1]), "stopped": loc.stopped}
    if loc.final is not None:
        stats["stop_time_s"] = loc.final.window.duration_s
    return loc, stats


def evaluate_stream(
    dataset: Dataset,
    *,
    method: str = DEFAULT_METHOD,
    stop_radius_cm: float | None = None,
    on_problem: Callable[[PickResult], None] | None = None,
) -> Evaluation:
    """Localise and score every pick through the streaming localiser.

    A pick's estimate carries its streaming figures (:data:`STREAM_COLUMNS`) in
    ``details["stream"]``. A pick whose row gives ``pull_start`` is still streamed by the
    hand's motion (a robot does not know it).
    """
    get_method(method)
    started = time.perf_counter()
    results: list[PickResult] = []
    for trial in dataset.trials:
        try:  # an invalid row is refused by pick_path, with its status
            loc, stats = _stream_one(dataset, trial, method, stop_radius_cm)
        except Exception as exc:  # one bad pick must not stop the others
            result = failed_result(trial, method, exc, stage="read")
        else:
            if loc.final is None:
                result = PickResult(trial=trial, method=method, status=loc.status,
                                    message=loc.message)
            else:
                details = {**dict(loc.final.details), "stream": stats}
                result = scored_result(trial, method, dataclasses.replace(loc.final, details=details))
        if not result.ok and on_problem is not None:
            on_problem(result)
        results.append(result)
    elapsed = time.perf_counter() - started
    return Evaluation(dataset=dataset, method=method, results=tuple(results),
                      elapsed_s=elapsed, fit_elapsed_s=elapsed)


def stream_row(result: PickResult) -> dict[str, str]:
    """The streaming columns of one ``estimates.csv`` row (empty without an estimate)."""
    stats = result.estimate.details.get("stream", {}) if result.estimate is not None else {}
    return {c: csv_cell(stats.get(c)) for c in STREAM_COLUMNS}


def _median(values: Sequence[float]) -> float:
    """The median, NaN for no values (no warning)."""
    return float(np.median(values)) if len(values) else float("nan")


def _median_err(results: Sequence[PickResult]) -> float:
    return _median([r.loc_err_cm for r in results if r.loc_err_cm is not None])


def stream_figure(dataset: Dataset, path: str | Path, *, method: str = DEFAULT_METHOD) -> Path:
    """Draw ``stream_stop.png``: error and stop time against R; error against the threshold
    (:func:`pedloc.plots.plot_stream_stop` draws what this computes)."""
    from ..plots import plot_stream_stop

    errs, stop_s = [], []
    base = evaluate_stream(dataset, method=method)
    t5 = [r.estimate.window.duration_s for r in base.results if r.ok and r.estimate is not None]
    for radius in FIGURE_RADII_CM:
        ev = evaluate_stream(dataset, method=method, stop_radius_cm=radius)
        ok = [r for r in ev.results if r.ok and r.estimate is not None]
        errs.append(_median_err(ok))
        stop_s.append(_median([r.estimate.window.duration_s for r in ok if r.estimate]))
    by_method: dict[str, list[float]] = {}
    for name in ("paper", method) if method != "paper" else ("paper",):
        solver = get_method(name)
        line = []
        for threshold in FIGURE_THRESHOLDS_N:
            cfg = dataclasses.replace(dataset.config, signal=dataclasses.replace(
                dataset.config.signal, tension_threshold=threshold))
            found = []
            for trial in dataset.trials:
                if trial.probe_w is None or trial.problem is not None:
                    continue
                try:
                    pick = read_pick(dataset.pick_path(trial), cfg)
                    est = solver.fit(trial_window(pick, cfg, trial), trial_stem(cfg, trial))
                except Exception:  # that pick has no estimate at this threshold
                    continue
                found.append(float(np.linalg.norm(est.position_w - trial.probe_w) * 100))
            line.append(_median(found))
        by_method[name] = line
    return plot_stream_stop(path, method=method, radii_cm=FIGURE_RADII_CM, median_err_cm=errs,
                            median_stop_s=stop_s,
                            threshold_n=dataset.config.signal.tension_threshold,
                            median_threshold_s=_median(t5), thresholds_n=FIGURE_THRESHOLDS_N,
                            err_by_method=by_method)
