r"""Putting a pose (or joint) stream on the wrench stream's stamps (SPEC.md, "ROS bags").

In a bag the wrench and the pose of {S} come on their own topics, at their own rates and
stamps. This module, pure numpy, turns both into one sample per wrench stamp:

1. each stream is sorted by stamp and stripped of exact duplicate stamps (the first
   message of a duplicated stamp is kept), and its gaps (intervals longer than
   :data:`GAP_FACTOR` times its median period) are found;
2. wrench samples outside the pose stream's span ``[pose_t[0], pose_t[-1]]`` are dropped
   (never extrapolated);
3. the pose is interpolated at each remaining wrench stamp :math:`t`, between the pose
   samples :math:`t_j \le t \le t_{j+1}`, with :math:`\alpha = (t - t_j)/(t_{j+1} - t_j)`:
   linearly in position, :math:`p = p_j + \alpha (p_{j+1} - p_j)`, and by slerp in
   rotation, :math:`R = R_j \exp(\alpha \log(R_j^\top R_{j+1}))`; joint angles are
   interpolated linearly (then go through forward kinematics, in the reader).

Where a wrench stamp equals a pose stamp exactly, the pose sample itself is used, so
streams with coinciding stamps come through bit for bit.

What was found is an :class:`AlignReport`; :meth:`AlignReport.notes` words it for
``Pick.notes``. The reader also sets ``Pick.pose_end_s`` when trailing wrench samples
were dropped, so that the window can tell "the pose stream ended before the window did"
from "the threshold was never reached".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import Array
from ..frames import quat_to_matrix, slerp

__all__ = [
    "GAP_FACTOR",
    "AlignError",
    "AlignReport",
    "StreamReport",
    "align_joints_to_wrench",
    "align_pose_to_wrench",
    "clean_stamps",
    "interpolate_linear",
    "interpolate_pose",
]

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: An interval between consecutive stamps longer than this many median periods is a gap.
GAP_FACTOR = 3.0

# Streams further apart than this (s) were stamped by different clocks, not cut short.
_CLOCKS_APART_S = 3600.0

# The wording of the two coverage notes.
_LEADING_NOTE = "{wrench}: {n} leading wrench samples dropped (before {pose} starts at t = {t:.6f} s)"
_TRAILING_NOTE = "{wrench}: {n} trailing wrench samples dropped (after {pose} ends at t = {t:.6f} s)"


class AlignError(ValueError):
    """The two streams cannot be aligned (too few pose samples, or no overlap).

    The message says why, without file or topic names: the reader adds those.
    """


@dataclass(frozen=True)
class StreamReport:
    """What :func:`clean_stamps` found in one stream's stamps.

    Attributes
    ----------
    count : int
        Samples given.
    out_of_order : int
        Samples whose stamp is earlier than the one given just before it (the stream is
        sorted by stamp).
    duplicates : int
        Samples dropped because their stamp equals an earlier sample's.
    median_period_s : float
        Median interval between consecutive distinct stamps, s (NaN for < 2 stamps).
    gaps : tuple of (float, float)
        ``(start_s, length_s)`` of each interval longer than :data:`GAP_FACTOR` median
        periods, in the stamps' time base.
    """

    count: int
    out_of_order: int
    duplicates: int
    median_period_s: float
    gaps: tuple[tuple[float, float], ...] = ()

    def notes(self, name: str) -> tuple[str, ...]:
        """One line per anomaly, each starting with the stream's `name`."""
        out = []
        if self.out_of_order:
            out.append(
                f"{name}: {self.out_of_order} out-of-order stamp"
                f"{'s' if self.out_of_order > 1 else ''} (sorted by header stamp)"
            )
        if self.duplicates:
            out.append(
                f"{name}: {self.duplicates} duplicated stamp"
                f"{'s' if self.duplicates > 1 else ''} (dropped; the first message kept)"
            )
        if self.gaps:
            start, length = max(self.gaps, key=lambda g: g[1])
            k = len(self.gaps)
            out.append(
                f"{name}: {k} gap{'s' if k > 1 else ''} longer than {GAP_FACTOR:g}x the median "
                f"period {self.median_period_s * 1e3:.3g} ms; the longest {length:.4g} s "
                f"at t = {start:.4f} s"
            )
        return tuple(out)


