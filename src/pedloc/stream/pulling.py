r"""The pull, sample by sample: where its window ends, its running estimates, its final fit.

:class:`Pulling` takes over once the pull's start and the tare are known
(:mod:`pedloc.stream.detect`). Each push of the pull

- is tared and moved to {W} as it comes (:meth:`~pedloc.stream.pull.WorldRows.append`: a
  few dozen float operations; a joint push's forward kinematics in floats too,
  :class:`~pedloc.stream.pull.JointPoses`);
- ends the window where :func:`pedloc.window.window_end` would end it: the first sample
  whose tared |F| reaches the threshold and that is not saturated (a spike is left out of
  the window, as in the batch). When the next sample may reach the threshold (twice the
  last rise, or four times the running mean rise, would take it there), the clean window
  through it is built ahead, over rows written in place: the threshold's push is then an
  ordinary push and the fit;
- at ``estimate_hz`` of stamps, fits the window so far for a running estimate, which
  :class:`~pedloc.stream.stop.StopRule` may find sure enough to stop the pull.

What a push says comes back as :class:`~pedloc.stream.events.StreamEvent`\ s; a ``stop``,
``threshold`` or ``error`` event ends the pick.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..config import SignalConfig
from ..errors import PedlocError
from ..solvers import Estimate
from ..window import Window, beyond_spike_reach, check_passive, saturated_samples, window_end
from .events import StreamEvent, error_event
from .fit import WindowFit
from .pull import NO_SATURATION, JointPoses, SampleBuffers, WorldRows, rotation_row
from .stop import StopRule

__all__ = ["Pulling"]

_NO_EVENTS: tuple[StreamEvent, ...] = ()
#: The running mean |rise| per sample of the tared |F|: its gain (about 16 samples).
_RISE_GAIN = 1.0 / 16.0


class Pulling:
    """The pull from its start: each sample's tared |F|, the window's end, the running
    estimates and the stop, the final fit.

    Parameters
    ----------
    samples : SampleBuffers
        The localiser's buffers (every pushed sample; rows are appended there first).
    rows : WorldRows
        The pull's rows in {W}, from its start, tared.
    signal : SignalConfig
        The threshold and the batch window's rules.
    fit : WindowFit
        The method's fit of a window.
    estimates : list of Estimate
        Where the running estimates go (the localiser's list).
    estimate_period_s : float
        Stamps between running estimates, s (``inf``: none).
    stop : StopRule or None
        When a running estimate may stop the pull (None: never).
    joints : JointPoses or None
        A joint push's pose, for joint pushes; None for pose pushes.
    """

    def __init__(self, samples: SampleBuffers, rows: WorldRows, signal: SignalConfig,
                 fit: WindowFit, estimates: list[Estimate], *, estimate_period_s: float,
                 stop: StopRule | None, joints: JointPoses | None) -> None:
        self._buf = samples
        self._rows = rows
        self.start = rows.start
        self._signal = signal
        self._threshold = float(signal.tension_threshold)
        self._rated = signal.force_range_n is not None or signal.torque_range_nm is not None
        self._fit_window = fit
        self._estimates = estimates
        self._period = estimate_period_s
        self._next_estimate = math.inf
        self._stop = stop
        self._joints = joints
        self._last_f = 0.0                     # the last pushed sample's tared |F|
        self._mean_rise = 0.0                  # a running mean of its |rise| per sample
        self._ahead: tuple[int, Window] | None = None   # a window built ahead of its end
        self._max_f = self._max_tau = 0.0   # the pull's largest tared |F| and |τ| so far
        self._saturated = np.zeros(0, dtype=bool)   # over the final window's rows
        self._spikes = np.zeros(0, dtype=bool)      # the rows window_end left out so far

    def __getstate__(self) -> dict[str, object]:
        # the window built ahead is views of the buffers, whose copy it would not see
        # written: a copy builds its window again at the fit (the same window)
        return {**self.__dict__, "_ahead": None}

    def begin(self, n: int) -> tuple[StreamEvent, ...]:
        """Take the rows [start, n) pushed before the start was found, in one chunk: they
        may already have reached the threshold, or be due a running estimate."""
        b = self._buf
        start = self.start
        self._next_estimate = float(b.stamp_s[start]) + self._period
        self._to_world(n)
        rows = self._rows
        tared = np.linalg.norm(b.force_s[start:n] - rows.tare_force_s, axis=1)
        self._max_f = float(tared.max())
        self._last_f = float(tared[-1])
        self._max_tau = float(np.linalg.norm(b.torque_s[start:n] - rows.tare_torque_s, axis=1).max())
        if (tared >= self._threshold).any():
            end = self._window_end(n - 1)
            if end is not None:
                return (self._final(end, float(tared[end - start]), n - 1),)
        t = float(b.stamp_s[n - 1])
        if n - 1 > start and t >= self._next_estimate:
            return self._running(n - 1, t, float(tared[-1]))
        return _NO_EVENTS

    def push(self, i: int, t: float, force_s: tuple[float, float, float],
             torque_s: tuple[float, float, float], raw: tuple[float, ...] | None,
             position_w: tuple[float, float, float] | None,
             rot: Array | None) -> tuple[StreamEvent, ...]:
        """Take row `i` of the pull (stamp `t`; the wrench as pushed, force_sign and the
        correction applied; the raw pose, the position or the rotation as
        :meth:`_world_row` takes them), already written to the buffers."""
        rows = self._rows
        if rows.end == i:
            self._world_row(i, force_s, torque_s, raw, position_w, rot)
        # x * x, not x ** 2: a float's power raises OverflowError where a garbage sample's
        # square overflows (the product is inf, which the batch rules handle)
        a, b, c = rows.tare_f
        x, y, z = force_s[0] - a, force_s[1] - b, force_s[2] - c
        force = math.sqrt(x * x + y * y + z * z)
        a, b, c = rows.tare_tau
        x, y, z = torque_s[0] - a, torque_s[1] - b, torque_s[2] - c
        torque = math.sqrt(x * x + y * y + z * z)
        self._max_f = max(self._max_f, force)
        self._max_tau = max(self._max_tau, torque)
        rise, self._last_f = abs(force - self._last_f), force
        self._mean_rise += _RISE_GAIN * (rise - self._mean_rise)
        if force < self._threshold:
            # the next sample may reach the threshold: twice the last rise, or four times
            # the mean |rise| (3 sigma of the force's noise where the noise makes the rise)
            if force + max(2.0 * rise, 4.0 * self._mean_rise) >= self._threshold:
                self._window_ahead(i + 1)
        else:
            # the batch rule ends here unless this or an earlier sample is saturated; when
            # none can be (no rated range, and nothing within reach of the spike test) the
            # rule's answer is known without asking it
            if not self._rated and beyond_spike_reach(self._max_f, self._max_tau, self._signal):
                self._saturated = NO_SATURATION
                return (self._final(i, force, i),)
            if self._window_end(i) == i:
                return (self._final(i, force, i),)
        if t < self._next_estimate:
            return _NO_EVENTS
        return self._running(i, t, force)

    # ------------------------------------------------------------ the pull's rows

    def _world_row(self, i: int, force_s: tuple[float, float, float],
                   torque_s: tuple[float, float, float], raw: tuple[float, ...] | None,
                   position_w: tuple[float, float, float] | None, rot: Array | None) -> None:
        """Row `i` (pushed during the pull) in {W} as it comes, so that at the threshold
        only the fit remains (:meth:`WorldRows.append`; a pose push's rotation from
        :func:`~pedloc.stream.pull.rotation_row` of its quaternion `raw`, a joint push's
        pose from :class:`~pedloc.stream.pull.JointPoses` of its joint angles `raw`, an
        aligned push's `rot` as it came)."""
        b = self._buf
        r: tuple[float, ...]
        if rot is not None:
            r = tuple(rot.ravel().tolist())
        elif self._joints is not None:
            assert raw is not None
            r, position_w = self._joints(raw)
            b.rot_flat[i] = r
            b.pos[i] = position_w
        else:
            assert raw is not None
            r = rotation_row(raw)
            b.rot_flat[i] = r
        assert position_w is not None
        self._rows.append(r, position_w, force_s, torque_s)
        b.ready = max(b.ready, i + 1)

    def _to_world(self, n: int) -> None:
        """The pull's {W} rows up to `n` (exclusive), in one chunk."""
        rows = self._rows
        lo = rows.end
        if n <= lo:
            return
        b = self._buf
        b.poses(n, self._joints)
        rows.fill(b.rot[lo:n], b.pos[lo:n], b.force_s[lo:n], b.torque_s[lo:n])

    # ------------------------------------------------------------- the window

    def _tared(self, lo: int, hi: int) -> tuple[Array, Array]:
        rows = self._rows
        b = self._buf
        return b.force_s[lo:hi] - rows.tare_force_s, b.torque_s[lo:hi] - rows.tare_torque_s

    def _window_end(self, upto: int) -> int | None:
        """The window's end among rows [start, upto] by the batch rule
        (:func:`~pedloc.window.window_end`: a saturated sample does not end it), or None."""
        start = self.start
        b = self._buf
        f, tau = self._tared(start, upto + 1)
        end, saturated = window_end(f, tau, b.force_s[start:upto + 1], b.torque_s[start:upto + 1],
                                    self._signal, known=self._spikes)
        if end is None:
            self._spikes = saturated      # the next look resumes from these
            return None
        self._saturated = saturated[: end + 1]
        return start + end

    def _window(self, end: int, saturated: NDArray[np.bool_]) -> Window:
        """The window from the pull's start to `end` (inclusive) without the `saturated`
        samples: what the batch window holds."""
        self._to_world(end + 1)
        return self._rows.window(end, saturated, self._buf, self._signal)

    def _window_ahead(self, end: int) -> None:
        """The clean window through `end`, built before its last row has come
        (:meth:`WorldRows.window_ahead`), when the next sample may reach the threshold."""
        window = self._rows.window_ahead(end, self._buf, self._signal)
        if window is not None:
            self._ahead = (end, window)

    # --------------------------------------------------------------- the fits

    def _fit(self, end: int, saturated: NDArray[np.bool_]) -> Estimate:
        ahead = self._ahead
        if ahead is not None and ahead[0] == end and not saturated.any():
            self._to_world(end + 1)          # joint pushes: the chunk's rows, in place
            window = ahead[1]
        else:
            window = self._window(end, saturated)
        check_passive(window, "stream")      # as extract_window: force_along_motion
        return self._fit_window(window, self._rows, end, self._buf, saturated)

    def _running(self, i: int, t: float, force: float) -> tuple[StreamEvent, ...]:
        """A running estimate on the window through row `i` (stamp `t`, tared |F| `force`),
        and the stop if it is sure enough; the next one is due a period later."""
        self._next_estimate = t + self._period
        start = self.start
        if i - start + 1 < self._signal.min_window_samples:
            return _NO_EVENTS
        b = self._buf
        f, tau = self._tared(start, i + 1)
        saturated = saturated_samples(f, tau, b.force_s[start:i + 1], b.torque_s[start:i + 1],
                                      self._signal)
        try:
            est = self._fit(i, saturated)
        except PedlocError:
            return _NO_EVENTS
        if est.status != "ok":   # non_finite, diverged: no running estimate to act on
            return _NO_EVENTS
        self._estimates.append(est)
        events = [StreamEvent("estimate", t, i, force_n=force, estimate=est)]
        held = self._stop.look(est, force) if self._stop is not None else None
        if held is not None:
            # the stop's radius holds the last looks' spheres (pedloc.stream.stop)
            final = dataclasses.replace(est, radius95_cm=held)
            events.append(StreamEvent("stop", t, i, force_n=force, estimate=final))
        return tuple(events)

    def _final(self, end: int, force: float, last: int) -> StreamEvent:
        """The final estimate on the window ending at `end` (:meth:`_window_end` found it;
        `last`: the last row pushed, which an error refers to)."""
        t = float(self._buf.stamp_s[end])
        try:
            est = self._fit(end, self._saturated)
        except PedlocError as exc:
            return error_event(exc, float(self._buf.stamp_s[last]), last)
        if est.status != "ok":   # as the batch: no usable estimate, and the status says why
            return StreamEvent("error", t, end, force_n=force, status=est.status,
                               message=est.message)
        return StreamEvent("threshold", t, end, force_n=force, estimate=est)
