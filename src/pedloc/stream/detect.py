"""Finding the still hand and the pull's start online, by the batch window's rules.

:class:`PullStartFinder` watches the samples before the pull. The still hand's reference
(:func:`pedloc.window.still_reference`) is taken once; each look (at ``detect_hz``, and
at once when the raw force has moved half the threshold) then tests only the rows pushed
since the last look against it, so a look's cost does not grow with a long still phase.
On the first row ``motion_threshold`` away, :func:`pedloc.window.pull_start_and_tare`
(the batch window's own rules, which use nothing after that row or the reference
period, including its robustness to pose noise) decides the start and the tare, once.
"""

from __future__ import annotations

import math

import numpy as np

from .._typing import Array
from ..config import SignalConfig
from ..window import REFERENCE_S, PullStart, pull_start_and_tare, still_reference

__all__ = ["PullStartFinder"]


class PullStartFinder:
    """The still hand and the pull's start, from the samples pushed so far.

    Parameters
    ----------
    signal : SignalConfig
        ``motion_threshold``, ``min_still_samples``, the threshold and the tare's rules.
    detect_hz : float
        Looks per second of stamps before the start is found.
    """

    def __init__(self, signal: SignalConfig, detect_hz: float) -> None:
        self._signal = signal
        self._period = 1.0 / detect_hz
        self._half_threshold = 0.5 * float(signal.tension_threshold)
        self._f0: tuple[float, float, float] | None = None
        self._t0 = math.nan
        self._next = -math.inf
        self._ref: Array | None = None   # the still hand's reference position
        self._n_ref = 0                  # the samples it was taken over
        self._checked = 0                # rows [0, _checked) are not motion_threshold away

    def still(self, stamp_s: float, n: int) -> bool:
        """Whether `n` samples up to `stamp_s` hold the still hand's reference period."""
        return stamp_s - self._t0 >= REFERENCE_S and n >= self._signal.min_still_samples

    def due(self, stamp_s: float, force_s: tuple[float, float, float], *, still: bool) -> bool:
        """Take a sample's stamp and raw force: whether to look for the start now (never
        before the still hand has been seen, `still`)."""
        fx, fy, fz = force_s
        if self._f0 is None:
            self._f0 = (fx, fy, fz)
            self._t0 = stamp_s
            self._next = stamp_s + REFERENCE_S
        if not still:
            return False
        a, b, c = self._f0
        dx, dy, dz = fx - a, fy - b, fz - c          # (x * x: a float's ** 2 raises on overflow)
        moved = math.sqrt(dx * dx + dy * dy + dz * dz) >= self._half_threshold
        if stamp_s >= self._next or moved:
            self._next = stamp_s + self._period
            return True
        return False

    def look(self, stamp_s: Array, force_s: Array, torque_s: Array,
             sensor2world_pos: Array) -> PullStart | None:
        """The pull's start among the rows given (all pushed so far), or None yet.

        Raises
        ------
        WindowError
            The batch rules' (e.g. too few still samples for the tare).
        """
        n = stamp_s.shape[0]
        if self._ref is None:
            n_ref, ref = still_reference(stamp_s, sensor2world_pos)
            if n_ref > n or stamp_s[n - 1] < self._t0 + REFERENCE_S:
                return None
            self._ref, self._n_ref = ref, n_ref
        lo = self._checked
        rel = sensor2world_pos[lo:n] - self._ref
        moved = np.flatnonzero(np.einsum("ij,ij->i", rel, rel)
                               > self._signal.motion_threshold ** 2)
        if not moved.size:
            self._checked = n
            return None
        # the rows through the first one away, and at least those the reference was taken
        # over (a hand that moved within them): the batch rules then take the reference
        # the whole recording gives
        first = max(lo + int(moved[0]) + 1, self._n_ref)
        return pull_start_and_tare(stamp_s[:first], force_s[:first], torque_s[:first],
                                   sensor2world_pos[:first], self._signal, where="stream")
