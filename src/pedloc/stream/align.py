"""Wrench and pose on their own stamps, put together as they arrive.

A robot whose pose stream is slower than its wrench stream pushes the two separately
(:meth:`pedloc.StreamingLocalizer.push_wrench`, :meth:`~pedloc.StreamingLocalizer.push_pose`).
:class:`PoseAligner` pairs them the way the readers do
(:func:`pedloc.io.align.interpolate_pose`: linear in position, slerp in rotation): a
wrench sample waits until a pose stamped at or after it has come; wrench samples older
than the first pose are dropped.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..errors import DataError
from ..frames import normalize_quaternions
from ..io.align import interpolate_pose

__all__ = ["PoseAligner", "Vector"]

#: One sample's vector: a sequence of floats or a 1-d array.
Vector = Sequence[float] | NDArray[np.floating[Any]]

#: One wrench sample waiting for its pose: stamp (s), force and torque as pushed.
Pending = tuple[float, tuple[float, ...], tuple[float, ...]]

#: Poses kept before the older ones are trimmed: before any wrench sample has come, the
#: last this many; after, every pose from the one before the oldest wrench sample still
#: waiting (or the newest that came) on (a later wrench sample is newer, or out of order
#: and dropped).
_KEEP_POSES = 64
#: ... and never more than this many (a wrench stream that stopped while poses still come).
_MAX_POSES = 65_536


class PoseAligner:
    """Wrench samples waiting for the pose stream to pass their stamp.

    Attributes
    ----------
    dropped : int
        Wrench samples older than the first pose, and poses not after the last one.
    """

    def __init__(self) -> None:
        self._pending: list[Pending] = []
        self._pose_t: list[float] = []
        self._pose_p: list[tuple[float, float, float]] = []
        self._pose_q: list[tuple[float, float, float, float]] = []
        self._newest = -math.inf      # the newest wrench stamp that came
        self.dropped = 0

    def add_wrench(self, stamp_s: float, force: tuple[float, ...],
                   torque: tuple[float, ...]) -> bool:
        """Queue a wrench sample; whether a pose at or after it has already come."""
        self._pending.append((float(stamp_s), force, torque))
        self._newest = max(self._newest, float(stamp_s))
        return bool(self._pose_t) and self._pose_t[-1] >= stamp_s

    def add_pose(self, stamp_s: float, position_w: Vector, quaternion_w: Vector) -> bool:
        """Take a pose of {S} in {W}; whether wrench samples are waiting for one.

        Raises
        ------
        DataError
            A bad quaternion or a position that is not finite.
        """
        t = float(stamp_s)
        if self._pose_t and t <= self._pose_t[-1]:
            self.dropped += 1
            return False
        try:
            quat = normalize_quaternions(np.asarray(quaternion_w, dtype=float).reshape(1, 4))[0]
        except ValueError as exc:
            raise DataError(f"pose at t = {t!r} s: {exc}") from None
        px, py, pz = (float(v) for v in position_w)
        if not math.isfinite(t):
            raise DataError(f"pose at t = {t!r} s: stamp is not finite")
        if not all(map(math.isfinite, (px, py, pz))):
            raise DataError(f"pose at t = {t!r} s: position is not finite")
        self._pose_t.append(t)
        self._pose_p.append((px, py, pz))
        self._pose_q.append((float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])))
        n = len(self._pose_t)
        if n > _KEEP_POSES:
            # keep the pose before the oldest wrench stamp to pair and all after it: a
            # wrench stream that lags the pose stream still finds its poses
            if self._newest == -math.inf:
                cut = n - _KEEP_POSES
            else:
                oldest = self._pending[0][0] if self._pending else self._newest
                cut = max(min(bisect.bisect_right(self._pose_t, oldest) - 1, n - 2),
                          n - _MAX_POSES)
            if cut >= n // 2:                   # amortised: trims when half can go
                del self._pose_t[:cut], self._pose_p[:cut], self._pose_q[:cut]
        return bool(self._pending)

    def ready(self) -> Iterator[tuple[float, tuple[float, ...], tuple[float, ...], Array,
                                      Array]]:
        """The waiting wrench samples a pose now brackets, with their interpolated pose.

        Yields ``(stamp_s, force, torque, rotation (3, 3), position (3,))`` in stamp order.
        Wrench samples older than the first pose kept are dropped: before any has been
        paired, those older than the first pose (or than the last :data:`_KEEP_POSES` of
        those that came before any wrench sample); after, only ones older than one already
        paired, which the localiser would drop as out of order.
        """
        if len(self._pose_t) < 2:          # nothing to interpolate between yet
            return
        last = self._pose_t[-1]
        first = self._pose_t[0]
        ready = [w for w in self._pending if first <= w[0] <= last]
        self.dropped += sum(1 for w in self._pending if w[0] < first)
        self._pending = [w for w in self._pending if w[0] > last]
        if not ready:
            return
        query = np.array([w[0] for w in ready])
        keys = np.asarray(self._pose_t)
        lo = max(0, int(np.searchsorted(keys, query.min(), side="right")) - 1)
        lo = min(lo, keys.size - 2)
        rot, pos = interpolate_pose(keys[lo:], np.asarray(self._pose_p)[lo:],
                                    np.asarray(self._pose_q)[lo:], query)
        for (t, f, tau), r, p in zip(ready, rot, pos, strict=True):
            yield t, f, tau, r, p
