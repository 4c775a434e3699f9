r"""When a running estimate is sure enough to stop the pull, and how sure it then is.

Stopping at the first running estimate whose 95 % radius is below R picks the estimate at
a moment the data chose: of many looks, a radius that noise or a passing agreement of the
model's parts made small is the likelier to stop the pull, so the coverage of r_O by that
radius at the stop is optimistic. On ``pedloc simulate --preset orchard`` (seed 0, 105
picks, fused method, 20 Hz running estimates), stopping on the first radius below
R = 6 cm held the true r_O for 59 % of the picks (at their stop, or the threshold for
those that never stopped), though the same method's radius at the threshold holds it
for 90 %.

:class:`StopRule` asks for more than one look and reports a radius that holds for all of
them: with the last :data:`STOP_CONSECUTIVE` running estimates :math:`x_j` (radii
:math:`r_j`) all at a tared |F| of at least ``min_force_n``, the stop's radius about the
newest :math:`x_i` is

.. math:: r_\text{stop} = \max_j \left(r_j + |x_i - x_j|\right),

the smallest sphere about :math:`x_i` that holds each of their 95 % spheres, and the pull
stops when it is below R. An estimate that still moves by about its own radius between
looks (a window not yet long enough to pin r_O down) cannot stop the pull; one that has
settled pays only its own radius. On the same orchard picks at R = 6 cm this rule's
radius holds r_O for 89.5 % of the picks at their stop or threshold; on the reference
picks (``pedloc simulate``, seed 0) for all of them (``bench/bench_stream.py`` measures
both rules).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..solvers import Estimate

__all__ = ["STOP_CONSECUTIVE", "StopRule"]

#: Running estimates whose spheres the stop's radius must hold (the newest among them).
STOP_CONSECUTIVE = 2


class StopRule:
    """Watches the running estimates and says when the pull may stop.

    Parameters
    ----------
    radius_cm : float
        R: stop once the stop's radius (module docstring) is below it, cm.
    min_force_n : float
        Running estimates at a tared |F| below this do not count, N.
    consecutive : int
        Running estimates in a row that the stop's radius holds.
    """

    def __init__(self, radius_cm: float, min_force_n: float,
                 consecutive: int = STOP_CONSECUTIVE) -> None:
        self.radius_cm = float(radius_cm)
        self.min_force_n = float(min_force_n)
        self.consecutive = int(consecutive)
        self._recent: deque[tuple[np.ndarray, float]] = deque(maxlen=self.consecutive)

    def look(self, estimate: Estimate, force_n: float) -> float | None:
        """Take a running estimate (at tared |F| `force_n`): the stop's radius (cm) if the
        pull may stop on it, else None."""
        radius = estimate.radius95_cm
        if (radius is None or not math.isfinite(radius) or force_n < self.min_force_n):
            self._recent.clear()
            return None
        self._recent.append((estimate.position_w, float(radius)))
        if len(self._recent) < self.consecutive:
            return None
        x = estimate.position_w
        held = max(r + 100.0 * float(np.linalg.norm(x - p)) for p, r in self._recent)
        return held if held < self.radius_cm else None
