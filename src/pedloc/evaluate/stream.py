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


def _median_err(results: Sequence[PickResult]) -> float:
    errs = [r.loc_err_cm for r in results if r.loc_err_cm is not None]
    return float(np.median(errs)) if errs else float("nan")


def stream_figure(dataset: Dataset, path: str | Path, *, method: str = DEFAULT_METHOD) -> Path:
    """Draw ``stream_stop.png``: error and stop time against R; error against the threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    radii, errs, stop_s = [], [], []
    base = evaluate_stream(dataset, method=method)
    t5 = [r.estimate.window.duration_s for r in base.results if r.ok and r.estimate is not None]
    for radius in FIGURE_RADII_CM:
        ev = evaluate_stream(dataset, method=method, stop_radius_cm=radius)
        ok = [r for r in ev.results if r.ok and r.estimate is not None]
        radii.append(radius)
        errs.append(_median_err(ok))
        stop_s.append(float(np.median([r.estimate.window.duration_s for r in ok if r.estimate])))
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
            line.append(float(np.median(found)) if found else float("nan"))
        by_method[name] = line
    fig, (ax1, ax3) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(radii, errs, "o-", color="C0", label="median error at the stop")
    ax1.set_xlabel("stop radius R (cm)")
    ax1.set_ylabel("median localisation error (cm)", color="C0")
    ax2 = ax1.twinx()
    ax2.plot(radii, stop_s, "s--", color="C1", label="median stop time")
    if t5:
        ax2.axhline(float(np.median(t5)), color="C1", lw=0.8, ls=":",
                    label=f"median time to {dataset.config.signal.tension_threshold:g} N")
    ax2.set_ylabel("median stop time from the pull's start (s)", color="C1")
    ax2.legend(loc="lower right", fontsize=8)
    ax1.set_title(f"early stop ({method})")
    for name, line in by_method.items():
        ax3.plot(FIGURE_THRESHOLDS_N, line, "o-", label=name)
    ax3.set_xlabel("tension threshold (N)")
    ax3.set_ylabel("median localisation error (cm)")
    ax3.set_title("error against the threshold (batch fits)")
    ax3.legend()
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
