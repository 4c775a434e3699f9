"""The typed pick every reader produces: time, wrench in {S}, pose of {S} in {W}."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ._typing import Array
from .errors import DataError

__all__ = ["ROTATION_TOLERANCE", "Pick", "StreamInfo", "make_pick"]

#: Largest accepted entry of ``|R^T R - I|`` of a pose's rotation (the 1 % SPEC.md allows
#: a quaternion's norm).
ROTATION_TOLERANCE = 0.01


@dataclass(frozen=True)
class StreamInfo:
    """One recorded stream (a CSV's column group or a bag topic), for ``pedloc inspect``.

    Attributes
    ----------
    name : str
        Topic name, or the CSV column group (``wrench``, ``pose``, ``joints``).
    kind : str
        Message type (e.g. ``geometry_msgs/msg/WrenchStamped``) or ``csv``.
    count : int
        Messages or rows.
    rate_hz : float
        Median rate.
    duration_s : float
        Last stamp minus first.
    """

    name: str
    kind: str
    count: int
    rate_hz: float
    duration_s: float


@dataclass(frozen=True)
class Pick:
    """One recorded pick, in pedloc's conventions (SPEC.md).

    The wrench is already in the ``force_sign = +1`` convention: what the environment
    (stem, gravity, inertia) exerts on the hand.

    Attributes
    ----------
    stamp_s : ndarray, shape (n,)
        Strictly increasing seconds in the pick's time base (SPEC.md: from the recording's
        start; in a bag, the wrench stamp minus the first wrench stamp).
    force_s : ndarray, shape (n, 3)
        Force in {S}, N.
    torque_s : ndarray, shape (n, 3)
        Torque about {S}'s origin, in {S}, N m.
    sensor2world_rot : ndarray, shape (n, 3, 3)
        Orientation of {S} in {W}.
    sensor2world_pos : ndarray, shape (n, 3)
        Position of {S}'s origin in {W}, m.
    source : str
        Where it came from (a path), for messages.
    streams : tuple of StreamInfo
        What the recording held.
    notes : tuple of str
        What reading it noticed (gaps, duplicated or out-of-order stamps, dropped samples).
    pose_end_s : float or None
        Set when the reader dropped trailing wrench samples because the pose stream ended
        there (s, pick time base): a window that would need them is an error.
    checked : bool
        Whether these arrays passed :func:`make_pick`'s checks (every reader's pick has):
        a Pick built directly, or a copy made with :func:`dataclasses.replace`, has not,
        and :func:`pedloc.window_for` checks it once more.
    """

    stamp_s: Array
    force_s: Array
    torque_s: Array
    sensor2world_rot: Array
    sensor2world_pos: Array
    source: str = ""
    streams: tuple[StreamInfo, ...] = field(default=())
    notes: tuple[str, ...] = field(default=())
    pose_end_s: float | None = None
    checked: bool = field(default=False, init=False, repr=False, compare=False)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.stamp_s.shape[0])


def stream_info(name: str, kind: str, stamps_s: ArrayLike) -> StreamInfo:
    """Summarise a stream from its stamps (s)."""
    t = np.asarray(stamps_s, dtype=float)
    dt = np.diff(t)
    rate = float(1.0 / np.median(dt)) if dt.size and np.median(dt) > 0 else float("nan")
    duration = float(t[-1] - t[0]) if t.size else 0.0
    return StreamInfo(name=name, kind=kind, count=int(t.size), rate_hz=rate, duration_s=duration)


def make_pick(
    stamp_s: ArrayLike,
    force_s: ArrayLike,
    torque_s: ArrayLike,
    sensor2world_rot: ArrayLike,
    sensor2world_pos: ArrayLike,
    *,
    source: str,
    force_sign: int = 1,
    row_label: str = "row",
    row_offset: int = 0,
    streams: tuple[StreamInfo, ...] = (),
    notes: tuple[str, ...] = (),
    pose_end_s: float | None = None,
) -> Pick:
    """Validate arrays and build a :class:`Pick`, applying ``force_sign``.

    Parameters
    ----------
    row_label, row_offset : str, int
        How a sample index is named in messages: sample ``i`` is ``f"{row_label} {i + row_offset}"``
        (a CSV's data row ``i`` sits on line ``i + 2``).

    Raises
    ------
    DataError
        If there are no samples, a value is not finite, a rotation is not one (not
        orthonormal within :data:`ROTATION_TOLERANCE`, or left-handed), or time does not
        increase; the message names the source, the row and the field.
    """
    t = np.asarray(stamp_s, dtype=float)
    f = np.asarray(force_s, dtype=float) * force_sign
    tau = np.asarray(torque_s, dtype=float) * force_sign
    rot = np.asarray(sensor2world_rot, dtype=float)
    pos = np.asarray(sensor2world_pos, dtype=float)
    n = t.shape[0] if t.ndim == 1 else -1
    if n <= 0:
        raise DataError(f"{source}: no samples", status="unreadable")
    shapes = {"force": (f, (n, 3)), "torque": (tau, (n, 3)), "position": (pos, (n, 3)),
              "rotation": (rot, (n, 3, 3))}
    for name, (arr, shape) in shapes.items():
        if arr.shape != shape:
            raise DataError(f"{source}: {name} has shape {arr.shape}, expected {shape}")
    for name, arr in (("t", t), ("force", f), ("torque", tau), ("position", pos),
                      ("rotation", rot)):
        bad = ~np.isfinite(arr.reshape(n, -1)).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataError(f"{source}: {row_label} {i + row_offset}: {name} is not finite")
    _check_rotations(rot, source, row_label, row_offset)
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise DataError(
            f"{source}: {row_label} {i + row_offset}: t = {t[i]:.9g} s does not increase "
            f"(previous {t[i - 1]:.9g} s)"
        )
    pick = Pick(
        stamp_s=t,
        force_s=f,
        torque_s=tau,
        sensor2world_rot=rot,
        sensor2world_pos=pos,
        source=source,
        streams=streams,
        notes=notes,
        pose_end_s=pose_end_s,
    )
    object.__setattr__(pick, "checked", True)   # frozen; not an init field, so replace() resets it
    return pick


def _check_rotations(rot: Array, source: str, row_label: str, row_offset: int) -> None:
    """Every ``rot[i]`` a right-handed rotation: orthonormal within
    :data:`ROTATION_TOLERANCE` and of determinant +1 (a mirrored frame has -1)."""
    gram = np.einsum("nji,njk->nik", rot, rot) - np.eye(3)
    off = np.abs(gram).reshape(rot.shape[0], 9).max(axis=1)
    bad = np.flatnonzero(off > ROTATION_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{source}: {row_label} {i + row_offset}: rotation is not orthonormal "
                        f"(|R^T R - I| up to {off[i]:.3g}, expected at most "
                        f"{ROTATION_TOLERANCE:g})")
    det = np.linalg.det(rot)
    bad = np.flatnonzero(det < 0.0)
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{source}: {row_label} {i + row_offset}: rotation is left-handed "
                        f"(det {det[i]:.3g}, expected +1: a right-handed frame)")
