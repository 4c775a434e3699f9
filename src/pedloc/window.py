"""The pull window (SPEC.md): where the pull starts, the tare, and the samples up to 5 N.

A recording starts with the grasp settled and the hand still. The pull's start is found
from the hand's motion (or taken from ``pull_start``); force and torque are tared in {S}
with their mean over the still hand just before it (at most ``tare_duration``, 0.2 s);
the window runs from the pull's start up to and including the first sample whose tared
|F| reaches ``tension_threshold``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._typing import Array
from .config import SignalConfig
from .errors import DataError, FitError, UsageError
from .frames import invert, transform_points, wrench_world_from_sensor
from .motion import REFERENCE_S, find_pull_start, still_reference
from .pick import Pick

__all__ = [
    "ALONG_MOTION_INDEX",
    "MAX_SATURATED_FRACTION",
    "REFERENCE_S",
    "SPIKE_RATIO",
    "PullStart",
    "Window",
    "WindowError",
    "beyond_spike_reach",
    "check_passive",
    "extract_window",
    "find_pull_start",
    "kept_samples",
    "pull_start_and_tare",
    "robust_tare",
    "saturated_samples",
    "still_reference",
    "window_end",
]


class WindowError(FitError):
    """A pick has no usable window; ``status`` says why (SPEC.md's status names)."""


@dataclass(frozen=True)
class Window:
    """The samples of the first tensioning pull, tared, in {W}.

    Attributes
    ----------
    stamp_s : ndarray, shape (n,)
        Time, s (pick time base).
    force_w : ndarray, shape (n, 3)
        Tared force in {W}, N (what the environment exerts on the hand).
    torque_w : ndarray, shape (n, 3)
        Tared torque about {W}'s origin, in {W}, N m.
    fruit_w : ndarray, shape (n, 3)
        The fruit centre r_a,t in {W} (the hand's pose applied to ``fruit_in_sensor``), m.
    sensor2world_rot : ndarray, shape (n, 3, 3)
    sensor2world_pos : ndarray, shape (n, 3)
        The pose of {S} in {W} at each sample.
    start_index, end_index : int
        The window is ``pick[start_index : end_index + 1]``.
    tare_force_s, tare_torque_s : ndarray, shape (3,)
        The still hand's mean wrench in {S} that was subtracted.
    n_still : int
        Samples the tare averaged.
    pull_start_given : bool
        Whether the start came from ``pull_start`` rather than the hand's motion.
    fruit_in_sensor : ndarray, shape (3,)
        r_a in {S}, m.
    saturated_index : tuple of int
        Pick indices between ``start_index`` and ``end_index`` left out of the window as
        saturated (:func:`saturated_samples`); empty for a clean pull.
    """

    stamp_s: Array
    force_w: Array
    torque_w: Array
    fruit_w: Array
    sensor2world_rot: Array
    sensor2world_pos: Array
    start_index: int
    end_index: int
    tare_force_s: Array
    tare_torque_s: Array
    n_still: int
    pull_start_given: bool
    fruit_in_sensor: Array
    saturated_index: tuple[int, ...] = ()

    @property
    def n_samples(self) -> int:
        """Samples in the window."""
        return int(self.stamp_s.shape[0])

    @property
    def start_s(self) -> float:
        """Time of the window's first sample, s."""
        return float(self.stamp_s[0])

    @property
    def end_s(self) -> float:
        """Time of the window's last sample, s."""
        return float(self.stamp_s[-1])

    @property
    def duration_s(self) -> float:
        """Last minus first stamp, s."""
        return self.end_s - self.start_s

    @property
    def fruit0_w(self) -> Array:
        """r_a0: the fruit centre at the window's first sample, in {W}, shape (3,)."""
        return self.fruit_w[0]

    def world_to_s0(self, points_w: ArrayLike) -> Array:
        """Points in {W} expressed in {S0} ({S} at the window's first sample); shape (..., 3)."""
        rot, pos = invert(self.sensor2world_rot[0], self.sensor2world_pos[0])
        return transform_points(rot, pos, points_w)


@dataclass(frozen=True)
class PullStart:
    """Where the pull starts and the still hand's tare (the window's first half).

    Attributes
    ----------
    start : int
        The pull's first sample.
    tare_from : int
        The first sample the tare averaged (``[tare_from, start)``).
    tare_force_s, tare_torque_s : ndarray, shape (3,)
        The still hand's mean force (N) and torque (N m) in {S}.
    given : bool
        Whether the start came from ``pull_start`` rather than the hand's motion.
    """

    start: int
    tare_from: int
    tare_force_s: Array
    tare_torque_s: Array
    given: bool

    @property
    def n_still(self) -> int:
        """Samples the tare averaged."""
        return self.start - self.tare_from


def pull_start_and_tare(
    stamp_s: Array,
    force_s: Array,
    torque_s: Array,
    sensor2world_pos: Array,
    signal: SignalConfig,
    *,
    pull_start_s: float | None = None,
    where: str = "pick",
) -> PullStart:
    """The pull's start (:func:`find_pull_start`, or `pull_start_s`) and the tare before it.

    The samples given may end anywhere after the hand's first clear motion and the
    still hand's reference period (:data:`REFERENCE_S`): the answer is the one the whole
    recording gives (a stream asks it as soon as it has both).

    Parameters
    ----------
    stamp_s : ndarray, shape (n,)
    force_s, torque_s : ndarray, shape (n, 3)
        As recorded in {S} (``force_sign`` applied), N and N m.
    sensor2world_pos : ndarray, shape (n, 3)
    signal : SignalConfig
    pull_start_s : float, optional
    where : str
        What to name in messages.

    Raises
    ------
    WindowError
        ``threshold_not_reached`` (the hand never moves, or `pull_start_s` is after the
        samples), ``no_still_segment``, ``saturated`` (:func:`robust_tare`).
    """
    t = stamp_s
    if pull_start_s is not None:
        if not np.isfinite(pull_start_s):
            raise WindowError(f"{where}: pull_start {pull_start_s} is not finite",
                              status="no_still_segment")
        start = int(np.searchsorted(t, pull_start_s, side="left"))
        if start == 0:
            raise WindowError(
                f"{where}: pull_start = {pull_start_s:.4g} s is at or before the recording's "
                f"first sample ({t[0]:.4g} s): nothing still before it to tare on",
                status="no_still_segment")
        if start >= t.size:
            raise WindowError(
                f"{where}: pull_start = {pull_start_s:.4g} s is after the recording ends "
                f"({t[-1]:.4g} s)", status="threshold_not_reached")
        still_from = 0
    else:
        found = find_pull_start(t, sensor2world_pos, motion_threshold=signal.motion_threshold)
        if found is None:
            raise WindowError(
                f"{where}: the hand never moves {signal.motion_threshold * 1000:.3g} mm: no pull "
                f"found", status="threshold_not_reached")
        start, still_from = found
    tare_from = max(still_from, int(np.searchsorted(t, t[start] - signal.tare_duration)))
    n_still = start - tare_from
    if n_still < signal.min_still_samples:
        raise WindowError(
            f"{where}: {n_still} still sample(s) before the pull at t = {t[start]:.4g} s, need "
            f"{signal.min_still_samples} to tare on", status="no_still_segment")
    tare_f, tare_tau = robust_tare(force_s[tare_from:start], torque_s[tare_from:start],
                                   signal, where=f"{where}: the still hand before t = "
                                                 f"{t[start]:.4g} s")
    return PullStart(start=start, tare_from=tare_from, tare_force_s=tare_f,
                     tare_torque_s=tare_tau, given=pull_start_s is not None)


def kept_samples(saturated: NDArray[np.bool_], stamp_s: Array, signal: SignalConfig,
                 *, where: str = "pick") -> NDArray[np.intp]:
    """The samples of a cut window that enter the fit: those not saturated.

    Parameters
    ----------
    saturated : ndarray of bool, shape (m,)
        Over the window's samples, its start to its end inclusive (:func:`window_end`).
    stamp_s : ndarray, shape (m,)
        Their stamps (for messages).

    Returns
    -------
    ndarray of int, shape (k,)
        Indices into the window's samples.

    Raises
    ------
    WindowError
        ``saturated`` (more than :data:`MAX_SATURATED_FRACTION` left out),
        ``window_too_short`` (fewer than ``min_window_samples`` left).
    """
    m = saturated.size
    kept = np.flatnonzero(~saturated)
    n_saturated = m - kept.size
    if n_saturated > m * MAX_SATURATED_FRACTION:
        raise WindowError(
            f"{where}: {n_saturated} of the window's {m} samples (t = "
            f"{stamp_s[0]:.4g}–{stamp_s[-1]:.4g} s) are saturated, more than "
            f"{MAX_SATURATED_FRACTION:.0%} can be left out", status="saturated")
    if kept.size < signal.min_window_samples:
        raise WindowError(
            f"{where}: the window holds {kept.size} sample(s) (t = {stamp_s[0]:.4g}–"
            f"{stamp_s[-1]:.4g} s), need {signal.min_window_samples}", status="window_too_short")
    return kept


def _check_arguments(pick: object, fruit_in_sensor: object, signal: object) -> None:
    def kind(value: object) -> str:
        return "None" if value is None else f"a {type(value).__name__}"

    if not isinstance(pick, Pick):
        raise UsageError(f"pick: expected a pedloc Pick, found {kind(pick)}")
    if not isinstance(signal, SignalConfig):
        raise UsageError(f"signal: expected a pedloc SignalConfig (config.signal), found "
                         f"{kind(signal)}")
    try:
        shape = np.asarray(fruit_in_sensor, dtype=float).shape
    except (TypeError, ValueError):
        shape = None
    if shape != (3,):
        raise UsageError(f"fruit_in_sensor: expected 3 numbers (m, in {{S}}), found "
                         f"{fruit_in_sensor!r}")


def extract_window(
    pick: Pick,
    *,
    fruit_in_sensor: ArrayLike,
    signal: SignalConfig,
    pull_start_s: float | None = None,
    wrench_correction: ArrayLike | None = None,
) -> Window:
    """Find, tare and cut the pull window of a pick.

    Parameters
    ----------
    pick : Pick
    fruit_in_sensor : array_like, shape (3,)
        r_a in {S}, m.
    signal : SignalConfig
        Threshold and window settings.
    pull_start_s : float, optional
        When the pull began (pick time base); found from the hand's motion when omitted.
    wrench_correction : array_like, shape (6, 6), optional
        ``[calibration] wrench_correction``: C in ``W = C W_recorded``, ``W = (F, τ)`` in
        {S}, applied to every sample before anything else (the tare's outlier screen and
        the saturation check then see the corrected wrench). The pick already holds
        ``force_sign`` times the recording, and C commutes with that scalar, so the
        correction is exactly "before ``force_sign``"; it is applied before the tare as
        SPEC.md asks, though the tare is a mean (linear: ``C (W - mean W) = C W - mean C W``)
        and would commute with it too, were it not for the screen that picks its samples.

    Raises
    ------
    WindowError
        ``no_still_segment`` (nothing still before the pull to tare on),
        ``threshold_not_reached`` (the tared |F| never reaches the threshold),
        ``window_too_short`` (fewer than ``min_window_samples``),
        ``force_along_motion`` (:func:`check_passive`).
    DataError
        ``missing_stream`` if the pose stream ended before the window did.
    UsageError
        If `pick` is not a Pick, `signal` not a SignalConfig, or `fruit_in_sensor` not
        3 numbers (:func:`pedloc.window_for` builds all three from a Config).
    """
    _check_arguments(pick, fruit_in_sensor, signal)
    if wrench_correction is not None:
        c = np.asarray(wrench_correction, dtype=float).reshape(6, 6)
        wrench = np.concatenate((pick.force_s, pick.torque_s), axis=1) @ c.T
        pick = replace(pick, force_s=wrench[:, :3], torque_s=wrench[:, 3:])
    t = pick.stamp_s
    where = pick.source or "pick"
    ps = pull_start_and_tare(t, pick.force_s, pick.torque_s, pick.sensor2world_pos, signal,
                             pull_start_s=pull_start_s, where=where)
    start, n_still, tare_f, tare_tau = ps.start, ps.n_still, ps.tare_force_s, ps.tare_torque_s
    force_s = pick.force_s[start:] - tare_f
    end_rel, saturated = window_end(force_s, pick.torque_s[start:] - tare_tau,
                                    pick.force_s[start:], pick.torque_s[start:], signal)
    if end_rel is None:
        with np.errstate(over="ignore", invalid="ignore"):
            magnitude = np.where(saturated, 0.0, np.linalg.norm(force_s, axis=1))
        if pick.pose_end_s is not None:
            raise DataError(
                f"{where}: the pose stream ends at t = {pick.pose_end_s:.4g} s, before the "
                f"window ends (tared |F| {magnitude.max():.3g} N < "
                f"{signal.tension_threshold:g} N by then)", status="missing_stream")
        raise WindowError(
            f"{where}: tared |F| peaks at {magnitude.max():.3g} N after the pull's start at "
            f"t = {t[start]:.4g} s, never reaching {signal.tension_threshold:g} N",
            status="threshold_not_reached")
    end = start + end_rel
    kept = kept_samples(saturated[: end - start + 1], t[start: end + 1], signal, where=where)
    sl = start + kept
    rot = pick.sensor2world_rot[sl]
    pos = pick.sensor2world_pos[sl]
    force_w, torque_w = wrench_world_from_sensor(rot, pos, force_s[kept], pick.torque_s[sl] - tare_tau)
    r_a = np.asarray(fruit_in_sensor, dtype=float)
    window = Window(
        stamp_s=t[sl].copy(),
        force_w=force_w,
        torque_w=torque_w,
        fruit_w=transform_points(rot, pos, r_a),
        sensor2world_rot=rot.copy(),
        sensor2world_pos=pos.copy(),
        start_index=start,
        end_index=end,
        tare_force_s=tare_f,
        tare_torque_s=tare_tau,
        n_still=n_still,
        pull_start_given=ps.given,
        fruit_in_sensor=r_a.copy(),
        saturated_index=tuple(int(i) for i in start + np.flatnonzero(saturated[: end - start + 1])),
    )
    check_passive(window, where)
    return window


# --- passivity: a stem pulled from rest stores energy -------------------------------

#: The force's mean component along the fruit's motion, as a fraction of its magnitude,
#: beyond which a window is ``force_along_motion`` (:func:`check_passive`).
ALONG_MOTION_INDEX = 0.2


def check_passive(window: Window, where: str = "pick") -> None:
    r"""Refuse a window in which the environment does work on the hand.

    The tared force in the window is what the stem (and the branch behind it) exerts on
    the hand; gravity and the still hand's wrench are tared out. Stem and branch are
    passive: pulled from rest they store (elastic) or dissipate (damping, friction, a
    slipping grasp) the work the hand does, so the work the force does on the moving fruit,
    :math:`W = \sum_i \tfrac12 (F_i + F_{i+1}) \cdot (r_{a,i+1} - r_{a,i})` (trapezoid,
    {W}), is negative. A positive W means the recorded force points with the motion, which
    no pull of a stem can make: the wrench's sign (``[signal] force_sign``) or its frame
    (``flange_to_sensor``, the pose's frame) is wrong, and any fit would be confidently
    wrong (a fused fit of a sign-flipped pick lands 12-15 cm off with a 3 cm radius).

    Hand-computed case: a spring of 500 N/m pulled 10 mm along x from rest gives
    :math:`F = -500 x`, so :math:`W = -\tfrac12 \cdot 500 \cdot 0.01^2 = -0.025` J: passive.

    The index :math:`W / \sum_i |\bar F_i|\,|\Delta r_{a,i}|` is the force's mean
    component along the motion, -1 (straight against it) to +1; the window is refused when
    it exceeds :data:`ALONG_MOTION_INDEX`, a margin over zero so that a pull nearly across
    the stem, whose index sits near zero, is not refused on noise (on pedloc's own
    simulations and the example picks the index lies between -1 and -0.28).

    Raises
    ------
    WindowError
        ``force_along_motion``.
    """
    f, r = window.force_w, window.fruit_w
    if f.shape[0] < 2:
        return
    # the work first (a few µs on 500 rows: the stream checks every running estimate);
    # the scale only when the work is positive
    sum_f, step = f[1:] + f[:-1], r[1:] - r[:-1]
    work = 0.5 * float(np.vdot(sum_f, step))
    if not work > 0.0:
        return
    scale = 0.5 * float(np.sum(np.linalg.norm(sum_f, axis=1) * np.linalg.norm(step, axis=1)))
    if not work > ALONG_MOTION_INDEX * scale:
        return
    raise WindowError(
        f"{where}: the tared force points with the fruit's motion over the pull (it does "
        f"{work:.3g} J of work on the hand, mean {work / scale:+.2f} of |F| along the motion), "
        "which a stem pulled from rest cannot do: check [signal] force_sign and the sensor's "
        "frame (flange_to_sensor, the pose's frame)", status="force_along_motion")


# --- saturation: samples beyond the sensor's range, or lone spikes, are left out ---------

#: Without a rated range, a tared |F| (|τ|) above this many times the window's median is saturated.
SPIKE_RATIO = 100.0
#: A window with more saturated samples than this fraction is ``saturated`` rather than thinned.
MAX_SATURATED_FRACTION = 0.25
#: Lever arm (m) that turns a force scale into a torque scale: the fruit is held within
#: 0.5 m of the sensor (:data:`pedloc.limits.FRUIT_IN_SENSOR_MAX_M`).
_LEVER_M = 0.5


def _rated_saturation(force_s: Array, torque_s: Array, signal: SignalConfig) -> NDArray[np.bool_]:
    """Samples with a recorded force or torque component at or beyond the sensor's rated range."""
    out = np.zeros(force_s.shape[0], dtype=bool)
    if signal.force_range_n is not None:
        out |= (np.abs(force_s) >= signal.force_range_n).any(axis=1)
    if signal.torque_range_nm is not None:
        out |= (np.abs(torque_s) >= signal.torque_range_nm).any(axis=1)
    return out


def saturated_samples(force_tared_s: ArrayLike, torque_tared_s: ArrayLike,
                      force_s: ArrayLike, torque_s: ArrayLike, signal: SignalConfig,
                      *, end: int | None = None) -> NDArray[np.bool_]:
    """Which samples are saturated.

    With ``[signal] force_range_n`` / ``torque_range_nm`` (the sensor's rated range): a
    sample whose recorded force (torque) has a component at or beyond it. Without them:
    a sample among the first ``end + 1`` whose tared |F| is more than :data:`SPIKE_RATIO`
    (100) times the median tared |F| of those samples, or whose tared |τ| is more than 100
    times their median |τ|. The medians are taken at least half the tension threshold
    (and that times 0.5 m for torque), the median of a steady ramp up to the threshold,
    so that a pull whose early samples are near zero does not call its own last sample a
    spike.

    Parameters
    ----------
    force_tared_s, torque_tared_s : array_like, shape (n, 3)
        Tared force (N) and torque (N m) in {S}.
    force_s, torque_s : array_like, shape (n, 3)
        The same as recorded (before the tare), for the rated range.
    signal : SignalConfig
    end : int, optional
        The window's last sample (index into the arrays); all samples when omitted.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    f = np.asarray(force_s, dtype=float)
    tau = np.asarray(torque_s, dtype=float)
    if signal.force_range_n is not None or signal.torque_range_nm is not None:
        return _rated_saturation(f, tau, signal)
    with np.errstate(over="ignore", invalid="ignore"):
        mag = np.linalg.norm(np.asarray(force_tared_s, dtype=float), axis=1)
        tmag = np.linalg.norm(np.asarray(torque_tared_s, dtype=float), axis=1)
    stop = mag.size if end is None else end + 1
    out = np.zeros(mag.size, dtype=bool)
    limits = _spike_limits(mag[:stop], tmag[:stop], signal)
    if limits is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            out[:stop] = (mag[:stop] > limits[0]) | (tmag[:stop] > limits[1])
    return out


def _spike_limits(mag: Array, tmag: Array, signal: SignalConfig) -> tuple[float, float] | None:
    """The tared |F| (N) and |τ| (N m) above which a sample of these is a spike
    (:func:`saturated_samples`); None when none can be (no samples, or within reach)."""
    if not mag.size or beyond_spike_reach(float(mag.max()), float(tmag.max()), signal):
        return None
    floor = 0.5 * signal.tension_threshold
    return (SPIKE_RATIO * max(float(np.median(mag)), floor),
            SPIKE_RATIO * max(float(np.median(tmag)), floor * _LEVER_M))


def beyond_spike_reach(max_force_n: float, max_torque_nm: float, signal: SignalConfig) -> bool:
    """Whether no sample can be a spike when the tared |F| and |τ| stay within these maxima.

    The spike test's medians are at least their floors, so a sample is a spike only above
    :data:`SPIKE_RATIO` times them (250 N and 62.5 N m at 5 N). Without a rated range,
    :func:`window_end` then ends at the first sample that reaches the threshold and
    leaves nothing out (a stream that tracks the maxima need not ask it).
    """
    floor = 0.5 * signal.tension_threshold
    return max_force_n <= SPIKE_RATIO * floor and max_torque_nm <= SPIKE_RATIO * floor * _LEVER_M


def window_end(force_tared_s: Array, torque_tared_s: Array, force_s: Array, torque_s: Array,
               signal: SignalConfig, *, known: NDArray[np.bool_] | None = None
               ) -> tuple[int | None, NDArray[np.bool_]]:
    """The window's last sample and the saturated samples, from the pull's start on.

    The window ends at the first sample that is not saturated and whose tared |F| reaches
    the threshold; saturated samples up to it are left out (so a lone spike neither ends
    the window nor enters the fit). Without a rated range, the spike test depends on the
    window, so the two are found together: cut, test, and cut again without the spikes,
    until the sample the window ends on is no spike (however many come in a row).

    Parameters
    ----------
    known : ndarray of bool, optional
        The saturated samples an earlier call found over the first ``known.size`` of
        these samples when it found no end (a stream's, resumed as samples come): the
        answer is the one a call from scratch gives.

    Returns
    -------
    (end, saturated) : int or None, ndarray of bool, shape (n,)
        ``end`` indexes the arrays (None: the threshold is never reached by a clean
        sample); ``saturated`` is the samples found saturated, through ``end``.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        mag = np.linalg.norm(force_tared_s, axis=1)
        tmag = np.linalg.norm(torque_tared_s, axis=1)
    saturated = _rated_saturation(force_s, torque_s, signal)
    rated = signal.force_range_n is not None or signal.torque_range_nm is not None
    if known is not None:
        saturated[: known.size] |= known
    reaching = mag >= signal.tension_threshold
    while True:          # a pass that does not return marks a sample: at most n passes
        reached = np.flatnonzero(reaching & ~saturated)
        if reached.size == 0:
            return None, saturated
        end = int(reached[0])
        if rated:
            return end, saturated
        clean = np.flatnonzero(~saturated[: end + 1])
        limits = _spike_limits(mag[clean], tmag[clean], signal)
        if limits is None:
            return end, saturated
        with np.errstate(over="ignore", invalid="ignore"):
            spikes = clean[(mag[clean] > limits[0]) | (tmag[clean] > limits[1])]
        if not spikes.size:
            return end, saturated
        saturated[spikes] = True
        if spikes.size == 1 and spikes[0] == end:
            _mark_spike_run(saturated, reaching, mag, tmag, clean[:-1], end, limits)


def _mark_spike_run(saturated: NDArray[np.bool_], reaching: NDArray[np.bool_], mag: Array,
                    tmag: Array, before: NDArray[np.intp], end: int,
                    limits: tuple[float, float]) -> None:
    """After `end`, the lone spike of its window, was left out: the spikes right after
    it that the next passes would leave out one by one, marked at once.

    Each next sample that reaches the threshold and is not below any of the window's
    other clean samples `before` in |F| or |τ| takes `end`'s place at the top of both
    medians: its window's limits are `end`'s, the samples before pass them as they did,
    so it is a spike exactly when it is beyond them; the run stops at the first sample
    that is not all of that.
    """
    tail = slice(end + 1, None)
    top_f = float(mag[before].max()) if before.size else -np.inf
    top_t = float(tmag[before].max()) if before.size else -np.inf
    with np.errstate(over="ignore", invalid="ignore"):
        run = (reaching[tail] & ~saturated[tail] & (mag[tail] >= top_f) & (tmag[tail] >= top_t)
               & ((mag[tail] > limits[0]) | (tmag[tail] > limits[1])))
    stop = np.flatnonzero(~run)
    saturated[end + 1: end + 1 + (int(stop[0]) if stop.size else run.size)] = True


def robust_tare(force_s: Array, torque_s: Array, signal: SignalConfig,
                *, where: str) -> tuple[Array, Array]:
    """The mean force and torque of the still hand, without saturated samples.

    A still hand's wrench varies by the sensor's noise, far less than the tension
    threshold (else the window would end before the pull began): a sample whose force
    lies more than the threshold from the segment's median (its torque more than the
    threshold times 0.5 m), or beyond the rated range, is left out of the mean.

    Raises
    ------
    WindowError
        ``saturated`` if fewer than half of the still samples are left.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        dev_f = np.linalg.norm(force_s - np.median(force_s, axis=0), axis=1)
        dev_t = np.linalg.norm(torque_s - np.median(torque_s, axis=0), axis=1)
    bad = _rated_saturation(force_s, torque_s, signal)
    bad |= ~(dev_f <= signal.tension_threshold)
    bad |= ~(dev_t <= signal.tension_threshold * _LEVER_M)
    keep = ~bad
    if 2 * int(keep.sum()) < keep.size:
        raise WindowError(f"{where}: {int(bad.sum())} of {keep.size} still samples are saturated "
                          f"or spiked, too few left to tare on", status="saturated")
    return force_s[keep].mean(axis=0), torque_s[keep].mean(axis=0)
