r"""Localising while the pull is still going: one sample at a time, as a robot's node would.

:class:`StreamingLocalizer` takes the samples of one pick as they arrive and answers with
:class:`StreamEvent`\ s: the still hand, the pull's start, running estimates during the
pull, an early stop when the running estimate is sure enough, and the final
:class:`~pedloc.solvers.Estimate` on the sample whose tared |F| reaches the tension
threshold. It asks the batch window's rules (:mod:`pedloc.window`) about what it has
buffered, so the final estimate is the batch fit of the same window.

Its states, and who does the work in each:

- every push is checked at the front door (:mod:`pedloc.stream.parse`; wrench and pose
  on their own stamps are paired by :class:`~pedloc.stream.align.PoseAligner`) and writes
  one row into preallocated buffers that double when full (:mod:`pedloc.stream.pull`);
  before the pull, quaternions (and joint angles, through forward kinematics) become
  rotation matrices in chunks, only when something needs them;
- ``waiting`` and ``still``: each look for the pull's start tests only the rows pushed
  since the last look (:class:`~pedloc.stream.detect.PullStartFinder`), and the batch
  window's rules decide the start and the tare once;
- ``pulling``: :class:`~pedloc.stream.pulling.Pulling` tares each sample and moves it to
  {W} as it comes, ends the window where :func:`pedloc.window.window_end` would end it
  (building it ahead when the next sample may reach the threshold), runs the running
  estimates and the stop (:class:`~pedloc.stream.stop.StopRule`) and the final fit (the
  fused method reads the pull's rows where they were written, :mod:`pedloc.stream.fit`,
  with its options and the stem checked once, when the localiser is built);
- ``done``: a stop, the threshold, an error or :meth:`~StreamingLocalizer.finish`; further
  pushes are ignored until :meth:`~StreamingLocalizer.reset` readies it for the next pick.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._typing import Array
from ..api import _check_config, _source, calibrated_options, stem_for, window_settings
from ..config import Config
from ..errors import ConfigError, DataError, PedlocError
from ..frames import QUAT_NORM_TOLERANCE, matrix_to_quat
from ..pick import Pick
from ..solvers import DEFAULT_METHOD, Estimate, get_method
from ..window import WindowError
from .align import PoseAligner, Vector
from .detect import PullStartFinder
from .events import State, StreamEvent, error_event
from .fit import WindowFit
from .parse import check_settings, malformed, wrench_numbers
from .pull import JointPoses, SampleBuffers, WorldRows, frozen
from .pulling import Pulling
from .stop import StopRule

__all__ = ["StreamingLocalizer", "push_pick"]

_NO_EVENTS: tuple[StreamEvent, ...] = ()
#: The push methods of each way a pick is pushed, as an error names them.
_PUSHES = {"pose": "push", "joints": "push_joints", "aligned": "push_wrench/push_pose"}
#: The events that end a pick.
_ENDS = frozenset(("stop", "threshold", "error"))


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
        threshold, an error or :meth:`finish`), pushes are ignored and return no events
        until :meth:`reset` readies the localiser for the next pick.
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
        check_settings(estimate_hz=estimate_hz, stop_min_force_n=stop_min_force_n,
                       detect_hz=detect_hz, stop_radius_cm=stop_radius_cm)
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
        self._detect_hz = detect_hz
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
        self._begin()

    def _begin(self) -> None:
        """What one pick's samples fill: empty buffers, the state ``waiting``."""
        self._buf = SampleBuffers(1024)
        self._n = 0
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
        self._pull: Pulling | None = None
        self._finder = PullStartFinder(self._signal, self._detect_hz)
        self._aligner = PoseAligner()   # push_wrench / push_pose

    def reset(self) -> None:
        """Ready the localiser for the next pick, with the same configuration, method and
        settings: ``waiting``, nothing pushed, no estimate, and a pick may be pushed any
        way again.

        What the last pick gave stays as it was (:attr:`final`'s window, :meth:`pick`'s
        arrays: the next pick's samples go into new buffers); what does not depend on the
        pick (the method's checked options, the stem, the arm's kinematics) is kept, so
        this is cheaper than building a new localiser.
        """
        self._begin()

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
            raise malformed(stamp_s, quaternion=(quaternion_w, 4)) from None
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
            raise DataError(f"sample at t = {stamp_s!r} s: quaternion norm {norm:.6g}, expected 1 "
                            f"(within {QUAT_NORM_TOLERANCE:g})")
        if position_w is None:
            raise malformed(stamp_s, position=(position_w, 3))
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
            raise malformed(stamp_s, joints=(q, 6)) from None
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
        t, f, tau = wrench_numbers(stamp_s, force_s, torque_s)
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
            raise malformed(stamp_s, stamp=(stamp_s, 0), position=(position_w, 3),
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

    # ------------------------------------------------------- a sample, by state

    def _take(self, stamp_s: float, force_s: Vector, torque_s: Vector,
              raw: tuple[float, ...] | None, position_w: Vector | None,
              *, rot: Array | None = None) -> tuple[StreamEvent, ...]:
        """One sample into the buffers (checked, force_sign and the correction applied),
        then the state's step: look for the pull's start, or the pull's push."""
        if self.state == "done":
            return _NO_EVENTS
        t, (fx, fy, fz), (tx, ty, tz) = wrench_numbers(stamp_s, force_s, torque_s)
        pos: tuple[float, float, float] | None = None
        if position_w is not None:
            try:
                p0, p1, p2 = position_w
                pos = (float(p0), float(p1), float(p2))
            except (TypeError, ValueError):
                raise malformed(stamp_s, position=(position_w, 3)) from None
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
            b.ready = i + 1
        self._n = i + 1
        self._last_t = t
        if self.state == "pulling":
            pull = self._pull
            assert pull is not None
            events = pull.push(i, t, (fx, fy, fz), (tx, ty, tz), raw, pos, rot)
            if events:
                self._settle(events)
            return events
        # waiting for the pull: look for its start at detect_hz, or at once when the raw
        # force has moved half the threshold
        events = _NO_EVENTS
        if self.state == "waiting" and self._finder.still(t, self._n):
            self.state = "still"
            events = (StreamEvent("still", t, i),)
        if self._finder.due(t, (fx, fy, fz), still=self.state == "still"):
            return events + self._look()
        return events

    def _look(self) -> tuple[StreamEvent, ...]:
        """Look for the pull's start in the rows pushed since the last look
        (:class:`~pedloc.stream.detect.PullStartFinder`); once found, the pull is on."""
        n = self._n
        b = self._buf
        if self._mode == "joints":
            b.poses(n, self._joint_pose)
        try:
            ps = self._finder.look(b.stamp_s[:n], b.force_s[:n], b.torque_s[:n], b.pos[:n])
        except WindowError as exc:
            return self._fail(exc)
        if ps is None:
            return _NO_EVENTS
        start = ps.start
        self.pull_start_index = start
        rows = WorldRows(start, ps.tare_force_s, ps.tare_torque_s, self._fruit, ps.n_still)
        self._pull = pull = Pulling(
            b, rows, self._signal, self._fit_window, self.estimates,
            estimate_period_s=1.0 / self.estimate_hz if self.rates_estimate else math.inf,
            stop=(None if self.stop_radius_cm is None
                  else StopRule(self.stop_radius_cm, self.stop_min_force_n)),
            joints=self._joint_pose if self._mode == "joints" else None)
        self.state = "pulling"
        # the samples since the start may already have reached the threshold
        events = (StreamEvent("pull_start", float(b.stamp_s[start]), start, force_n=0.0),
                  *pull.begin(n))
        self._settle(events)
        return events

    # ------------------------------------------------------------------ done

    def _settle(self, events: tuple[StreamEvent, ...]) -> None:
        """Done if the last of a push's `events` ends the pick: a stop or the threshold
        (:attr:`final` its estimate), an error (:attr:`status` and :attr:`message` its)."""
        last = events[-1]
        if last.kind not in _ENDS:
            return
        self.state = "done"
        if last.kind == "error":
            self.status, self.message = last.status, last.message
        else:
            self.final = last.estimate
            self.stopped = last.kind == "stop"

    def _fail(self, exc: PedlocError) -> tuple[StreamEvent, ...]:
        i = self._n - 1
        events = (error_event(exc, float(self._buf.stamp_s[i]), i),)
        self._settle(events)
        return events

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

    # ------------------------------------------------------------ what was pushed

    def pick(self) -> Pick:
        """What has been pushed, as a :class:`Pick` (views of the buffers)."""
        n = self._n
        b = self._buf
        b.poses(n, self._joint_pose if self._mode == "joints" else None)
        return Pick(stamp_s=b.stamp_s[:n], force_s=b.force_s[:n], torque_s=b.torque_s[:n],
                    sensor2world_rot=b.rot[:n], sensor2world_pos=b.pos[:n], source="stream")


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
