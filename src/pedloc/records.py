"""An estimate and its window as flat fields under ``estimates.csv``'s column names.

The one mapping from :class:`~pedloc.solvers.Estimate` and :class:`~pedloc.window.Window`
to named values: ``estimates.csv`` (:func:`pedloc.evaluate.report.estimate_row`) formats
them as cells, ``pedloc fit --json`` (:func:`pedloc.cli.estimate_record`) arranges them as
its JSON record. Every number is finite or ``None``.
"""

from __future__ import annotations

import math
from typing import Any

from .solvers import Estimate
from .window import Window

__all__ = ["estimate_fields", "finite", "window_fields"]


def finite(value: float | None) -> float | None:
    """`value` as a float, or ``None`` when it is absent or not finite."""
    return None if value is None or not math.isfinite(value) else float(value)


def window_fields(window: Window) -> dict[str, Any]:
    """The window's columns: ``n_samples``, ``window_start_s``, ``window_end_s``,
    ``window_duration_s`` and r_a0 in {W} (``a0_x``, ``a0_y``, ``a0_z``, m)."""
    a0 = window.fruit0_w
    return {"n_samples": int(window.n_samples), "window_start_s": finite(window.start_s),
            "window_end_s": finite(window.end_s), "window_duration_s": finite(window.duration_s),
            "a0_x": finite(float(a0[0])), "a0_y": finite(float(a0[1])),
            "a0_z": finite(float(a0[2]))}


def estimate_fields(est: Estimate) -> dict[str, Any]:
    """The estimate's own columns: ``method``, ``status``, ``message``, r_O in {W} (``x``,
    ``y``, ``z``) and in {S0} (``x_s0``, ``y_s0``, ``z_s0``) and ``final_mse`` — these
    ``None`` unless the status is ``ok`` — and ``runtime_s``, ``iterations``,
    ``restarts``, ``converged``, ``radius95_cm``, ``quality``, and the stem's direction
    (unit vector r_a0 to r_O) in {W} (``dir_x``, ``dir_y``, ``dir_z``) and {S0}
    (``dir_x_s0``, ...) with its 95 % angular radius ``dir_radius95_deg`` (``None``
    unless ``ok``; the radius also where the method gives none)."""
    ok = est.status == "ok"
    p, s0 = est.position_w, est.position_s0
    return {
        "method": est.method, "status": est.status, "message": est.message,
        **{k: finite(float(v)) if ok else None for k, v in zip(("x", "y", "z"), p, strict=True)},
        **{k: finite(float(v)) if ok else None
           for k, v in zip(("x_s0", "y_s0", "z_s0"), s0, strict=True)},
        "final_mse": finite(float(est.final_mse)) if ok else None,
        "runtime_s": finite(float(est.runtime_s)),
        "iterations": est.iterations, "restarts": est.restarts,
        "converged": bool(est.converged),
        "radius95_cm": finite(est.radius95_cm), "quality": finite(est.quality),
        **{k: finite(float(v)) if ok else None
           for k, v in zip(("dir_x", "dir_y", "dir_z"), est.stem_direction_w, strict=True)},
        **{k: finite(float(v)) if ok else None
           for k, v in zip(("dir_x_s0", "dir_y_s0", "dir_z_s0"), est.stem_direction_s0,
                           strict=True)},
        "dir_radius95_deg": finite(est.direction_radius95_deg) if ok else None,
    }