@dataclass(frozen=True)
class AlignReport:
    """What aligning a pose stream to a wrench stream found.

    Attributes
    ----------
    wrench, pose : StreamReport
        Each stream's out-of-order and duplicated stamps and gaps.
    pose_start_s, pose_end_s : float
        The pose stream's span, in the stamps' time base.
    dropped_leading : int
        Distinct wrench samples before ``pose_start_s``, dropped.
    dropped_trailing : int
        Distinct wrench samples after ``pose_end_s``, dropped. Code that needs the pose
        up to some time (the window's end) must check this: the dropped samples are not
        in the pick.
    exact : int
        Kept wrench samples whose stamp equals a pose stamp (the pose taken as is).
    wrench_index : ndarray of int, shape (k,)
        Indices into the given wrench arrays of the kept samples, in increasing stamp
        order: the rows of the aligned pose.
    """

    wrench: StreamReport
    pose: StreamReport
    pose_start_s: float
    pose_end_s: float
    dropped_leading: int
    dropped_trailing: int
    exact: int
    wrench_index: IntArray = field(repr=False, compare=False)

    @property
    def kept(self) -> int:
        """Number of wrench samples kept."""
        return int(self.wrench_index.size)

    def notes(self, wrench_name: str = "wrench", pose_name: str = "pose") -> tuple[str, ...]:
        """The report as one-line notes for ``Pick.notes`` (nothing when all is well).

        Parameters
        ----------
        wrench_name, pose_name : str
            How the streams are named (topics, in a bag).
        """
        out = [*self.wrench.notes(wrench_name), *self.pose.notes(pose_name)]
        for n, note, t in ((self.dropped_leading, _LEADING_NOTE, self.pose_start_s),
                           (self.dropped_trailing, _TRAILING_NOTE, self.pose_end_s)):
            if n:
                out.append(note.format(wrench=wrench_name, n=n, pose=pose_name, t=t))
        return tuple(out)


