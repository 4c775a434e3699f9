"""What the streaming localiser says: its states and the events of a push."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..errors import PedlocError
from ..solvers import Estimate

__all__ = ["EventKind", "State", "StreamEvent", "error_event"]

State = Literal["waiting", "still", "pulling", "done"]
EventKind = Literal["still", "pull_start", "estimate", "stop", "threshold", "error"]


@dataclass(frozen=True)
class StreamEvent:
    """Something the localiser noticed on a push.

    Attributes
    ----------
    kind : str
        ``still`` (the still hand's reference period has been seen), ``pull_start`` (the
        pull's start was found; ``stamp_s`` is its first sample's), ``estimate`` (a
        running estimate), ``stop`` (a running estimate sure enough to stop pulling:
        ``stop_radius_cm``), ``threshold`` (the final estimate, on the sample whose tared
        |F| reaches the threshold), ``error`` (the pick cannot be localised; ``status``
        says why).
    stamp_s : float
        The stamp of the sample it refers to, s.
    index : int
        That sample's index in the pushed stream (after dropped samples).
    force_n : float
        Tared |F| at that sample, N (NaN before the pull's start is known).
    estimate : Estimate or None
        For ``estimate``, ``stop`` and ``threshold``.
    status : str
        ``ok``, or for ``error`` the estimates.csv status.
    message : str
    """

    kind: EventKind
    stamp_s: float
    index: int
    force_n: float = float("nan")
    estimate: Estimate | None = None
    status: str = "ok"
    message: str = ""


def error_event(exc: PedlocError, stamp_s: float, index: int) -> StreamEvent:
    """The ``error`` event of a pick that `exc` ends, at the sample `index` (stamp
    `stamp_s`): its status and its one-line message."""
    return StreamEvent("error", stamp_s, index, status=exc.status, message=str(exc))
