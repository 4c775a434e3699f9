r"""Localising while the pull is still going: one sample at a time, as a robot's node would.

:class:`StreamingLocalizer` takes the samples of one pick as they arrive and answers with
:class:`StreamEvent`\ s: the still hand, the pull's start, running estimates during the
pull, an early stop when the running estimate is sure enough, and the final
:class:`~pedloc.solvers.Estimate` on the sample whose tared |F| reaches the tension
threshold. It asks the batch window's rules (:mod:`pedloc.window`) about what it has
buffered, so the final estimate is the batch fit of the same window.

How each part stays cheap per sample:

- a push writes one row into preallocated buffers that double when full
  (:mod:`pedloc.stream.pull`); before the pull, quaternions (and joint angles, through
  forward kinematics) become rotation matrices in chunks, only when something needs them;
- before the pull, each look for its start tests only the rows pushed since the last
  look (:mod:`pedloc.stream.detect`), and the batch window's rules decide the start and
  the tare once;
- during the pull each sample is tared and moved to {W} as it comes (a few dozen float
  operations; a joint push's forward kinematics in floats too), and the window ends
  where :func:`pedloc.window.window_end` would end it: the first sample whose tared |F|
  reaches the threshold and that is not saturated (a spike is left out of the window, as
  in the batch). When the next sample may reach the threshold (twice the last rise, or
  four times the running mean rise, would take it there), the clean window through it is
  built ahead, over rows written in place: the threshold's push is then an ordinary push
  and the fit;
- the fused method's fit reads the pull's rows where they were written, laid out as it
  lays out a window's samples (:mod:`pedloc.stream.fit`), with its options and the
  stem checked once, when the localiser is built.

Wrench and pose on their own stamps are paired by :class:`~pedloc.stream.align.PoseAligner`;
what is buffered lives in :mod:`pedloc.stream.pull`, and when to stop early is
:class:`~pedloc.stream.stop.StopRule`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..api import _check_config, _source, calibrated_options, stem_for, window_settings
from ..config import Config
from ..errors import ConfigError, DataError, PedlocError
from ..frames import QUAT_NORM_TOLERANCE, matrix_to_quat, normalize_quaternions, quat_to_matrix
from ..pick import Pick
from ..solvers import DEFAULT_METHOD, Estimate, get_method
from ..window import (
    Window,
    WindowError,
    beyond_spike_reach,
    check_passive,
    saturated_samples,
    window_end,
)
from .align import PoseAligner, Vector
from .detect import PullStartFinder
from .events import State, StreamEvent
from .fit import WindowFit
from .pull import NO_SATURATION, JointPoses, SampleBuffers, WorldRows, frozen, rotation_row
from .stop import StopRule

__all__ = ["StreamingLocalizer", "push_pick"]

_NO_EVENTS: tuple[StreamEvent, ...] = ()
#: The push methods of each way a pick is pushed, as an error names them.
_PUSHES = {"pose": "push", "joints": "push_joints", "aligned": "push_wrench/push_pose"}
#: The running mean |rise| per sample of the tared |F|: its gain (about 16 samples).
_RISE_GAIN = 1.0 / 16.0


class StreamingLocalizer:
    """Localise one pick from its samples as they arrive.

    Parameters
    ----------
    config : Config
        The robot's configuration (model, signal, robot for joint pushes).
    method : str
        A registered method (``pedloc.METHODS``). Methods that rate their estimate
        (``radius95_cm``) give running estimates; the paper's method fits at the
        threshold only.
    estimate_hz : float
        Running estimates per second of stamps during the pull (0: none).
    stop_radius_cm : float, optional
        Say ``stop`` once the last :data:`~pedloc.stream.stop.STOP_CONSECUTIVE` running
        estimates, all at a tared |F| of at least `stop_min_force_n`, are sure enough:
        the sphere about the newest that holds each one's 95 % sphere has a radius below
        this (cm; :class:`~pedloc.stream.stop.StopRule`). The localiser is then ``done``
        and :attr:`final` is the newest estimate with that radius as its
        ``radius95_cm`` (the method's own is never larger). The stop looks only at
        running estimates: with ``method="paper"`` or ``estimate_hz=0`` there are none,
        and the pick always ends at the threshold.
    stop_min_force_n : float
        Tared |F| below which no stop is made, N.
    detect_hz : float
        How often, per second of stamps, the window's rules look for the pull's start
        before it is found.
    stiffness, rest_length : float, optional
        Override the configuration's k and l for this pick.
    **options
        The method's own options.

    Attributes
    ----------
    state : str
        ``waiting``, ``still``, ``pulling``, ``done``. Once ``done`` (a stop, the
        threshold, an error or :meth:`finish`), pushes are ignored and return no events:
        a localiser serves one pick, and the next pick needs a new one.
    final : Estimate or None
        The stopping or threshold estimate (``None`` until then, and when the pick has
        none: a fit that is ``non_finite`` or ``diverged`` ends with an ``error`` event).
    status, message : str
        ``ok``, or why the pick has no estimate (:data:`~pedloc.solvers.base.STATUSES`).
    estimates : list of Estimate
        The running estimates so far (each ``ok``).

    Examples
    --------
    >>> loc = StreamingLocalizer(config, stop_radius_cm=2.0)   # doctest: +SKIP
    >>> for msg in messages:                                     # doctest: +SKIP
    ...     for event in loc.push(msg.t, msg.force, msg.torque, msg.position, msg.quat):
    ...         if event.kind in ("stop", "threshold"):
    ...             robot.start_picking(event.estimate.position_w)
    """

    def __init__(
        self,
        config: Config,
        method: str = DEFAULT_METHOD,
        *,
        estimate_hz: float = 20.0,
        stop_radius_cm: float | None = None,
        stop_min_force_n: float = 1.0,
        detect_hz: float = 50.0,
        stiffness: float | None = None,
        rest_length: float | None = None,
        **options: Any,
    ) -> None:
        _check_config(config)
        numbers = {"estimate_hz": estimate_hz, "stop_min_force_n": stop_min_force_n,
                   "detect_hz": detect_hz, "stop_radius_cm": stop_radius_cm}
        for name, value in numbers.items():
            # a str, None or an array is named here, not by math.isfinite's TypeError
            if ((value is not None or name != "stop_radius_cm")
                    and (isinstance(value, bool | np.bool_)
                         or not isinstance(value, int | float | np.number))):
                raise ConfigError(f"{name} = {value!r}: expected a number")
        for name, value in (("estimate_hz", estimate_hz), ("stop_min_force_n", stop_min_force_n),
                            ("detect_hz", detect_hz)):
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} = {value!r}: expected a non-negative number")
        if detect_hz <= 0:
            raise ConfigError(f"detect_hz = {detect_hz!r}: expected a positive number")
        if stop_radius_cm is not None and not (math.isfinite(stop_radius_cm) and stop_radius_cm > 0):
            raise ConfigError(f"stop_radius_cm = {stop_radius_cm!r}: expected a positive number")
        self.config = config
        self.method = method
        self._method = get_method(method)
        # the calibrated priors ([calibration]) under the caller's options, as localize does
        self.options: Mapping[str, Any] = calibrated_options(config, method, dict(options))
        # C in W = C W_recorded ([calibration] wrench_correction), applied to each sample
        # on arrival as the batch window applies it to the recording
        self._correction = (None if config.calibration.wrench_correction is None
                            else np.asarray(config.calibration.wrench_correction,
                                            dtype=float).reshape(6, 6))
        # checked as localize checks them (every method, not only those whose fit checks)
        self.stem = stem_for(config, stiffness=stiffness, rest_length=rest_length)
        # the fused method reads the pull's rows where they are written (pedloc.stream.fit)
        self._fit_window = WindowFit(self._method, self.options, self.stem)
        self.estimate_hz = float(estimate_hz)
        self.stop_radius_cm = stop_radius_cm
        self.stop_min_force_n = float(stop_min_force_n)
        self._finder = PullStartFinder(config.signal, detect_hz)
        self._signal = config.signal
        sign = config.signal.force_sign
        if isinstance(sign, bool) or sign not in (1, -1):   # each push is multiplied by it
            raise ConfigError(f"{_source(config)}: [signal] force_sign: expected 1 or -1, "
                              f"found {sign!r}")
        self._threshold = float(config.signal.tension_threshold)
        # checked as window_for checks them: a hand-built Config skips read_config's checks
        self._fruit = frozen(np.array(window_settings(config), dtype=float))
        self._robot: Any = None
        self._joint_pose: JointPoses | None = None    # a joint push's pose, in floats
        self._flange = np.asarray(config.robot.flange_to_sensor, dtype=float)
        self._buf = SampleBuffers(1024)
        self._n = 0
        self._ready = 0              # rows [0, _ready) have rot/pos
        self._mode: str | None = None
        self.state: State = "waiting"
        self.final: Estimate | None = None
        self.stopped = False
        self.status = "ok"
        self.message = ""
        self.estimates: list[Estimate] = []
        self._dropped = 0
        self._last_t = -math.inf    # the last taken sample's stamp
        self.pull_start_index: int | None = None
        self._rows: WorldRows | None = None   # the pull's rows in {W}, from its start
        self._last_f = 0.0                     # the last pushed sample's tared |F|
        self._mean_rise = 0.0                  # a running mean of its |rise| per sample
        self._ahead: tuple[int, Window] | None = None   # a window built ahead of its end
        self._max_f = self._max_tau = 0.0   # the pull's largest tared |F| and |τ| so far
        self._rated = (config.signal.force_range_n is not None
                       or config.signal.torque_range_nm is not None)
        self._next_estimate = math.inf
        self._stop = (None if stop_radius_cm is None
                      else StopRule(stop_radius_cm, self.stop_min_force_n))
        self._saturated = np.zeros(0, dtype=bool)   # over the final window's rows
        self._spikes = np.zeros(0, dtype=bool)      # the rows window_end left out so far
        self._aligner = PoseAligner()   # push_wrench / push_pose

    # ------------------------------------------------------------------ the pushes

    @property
    def n_samples(self) -> int:
        """Samples taken so far (dropped ones not counted)."""
        return self._n

    @property
    def dropped(self) -> int:
        """Samples dropped: repeated or earlier stamps, wrench samples older than the first
        pose, poses not after the last."""
        return self._dropped + self._aligner.dropped

    @property
    def rates_estimate(self) -> bool:
        """Whether the method gives running estimates (it rates them with a radius)."""
        return self.method != "paper" and self.estimate_hz > 0

    def push(self, stamp_s: float, force_s: Vector, torque_s: Vector,
             position_w: Vector, quaternion_w: Vector) -> tuple[StreamEvent, ...]:
        """Take one sample: the wrench in {S} and the pose of {S} in {W} at `stamp_s`.

        Parameters
        ----------
        stamp_s : float
            s; samples must come in increasing stamp order (a repeated or earlier stamp
            is dropped and counted in :attr:`dropped`).
        force_s, torque_s : array_like, shape (3,)
            As recorded (``force_sign`` is applied here), N and N m.
        position_w : array_like, shape (3,)
            m.
        quaternion_w : array_like, shape (4,)
            ``x, y, z, w``; normalised, rejected if its norm is off 1 by more than 1 %.

        Returns
        -------
        tuple of StreamEvent
            Usually empty.

        Raises
        ------
        DataError
            A value that is not finite, or a bad quaternion.
        """
        if self._mode != "pose":
            self._set_mode("pose")
        try:
            q0, q1, q2, q3 = quaternion_w
            qx, qy, qz, qw = float(q0), float(q1), float(q2), float(q3)
        except (TypeError, ValueError):
            raise _malformed(stamp_s, quaternion=(quaternion_w, 4)) from None
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
            raise DataError(f"sample at t = {stamp_s!r} s: quaternion norm {norm:.6g}, expected 1 "
                            f"(within {QUAT_NORM_TOLERANCE:g})")
        if position_w is None:
            raise _malformed(stamp_s, position=(position_w, 3))
        return self._take(stamp_s, force_s, torque_s, (qx, qy, qz, qw, 0.0, 0.0), position_w)

    def push_joints(self, stamp_s: float, force_s: Vector, torque_s: Vector,
                    q: Vector) -> tuple[StreamEvent, ...]:
        """Take one sample with the arm's joint angles (UR order, rad) instead of a pose.

        The pose of {S} comes from forward kinematics of ``[robot] model`` and
        ``flange_to_sensor``, as the joint-form readers compute it.
        """
        if self._robot is None:
            from ..kinematics import get_robot_model

            self._robot = get_robot_model(self.config.require_robot("push_joints").model)
            self._joint_pose = JointPoses(self._robot, self._flange)
        self._set_mode("joints")
        try:
            joints = tuple(float(v) for v in q)
        except (TypeError, ValueError):
            raise _malformed(stamp_s, joints=(q, 6)) from None
        if len(joints) != 6:
            raise DataError(f"sample at t = {stamp_s!r} s: {len(joints)} joint angles, expected 6")
        return self._take(stamp_s, force_s, torque_s, joints, None)

    def push_wrench(self, stamp_s: float, force_s: Vector,
                    torque_s: Vector) -> tuple[StreamEvent, ...]:
        """Take a wrench sample whose pose comes on its own stream (:meth:`push_pose`).

        It is used once a pose stamped at or after it has come (the pose interpolated at
        its stamp, as the readers align a bag's streams); one older than the first pose
        is dropped.
        """
        self._set_mode("aligned")
        if self.state == "done":
            return _NO_EVENTS
        t, f, tau = _wrench_numbers(stamp_s, force_s, torque_s)
        if not math.isfinite(t):   # it would wait for its pose forever, unpaired, uncounted
            raise DataError(f"sample at t = {stamp_s!r} s: stamp is not finite")
        return self._resolve() if self._aligner.add_wrench(t, f, tau) else _NO_EVENTS

    def push_pose(self, stamp_s: float, position_w: Vector,
                  quaternion_w: Vector) -> tuple[StreamEvent, ...]:
        """Take a pose sample of {S} in {W} (for :meth:`push_wrench`)."""
        self._set_mode("aligned")
        if self.state == "done":
            return _NO_EVENTS
        try:
            t = float(stamp_s)
            p0, p1, p2 = position_w
            q0, q1, q2, q3 = quaternion_w
            position = (float(p0), float(p1), float(p2))
            quaternion = (float(q0), float(q1), float(q2), float(q3))
        except (TypeError, ValueError):
            raise _malformed(stamp_s, stamp=(stamp_s, 0), position=(position_w, 3),
                             quaternion=(quaternion_w, 4)) from None
        waiting = self._aligner.add_pose(t, position, quaternion)
        return self._resolve() if waiting else _NO_EVENTS

    def _resolve(self) -> tuple[StreamEvent, ...]:
        events: list[StreamEvent] = []
        for t, f, tau, rot, pos in self._aligner.ready():
            events.extend(self._take(t, f, tau, None, pos, rot=rot))
            if self.state == "done":
                break
        return tuple(events)

    def _set_mode(self, mode: str) -> None:
        if self._mode != mode:
            if self._mode is not None:
                raise DataError(f"{_PUSHES[mode]} after {self._mode} pushes "
                                f"({_PUSHES[self._mode]}): a pick is pushed one way")
            self._mode = mode

    def _take(self, stamp_s: float, force_s: Vector, torque_s: Vector,
              raw: tuple[float, ...] | None, position_w: Vector | None,
              *, rot: Array | None = None) -> tuple[StreamEvent, ...]:
        if self.state == "done":
            return _NO_EVENTS
        t, (fx, fy, fz), (tx, ty, tz) = _wrench_numbers(stamp_s, force_s, torque_s)
        pos: tuple[float, float, float] | None = None
        if position_w is not None:
            try:
                p0, p1, p2 = position_w
                pos = (float(p0), float(p1), float(p2))
            except (TypeError, ValueError):
                raise _malformed(stamp_s, position=(position_w, 3)) from None
        i = self._n
        if i and not t > self._last_t:
            if math.isnan(t):           # not an earlier stamp: not a stamp at all
                raise DataError(f"sample after t = {self._last_t!r} s: stamp is not finite")
            self._dropped += 1
            return _NO_EVENTS
        sign = self._signal.force_sign
        fx, fy, fz = sign * fx, sign * fy, sign * fz
        tx, ty, tz = sign * tx, sign * ty, sign * tz
        if not all(map(math.isfinite, (t, fx, fy, fz, tx, ty, tz))):
            raise DataError(f"sample at t = {stamp_s!r} s: stamp, force or torque is not finite")
        if self._correction is not None:
            fx, fy, fz, tx, ty, tz = (float(v) for v in
                                      self._correction @ (fx, fy, fz, tx, ty, tz))
        b = self._buf
        if i == b.capacity:
            b.grow()
        b.stamp_s[i] = t
        b.force_s[i] = (fx, fy, fz)
        b.torque_s[i] = (tx, ty, tz)
        if raw is not None:
            b.raw[i] = raw
            if not all(map(math.isfinite, raw)):
                raise DataError(f"sample at t = {stamp_s!r} s: pose or joint angle is not finite")
        if pos is not None:
            b.pos[i] = pos
            if not all(map(math.isfinite, pos)):
                raise DataError(f"sample at t = {stamp_s!r} s: position is not finite")
        if rot is not None:
            b.rot[i] = rot
            self._ready = i + 1
        self._n = i + 1
        self._last_t = t
        if self.state == "pulling":
            rows = self._rows
            assert rows is not None
            if rows.end == i:
                self._world_row(i, (fx, fy, fz), (tx, ty, tz), raw, pos, rot)
            return self._pulling(i, t, (fx, fy, fz), (tx, ty, tz))
        # waiting for the pull: look for its start at detect_hz, or at once when the raw
        # force has moved half the threshold
        events: tuple[StreamEvent, ...] = _NO_EVENTS
        if self.state == "waiting" and self._finder.still(t, self._n):
            self.state = "still"
            events = (StreamEvent("still", t, i),)
        if self._finder.due(t, (fx, fy, fz), still=self.state == "still"):
            return events + self._detect()
        return events

    # --------------------------------------------------------- the window's rules

    def _poses(self, upto: int) -> None:
        """Rotation and position for rows [_ready, upto), in one vectorised chunk."""
        lo = self._ready
        if upto <= lo:
            return
        b = self._buf
        if self._mode == "pose":
            b.rot[lo:upto] = quat_to_matrix(normalize_quaternions(b.raw[lo:upto, :4]))
        elif self._mode == "joints":
            from ..kinematics import sensor_pose_from_joints

            b.rot[lo:upto], b.pos[lo:upto] = sensor_pose_from_joints(
                self._robot, b.raw[lo:upto], self._flange)
        self._ready = upto

    def pick(self) -> Pick:
        """What has been pushed, as a :class:`Pick` (views of the buffers)."""
        n = self._n
        self._poses(n)
        b = self._buf
        return Pick(stamp_s=b.stamp_s[:n], force_s=b.force_s[:n], torque_s=b.torque_s[:n],
                    sensor2world_rot=b.rot[:n], sensor2world_pos=b.pos[:n], source="stream")

    def _detect(self) -> tuple[StreamEvent, ...]:
        """Look for the pull's start in the rows pushed since the last look
        (:class:`~pedloc.stream.detect.PullStartFinder`)."""
        n = self._n
        b = self._buf
        if self._mode == "joints":
            self._poses(n)
        try:
            ps = self._finder.look(b.stamp_s[:n], b.force_s[:n], b.torque_s[:n], b.pos[:n])
        except WindowError as exc:
            return self._fail(exc)
        if ps is None:
            return _NO_EVENTS
        start = ps.start
        self.pull_start_index = start
        self._rows = WorldRows(start, ps.tare_force_s, ps.tare_torque_s, self._fruit, ps.n_still)
        self.state = "pulling"
        t_start = float(b.stamp_s[start])
        self._next_estimate = t_start + 1.0 / self.estimate_hz if self.rates_estimate else math.inf
        events = [StreamEvent("pull_start", t_start, start, force_n=0.0)]
        self._to_world(n)
        # the samples since the start may already have reached the threshold
        tared = np.linalg.norm(b.force_s[start:n] - ps.tare_force_s, axis=1)
        self._max_f = float(tared.max())
        self._last_f = float(tared[-1])
        self._max_tau = float(np.linalg.norm(b.torque_s[start:n] - ps.tare_torque_s, axis=1).max())
        if (tared >= self._threshold).any():
            end = self._window_end(n - 1)
            if end is not None:
                events.append(self._finish(end, float(tared[end - start])))
                return tuple(events)
        if n - 1 > start:
            events.extend(self._after(n - 1, float(b.stamp_s[n - 1]), float(tared[-1])))
        return tuple(events)

    def _tared(self, lo: int, hi: int) -> tuple[Array, Array]:
        rows = self._rows
        assert rows is not None
        b = self._buf
        return b.force_s[lo:hi] - rows.tare_force_s, b.torque_s[lo:hi] - rows.tare_torque_s

    def _window_end(self, upto: int) -> int | None:
        """The window's end among rows [start, upto] by the batch rule
        (:func:`~pedloc.window.window_end`: a saturated sample does not end it), or None."""
        start = self.pull_start_index
        assert start is not None
        b = self._buf
        f, tau = self._tared(start, upto + 1)
        end, saturated = window_end(f, tau, b.force_s[start:upto + 1], b.torque_s[start:upto + 1],
                                    self._signal, known=self._spikes)
        if end is None:
            self._spikes = saturated      # the next look resumes from these
            return None
        self._saturated = saturated[: end + 1]
        return start + end

    def _pulling(self, i: int, t: float, force_s: tuple[float, float, float],
                 torque_s: tuple[float, float, float]) -> tuple[StreamEvent, ...]:
        rows = self._rows
        assert rows is not None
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
                return (self._finish(i, force),)
            if self._window_end(i) == i:
                return (self._finish(i, force),)
        return self._after(i, t, force)

    def _after(self, i: int, t: float, force: float) -> tuple[StreamEvent, ...]:
        if t < self._next_estimate:
            return _NO_EVENTS
        self._next_estimate = t + 1.0 / self.estimate_hz
        start = self.pull_start_index
        assert start is not None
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
        self.estimates.append(est)
        events = [StreamEvent("estimate", t, i, force_n=force, estimate=est)]
        held = self._stop.look(est, force) if self._stop is not None else None
        if held is not None:
            # the stop's radius holds the last looks' spheres (pedloc.stream.stop)
            final = dataclasses.replace(est, radius95_cm=held)
            self.final, self.stopped, self.state = final, True, "done"
            events.append(StreamEvent("stop", t, i, force_n=force, estimate=final))
        return tuple(events)

    def _to_world(self, n: int) -> None:
        """The pull's {W} rows up to `n` (exclusive), in one chunk."""
        rows = self._rows
        assert rows is not None
        lo = rows.end
        if n <= lo:
            return
        self._poses(n)
        b = self._buf
        rows.fill(b.rot[lo:n], b.pos[lo:n], b.force_s[lo:n], b.torque_s[lo:n])

    def _world_row(self, i: int, force_s: tuple[float, float, float],
                   torque_s: tuple[float, float, float], raw: tuple[float, ...] | None,
                   position_w: tuple[float, float, float] | None, rot: Array | None) -> None:
        """Row `i` (pushed during the pull) in {W} as it comes, so that at the threshold
        only the fit remains (:meth:`WorldRows.append`; a pose push's rotation from
        :func:`~pedloc.stream.pull.rotation_row`, a joint push's pose from
        :class:`~pedloc.stream.pull.JointPoses`)."""
        rows = self._rows
        assert rows is not None
        r: tuple[float, ...]
        if rot is not None:
            r = tuple(rot.ravel().tolist())
        elif self._mode == "joints":
            assert raw is not None
            assert self._joint_pose is not None
            r, position_w = self._joint_pose(raw)
            self._buf.rot_flat[i] = r
            self._buf.pos[i] = position_w
        else:
            assert raw is not None
            r = rotation_row(raw)
            self._buf.rot_flat[i] = r
        assert position_w is not None
        rows.append(r, position_w, force_s, torque_s)
        self._ready = max(self._ready, i + 1)

    def _window(self, end: int, saturated: NDArray[np.bool_]) -> Window:
        """The window from the pull's start to `end` (inclusive) without the `saturated`
        samples: what the batch window holds."""
        rows = self._rows
        assert rows is not None
        self._to_world(end + 1)
        return rows.window(end, saturated, self._buf, self._signal)

    def _window_ahead(self, end: int) -> None:
        """The clean window through `end`, built before its last row has come
        (:meth:`WorldRows.window_ahead`), when the next sample may reach the threshold."""
        rows = self._rows
        assert rows is not None
        window = rows.window_ahead(end, self._buf, self._signal)
        if window is not None:
            self._ahead = (end, window)

    def _fit(self, end: int, saturated: NDArray[np.bool_]) -> Estimate:
        ahead = self._ahead
        if ahead is not None and ahead[0] == end and not saturated.any():
            self._to_world(end + 1)          # joint pushes: the chunk's rows, in place
            window = ahead[1]
        else:
            window = self._window(end, saturated)
        check_passive(window, "stream")      # as extract_window: force_along_motion
        return self._fit_window(window, self._rows, end, self._buf, saturated)

    def _finish(self, end: int, force: float) -> StreamEvent:
        """The final estimate on the window ending at `end` (:meth:`_window_end` found it)."""
        self.state = "done"
        t = float(self._buf.stamp_s[end])
        try:
            est = self._fit(end, self._saturated)
        except PedlocError as exc:
            return self._fail(exc)[0]
        if est.status != "ok":   # as the batch: no usable estimate, and the status says why
            self.status, self.message = est.status, est.message
            return StreamEvent("error", t, end, force_n=force, status=est.status,
                               message=est.message)
        self.final = est
        return StreamEvent("threshold", t, end, force_n=force, estimate=est)

    def _fail(self, exc: PedlocError) -> tuple[StreamEvent, ...]:
        self.state = "done"
        self.status, self.message = exc.status, str(exc)
        i = self._n - 1
        return (StreamEvent("error", float(self._buf.stamp_s[i]), i, status=exc.status,
                            message=str(exc)),)

    def finish(self) -> tuple[StreamEvent, ...]:
        """The stream has ended: an ``error`` event if no estimate came (else nothing)."""
        if self.state == "done":
            return _NO_EVENTS
        self.state = "done"
        if self._n == 0:   # status and message say why, as for a stream that ran short
            self.status, self.message = "unreadable", "no samples"
            return (StreamEvent("error", float("nan"), -1, status=self.status,
                                message=self.message),)
        if self.pull_start_index is None:
            self.status = "threshold_not_reached"
            self.message = (f"the hand never moves {self._signal.motion_threshold * 1000:.3g} mm: "
                            "no pull found")
        else:
            self.status = "threshold_not_reached"
            self.message = f"tared |F| never reaches {self._threshold:g} N"
        i = self._n - 1
        return (StreamEvent("error", float(self._buf.stamp_s[i]), i, status=self.status,
                            message=self.message),)


def _wrench_numbers(stamp_s: Any, force_s: Vector, torque_s: Vector
                    ) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """A push's stamp, force and torque as floats; a malformed one is named
    (:func:`_malformed`)."""
    try:
        f0, f1, f2 = force_s
        m0, m1, m2 = torque_s
        return (float(stamp_s), (float(f0), float(f1), float(f2)),
                (float(m0), float(m1), float(m2)))
    except (TypeError, ValueError):
        raise _malformed(stamp_s, stamp=(stamp_s, 0), force=(force_s, 3),
                         torque=(torque_s, 3)) from None


def _malformed(stamp_s: Any, **given: tuple[Any, int]) -> DataError:
    """The error for a push whose first malformed argument is among `given`
    (name: (value, how many numbers; 0 for one number))."""
    where = f"sample at t = {stamp_s!r} s" if isinstance(stamp_s, int | float) else "sample"
    for name, (value, n) in given.items():
        try:
            ok = float(value) is not None if n == 0 else (
                len(value) == n and all(float(v) is not None for v in value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            expected = "a number" if n == 0 else f"{n} numbers"
            return DataError(f"{where}: {name}: expected {expected}, found {value!r}")
    return DataError(f"{where}: expected numbers")


def push_pick(loc: StreamingLocalizer, pick: Pick) -> list[StreamEvent]:
    """Push every sample of a read pick (pose form), in stamp order, until done."""
    quats = matrix_to_quat(pick.sensor2world_rot)
    events: list[StreamEvent] = []
    sign = loc.config.signal.force_sign
    for t, f, tau, p, q in zip(pick.stamp_s, pick.force_s * sign, pick.torque_s * sign,
                               pick.sensor2world_pos, quats, strict=True):
        events.extend(loc.push(t, f, tau, p, q))
        if loc.state == "done":
            break
    events.extend(loc.finish())
    return events
