"""``pedloc inspect``: what a pick holds, its pull window, and a figure of it."""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .api import window_for
from .config import Config
from .errors import ConfigError, PedlocError
from .io import read_pick, reader_for
from .pick import Pick
from .window import Window

__all__ = ["PickReport", "describe_pick", "figure_path", "format_report", "plot_pick"]


@dataclass(frozen=True)
class PickReport:
    """What ``pedloc inspect`` says about a pick.

    Attributes
    ----------
    path : str
        The recording.
    form : str
        ``csv``, ``ros2 bag`` or ``ros1 bag``.
    pick : Pick
        What was read.
    window : Window or None
        The detected pull window, or None when there is none.
    window_problem : str
        Why there is no window (empty when there is one).
    window_status : str
        The status a fit would get (``ok`` when there is a window).
    peak_force_n : float
        Largest tared |F| over the whole recording (tared as the window tares), N.
    travel_m : float
        Largest distance of the hand from where it started, m.
    tare_force_s : ndarray, shape (3,)
        The force subtracted before ``peak_force_n`` and the figure: the window's tare,
        or without a window the mean over the recording's first 0.1 s.
    tension_threshold_n : float
        The configured tension threshold, N: where the window ends (NaN when unknown).
    """

    path: str
    form: str
    pick: Pick
    window: Window | None
    window_problem: str
    window_status: str
    peak_force_n: float
    travel_m: float
    tare_force_s: np.ndarray
    tension_threshold_n: float = float("nan")


def describe_pick(path: str | Path, config: Config, *, pull_start_s: float | None = None
                  ) -> PickReport:
    """Read a pick and describe it (raises :class:`DataError` when it cannot be read)."""
    form, _ = reader_for(path)
    pick = read_pick(path, config)
    window: Window | None = None
    problem, status = "", "ok"
    try:
        window = window_for(pick, config, pull_start_s=pull_start_s)
    except PedlocError as exc:
        problem, status = str(exc), exc.status
    if window is not None:
        tare = window.tare_force_s
    else:
        n0 = max(1, min(pick.n_samples, int(np.searchsorted(pick.stamp_s, pick.stamp_s[0] + 0.1))))
        tare = pick.force_s[:n0].mean(axis=0)
    peak = float(np.linalg.norm(pick.force_s - tare, axis=1).max())
    travel = float(np.linalg.norm(pick.sensor2world_pos - pick.sensor2world_pos[0], axis=1).max())
    return PickReport(path=str(path), form=form, pick=pick, window=window, window_problem=problem,
                      window_status=status, peak_force_n=peak, travel_m=travel,
                      tare_force_s=tare,
                      tension_threshold_n=float(config.signal.tension_threshold))


def format_report(report: PickReport) -> str:
    """The report as terminal text."""
    pick = report.pick
    lines = [f"pick      {report.path}", f"form      {report.form}",
             f"samples   {pick.n_samples} over {pick.stamp_s[-1] - pick.stamp_s[0]:.3f} s",
             "streams"]
    width = max((len(s.name) for s in pick.streams), default=0)
    kwidth = max((len(s.kind) for s in pick.streams), default=0)
    for s in pick.streams:
        lines.append(f"  {s.name:<{width}}  {s.kind:<{kwidth}}  {s.count:6d} msgs  "
                     f"{s.rate_hz:8.1f} Hz  {s.duration_s:7.3f} s")
    for note in pick.notes:
        lines.append(f"  note: {note}")
    lines.append(f"peak |F|  {report.peak_force_n:.2f} N (tared)")
    lines.append(f"travel    {report.travel_m * 100:.2f} cm")
    w = report.window
    if w is None:
        lines.append(f"window    none: {report.window_status}: {report.window_problem}")
    else:
        how = "given by pull_start" if w.pull_start_given else "found from the hand's motion"
        lines.append(f"window    t = {w.start_s:.4f} – {w.end_s:.4f} s ({w.duration_s:.3f} s), "
                     f"{w.n_samples} samples, pull start {how}; tared over {w.n_still} still "
                     f"samples")
        a0 = w.fruit0_w
        lines.append(f"r_a0      x {a0[0]:+.4f}  y {a0[1]:+.4f}  z {a0[2]:+.4f}  m in {{W}}")
    return "\n".join(lines)


def plot_pick(report: PickReport, out: str | Path) -> Path:
    """Figure: tared |F| and the hand's displacement over time, the window shaded and
    the tension threshold dotted."""
    from .plots import _figure

    pick = report.pick
    t = pick.stamp_s
    w = report.window
    force = np.linalg.norm(pick.force_s - report.tare_force_s, axis=1)
    disp = np.linalg.norm(pick.sensor2world_pos - pick.sensor2world_pos[0], axis=1) * 100
    fig = _figure(8.0, 4.5)
    ax = fig.subplots()
    ax.plot(t, force, color="tab:blue", lw=1.2, label="tared |F|")
    if np.isfinite(report.tension_threshold_n):
        ax.axhline(report.tension_threshold_n, color="tab:blue", lw=0.9, ls=":",
                   label=f"tension threshold {report.tension_threshold_n:g} N")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("tared force magnitude |F| (N)", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(t, disp, color="tab:orange", lw=1.2, label="hand displacement")
    ax2.set_ylabel("hand displacement from start (cm)", color="tab:orange")
    if w is not None:
        ax.axvspan(w.start_s, w.end_s, color="tab:green", alpha=0.15, label="pull window")
        ax.axvspan(t[w.start_index - w.n_still], w.start_s, color="grey", alpha=0.15,
                   label="tare (still hand)")
        title_tail = f"window {w.start_s:.3f}–{w.end_s:.3f} s, {w.n_samples} samples"
    else:
        title_tail = f"no window: {report.window_status}"
    handles = ax.get_legend_handles_labels()
    handles2 = ax2.get_legend_handles_labels()
    ax.legend(handles[0] + handles2[0], handles[1] + handles2[1], loc="upper left", fontsize=9)
    ax.set_title(f"{Path(report.path).name}: force and hand motion ({title_tail})")
    ax.grid(alpha=0.3)
    out = Path(out)
    fmt = out.suffix.lower().lstrip(".")
    tmp = out.with_name(f".{out.name}.tmp-{secrets.token_hex(6)}")
    try:
        fig.savefig(tmp, dpi=120, format=fmt)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def figure_path(requested: str | Path | None, pick: str | Path) -> Path:
    """Where ``inspect --figure`` writes: checked before anything is read or drawn.

    ``None`` means ``PICK name + .inspect.png`` in the working folder; an existing
    folder means that name inside it. The folder must exist and the extension must be
    a format matplotlib writes (``.png``, ``.pdf``, ``.svg``, ...).

    Raises
    ------
    ConfigError
        One line naming ``--figure`` and what is wrong.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    default = f"{Path(os.path.abspath(pick)).name}.inspect.png"  # `.` is its folder's name
    if requested is None:
        return Path(default)
    out = Path(requested)
    if out.is_dir():
        out = out / default
    where = f"--figure {requested}"
    if not out.parent.is_dir():
        raise ConfigError(f"{where}: {out.parent} is not a folder" if out.parent.exists()
                          else f"{where}: folder {out.parent} does not exist")
    if out.exists() and not out.is_file():
        raise ConfigError(f"{where}: {out} exists and is not a file")
    formats = FigureCanvasBase.get_supported_filetypes()
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in formats:
        found = f"'{out.suffix}'" if out.suffix else "no extension"
        raise ConfigError(f"{where}: unknown figure format ({found}); use one of "
                          + ", ".join(f".{f}" for f in sorted(formats)))
    return out
