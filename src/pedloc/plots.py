"""Figures of an evaluation, after the paper's Figs. 4, 6, 7 and 9 (PNG, Agg backend).

Each figure is drawn on its own :class:`matplotlib.figure.Figure` with the Agg canvas, so
nothing here touches pyplot's global state or needs a display.

- ``optimization_path.png`` (Fig. 4): one pick's iterate path, cost per iteration and
  final fit of force against time, from the paper's method;
- ``attachment_points.png`` (Fig. 6): probed and estimated attachment points in {S0} and
  in {W}, coloured by outcome;
- ``error_vs_mse.png`` (Fig. 7): localization error against final MSE, and both by outcome;
- ``runtimes.png`` (Fig. 9): the solver's runtime per pick, by outcome;
- ``quality_vs_error.png``: the method's quality rating against the true localization
  error, when the method rates its estimates;
- ``learning_curve.png``: with ``--cv``, the success and failed median errors against the
  labelled picks calibrated on, beside each fold's uncalibrated medians.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._typing import Array
from .io.dataset import OUTCOMES
from .model import predicted_force

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .evaluate.results import Evaluation, PickResult
    from .solvers import Estimate

__all__ = [
    "FIGURES",
    "choose_example",
    "draw_learning_curve",
    "plot_attachment_points",
    "plot_error_vs_mse",
    "plot_learning_curve",
    "plot_optimization_path",
    "plot_quality_vs_error",
    "plot_runtimes",
    "plot_stream_stop",
    "write_figures",
]

#: File name → what it shows.
FIGURES: dict[str, str] = {
    "optimization_path.png": "one pick's optimization: iterate path, cost per iteration, "
                             "final fit of force against time (paper Fig. 4)",
    "attachment_points.png": "probed and estimated attachment points in {S0} and {W}, by "
                             "outcome (paper Fig. 6)",
    "error_vs_mse.png": "localization error against final MSE, by outcome (paper Fig. 7)",
    "runtimes.png": "solver runtime per pick, by outcome (paper Fig. 9)",
    "quality_vs_error.png": "the method's quality rating against the true localization error",
}

#: Okabe–Ito colours, distinguishable with colour-blindness.
_COLOURS = {"success": "#0072B2", "failed": "#D55E00"}
_LABELS = {"success": "success", "failed": "failed"}
_AXIS_COLOURS = ("#CC79A7", "#009E73", "#0072B2")


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, format="png")
    return path


def _empty(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


# ---------------------------------------------------------------------------------------
# Fig. 4: one pick's optimization


def choose_example(results: Sequence[PickResult]) -> PickResult | None:
    """The pick to show in ``optimization_path.png``.

    The scored success whose localization error is closest to the successes' median
    (the typical case); failing that, the same among all scored picks, then the localised
    pick with the median final MSE; ``None`` when nothing was localised.
    """
    ok = [r for r in results if r.ok and r.estimate is not None]
    for pool in ([r for r in ok if r.scored and r.outcome == "success"],
                 [r for r in ok if r.scored]):
        if pool:
            err = np.array([r.loc_err_cm for r in pool], dtype=float)
            return pool[int(np.argmin(np.abs(err - np.median(err))))]
    if ok:
        mse = np.array([r.estimate.final_mse for r in ok if r.estimate is not None])
        return ok[int(np.argmin(np.abs(mse - np.median(mse))))]
    return None


def plot_optimization_path(estimate: Estimate, path: str | Path, *,
                           probe_w: Array | None = None, trial: str = "") -> Path:
    """Draw one pick's optimization (the paper's Fig. 4) and save it as PNG.

    Top: the iterates ``estimate.path_w`` relative to r_a0 in {W} (projections on x–y and
    x–z, cm) with the start, the estimate and the probe marked, and the cost per iteration
    (log scale). Bottom: measured against predicted force in {W} and |F| over the window.

    Parameters
    ----------
    estimate : Estimate
        A fit carrying its iterate path (the paper's method records it).
    path : path
        The PNG to write.
    probe_w : ndarray, shape (3,), optional
        The probed attachment point in {W}, m.
    trial : str
        The pick's name, for the title.
    """
    win = estimate.window
    a0 = win.fruit0_w
    iterates = estimate.path_w if estimate.path_w.size else estimate.position_w[None, :]
    rel = (iterates - a0) * 100.0
    est_rel = (estimate.position_w - a0) * 100.0
    probe_rel = None if probe_w is None else (np.asarray(probe_w, float) - a0) * 100.0

    fig = _figure(12.0, 8.0)
    grid = fig.add_gridspec(2, 3, height_ratios=(1.0, 0.9))
    axes_xy = fig.add_subplot(grid[0, 0])
    axes_xz = fig.add_subplot(grid[0, 1])
    axes_cost = fig.add_subplot(grid[0, 2])
    axes_fit = fig.add_subplot(grid[1, :])
    # The view holds the fruit, the start, the estimate and the probe; SLSQP's first steps
    # can leap metres away, and those iterates are counted rather than drawn to scale.
    anchors = np.vstack([np.zeros(3), rel[0], est_rel]
                        + ([probe_rel] if probe_rel is not None else []))
    lo, hi = anchors.min(axis=0), anchors.max(axis=0)
    margin = max(2.0, 0.25 * float((hi - lo).max()))
    lo, hi = lo - margin, hi + margin
    outside = int(np.count_nonzero(((rel < lo) | (rel > hi)).any(axis=1)))
    for ax, (i, j), name in ((axes_xy, (0, 1), "x–y"), (axes_xz, (0, 2), "x–z")):
        ax.plot(rel[:, i], rel[:, j], "-", color="0.55", lw=1.0, zorder=1)
        ax.scatter(rel[:, i], rel[:, j], s=9, color="0.55", zorder=2, label="iterates")
        ax.scatter(rel[0, i], rel[0, j], s=70, marker="s", color="#E69F00", zorder=3,
                   label="start (r_a0 + offset)")
        ax.scatter(est_rel[i], est_rel[j], s=110, marker="X", color=_COLOURS["success"], zorder=4,
                   label="estimate")
        if probe_rel is not None:
            ax.scatter(probe_rel[i], probe_rel[j], s=90, marker="o", facecolor="none",
                       edgecolor="k", lw=1.8, zorder=5, label="probe")
        ax.scatter(0.0, 0.0, s=40, marker="+", color="k", zorder=3, label="fruit r_a0")
        axis = "xyz"
        ax.set_xlabel(f"Δ{axis[i]} from r_a0, {{W}} [cm]")
        ax.set_ylabel(f"Δ{axis[j]} from r_a0, {{W}} [cm]")
        ax.set_title(f"Iterate path ({name} projection)")
        half = 0.5 * float(max(hi[i] - lo[i], hi[j] - lo[j]))
        for axis_k, set_lim in ((i, ax.set_xlim), (j, ax.set_ylim)):
            mid = 0.5 * float(lo[axis_k] + hi[axis_k])
            set_lim(mid - half, mid + half)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    # below the panels: a crowded path leaves no free corner, and the probe must not hide
    axes_xy.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8)
    if outside:
        far = float(np.linalg.norm(rel, axis=1).max())
        axes_xz.text(0.5, -0.16, f"{outside} iterate(s) outside both views (up to {far:.3g} cm "
                     f"from r_a0)", transform=axes_xz.transAxes, fontsize=8, color="0.35",
                     ha="center", va="top")

    cost = np.asarray(estimate.cost_path, dtype=float)
    if cost.size:
        positive = cost[cost > 0]
        floor = float(positive.min()) if positive.size else 1e-12
        axes_cost.semilogy(np.arange(cost.size), np.maximum(cost, floor * 0.5), "o-",
                           color=_COLOURS["success"], ms=3, lw=1.2)
        axes_cost.axhline(estimate.final_mse if estimate.final_mse > 0 else floor * 0.5,
                          color="0.4", ls=":", lw=1,
                          label=f"final MSE {estimate.final_mse:.3g} N²")
        axes_cost.legend(loc="best", fontsize=8)
    else:
        _empty(axes_cost, "the method recorded no cost path")
    axes_cost.set_xlabel("iteration (all restarts)")
    axes_cost.set_ylabel("cost J(r_O) = MSE [N²]")
    axes_cost.set_title(f"Cost per iteration ({estimate.iterations} it., "
                        f"{estimate.restarts} restart{'s' if estimate.restarts != 1 else ''})")
    axes_cost.grid(True, which="both", alpha=0.3)

    t = win.stamp_s - win.stamp_s[0]
    pred = predicted_force(estimate.position_w, win.fruit_w, estimate.stem)
    for k, (name, colour) in enumerate(zip("xyz", _AXIS_COLOURS, strict=True)):
        axes_fit.plot(t, win.force_w[:, k], "-", color=colour, lw=1.4, label=f"F_{name} measured")
        axes_fit.plot(t, pred[:, k], "--", color=colour, lw=1.6, label=f"F_{name} predicted")
    axes_fit.plot(t, np.linalg.norm(win.force_w, axis=1), "-", color="k", lw=1.8,
                  label="|F| measured")
    axes_fit.plot(t, np.linalg.norm(pred, axis=1), "--", color="k", lw=1.8,
                  label="|F| predicted")
    axes_fit.set_xlabel(f"time since the pull's start at t = {win.start_s:.3f} s [s]")
    axes_fit.set_ylabel("force on the hand in {W} [N]")
    axes_fit.set_title(f"Final fit over the window ({win.n_samples} samples)")
    axes_fit.legend(loc="upper left", ncol=4, fontsize=8)
    axes_fit.grid(True, alpha=0.3)

    err = ""
    if probe_w is not None:
        err = f", error {np.linalg.norm(estimate.position_w - probe_w) * 100:.1f} cm"
    fig.suptitle(f"Optimization of pick {trial or '?'} with the paper's method "
                 f"(final MSE {estimate.final_mse:.3g} N²{err})", fontsize=13)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# Fig. 6: attachment points


def plot_attachment_points(evaluation: Evaluation, path: str | Path) -> Path:
    """Probed and estimated attachment points in {S0} and {W}, by outcome (Fig. 6).

    Rows: {S0} (with the fruit centre r_a marked) and {W}; columns: the x–y, x–z and y–z
    projections, cm. A thin line joins each estimate to its probe.
    """
    fig = _figure(13.0, 8.5)
    axes = fig.subplots(2, 3)
    rows_s0: list[tuple[str, Array | None, Array | None]] = []
    rows_w: list[tuple[str, Array | None, Array | None]] = []
    for r in evaluation.results:
        if r.window is None:
            continue
        est = r.estimate
        rows_s0.append((r.outcome, r.probe_s0, None if est is None else est.position_s0))
        rows_w.append((r.outcome, r.trial.probe_w, None if est is None else est.position_w))
    frames = [("{S0}", rows_s0), ("{W}", rows_w)]
    pairs = ((0, 1), (0, 2), (1, 2))
    fruit_s0 = None
    for r in evaluation.results:
        if r.window is not None:
            fruit_s0 = r.window.fruit_in_sensor * 100.0
            break
    for row, (frame, items) in enumerate(frames):
        for col, (i, j) in enumerate(pairs):
            ax = axes[row, col]
            for outcome in OUTCOMES:
                mine = [(p, e) for o, p, e in items if o == outcome]
                probes = np.array([p for p, _ in mine if p is not None]).reshape(-1, 3) * 100
                ests = np.array([e for _, e in mine if e is not None]).reshape(-1, 3) * 100
                for p, e in mine:
                    if p is not None and e is not None:
                        ax.plot([p[i] * 100, e[i] * 100], [p[j] * 100, e[j] * 100], "-",
                                color=_COLOURS[outcome], alpha=0.25, lw=0.8)
                ax.scatter(probes[:, i], probes[:, j], s=28, marker="o",
                           color=_COLOURS[outcome], alpha=0.85,
                           label=f"probe ({_LABELS[outcome]})")
                ax.scatter(ests[:, i], ests[:, j], s=34, marker="x",
                           color=_COLOURS[outcome], alpha=0.85,
                           label=f"estimate ({_LABELS[outcome]})")
            if frame == "{S0}" and fruit_s0 is not None:
                ax.scatter(fruit_s0[i], fruit_s0[j], s=120, marker="*", color="k",
                           label="fruit centre r_a")
                ax.scatter(0.0, 0.0, s=50, marker="+", color="0.6", zorder=4,  # over r_a
                           label="sensor origin")
            ax.set_xlabel(f"{'xyz'[i]} in {frame} [cm]")
            ax.set_ylabel(f"{'xyz'[j]} in {frame} [cm]")
            ax.set_title(f"{frame}: {'xyz'[i]}–{'xyz'[j]}")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
    if not rows_w:
        _empty(axes[0, 0], "no pick could be windowed")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=6, fontsize=9)
    fig.suptitle(f"Attachment points, probed and estimated ({evaluation.method}), in {{S0}} "
                 f"(top) and {{W}} (bottom)", fontsize=13)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# Fig. 7: localization error against final MSE


def _outcome_values(evaluation: Evaluation, outcome: str) -> tuple[Array, Array]:
    mse, loc = [], []
    for r in evaluation.results:
        if r.outcome == outcome and r.scored and r.estimate is not None:
            mse.append(r.estimate.final_mse)
            loc.append(float(r.loc_err_cm or 0.0))
    return np.asarray(mse, float), np.asarray(loc, float)


def _log_scale_wanted(values: Array) -> bool:
    v = values[np.isfinite(values) & (values > 0)]
    return bool(v.size >= 2 and v.max() / v.min() > 30.0)


def plot_error_vs_mse(evaluation: Evaluation, path: str | Path) -> Path:
    """Localization error against final MSE, and each by outcome (the paper's Fig. 7)."""
    from .evaluate.metrics import student_t_test

    fig = _figure(13.0, 4.8)
    ax_scatter, ax_loc, ax_mse = fig.subplots(1, 3, width_ratios=(1.6, 1.0, 1.0))
    data = {o: _outcome_values(evaluation, o) for o in OUTCOMES}
    all_mse = np.concatenate([m for m, _ in data.values()])
    for outcome, (mse, loc) in data.items():
        ax_scatter.scatter(mse, loc, s=30, color=_COLOURS[outcome], alpha=0.8,
                           label=f"{_LABELS[outcome]} (n = {mse.size})")
    if _log_scale_wanted(all_mse):
        ax_scatter.set_xscale("log")
    if all_mse.size == 0:
        _empty(ax_scatter, "no scored picks")
    else:
        ax_scatter.legend(loc="best", fontsize=9)
    ax_scatter.set_xlabel("final MSE [N²]")
    ax_scatter.set_ylabel("localization error [cm]")
    ax_scatter.set_title("Localization error against final MSE")
    ax_scatter.grid(True, which="both", alpha=0.3)

    for ax, index, label, metric in ((ax_loc, 1, "localization error [cm]", "Localization error"),
                                     (ax_mse, 0, "final MSE [N²]", "Final MSE")):
        groups = [data[o][index] for o in OUTCOMES]
        _strip_box(ax, groups)
        test = student_t_test(groups[0], groups[1])
        p = "—" if not np.isfinite(test.p) else f"{test.p:.2g}"
        ax.set_title(f"{metric} by outcome\n(Student t-test p = {p})")
        ax.set_xlabel("grasp outcome")
        ax.set_ylabel(label)
        if index == 0 and _log_scale_wanted(all_mse):
            ax.set_yscale("log")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle(f"Fit quality and localization error ({evaluation.method})", fontsize=13)
    return _save(fig, path)


def _strip_box(ax: Axes, groups: Sequence[Array]) -> None:
    """Box plots with the points jittered over them, one per outcome."""
    rng = np.random.default_rng(0)
    present = [k for k, g in enumerate(groups) if g.size]
    if present:
        box = ax.boxplot([groups[k] for k in present], positions=[k + 1 for k in present],
                         widths=0.5, showfliers=False, patch_artist=True,
                         medianprops={"color": "k", "lw": 1.6})
        for patch, k in zip(box["boxes"], present, strict=True):
            patch.set_facecolor(_COLOURS[OUTCOMES[k]])
            patch.set_alpha(0.25)
    for k, g in enumerate(groups):
        x = k + 1 + rng.uniform(-0.12, 0.12, g.size)
        ax.scatter(x, g, s=16, color=_COLOURS[OUTCOMES[k]], alpha=0.8, zorder=3)
    ax.set_xticks([1, 2], [f"{_LABELS[o]}\n(n = {g.size})"
                           for o, g in zip(OUTCOMES, groups, strict=True)])
    ax.set_xlim(0.4, 2.6)
    if not present:
        _empty(ax, "no scored picks")


# ---------------------------------------------------------------------------------------
# Fig. 9: runtimes


def plot_runtimes(evaluation: Evaluation, path: str | Path) -> Path:
    """The solver's runtime per pick, as histograms by outcome (the paper's Fig. 9).

    The runtime axis is logarithmic when the runtimes spread over more than a factor 30.
    """
    from matplotlib.ticker import MaxNLocator

    fig = _figure(8.5, 4.8)
    ax = fig.subplots()
    runtimes = {o: np.array([r.estimate.runtime_s for r in evaluation.results
                             if r.outcome == o and r.ok and r.estimate is not None], float)
                for o in OUTCOMES}
    values = np.concatenate(list(runtimes.values()))
    positive = values[values > 0]
    if positive.size:
        log = _log_scale_wanted(positive)
        lo, hi = float(positive.min()), float(positive.max())
        if hi <= lo:
            lo, hi = lo * 0.9, hi * 1.1
        bins = list(np.geomspace(lo, hi, 25) if log else np.linspace(0.0, hi * 1.05, 25))
        present = [o for o in OUTCOMES if runtimes[o].size]
        ax.hist([runtimes[o] for o in present], bins=bins, histtype="barstacked",
                color=[_COLOURS[o] for o in present], alpha=0.75,
                label=[f"{_LABELS[o]} (n = {runtimes[o].size}, median "
                       f"{np.median(runtimes[o]) * 1000:.3g} ms)" for o in present])
        for o in present:
            ax.axvline(float(np.median(runtimes[o])), color=_COLOURS[o], ls="--", lw=1.4)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        if log:
            ax.set_xscale("log")
        ax.legend(loc="best", fontsize=9)
    else:
        _empty(ax, "no localised picks")
    ax.set_xlabel("runtime per pick [s]" + (" (log scale)" if positive.size and
                                           _log_scale_wanted(positive) else ""))
    ax.set_ylabel("picks (bars stacked by outcome)")
    title = f"Runtime per pick of the {evaluation.method} method (dashed: medians)"
    if values.size > 1 and np.ptp(values) == 0.0:  # a batch fit: one time shared out
        title += (f"\nevery pick shows {values[0] * 1000:.3g} ms: the batch's time over its "
                  f"{values.size} picks, fitted together")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# quality against error


def plot_quality_vs_error(evaluation: Evaluation, path: str | Path) -> Path:
    """The method's quality rating (0 poor – 1 good) against the true localization error."""
    fig = _figure(7.5, 5.0)
    ax = fig.subplots()
    shown = 0
    for outcome in OUTCOMES:
        pts = [(r.estimate.quality, r.loc_err_cm) for r in evaluation.results
               if r.outcome == outcome and r.scored and r.estimate is not None
               and r.estimate.quality is not None]
        if pts:
            q, e = np.array(pts, dtype=float).T
            ax.scatter(e, q, s=30, color=_COLOURS[outcome], alpha=0.8,
                       label=f"{_LABELS[outcome]} (n = {q.size})")
            shown += q.size
    if shown:
        ax.legend(loc="best", fontsize=9)
    else:
        _empty(ax, "no scored pick carries a quality rating")
    ax.set_xlabel("true localization error [cm]")
    ax.set_ylabel("quality (0 poor – 1 good)")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"Quality rating against localization error ({evaluation.method})")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------


def write_figures(evaluation: Evaluation, out_dir: str | Path, *,
                  example: tuple[PickResult, Estimate] | None = None,
                  ) -> tuple[dict[str, str], str | None]:
    """Draw every figure that applies into `out_dir`.

    ``optimization_path.png`` is drawn when `example` gives the pick to show and a fit of
    it with an iterate path (:func:`pedloc.evaluate.run.example_fit` finds both);
    ``quality_vs_error.png`` only when the estimates carry a quality rating.

    Returns
    -------
    figures : dict
        File name → what it shows, for the figures written.
    example : str or None
        The trial shown in ``optimization_path.png``.
    """
    out = Path(out_dir)
    written: dict[str, str] = {}
    example_name: str | None = None
    if example is not None:
        shown, est = example
        plot_optimization_path(est, out / "optimization_path.png",
                               probe_w=shown.trial.probe_w, trial=shown.trial.name)
        written["optimization_path.png"] = FIGURES["optimization_path.png"]
        example_name = shown.trial.name
    for name, draw in (("attachment_points.png", plot_attachment_points),
                       ("error_vs_mse.png", plot_error_vs_mse),
                       ("runtimes.png", plot_runtimes)):
        draw(evaluation, out / name)
        written[name] = FIGURES[name]
    if any(r.estimate is not None and r.estimate.quality is not None
           for r in evaluation.results):
        plot_quality_vs_error(evaluation, out / "quality_vs_error.png")
        written["quality_vs_error.png"] = FIGURES["quality_vs_error.png"]
    return written, example_name


def plot_stream_stop(path: str | Path, *, method: str, radii_cm: Sequence[float],
                     median_err_cm: Sequence[float], median_stop_s: Sequence[float],
                     threshold_n: float, median_threshold_s: float,
                     thresholds_n: Sequence[float],
                     err_by_method: Mapping[str, Sequence[float]]) -> Path:
    """``stream_stop.png``: what the early stop and the tension threshold cost.

    Left: the median localization error at the stop and the median stop time against the
    stop radius R, with the median time to `threshold_n` (no stop) dotted. Right: the
    median error of batch fits against the tension threshold, one line per method, this
    dataset's threshold dotted. NaN (no scored pick) is left out, and a panel with nothing
    to show says so.
    """
    fig = _figure(12.0, 4.8)
    ax_stop, ax_threshold = fig.subplots(1, 2)
    err_colour, time_colour = "#0072B2", "#E69F00"
    ax_time = ax_stop.twinx()
    ax_stop.plot(radii_cm, median_err_cm, "o-", color=err_colour,
                 label="median localization error at the stop")
    ax_time.plot(radii_cm, median_stop_s, "s--", color=time_colour, label="median stop time")
    if np.isfinite(median_threshold_s):
        ax_time.axhline(median_threshold_s, color=time_colour, lw=0.9, ls=":",
                        label=f"median time to {threshold_n:g} N (no stop)")
    if not np.isfinite(np.asarray(median_err_cm, float)).any():
        _empty(ax_stop, "no scored pick: no error to show")
    ax_stop.set_xlabel("stop radius R [cm]")
    ax_stop.set_ylabel("median localization error at the stop [cm]", color=err_colour)
    ax_time.set_ylabel("median stop time from the pull's start [s]", color=time_colour)
    ax_stop.set_title(f"Early stop at radius R ({method})")
    ax_stop.grid(True, alpha=0.3)
    handles, labels = ax_stop.get_legend_handles_labels()
    more = ax_time.get_legend_handles_labels()
    ax_stop.legend(handles + more[0], labels + more[1], loc="upper center",
                   bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8)

    shown = False
    for name, line in err_by_method.items():
        ax_threshold.plot(thresholds_n, line, "o-", label=name)
        shown = shown or bool(np.isfinite(np.asarray(line, float)).any())
    ax_threshold.axvline(threshold_n, color="0.4", lw=0.9, ls=":",
                         label=f"this dataset's threshold ({threshold_n:g} N)")
    if shown:
        ax_threshold.legend(loc="best", fontsize=8)
    else:
        _empty(ax_threshold, "no scored pick: no error to show")
    ax_threshold.set_xlabel("tension threshold [N]")
    ax_threshold.set_ylabel("median localization error [cm]")
    ax_threshold.set_title("Error against the tension threshold (batch fits)")
    ax_threshold.grid(True, alpha=0.3)
    fig.suptitle("Stopping early or at another tension threshold: error and time",
                 fontsize=13)
    return _save(fig, path)


def plot_learning_curve(evaluation: Evaluation, path: str | Path) -> Path | None:
    """``learning_curve.png``: success and failed median errors against labelled picks.

    Returns None, drawing nothing, when the evaluation has no learning curve (``--cv``
    computes one).
    """
    if evaluation.cv is None or "learning_curve" not in evaluation.cv:
        return None
    fig = _figure(6.0, 4.0)
    draw_learning_curve(fig.add_subplot(), evaluation.cv["learning_curve"],
                        k=int(evaluation.cv["k"]))
    out = Path(path)
    _save(fig, out)
    return out


def draw_learning_curve(ax: Axes, curve: Mapping[str, Any], *, k: int) -> None:
    """Draw a cross-validated learning curve (``cv["learning_curve"]``) on `ax`.

    Per outcome, the fold medians' mean ± std at each number of labelled picks, and dashed
    the same folds' uncalibrated medians (their mean, the band their std): like for like
    with the points, since a mean of fold medians is not the median of all picks.
    """
    points = curve["points"]
    n = [p["labelled_picks"] for p in points]
    base = curve["uncalibrated"]
    for outcome in OUTCOMES:
        label, colour = _LABELS[outcome], _COLOURS[outcome]
        mean = [_finite(p[f"{outcome}_median_loc_err_cm_mean"]) for p in points]
        std = [_finite(p[f"{outcome}_median_loc_err_cm_std"], 0.0) for p in points]
        if np.isfinite(mean).any():  # no legend entry for a line that is not there
            ax.errorbar(n, mean, yerr=std, marker="o", capsize=3, color=colour,
                        label=f"{label}, calibrated")
        fold_mean = _finite(base[f"{outcome}_median_loc_err_cm_fold_mean"])
        if np.isfinite(fold_mean):
            fold_std = _finite(base[f"{outcome}_median_loc_err_cm_fold_std"], 0.0)
            ax.axhline(fold_mean, color=colour, linestyle="--", linewidth=1,
                       label=f"{label}, uncalibrated")
            if fold_std > 0.0:
                ax.axhspan(fold_mean - fold_std, fold_mean + fold_std, color=colour,
                           alpha=0.1, linewidth=0)
    ax.set_xscale("log")
    ax.set_xticks(n, [f"{p['labelled_picks']:.0f}" + ("\n(all but\nthe fold)"
                                                     if p.get("all_but_fold") else "")
                      for p in points])
    ax.minorticks_off()
    ax.set_xlabel("labelled (probed) picks calibrated on [picks]")
    ax.set_ylabel("median localization error per fold [cm]")
    ax.set_title(f"Learning curve, {k}-fold cross-validated (mean ± std over folds)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    else:
        _empty(ax, "no fold has a scored pick")
    ax.grid(True, alpha=0.3)


def _finite(value: float | None, missing: float = float("nan")) -> float:
    """`value` as a float, `missing` where it is None or not finite (JSON's null)."""
    return missing if value is None or not np.isfinite(value) else float(value)