def _stamps(name: str, stamps: ArrayLike) -> Array:
    t = np.asarray(stamps, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"{name} needs shape (n,), got {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError(f"{name}: stamps must be finite")
    return t


def clean_stamps(stamps_s: ArrayLike) -> tuple[IntArray, StreamReport]:
    """Sort a stream by stamp, drop exact duplicate stamps, and find its gaps.

    Parameters
    ----------
    stamps_s : array_like, shape (n,)
        Stamps (s) in the order the samples came.

    Returns
    -------
    index : ndarray of int, shape (m,)
        Indices into `stamps_s` of the distinct stamps, in increasing order; of equal
        stamps the first given is kept.
    report : StreamReport
    """
    t = _stamps("stamps_s", stamps_s)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    first = np.ones(t.size, dtype=bool)
    first[1:] = np.diff(ts) > 0
    index = order[first]
    kept = t[index]
    dt = np.diff(kept)
    median = float(np.median(dt)) if dt.size else float("nan")
    gaps: tuple[tuple[float, float], ...] = ()
    if dt.size:
        big = np.flatnonzero(dt > GAP_FACTOR * median)
        gaps = tuple((float(kept[i]), float(dt[i])) for i in big)
    report = StreamReport(
        count=int(t.size),
        out_of_order=int(np.count_nonzero(np.diff(t) < 0)),
        duplicates=int(t.size - index.size),
        median_period_s=median,
        gaps=gaps,
    )
    return index, report


@dataclass(frozen=True)
class _Brackets:
    """Where query times fall in strictly increasing key times."""

    lower: IntArray  # j with t_j <= q <= t_{j+1} (j <= m - 2)
    alpha: Array  # (q - t_j) / (t_{j+1} - t_j)
    exact: BoolArray  # q equals a key time
    exact_index: IntArray  # that key's index (meaningful where exact)


def _brackets(keys: Array, query: Array) -> _Brackets:
    m = keys.size
    lower = np.clip(np.searchsorted(keys, query, side="right") - 1, 0, m - 2)
    alpha = (query - keys[lower]) / (keys[lower + 1] - keys[lower])
    left = np.searchsorted(keys, query, side="left")
    exact_index = np.minimum(left, m - 1)
    exact = keys[exact_index] == query
    return _Brackets(lower=lower, alpha=alpha, exact=exact, exact_index=exact_index)


def _check_keys(keys: Array, query: Array) -> None:
    if keys.size < 2 or (np.diff(keys) <= 0).any():
        raise ValueError("key stamps must be strictly increasing, at least 2")
    if query.size and (query.min() < keys[0] or query.max() > keys[-1]):
        raise ValueError("query stamps must lie inside the key stamps' span")


def interpolate_linear(stamps_s: ArrayLike, values: ArrayLike, query_s: ArrayLike) -> Array:
    r"""Linear interpolation of samples at query times, exact at the sample times.

    Parameters
    ----------
    stamps_s : array_like, shape (m,)
        Strictly increasing sample times, at least 2.
    values : array_like, shape (m, d)
        Samples.
    query_s : array_like, shape (k,)
        Times inside ``[stamps_s[0], stamps_s[-1]]``.

    Returns
    -------
    ndarray, shape (k, d)
        :math:`v_j + \alpha (v_{j+1} - v_j)`; the sample itself where a query time equals
        a sample time.
    """
    keys = _stamps("stamps_s", stamps_s)
    query = _stamps("query_s", query_s)
    vals = np.asarray(values, dtype=float)
    if vals.ndim != 2 or vals.shape[0] != keys.size:
        raise ValueError(f"values need shape ({keys.size}, d), got {vals.shape}")
    _check_keys(keys, query)
    b = _brackets(keys, query)
    out = vals[b.lower] + b.alpha[:, None] * (vals[b.lower + 1] - vals[b.lower])
    out[b.exact] = vals[b.exact_index[b.exact]]
    return out


def interpolate_pose(
    stamps_s: ArrayLike, pos: ArrayLike, quat: ArrayLike, query_s: ArrayLike
) -> tuple[Array, Array]:
    """A pose stream at query times: linear in position, slerp in rotation.

    Parameters
    ----------
    stamps_s : array_like, shape (m,)
        Strictly increasing sample times, at least 2.
    pos : array_like, shape (m, 3)
        Positions.
    quat : array_like, shape (m, 4)
        Unit quaternions ``x, y, z, w`` (the sign does not matter: slerp takes the
        shorter arc).
    query_s : array_like, shape (k,)
        Times inside ``[stamps_s[0], stamps_s[-1]]``.

    Returns
    -------
    rot : ndarray, shape (k, 3, 3)
    pos : ndarray, shape (k, 3)
        Where a query time equals a sample time, ``quat_to_matrix`` of that sample's
        quaternion and its position, bit for bit.
    """
    keys = _stamps("stamps_s", stamps_s)
    query = _stamps("query_s", query_s)
    q = np.asarray(quat, dtype=float)
    if q.shape != (keys.size, 4):
        raise ValueError(f"quat needs shape ({keys.size}, 4), got {q.shape}")
    pos_out = interpolate_linear(keys, pos, query)
    rot_out = np.empty((query.size, 3, 3))
    b = _brackets(keys, query)
    if b.exact.any():
        rot_out[b.exact] = quat_to_matrix(q[b.exact_index[b.exact]])
    between = ~b.exact
    if between.any():
        rot_out[between] = slerp(keys, q, query[between])
    return rot_out, pos_out


def _align(wrench_t: Array, pose_t: Array) -> tuple[BoolArray, IntArray, AlignReport]:
    """Clean both streams and choose the wrench samples inside the pose span.

    Returns the keep mask over the given wrench samples, the pose stream's clean index
    and the report (whose ``wrench_index`` gives the kept samples in time order).
    """
    if wrench_t.size == 0:
        raise AlignError("the wrench stream is empty")
    w_index, w_report = clean_stamps(wrench_t)
    p_index, p_report = clean_stamps(pose_t)
    if p_index.size < 2:
        found = (
            "no messages"
            if pose_t.size == 0
            else (
                f"{pose_t.size} message{'s' if pose_t.size > 1 else ''} with "
                f"{p_index.size} distinct stamp{'s' if p_index.size != 1 else ''}"
            )
        )
        raise AlignError(f"{found}; at least 2 distinct stamps are needed to interpolate")
    span = pose_t[p_index[[0, -1]]]
    w_sorted = wrench_t[w_index]
    before = w_sorted < span[0]
    after = w_sorted > span[1]
    inside = ~(before | after)
    if not inside.any():
        apart = float(max(span[0] - w_sorted[-1], w_sorted[0] - span[1]))
        clocks = (f"; they are {apart:.3g} s apart: stamped by different clocks (the wall "
                  f"clock, sim time from /clock, a clock counting from boot)?"
                  if apart > _CLOCKS_APART_S else "")
        raise AlignError(
            f"the pose stream (t = {span[0]:.4f} .. {span[1]:.4f} s) does not overlap the "
            f"wrench stream (t = {w_sorted[0]:.4f} .. {w_sorted[-1]:.4f} s){clocks}"
        )
    kept = w_index[inside]
    keep_mask = np.zeros(wrench_t.size, dtype=bool)
    keep_mask[kept] = True
    p_sorted = pose_t[p_index]
    exact = np.isin(wrench_t[kept], p_sorted)
    report = AlignReport(
        wrench=w_report,
        pose=p_report,
        pose_start_s=float(span[0]),
        pose_end_s=float(span[1]),
        dropped_leading=int(np.count_nonzero(before)),
        dropped_trailing=int(np.count_nonzero(after)),
        exact=int(np.count_nonzero(exact)),
        wrench_index=kept,
    )
    return keep_mask, p_index, report


def align_pose_to_wrench(
    wrench_t: ArrayLike, pose_t: ArrayLike, pos: ArrayLike, quat: ArrayLike
) -> tuple[BoolArray, Array, Array, AlignReport]:
    """The pose at each wrench stamp inside the pose stream's span.

    Parameters
    ----------
    wrench_t : array_like, shape (n,)
        Wrench stamps (s), in the order received; may be out of order or repeat.
    pose_t : array_like, shape (m,)
        Pose stamps (s), same time base; may be out of order or repeat.
    pos : array_like, shape (m, 3)
        Positions of {S} in {W}, m.
    quat : array_like, shape (m, 4)
        Unit quaternions ``x, y, z, w`` of {S} in {W} (validated by the caller).

    Returns
    -------
    keep_mask : ndarray of bool, shape (n,)
        The wrench samples kept: distinct stamps (the first of a repeated stamp) inside
        ``[pose start, pose end]``.
    rot : ndarray, shape (k, 3, 3)
    pos : ndarray, shape (k, 3)
        The pose at the kept wrench stamps in increasing stamp order, i.e. at
        ``wrench_t[report.wrench_index]`` (which is ``wrench_t[keep_mask]`` when the wrench
        came in order).
    report : AlignReport

    Raises
    ------
    AlignError
        Fewer than 2 distinct pose stamps, or no wrench stamp inside the pose span.
    """
    w_t = _stamps("wrench_t", wrench_t)
    p_t = _stamps("pose_t", pose_t)
    p = np.asarray(pos, dtype=float)
    q = np.asarray(quat, dtype=float)
    if p.shape != (p_t.size, 3) or q.shape != (p_t.size, 4):
        raise ValueError(
            f"pos and quat need shapes ({p_t.size}, 3) and ({p_t.size}, 4), got {p.shape} and {q.shape}"
        )
    keep_mask, p_index, report = _align(w_t, p_t)
    rot_k, pos_k = interpolate_pose(p_t[p_index], p[p_index], q[p_index], w_t[report.wrench_index])
    return keep_mask, rot_k, pos_k, report


def align_joints_to_wrench(
    wrench_t: ArrayLike, joint_t: ArrayLike, joints: ArrayLike
) -> tuple[BoolArray, Array, AlignReport]:
    """Joint angles at each wrench stamp inside the joint stream's span, linearly.

    Interpolating the joints and then running forward kinematics is exact where stamps
    coincide and, between samples, as good as interpolating the pose.

    Parameters
    ----------
    wrench_t : array_like, shape (n,)
        Wrench stamps (s), in the order received.
    joint_t : array_like, shape (m,)
        Joint-state stamps (s), same time base.
    joints : array_like, shape (m, d)
        Joint angles, rad.

    Returns
    -------
    keep_mask : ndarray of bool, shape (n,)
    joints : ndarray, shape (k, d)
        At ``wrench_t[report.wrench_index]``.
    report : AlignReport

    Raises
    ------
    AlignError
        As :func:`align_pose_to_wrench`.
    """
    w_t = _stamps("wrench_t", wrench_t)
    j_t = _stamps("joint_t", joint_t)
    q = np.asarray(joints, dtype=float)
    if q.ndim != 2 or q.shape[0] != j_t.size:
        raise ValueError(f"joints need shape ({j_t.size}, d), got {q.shape}")
    keep_mask, j_index, report = _align(w_t, j_t)
    q_k = interpolate_linear(j_t[j_index], q[j_index], w_t[report.wrench_index])
    return keep_mask, q_k, report
