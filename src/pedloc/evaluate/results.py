"""What an evaluation found: one :class:`PickResult` per trial, the :class:`Evaluation`.

The types every evaluation module shares (the batch run, the streaming run, the report,
the figures), below all of them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from .._typing import Array
from ..io import Dataset, Trial
from ..solvers import Estimate
from ..window import Window

__all__ = ["Evaluation", "PickResult"]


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
