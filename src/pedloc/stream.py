r"""Localising while the pull is still going: one sample at a time, as a robot's node would.

:class:`StreamingLocalizer` takes the samples of one pick as they arrive and answers with
:class:`StreamEvent`\ s: the still hand, the pull's start, running estimates during the
pull, an early stop when the running estimate is sure enough, and the final
:class:`~pedloc.solvers.Estimate` on the sample whose tared |F| reaches the tension
threshold. It asks the batch window's rules (:mod:`pedloc.window`) about what it has
buffered, so the final estimate is the batch fit of the same window.

How each part stays cheap per sample:

- a push writes one row into preallocated buffers that double when full; before the
  pull, quaternions (and joint angles, through forward kinematics) become rotation
  matrices in chunks, only when something needs them;
- before the pull, each look for its start (at ``detect_hz``, and at once when the raw
  force has moved half the threshold) tests only the rows pushed since the last look
  against the still hand's reference (:func:`pedloc.window.still_reference`); on the
  first row ``motion_threshold`` away, :func:`pedloc.window.pull_start_and_tare` (the
  batch window's own rules, which use nothing after that row) decides the start and
  the tare, once;
- during the pull each sample is tared and moved to {W} as it comes (a few dozen float
  operations), and the window ends where :func:`pedloc.window.window_end` would end it:
  the first sample whose tared |F| reaches the threshold and that is not saturated (a
  spike is left out of the window, as in the batch). At the threshold only the fit is
  left to do.

Wrench and pose on their own stamps (:meth:`StreamingLocalizer.push_wrench`,
:meth:`StreamingLocalizer.push_pose`) are put together the way the readers do it
(:func:`pedloc.io.align.interpolate_pose`: linear in position, slerp in rotation): a
wrench sample waits until a pose stamped at or after it has come; wrench samples older
than the first pose are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ._typing import Array
from .api import calibrated_options
from .config import Config
from .errors import ConfigError, DataError, PedlocError
from .frames import (
    QUAT_NORM_TOLERANCE,
    normalize_quaternions,
    quat_to_matrix,
    transform_points,
    wrench_world_from_sensor,
)
from .io.align import interpolate_pose
from .model import StemModel
from .pick import Pick
from .solvers import DEFAULT_METHOD, Estimate, get_method
from .window import (
    REFERENCE_S,
    Window,
    WindowError,
    beyond_spike_reach,
    kept_samples,
    pull_start_and_tare,
    saturated_samples,
    still_reference,
    window_end,
)

__all__ = ["STOP_CONSECUTIVE", "EventKind", "State", "StreamEvent", "StreamingLocalizer"]

#: One sample's vector: a sequence of floats or a 1-d array.
Vector = Sequence[float] | NDArray[np.floating[Any]]

State = Literal["waiting", "still", "pulling", "done"]
EventKind = Literal["still", "pull_start", "estimate", "stop", "threshold", "error"]

_NO_EVENTS: tuple[StreamEvent, ...] = ()


#: Running estimates in a row whose 95 % radius must be below ``stop_radius_cm`` to stop.
#:
#: Stopping at the first running estimate whose radius is below R picks the estimate at a
#: moment the data chose: a radius that noise made small is the likelier to stop the pull,
#: so coverage at the stop can be optimistic. On ``pedloc simulate``'s reference picks
#: (seed 0, 105 picks, fused method) the first-below rule still covered the true r_O with
#: 95 % of the stops at R = 2 cm (98.6 % of the successes); asking for two estimates in a
#: row covers 98 % (100 %) and lowers the held median error from 0.76 to 0.65 cm, for 50 ms
#: more of pulling (bench/bench_stream.py measures it).
STOP_CONSECUTIVE = 2

@dataclass(frozen=True)
class StreamEvent:
    """Something the localiser noticed on a push.

    Attributes
    ----------
    kind : str
        ``still`` (the still hand's reference period has been seen), ``pull_start`` (the
        pull's start was found; ``stamp_s`` is its first sample's), ``estimate`` (a
        running estimate), ``stop`` (a running estimate sure enough to stop pulling:
        ``stop_radius_cm``), ``threshold`` (the final estimate, on the sample whose tared
        |F| reaches the threshold), ``error`` (the pick cannot be localised; ``status``
        says why).
    stamp_s : float
        The stamp of the sample it refers to, s.
    index : int
        That sample's index in the pushed stream (after dropped samples).
    force_n : float
        Tared |F| at that sample, N (NaN before the pull's start is known).
    estimate : Estimate or None
        For ``estimate``, ``stop`` and ``threshold``.
    status : str
        ``ok``, or for ``error`` the estimates.csv status.
    message : str
    """

    kind: EventKind
    stamp_s: float
    index: int
    force_n: float = float("nan")
    estimate: Estimate | None = None
    status: str = "ok"
    message: str = ""


@dataclass
class _Buffers:
    """Growing per-sample arrays (capacity doubles), and the rows turned into poses."""

    capacity: int
    stamp_s: Array = field(init=False)
    force_s: Array = field(init=False)
    torque_s: Array = field(init=False)
    raw: Array = field(init=False)          # quaternion or joint angles, as pushed
    rot: Array = field(init=False)
    pos: Array = field(init=False)

    def __post_init__(self) -> None:
        c = self.capacity
        self.stamp_s = np.empty(c)
        self.force_s = np.empty((c, 3))
        self.torque_s = np.empty((c, 3))
        self.raw = np.empty((c, 6))
        self.rot = np.empty((c, 3, 3))
        self.pos = np.empty((c, 3))

    def grow(self) -> None:
        c = self.capacity * 2
        for name in ("stamp_s", "force_s", "torque_s", "raw", "rot", "pos"):
            old = getattr(self, name)
            new = np.empty((c, *old.shape[1:]))
            new[: self.capacity] = old
            setattr(self, name, new)
        self.capacity = c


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
        Say ``stop`` once :data:`STOP_CONSECUTIVE` running estimates in a row have a
        95 % radius below this (cm) at a tared |F| of at least `stop_min_force_n`. The
        localiser is then ``done`` and :attr:`final` is that estimate.
    stop_min_force_n : float
        Tared |F| below which no stop is made, N.
    detect_hz : float
        How often, per second of stamps, the window's rules look for the pull's start
        before it is found.
    stiffness, rest_length : float, optional
        Override the configuration's k and l for this pick.
    **options
        The method's own options.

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
        self.stem = StemModel(
            stiffness=config.model.stiffness if stiffness is None else float(stiffness),
            rest_length=config.model.rest_length if rest_length is None else float(rest_length))
        self.estimate_hz = float(estimate_hz)
        self.stop_radius_cm = stop_radius_cm
        self.stop_min_force_n = float(stop_min_force_n)
        self._detect_period = 1.0 / detect_hz
        self._signal = config.signal
        self._threshold = float(config.signal.tension_threshold)
        self._fruit = _frozen(np.array(config.model.fruit_in_sensor, dtype=float))
        self._robot: Any = None
        self._flange = np.asarray(config.robot.flange_to_sensor, dtype=float)
        self._buf = _Buffers(1024)
        self._n = 0
        self._ready = 0              # rows [0, _ready) have rot/pos
        self._world = 0              # rows [start, _world) have their {W} wrench and fruit
        self._mode: str | None = None
        self.state: State = "waiting"
        self.final: Estimate | None = None
        self.stopped = False
        self.status = "ok"
        self.message = ""
        self.estimates: list[Estimate] = []
        self.dropped = 0
        self.pull_start_index: int | None = None
        self._tare_f: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._tare_tau = np.zeros(3)
        self._tare_f_w = np.zeros(3)
        self._tare_tau_t = (0.0, 0.0, 0.0)
        self._max_f = self._max_tau = 0.0   # the pull's largest tared |F| and |τ| so far
        self._rated = (config.signal.force_range_n is not None
                       or config.signal.torque_range_nm is not None)
        self._fruit_t = tuple(float(v) for v in self._fruit)
        self._f0: tuple[float, float, float] | None = None
        self._t0 = math.nan
        self._n_still = 0
        self._next_detect = -math.inf
        self._next_estimate = math.inf
        self._below = 0
        self._force_w = np.empty((1024, 3))
        self._torque_w = np.empty((1024, 3))
        self._fruit_w = np.empty((1024, 3))
        self._ref: Array | None = None   # the still hand's reference position
        self._checked = 0            # rows [0, _checked) are not yet motion_threshold away
        self._saturated = np.zeros(0, dtype=bool)   # over the final window's rows
        # wrench waiting for a pose after it (push_wrench / push_pose)
        self._pending: list[tuple[float, tuple[float, ...], tuple[float, ...]]] = []
        self._pose_t: list[float] = []
        self._pose_p: list[tuple[float, float, float]] = []
        self._pose_q: list[tuple[float, float, float, float]] = []

    # ------------------------------------------------------------------ the pushes

    @property
    def n_samples(self) -> int:
        """Samples taken so far (dropped ones not counted)."""
        return self._n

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
        self._set_mode("pose")
        qx, qy, qz, qw = (float(v) for v in quaternion_w)
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
            raise DataError(f"sample at t = {stamp_s!r} s: quaternion norm {norm:.6g}, expected 1 "
                            f"(within {QUAT_NORM_TOLERANCE:g})")
        return self._take(stamp_s, force_s, torque_s, (qx, qy, qz, qw, 0.0, 0.0), position_w)

    def push_joints(self, stamp_s: float, force_s: Vector, torque_s: Vector,
                    q: Vector) -> tuple[StreamEvent, ...]:
        """Take one sample with the arm's joint angles (UR order, rad) instead of a pose.

        The pose of {S} comes from forward kinematics of ``[robot] model`` and
        ``flange_to_sensor``, as the joint-form readers compute it.
        """
        if self._robot is None:
            from .kinematics import get_robot_model

            self._robot = get_robot_model(self.config.robot.model)
        self._set_mode("joints")
        joints = tuple(float(v) for v in q)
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
        f = tuple(float(v) for v in force_s)
        tau = tuple(float(v) for v in torque_s)
        self._pending.append((float(stamp_s), f, tau))
        if self._pose_t and self._pose_t[-1] >= stamp_s:
            return self._resolve()
        return _NO_EVENTS

    def push_pose(self, stamp_s: float, position_w: Vector,
                  quaternion_w: Vector) -> tuple[StreamEvent, ...]:
        """Take a pose sample of {S} in {W} (for :meth:`push_wrench`)."""
        self._set_mode("aligned")
        t = float(stamp_s)
        if self.state == "done":
            return _NO_EVENTS
        if self._pose_t and t <= self._pose_t[-1]:
            self.dropped += 1
            return _NO_EVENTS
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
        if len(self._pose_t) > 64:          # only the last two are ever bracketed
            del self._pose_t[:-2], self._pose_p[:-2], self._pose_q[:-2]
        return self._resolve() if self._pending else _NO_EVENTS

    def _resolve(self) -> tuple[StreamEvent, ...]:
        last = self._pose_t[-1]
        first = self._pose_t[0] if not self._n else -math.inf
        if len(self._pose_t) < 2:          # nothing to interpolate between yet
            return _NO_EVENTS
        ready = [w for w in self._pending if first <= w[0] <= last]
        self.dropped += sum(1 for w in self._pending if w[0] < first)
        self._pending = [w for w in self._pending if w[0] > last]
        if not ready:
            return _NO_EVENTS
        query = np.array([w[0] for w in ready])
        keys = np.asarray(self._pose_t)
        lo = max(0, int(np.searchsorted(keys, query[0], side="right")) - 1)
        lo = min(lo, keys.size - 2)
        rot, pos = interpolate_pose(keys[lo:], np.asarray(self._pose_p)[lo:],
                                    np.asarray(self._pose_q)[lo:], query)
        events: list[StreamEvent] = []
        for (t, f, tau), r, p in zip(ready, rot, pos, strict=True):
            events.extend(self._take(t, f, tau, None, p, rot=r))
            if self.state == "done":
                break
        return tuple(events)

    def _set_mode(self, mode: str) -> None:
        if self._mode != mode:
            if self._mode is not None:
                raise DataError(f"push_{mode} after {self._mode} pushes: a pick is pushed one way")
            self._mode = mode

    def _take(self, stamp_s: float, force_s: Vector, torque_s: Vector,
              raw: tuple[float, ...] | None, position_w: Vector | None,
              *, rot: Array | None = None) -> tuple[StreamEvent, ...]:
        if self.state == "done":
            return _NO_EVENTS
        t = float(stamp_s)
        i = self._n
        if i and not t > self._buf.stamp_s[i - 1]:
            self.dropped += 1
            return _NO_EVENTS
        sign = self._signal.force_sign
        fx, fy, fz = (sign * float(v) for v in force_s)
        tx, ty, tz = (sign * float(v) for v in torque_s)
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
        if position_w is not None:
            b.pos[i] = position_w
            if not np.isfinite(b.pos[i]).all():
                raise DataError(f"sample at t = {stamp_s!r} s: position is not finite")
        if rot is not None:
            b.rot[i] = rot
            self._ready = i + 1
        self._n = i + 1
        if self._f0 is None:
            self._f0 = (fx, fy, fz)
            self._next_detect = t + REFERENCE_S
            self._t0 = t
        if self.state == "pulling":
            if self._world == i and self._mode != "joints":
                self._world_row(i, (fx, fy, fz), (tx, ty, tz), raw, position_w, rot)
            return self._pulling(i, t, (fx, fy, fz), (tx, ty, tz))
        # waiting for the pull: look for its start at detect_hz, or at once when the raw
        # force has moved half the threshold
        events: tuple[StreamEvent, ...] = _NO_EVENTS
        if self.state == "waiting" and t - self._t0 >= REFERENCE_S and \
                self._n >= self._signal.min_still_samples:
            self.state = "still"
            events = (StreamEvent("still", t, i),)
        a, c, d = self._f0
        moved = math.sqrt((fx - a) ** 2 + (fy - c) ** 2 + (fz - d) ** 2) >= 0.5 * self._threshold
        if self.state == "still" and (t >= self._next_detect or moved):
            self._next_detect = t + self._detect_period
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
            from .kinematics import sensor_pose_from_joints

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
        """Look for the pull's start in the rows pushed since the last look.

        The still hand's reference (:func:`~pedloc.window.still_reference`) is taken once;
        each look then tests only the new rows' distance from it, so its cost does not grow
        with a long still phase. On the first row `motion_threshold` away,
        :func:`~pedloc.window.pull_start_and_tare` (the batch window's own rules, which use
        nothing after that row) decides the start and the tare, once.
        """
        n = self._n
        b = self._buf
        if self._mode == "joints":
            self._poses(n)
        if self._ref is None:
            n_ref, ref = still_reference(b.stamp_s[:n], b.pos[:n])
            if n_ref > n or b.stamp_s[n - 1] < self._t0 + REFERENCE_S:
                return _NO_EVENTS
            self._ref = ref
        lo = self._checked
        rel = b.pos[lo:n] - self._ref
        moved = np.flatnonzero(np.einsum("ij,ij->i", rel, rel)
                               > self._signal.motion_threshold ** 2)
        if not moved.size:
            self._checked = n
            return _NO_EVENTS
        first = lo + int(moved[0]) + 1
        try:
            ps = pull_start_and_tare(b.stamp_s[:first], b.force_s[:first], b.torque_s[:first],
                                     b.pos[:first], self._signal, where="stream")
        except WindowError as exc:
            return self._fail(exc)
        start = ps.start
        self.pull_start_index = start
        fa, fb, fc = (float(v) for v in ps.tare_force_s)
        ta, tb, tc = (float(v) for v in ps.tare_torque_s)
        self._tare_f, self._tare_tau_t = (fa, fb, fc), (ta, tb, tc)
        self._tare_f_w = _frozen(np.array(ps.tare_force_s))    # shared by the windows
        self._tare_tau = _frozen(np.array(ps.tare_torque_s))
        self._n_still = ps.n_still
        self._world = start
        self.state = "pulling"
        t_start = float(b.stamp_s[start])
        self._next_estimate = t_start + 1.0 / self.estimate_hz if self.rates_estimate else math.inf
        events = [StreamEvent("pull_start", t_start, start, force_n=0.0)]
        self._to_world(n)
        # the samples since the start may already have reached the threshold
        tared = np.linalg.norm(b.force_s[start:n] - ps.tare_force_s, axis=1)
        self._max_f = float(tared.max())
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
        b = self._buf
        return (b.force_s[lo:hi] - np.asarray(self._tare_f), b.torque_s[lo:hi] - self._tare_tau)

    def _window_end(self, upto: int) -> int | None:
        """The window's end among rows [start, upto] by the batch rule
        (:func:`~pedloc.window.window_end`: a saturated sample does not end it), or None."""
        start = self.pull_start_index
        assert start is not None
        b = self._buf
        f, tau = self._tared(start, upto + 1)
        end, saturated = window_end(f, tau, b.force_s[start:upto + 1], b.torque_s[start:upto + 1],
                                    self._signal)
        if end is None:
            return None
        self._saturated = saturated[: end + 1]
        return start + end

    def _pulling(self, i: int, t: float, force_s: tuple[float, float, float],
                 torque_s: tuple[float, float, float]) -> tuple[StreamEvent, ...]:
        a, b, c = self._tare_f
        force = math.sqrt((force_s[0] - a) ** 2 + (force_s[1] - b) ** 2 + (force_s[2] - c) ** 2)
        a, b, c = self._tare_tau_t
        torque = math.sqrt((torque_s[0] - a) ** 2 + (torque_s[1] - b) ** 2
                           + (torque_s[2] - c) ** 2)
        self._max_f = max(self._max_f, force)
        self._max_tau = max(self._max_tau, torque)
        if force >= self._threshold:
            # the batch rule ends here unless this or an earlier sample is saturated; when
            # none can be (no rated range, and nothing within reach of the spike test) the
            # rule's answer is known without asking it
            if not self._rated and beyond_spike_reach(self._max_f, self._max_tau, self._signal):
                self._saturated = np.zeros(i + 1 - (self.pull_start_index or 0), dtype=bool)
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
        self.estimates.append(est)
        events = [StreamEvent("estimate", t, i, force_n=force, estimate=est)]
        radius = est.radius95_cm
        if self.stop_radius_cm is not None and radius is not None and math.isfinite(radius):
            if force >= self.stop_min_force_n and radius < self.stop_radius_cm:
                self._below += 1
            else:
                self._below = 0
            if self._below >= STOP_CONSECUTIVE:
                self.final, self.stopped, self.state = est, True, "done"
                events.append(StreamEvent("stop", t, i, force_n=force, estimate=est))
        return tuple(events)

    def _reserve(self, rows: int) -> None:
        """Room for `rows` rows in the {W} arrays (which hold the rows from the pull's start)."""
        have = self._force_w.shape[0]
        if rows <= have:
            return
        used = self._world - (self.pull_start_index or 0)
        size = max(rows, 2 * have)
        for name in ("_force_w", "_torque_w", "_fruit_w"):
            old = getattr(self, name)
            new = np.empty((size, 3))
            new[:used] = old[:used]
            setattr(self, name, new)

    def _to_world(self, n: int) -> None:
        """The tared wrench and the fruit centre in {W} for rows [_world, n), in one chunk
        (the {W} arrays hold the rows from the pull's start on)."""
        lo = self._world
        if n <= lo:
            return
        start = self.pull_start_index
        assert start is not None
        self._poses(n)
        b = self._buf
        self._reserve(n - start)
        rot, pos = b.rot[lo:n], b.pos[lo:n]
        f, tau = self._tared(lo, n)
        w = slice(lo - start, n - start)
        self._force_w[w], self._torque_w[w] = wrench_world_from_sensor(rot, pos, f, tau)
        self._fruit_w[w] = transform_points(rot, pos, self._fruit)
        self._world = n

    def _world_row(self, i: int, force_s: tuple[float, float, float],
                   torque_s: tuple[float, float, float], raw: tuple[float, ...] | None,
                   position_w: Vector | None, rot: Array | None) -> None:
        r"""Row `i` (pushed during the pull) in {W} as it comes, so that at the threshold
        only the fit remains.

        One sample's arithmetic, the same maps as the vectorised
        :func:`~pedloc.frames.quat_to_matrix` (for a pose push),
        :func:`~pedloc.frames.wrench_world_from_sensor` (:math:`F_W = R F_S`,
        :math:`\tau_W = R \tau_S + p \times F_W`, tared in {S} first) and
        :func:`~pedloc.frames.transform_points` (:math:`r_a = R\,r_{a,S} + p`): a numpy
        call per sample would cost more than all of it.
        """
        start = self.pull_start_index
        assert start is not None
        if rot is not None:
            (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot.tolist()
        else:
            assert raw is not None
            x, y, z, w = raw[:4]
            k = 2.0 / (x * x + y * y + z * z + w * w)   # normalises the quaternion too
            r00, r01, r02 = 1.0 - k * (y * y + z * z), k * (x * y - z * w), k * (x * z + y * w)
            r10, r11, r12 = k * (x * y + z * w), 1.0 - k * (x * x + z * z), k * (y * z - x * w)
            r20, r21, r22 = k * (x * z - y * w), k * (y * z + x * w), 1.0 - k * (x * x + y * y)
            self._buf.rot[i] = ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))
        assert position_w is not None
        px, py, pz = (float(v) for v in position_w)
        a, b, c = self._tare_f
        fx, fy, fz = force_s[0] - a, force_s[1] - b, force_s[2] - c
        a, b, c = self._tare_tau_t
        tx, ty, tz = torque_s[0] - a, torque_s[1] - b, torque_s[2] - c
        gx = r00 * fx + r01 * fy + r02 * fz
        gy = r10 * fx + r11 * fy + r12 * fz
        gz = r20 * fx + r21 * fy + r22 * fz
        a, b, c = self._fruit_t
        j = i - start
        self._reserve(j + 1)
        self._force_w[j] = (gx, gy, gz)
        self._torque_w[j] = (r00 * tx + r01 * ty + r02 * tz + py * gz - pz * gy,
                             r10 * tx + r11 * ty + r12 * tz + pz * gx - px * gz,
                             r20 * tx + r21 * ty + r22 * tz + px * gy - py * gx)
        self._fruit_w[j] = (r00 * a + r01 * b + r02 * c + px, r10 * a + r11 * b + r12 * c + py,
                            r20 * a + r21 * b + r22 * c + pz)
        self._ready = max(self._ready, i + 1)
        self._world = i + 1

    def _window(self, end: int, saturated: NDArray[np.bool_]) -> Window:
        """The window from the pull's start to `end` (inclusive) without the `saturated`
        samples (a mask over those rows), tared, in {W}: what the batch window holds."""
        start = self.pull_start_index
        assert start is not None
        self._to_world(end + 1)
        b = self._buf
        found = kept_samples(saturated, b.stamp_s[start:end + 1], self._signal, where="stream")
        kept: NDArray[np.intp] | slice
        sl: NDArray[np.intp] | slice
        left_out: tuple[int, ...] = ()
        if found.size == end + 1 - start:     # nothing left out: views (rows never change)
            kept, sl = slice(0, end + 1 - start), slice(start, end + 1)
        else:
            kept, sl = found, start + found
            left_out = tuple(int(j) for j in start + np.flatnonzero(saturated))
        return Window(
            stamp_s=_frozen(b.stamp_s[sl]), force_w=_frozen(self._force_w[kept]),
            torque_w=_frozen(self._torque_w[kept]), fruit_w=_frozen(self._fruit_w[kept]),
            sensor2world_rot=_frozen(b.rot[sl]), sensor2world_pos=_frozen(b.pos[sl]),
            start_index=start, end_index=end, tare_force_s=self._tare_f_w, tare_torque_s=self._tare_tau,
            n_still=self._n_still, pull_start_given=False, fruit_in_sensor=self._fruit,
            saturated_index=left_out)

    def _fit(self, end: int, saturated: NDArray[np.bool_]) -> Estimate:
        return self._method.fit(self._window(end, saturated), self.stem, **self.options)

    def _finish(self, end: int, force: float) -> StreamEvent:
        """The final estimate on the window ending at `end` (:meth:`_window_end` found it)."""
        self.state = "done"
        t = float(self._buf.stamp_s[end])
        try:
            est = self._fit(end, self._saturated)
        except PedlocError as exc:
            return self._fail(exc)[0]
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
        if self._n == 0:
            return (StreamEvent("error", float("nan"), -1, status="unreadable",
                                message="no samples"),)
        self.state = "done"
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


def _frozen(a: Array) -> Array:
    """`a` made read-only (a window's arrays may be views of the localiser's buffers)."""
    a.flags.writeable = False
    return a


def push_pick(loc: StreamingLocalizer, pick: Pick) -> list[StreamEvent]:
    """Push every sample of a read pick (pose form), in stamp order, until done."""
    from .frames import matrix_to_quat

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
