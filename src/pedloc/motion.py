"""The hand's motion before the pull (SPEC.md): the still hand's reference position, its
pose noise, and the sample where the pull starts.

Only the pose stream enters here: the tare and the window's end, which read the wrench,
are :mod:`pedloc.window`'s. Nothing after the first sample the hand is clearly away from
its still position is read (nor after the reference period, :data:`REFERENCE_S`), so a
stream that has pushed those samples gets the answer the whole recording gives.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._typing import Array

__all__ = ["REFERENCE_S", "find_pull_start", "pose_noise", "still_reference"]

#: Seconds at the start of a recording taken as the still hand's reference position.
REFERENCE_S = 0.1

#: Seconds over which the hand's position is smoothed to tell motion from pose noise.
_SMOOTH_S = 0.02
#: The smoothed motion counts once it is this many of its noise σ from the still hand...
_DETECT_SIGMAS = 5.0
#: ... or this far (m), whichever is more: a noiseless pose stream's resolution.
_DETECT_FLOOR_M = 1e-5
#: The still hand's smoothed position stays within this many detection thresholds.
_STILL_BAND = 2.0
#: The onset fit runs until the smoothed motion is this many detection thresholds.
_FIT_TO = 3.0


def find_pull_start(
    stamp_s: ArrayLike, sensor2world_pos: ArrayLike, *, motion_threshold: float = 0.001
) -> tuple[int, int] | None:
    """Where the pull starts, from the hand's motion, and where the still hand before it began.

    The still hand's position is the median over the recording's first 0.1 s, and the
    pose noise σ per axis the MAD of the positions' first differences there (about their
    median, so a hand already moving at constant speed does not inflate it; white noise of
    σ gives differences of σ √2). The hand has moved once it is `motion_threshold` away.
    No single sample decides when it began: the positions are smoothed over 20 ms and
    projected on the direction the hand moved in, and the motion is found where that
    smoothed travel last rose above five of its noise σ (at least 10 µm) before the hand
    moved `motion_threshold`. Its onset is then a fit of the raw travel over time — still
    (zero) up to the start, then a straight line — from 0.1 s before that crossing until
    the smoothed travel is three times as far: the pull's first sample is the one after the
    hinge that minimises the squared misfit, or, if earlier, the one after the last whose
    raw travel lay within five σ (on a noiseless ramp: the first that moved). White noise
    only spreads the minimum by a sample or two, and a slow, accelerating start is traced
    back towards its onset. The
    still run is the stretch before the start whose smoothed position (from samples before
    the start alone) stays within twice the detection threshold of the still hand.

    Nothing after the first sample `motion_threshold` away enters, but for the reference
    period's samples when the hand moved within it (the sampling interval too is the
    median up to that sample), so a stream that has pushed both finds the start the batch
    window finds.

    Returns
    -------
    (start, still_from) : tuple of int, or None
        The pull's first sample and the first sample of the still run before it
        (``still_from == start`` when the hand was never still); ``None`` if the hand
        never moves `motion_threshold` away.
    """
    t = np.asarray(stamp_s, dtype=float)
    pos = np.asarray(sensor2world_pos, dtype=float)
    n_ref, ref = still_reference(t, pos)
    rel = pos - ref
    disp = np.linalg.norm(rel, axis=1)
    moved = np.flatnonzero(disp > motion_threshold)
    if moved.size == 0:
        return None
    first_moved = int(moved[0])
    sigma = pose_noise(pos[: min(n_ref, first_moved)])
    dt = float(np.median(np.diff(t[: first_moved + 1]))) if first_moved > 0 else 1.0
    half = max(1, round(0.5 * _SMOOTH_S / dt)) if dt > 0 else 1
    # one σ of the smoothed position along an axis, and of its distance in 3-D
    thr = max(_DETECT_SIGMAS * sigma / np.sqrt(2 * half + 1), _DETECT_FLOOR_M)
    direction = rel[first_moved] / disp[first_moved]
    travel = rel[: first_moved + 1] @ direction
    smooth = _moving_mean(travel, half)
    below = np.flatnonzero(smooth[:first_moved] <= thr)
    if not below.size:
        return 0, 0
    crossed = int(below[-1]) + 1
    far = np.flatnonzero(smooth[crossed:] >= _FIT_TO * thr)
    fit_end = min(crossed + (int(far[0]) if far.size else first_moved - crossed) + half,
                  first_moved)
    fit_from = max(0, crossed - n_ref)
    start = fit_from + _hinge_onset(travel[fit_from: fit_end + 1]) + 1
    # a noiseless start is no later than the last raw sample within the noise (+1)
    raw_below = np.flatnonzero(travel[:first_moved] <= max(_DETECT_SIGMAS * sigma,
                                                           _DETECT_FLOOR_M))
    raw = int(raw_below[-1]) + 1 if raw_below.size else 0
    start = min(max(start, 1), crossed + half, max(raw, 1))
    # the still run: the smoothed distance from the still hand, from samples before the start
    band = _STILL_BAND * max(_DETECT_SIGMAS * sigma * np.sqrt(3.0) / np.sqrt(2 * half + 1),
                             _DETECT_FLOOR_M)
    still_dist = np.linalg.norm(_moving_mean(rel[:start], half), axis=1)
    outside = np.flatnonzero(still_dist > band)
    still_from = int(outside[-1]) + 1 if outside.size else 0
    return start, still_from


def still_reference(stamp_s: Array, sensor2world_pos: Array) -> tuple[int, Array]:
    """The still hand's reference: its samples in the recording's first :data:`REFERENCE_S`
    (at least three) and their median position, shape (3,).

    Fixed once a sample stamped :data:`REFERENCE_S` after the first has come, so a
    stream can take it then and test each later sample's distance from it.
    """
    n_ref = max(3, int(np.searchsorted(stamp_s, stamp_s[0] + REFERENCE_S)))
    return n_ref, np.median(sensor2world_pos[:n_ref], axis=0)


def pose_noise(pos: Array) -> float:
    """The white noise σ of a pose stream's positions `pos` (k, 3), m.

    Per axis, 1.4826 times the MAD of the first differences about their median, over
    √2 (white noise of σ gives differences of σ √2; about their median, a hand moving at
    constant speed adds nothing); the result is the norm of the three over √3, the
    per-axis σ for isotropic noise. Fewer than four samples give 0.
    """
    if pos.shape[0] < 4:
        return 0.0
    d1 = np.diff(pos, axis=0)
    mad = np.median(np.abs(d1 - np.median(d1, axis=0)), axis=0)
    return float(np.linalg.norm(1.4826 * mad / np.sqrt(2.0)) / np.sqrt(3.0))


def _moving_mean(x: Array, half: int) -> Array:
    """Mean of `x` over ``[i - half, i + half]`` clipped to its ends, along the first axis."""
    n = x.shape[0]
    if n == 0:
        return x.copy()
    c = np.concatenate((np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)))
    i = np.arange(n)
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, n)
    span = (hi - lo).reshape((n,) + (1,) * (x.ndim - 1))
    return np.asarray((c[hi] - c[lo]) / span)


def _hinge_onset(s: Array) -> int:
    """The hinge: the sample j minimising the squared misfit of ``s_i = 0`` (i < j) and
    ``s_i = b (i - j)`` (i >= j, b fitted by least squares) over `s` (length m >= 1)."""
    m = s.size
    if m < 3:
        return 0
    i = np.arange(m, dtype=float)
    c_s2 = np.concatenate(([0.0], np.cumsum(s * s)))
    c_s = np.concatenate(([0.0], np.cumsum(s)))
    c_is = np.concatenate(([0.0], np.cumsum(i * s)))
    j = np.arange(m - 1, dtype=float)          # at least two samples after j
    jj = j.astype(np.intp)
    # over i >= j: sum s (i - j) and sum (i - j)^2 (k = 0 .. m - 1 - j)
    sxy = (c_is[m] - c_is[jj]) - j * (c_s[m] - c_s[jj])
    kk = m - 1 - j
    sxx = kk * (kk + 1) * (2 * kk + 1) / 6.0
    b = np.maximum(sxy, 0.0) / sxx
    sse = c_s2[m] - 2.0 * b * sxy + b * b * sxx
    return int(np.argmin(sse))
