"""``pedloc replay``: a recording fed through the streaming localiser, as a robot would feed it.

The pick is read with :func:`pedloc.read_pick` (any form SPEC.md allows) and its samples
are pushed in stamp order. A bag whose pose stream is slower than its wrench stream is
aligned by the reader first (the pose interpolated at each wrench stamp), so the replay
pushes whole samples; :meth:`pedloc.StreamingLocalizer.push_wrench` /
:meth:`~pedloc.StreamingLocalizer.push_pose` do the same alignment live.

The timeline is printed as it happens (``--json``: one JSON object per event);
``--realtime`` paces the pushes to the recording's stamps; ``--out`` writes a ROS 2 bag
(mcap storage) of the recording's wrench and pose with the running estimates beside them,
for Foxglove or RViz.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cli_args import add_topic_args, check_stop_radius, config_with_topics, positive_float
from .config import Config, read_config
from .errors import PedlocError
from .frames import matrix_to_quat
from .io import read_pick
from .io.atomic import atomic_folder, check_output_folder
from .pick import Pick
from .solvers import DEFAULT_METHOD, METHODS
from .stream import StreamEvent, StreamingLocalizer

__all__ = ["ReplayResult", "add_arguments", "event_record", "replay", "run", "write_annotated_bag"]

#: Topics the replay adds to the bag.
ESTIMATE_TOPIC = "/pedloc/estimate"
RADIUS_TOPIC = "/pedloc/radius"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
MARKER = "visualization_msgs/msg/Marker"
_NS = 1_000_000_000


@dataclass(frozen=True)
class ReplayResult:
    """What a replay saw.

    Attributes
    ----------
    pick : Pick
    events : list of StreamEvent
    localizer : StreamingLocalizer
    wall_s : float
        Wall-clock time from the first push to the last, s.
    """

    pick: Pick
    events: list[StreamEvent]
    localizer: StreamingLocalizer
    wall_s: float


def replay(
    pick: Pick,
    config: Config,
    *,
    method: str = DEFAULT_METHOD,
    stop_radius_cm: float | None = None,
    realtime: bool = False,
    on_event: Callable[[StreamEvent], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> ReplayResult:
    """Push every sample of `pick` through a :class:`~pedloc.StreamingLocalizer`.

    Parameters
    ----------
    realtime : bool
        Push each sample when its stamp comes, measured from the first (all samples are
        pushed, also after the localiser is done, so the replay lasts the recording).
    on_event : callable, optional
        Called with each event as it comes.
    clock, sleep
        The time source and the wait (for tests).
    """
    loc = StreamingLocalizer(config, method, stop_radius_cm=stop_radius_cm)
    quats = matrix_to_quat(pick.sensor2world_rot)
    sign = config.signal.force_sign      # the pick holds the +1 convention; push as recorded
    rows = zip(pick.stamp_s.tolist(), (pick.force_s * sign).tolist(),
               (pick.torque_s * sign).tolist(), pick.sensor2world_pos.tolist(), quats.tolist(),
               strict=True)
    events: list[StreamEvent] = []

    def emit(batch: tuple[StreamEvent, ...]) -> None:
        for event in batch:
            events.append(event)
            if on_event is not None:
                on_event(event)

    t_first = float(pick.stamp_s[0])
    wall0 = clock()
    for t, f, tau, p, q in rows:
        if realtime:
            wait = wall0 + (t - t_first) - clock()
            if wait > 0:
                sleep(wait)
        elif loc.state == "done":
            break
        emit(loc.push(t, f, tau, p, q))
    emit(loc.finish())
    return ReplayResult(pick=pick, events=events, localizer=loc, wall_s=clock() - wall0)


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def event_record(event: StreamEvent) -> dict[str, Any]:
    """An event as a JSON-ready dict (no NaN: missing numbers are null)."""
    rec: dict[str, Any] = {"event": event.kind, "t": _finite(event.stamp_s), "index": event.index,
                           "force_n": _finite(event.force_n)}
    est = event.estimate
    if est is not None:
        x, y, z = (float(v) for v in est.position_w)
        rec.update(x=x, y=y, z=z, radius95_cm=_finite(est.radius95_cm),
                   quality=_finite(est.quality), final_mse=_finite(est.final_mse),
                   n_samples=est.window.n_samples, runtime_s=_finite(est.runtime_s))
    if event.kind == "error":
        rec.update(status=event.status, message=event.message)
    return rec


def _line(event: StreamEvent) -> str:
    t = f"t = {event.stamp_s:8.4f} s" if math.isfinite(event.stamp_s) else " " * 14
    force = f"  |F| {event.force_n:5.2f} N" if math.isfinite(event.force_n) else ""
    what = {"still": "still hand", "pull_start": "pull starts", "estimate": "estimate",
            "stop": "STOP (sure enough)", "threshold": "threshold reached: final",
            "error": f"no estimate ({event.status})"}[event.kind]
    text = f"{t}  {what:<24}{force}"
    est = event.estimate
    if est is not None:
        x, y, z = est.position_w
        text += f"  r_O = ({x:+.4f}, {y:+.4f}, {z:+.4f}) m"
        if est.radius95_cm is not None:
            text += f"  r95 {est.radius95_cm:5.2f} cm"
        if est.quality is not None:
            text += f"  quality {est.quality:.2f}"
    if event.kind == "error":
        text += f"  {event.message}"
    return text.rstrip()  # a line with no force or estimate ends at its words


def _messages(pick: Pick, events: list[StreamEvent], config: Config, base_ns: int,
              types: Any) -> Iterator[tuple[str, int, Any]]:
    """(topic, stamp ns, message) of the recording and the running estimates, in time order."""
    from .io.bag_writer import MessageBuilder

    build = MessageBuilder(_Store(types), ros1=False)
    world = config.ros.tf_parent or "base"
    quats = matrix_to_quat(pick.sensor2world_rot)
    stamps = base_ns + np.round(pick.stamp_s * 1e9).astype(np.int64)
    sign = config.signal.force_sign          # back to the recording's own convention
    force, torque = pick.force_s * sign, pick.torque_s * sign
    out: list[tuple[int, int, str, Any]] = []
    wrench_topic, pose_topic = config.ros.wrench_topic, config.ros.pose_topic
    for i, ns in enumerate(stamps.tolist()):
        out.append((ns, 0, wrench_topic, build.wrench(build.header(ns, "ft_sensor", wrench_topic),
                                                      force[i], torque[i])))
        out.append((ns, 1, pose_topic, build.pose(build.header(ns, world, pose_topic),
                                                  pick.sensor2world_pos[i], quats[i])))
    t = types
    for k, event in enumerate(e for e in events if e.estimate is not None):
        est = event.estimate
        assert est is not None
        ns = int(base_ns + round(event.stamp_s * 1e9))
        p = est.position_w
        point = t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        out.append((ns, 2, ESTIMATE_TOPIC, t[POINT_STAMPED](
            header=build.header(ns, world, ESTIMATE_TOPIC), point=point)))
        radius_m = (est.radius95_cm or 0.0) / 100.0
        d = 2.0 * radius_m
        color = (0.1, 0.8, 0.2) if event.kind in ("stop", "threshold") else (1.0, 0.6, 0.0)
        marker = t[MARKER](
            header=build.header(ns, world, RADIUS_TOPIC), ns="pedloc", id=k,
            type=t[MARKER].SPHERE, action=t[MARKER].ADD,
            pose=t["geometry_msgs/msg/Pose"](position=point, orientation=build.quaternion(
                np.array([0.0, 0.0, 0.0, 1.0]))),
            scale=build.vector(np.array([d, d, d])),
            color=t["std_msgs/msg/ColorRGBA"](r=color[0], g=color[1], b=color[2], a=0.4),
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False, points=[], colors=[], texture_resource="",
            texture=t["sensor_msgs/msg/CompressedImage"](
                header=build.header(ns, "", ""), format="", data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[], text="", mesh_resource="",
            mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False)
        out.append((ns, 3, RADIUS_TOPIC, marker))
    out.sort(key=lambda m: (m[0], m[1]))
    for ns, _, topic, msg in out:
        yield topic, ns, msg


class _Store:
    """The ``types`` view :class:`~pedloc.io.bag_writer.MessageBuilder` expects."""

    def __init__(self, types: Any) -> None:
        self.types = types


def write_annotated_bag(out: str | Path, pick: Pick, events: list[StreamEvent], config: Config,
                        *, base_ns: int = 0, protect: Sequence[str | Path] = ()) -> Path:
    """Write a ROS 2 bag (mcap) of the recording's wrench and pose and the running estimates.

    ``config.ros.wrench_topic`` carries ``WrenchStamped`` (in {S}, untared, in the
    recording's ``force_sign`` convention, so the bag reads back with the same
    configuration), ``config.ros.pose_topic`` ``PoseStamped`` ({S} in {W});
    ``/pedloc/estimate`` a ``PointStamped`` of r_O and ``/pedloc/radius`` a ``Marker``
    sphere whose diameter is twice the 95 % radius, at each running estimate, the stop and
    the final; all stamped ``base_ns`` plus the pick's time and framed in the world frame
    (``[ros] tf_parent``, ``base`` by default).

    The folder is written whole or not at all, and replaces an existing `out` only if
    that is empty or an earlier output of pedloc (:func:`pedloc.io.atomic.atomic_folder`);
    it may not be, hold or lie inside a `protect`ed path (the recording replayed).

    Raises
    ------
    ConfigError
        When `out` may not be written or replaced.
    """
    from rosbags.typesys import Stores, get_typestore

    from .io.bag import POSE_STAMPED, WRENCH_STAMPED
    from .io.bag_writer import BagMessage, write_ros2_messages

    out = check_output_folder(out, protect=protect)
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    msgtypes = {config.ros.wrench_topic: WRENCH_STAMPED, config.ros.pose_topic: POSE_STAMPED,
                ESTIMATE_TOPIC: POINT_STAMPED, RADIUS_TOPIC: MARKER}
    messages = [BagMessage(receive_ns=ns, topic=topic, msg=msg)
                for topic, ns, msg in _messages(pick, events, config, base_ns, typestore.types)]
    with atomic_folder(out, protect=protect) as tmp:
        bag = tmp / out.name
        write_ros2_messages(bag, typestore, msgtypes, messages, storage="mcap", compress=False, version=9)
        for item in bag.iterdir():
            item.rename(tmp / item.name)
        bag.rmdir()
    return out


def _base_ns(path: Path, config: Config) -> int:
    """The recording's first wrench stamp (ns) for a bag, else 0."""
    from .io.readers import reader_for

    form, _ = reader_for(path)
    if "bag" not in form:
        return 0
    from .io.bag import read_bag_streams

    return int(read_bag_streams(path, config).wrench_stamp_ns.min())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``replay`` subcommand's options."""
    parser.add_argument("pick", metavar="PICK", help="a pick: CSV, ROS 2 bag folder or ROS 1 .bag")
    parser.add_argument("--config", required=True, metavar="DATASET_TOML",
                        help="the dataset.toml that describes the pick")
    parser.add_argument("--method", default=DEFAULT_METHOD, choices=sorted(METHODS),
                        help=f"localisation method (default: {DEFAULT_METHOD})")
    parser.add_argument("--realtime", action="store_true",
                        help="push each sample when its stamp comes (the replay lasts the recording)")
    parser.add_argument("--stop-radius-cm", type=positive_float, metavar="R",
                        help="stop once the sphere about the last running estimate that holds "
                             "the last two estimates' 95 %% spheres has a radius below R (cm)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per event")
    parser.add_argument("--out", metavar="BAGDIR",
                        help="write a ROS 2 bag (mcap) of the recording with the estimates "
                             "(an earlier replay's bag there is replaced, nothing else)")
    add_topic_args(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``pedloc replay``; returns the exit code."""
    check_stop_radius(args)
    path = Path(args.pick)
    try:
        config = config_with_topics(read_config(args.config), args)
        if args.out:  # refused before the replay, not after it
            check_output_folder(args.out, protect=(path,))
        pick = read_pick(path, config)
    except PedlocError as exc:  # --json: the stream still says why it ends (an error event)
        if args.json:
            print(json.dumps({"event": "error", "t": None, "index": None, "force_n": None,
                              "status": exc.status, "message": str(exc)}, allow_nan=False))
        raise

    def show(event: StreamEvent) -> None:
        if args.json:
            print(json.dumps(event_record(event), allow_nan=False), flush=True)
        else:
            print(_line(event), flush=True)

    result = replay(pick, config, method=args.method, stop_radius_cm=args.stop_radius_cm,
                    realtime=args.realtime, on_event=show)
    loc = result.localizer
    if not args.json:
        for note in pick.notes:
            print(f"note: {note}")
        print(f"{loc.n_samples} of {pick.n_samples} samples used, pushed in {result.wall_s:.3f} s "
              f"(recording {pick.stamp_s[-1] - pick.stamp_s[0]:.3f} s)")
    if args.out:
        written = write_annotated_bag(args.out, pick, result.events, config,
                                      base_ns=_base_ns(path, config), protect=(path,))
        if not args.json:
            print(f"bag: {written}")
    return 0 if loc.final is not None else 1
