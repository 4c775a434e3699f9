"""Wrench and pose on their own stamps, put together as they arrive.

A robot whose pose stream is slower than its wrench stream pushes the two separately
(:meth:`pedloc.StreamingLocalizer.push_wrench`, :meth:`~pedloc.StreamingLocalizer.push_pose`).
:class:`PoseAligner` pairs them the way the readers do
(:func:`pedloc.io.align.interpolate_pose`: linear in position, slerp in rotation): a
wrench sample waits until a pose stamped at or after it has come; wrench samples older
than the first pose are dropped.
"""

from __future__ import annotations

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

#: Poses kept before the older ones are trimmed (only the last two are ever bracketed).
_KEEP_POSES = 64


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
        self.dropped = 0

    def add_wrench(self, stamp_s: float, force: tuple[float, ...],
                   torque: tuple[float, ...]) -> bool:
        """Queue a wrench sample; whether a pose at or after it has already come."""
        self._pending.append((float(stamp_s), force, torque))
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
        if not all(map(math.isfinite, (t, px, py, pz))):
            raise DataError(f"pose at t = {t!r} s: position is not finite")
        self._pose_t.append(t)
        self._pose_p.append((px, py, pz))
        self._pose_q.append((float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])))
        if len(self._pose_t) > _KEEP_POSES:
            del self._pose_t[:-2], self._pose_p[:-2], self._pose_q[:-2]
        return bool(self._pending)

    def ready(self, *, started: bool) -> Iterator[tuple[float, tuple[float, ...],
                                                        tuple[float, ...], Array, Array]]:
        """The waiting wrench samples a pose now brackets, with their interpolated pose.

        Yields ``(stamp_s, force, torque, rotation (3, 3), position (3,))`` in stamp order.
        Before any sample has been taken (`started` false), wrench samples older than the
        first pose are dropped.
        """
        if len(self._pose_t) < 2:          # nothing to interpolate between yet
            return
        last = self._pose_t[-1]
        first = -math.inf if started else self._pose_t[0]
        ready = [w for w in self._pending if first <= w[0] <= last]
        self.dropped += sum(1 for w in self._pending if w[0] < first)
        self._pending = [w for w in self._pending if w[0] > last]
        if not ready:
            return
        query = np.array([w[0] for w in ready])
        keys = np.asarray(self._pose_t)
        lo = max(0, int(np.searchsorted(keys, query[0], side="right")) - 1)
        lo = min(lo, keys.size - 2)
        rot, pos = interpolate_pose(keys[lo:], np.asarray(self._pose_p)[lo:],
                                    np.asarray(self._pose_q)[lo:], query)
        for (t, f, tau), r, p in zip(ready, rot, pos, strict=True):
            yield t, f, tau, r, p
