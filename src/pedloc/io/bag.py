"""Picks recorded as ROS bags (SPEC.md, "ROS bags"), read with rosbags' ``AnyReader``.

Forms: a ROS 2 bag directory (``metadata.yaml`` with ``.db3`` or ``.mcap`` files,
compressed or not), a bare ``.db3`` or ``.mcap`` storage file, or a ROS 1 ``.bag`` file.
Message definitions come from the bag; ROS 2 bags without them are read with the
ROS 2 Humble type store.

Streams, by ``config.ros`` topic names:

- the wrench, ``geometry_msgs/msg/WrenchStamped`` on ``wrench_topic``, in {S};
- the pose of {S} in {W}, from the first of these that the bag holds messages on (a
  recorder lists topics it saw advertised but never published to):

  1. ``geometry_msgs/msg/TransformStamped`` or ``PoseStamped`` on ``pose_topic``: {S} in {W};
  2. ``tf2_msgs/msg/TFMessage`` on ``tf_topic``: the transforms whose
     ``header.frame_id`` is ``tf_parent`` and ``child_frame_id`` is ``tf_child`` (by
     default ``base`` -> ``tool0_controller``, as ``ur_robot_driver`` publishes it): that
     is ``tool0`` in {W}, composed with ``[robot] flange_to_sensor``;
  3. ``sensor_msgs/msg/JointState`` on ``joint_states_topic``: each message's ``name``
     gives its joint order (any order, other joints allowed); forward kinematics of
     ``[robot] model`` and ``flange_to_sensor`` gives {S}.

Time base: ``t`` is the wrench ``header.stamp`` minus the earliest wrench stamp, never
the bag's receive time; the pose stream goes by its header stamps too, and is
interpolated at the wrench stamps (:mod:`pedloc.io.align`). Wrench samples outside the
pose stream's span are dropped and noted; when trailing ones were, ``Pick.pose_end_s``
says where the pose stream ended (a window reaching past it is an error), and a pick's
first stamp is above 0 when leading ones were. A message whose header stamp is zero was
never stamped (a node on sim time before the first ``/clock``): it is dropped and noted.
Stamps a little out of order (jitter) are sorted; a stream whose stamps, in the order
the messages were received, step back by more than :data:`~pedloc.io.align.GAP_FACTOR`
median periods (its clock stepped back) is an error. Frame names matter only on
``tf_topic``; a wrench whose ``header.frame_id`` names a frame of {W} (the pose's frame,
``base`` or ``base_link``) is read as in {S} all the same, with a note.

Messages are numbered from 0 per topic, in the bag's order, in error messages.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..config import Config, RosConfig
from ..errors import ConfigError, DataError, PedlocError, describe_os_error
from ..frames import QuaternionError, compose, normalize_quaternions, rpy_to_matrix
from ..pick import Pick, StreamInfo, make_pick, stream_info
from .align import GAP_FACTOR, AlignError, AlignReport, align_joints_to_wrench, align_pose_to_wrench

__all__ = [
    "JOINT_STATE",
    "PLAIN_POSE_TYPES",
    "POSE_STAMPED",
    "TF_MESSAGE",
    "TRANSFORM_STAMPED",
    "WRENCH_STAMPED",
    "BagStreams",
    "read_bag_pick",
    "read_bag_streams",
]

WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: The message types ``pose_topic`` may carry.
PLAIN_POSE_TYPES = (TRANSFORM_STAMPED, POSE_STAMPED)

PoseSource = Literal["pose", "tf", "joints"]
# A UR arm's flange and TCP frames (ur_description, ur_robot_driver).
_FLANGE_FRAMES = frozenset({"flange", "tool0", "tool0_controller"})
_MAX_LISTED = 12  # topics or frame pairs listed in a message


@dataclass
class _Stream:
    """One topic's samples as they came (lists grown while iterating messages once)."""

    topic: str
    msgtype: str
    stamps_ns: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)
    message: list[int] = field(default_factory=list)  # message number of each sample
    receive_ns: list[int] = field(default_factory=list)  # the bag's receive time of each
    count: int = 0  # messages on the topic

    def stamps(self) -> NDArray[np.int64]:
        return np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)

    def receives(self) -> NDArray[np.int64]:
        return np.asarray(self.receive_ns, dtype=np.int64).reshape(-1)

    def array(self, width: int) -> Array:
        return np.asarray(self.values, dtype=float).reshape(-1, width)


@dataclass(frozen=True)
class BagStreams:
    """The raw streams of a pick bag, before alignment (what :func:`read_bag_streams` gives).

    Attributes
    ----------
    path : Path
        The bag.
    wrench_topic : str
        The wrench topic.
    wrench_stamp_ns : ndarray of int64, shape (n,)
        Header stamps, ns, in bag order.
    wrench : ndarray, shape (n, 6)
        Force (N) and torque (N m) in {S}, as recorded (``force_sign`` not applied).
    pose_source : {"pose", "tf", "joints"}
        Which stream gives the pose.
    pose_topic, pose_msgtype : str
        Its topic and message type.
    pose_stamp_ns : ndarray of int64, shape (m,)
        Header stamps, ns, in bag order.
    pose : ndarray, shape (m, 7) or (m, 6)
        ``px, py, pz, qx, qy, qz, qw`` (quaternions normalised) for ``pose`` and ``tf``
        (for ``tf``, of ``tf_child`` in ``tf_parent``); joint angles in UR order (rad)
        for ``joints``.
    pose_message : ndarray of int, shape (m,)
        Message number (per topic, from 0) of each pose sample.
    pose_count : int
        Messages on the pose topic.
    notes : tuple of str
        What reading noticed before alignment (skipped messages, fallbacks).
    """

    path: Path
    wrench_topic: str
    wrench_stamp_ns: NDArray[np.int64]
    wrench: Array
    pose_source: PoseSource
    pose_topic: str
    pose_msgtype: str
    pose_stamp_ns: NDArray[np.int64]
    pose: Array
    pose_message: NDArray[np.intp]
    pose_count: int
    notes: tuple[str, ...] = ()


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _frame(name: str) -> str:
    """A tf frame name without the leading slash ROS 1 tools often add."""
    return name.lstrip("/")


def _listing(names: Sequence[str]) -> str:
    shown = ", ".join(names[:_MAX_LISTED])
    more = len(names) - _MAX_LISTED
    return f"{shown}, ... ({more} more)" if more > 0 else (shown or "none")


def _reason(exc: BaseException) -> str:
    """One line saying why a bag cannot be read: rosbags' own text, else the error's type
    (an operating-system error, even one rosbags wrapped, in words, not ``[Errno N]``)."""
    inner: BaseException | None = exc
    while inner is not None:
        if isinstance(inner, OSError):
            return describe_os_error(inner)
        inner = inner.__cause__ or inner.__context__
    text = str(exc)
    if "[Errno 13]" in text or "Permission denied" in text:
        return "permission denied"
    if "symlink loop" in text.lower():
        return "a loop of symbolic links"
    lines = text.strip().splitlines()
    first = lines[0].strip() if lines else ""
    if len(first) > 200:
        first = first[:197] + "..."
    kind = type(exc).__name__
    if kind in ("AnyReaderError", "ReaderError") and first:
        return first
    return f"{kind}: {first}" if first else f"{kind}: corrupt or truncated data"


class _JointMapper:
    """Joint order of JointState messages, cached per name list.

    Problems are kept, not raised, until the joint states turn out to be needed (a bag
    whose pose comes from ``/tf`` may carry joint states pedloc cannot use).
    """

    def __init__(self, path: Path, topic: str, prefix: str = "") -> None:
        from ..kinematics import UR_JOINT_NAMES, joint_indices

        self._path = path
        self._topic = topic
        self._prefix = prefix or None
        self._names = UR_JOINT_NAMES
        self._indices = joint_indices
        self._cache: dict[tuple[str, ...], NDArray[np.intp] | None] = {}
        self.skipped = 0
        self.error: DataError | None = None

    @property
    def seen(self) -> list[tuple[str, ...]]:
        """The distinct name lists met, in order."""
        return list(self._cache)

    @property
    def skipped_names(self) -> list[tuple[str, ...]]:
        """The name lists without any arm joint."""
        return [names for names, index in self._cache.items() if index is None]

    def __call__(self, msg: Any, number: int) -> Array | None:
        """UR-ordered positions of a message; None for one without any arm joint."""
        if self.error is not None:
            return None
        names = tuple(str(n) for n in msg.name)
        if names not in self._cache:
            if not any(n.endswith(j) for n in names for j in self._names):
                self._cache[names] = None
            else:
                try:
                    self._cache[names] = self._indices(names, prefix=self._prefix)
                except ValueError as exc:
                    self.error = DataError(
                        f"{self._path}: topic {self._topic}: message {number}: {exc}",
                        status="unreadable",
                    )
                    return None
        index = self._cache[names]
        if index is None:
            # another device's joints (a gripper's), whose position may be empty: JointState
            # allows any of its arrays to be
            self.skipped += 1
            return None
        position = np.asarray(msg.position, dtype=float).reshape(-1)
        if position.size != len(names):
            self.error = DataError(
                f"{self._path}: topic {self._topic}: message {number}: {position.size} "
                f"positions for {len(names)} joint names",
                status="unreadable",
            )
            return None
        return position[index]


def _check_type(path: Path, topic: str, found: set[str], expected: Sequence[str]) -> str:
    if len(found) == 1 and (msgtype := next(iter(found))) in expected:
        return msgtype
    want = " or ".join(expected)
    # a Wrench, Pose or Transform is the stamped type without its header
    bare = sorted(t for t in found if f"{t}Stamped" in expected)
    why = (f" (a {bare[0].rsplit('/', 1)[-1]} has no header stamp: pedloc times each sample "
           f"by its header stamp, never the bag's receive time)" if bare else "")
    raise DataError(
        f"{path}: topic {topic}: expected {want}, found {' and '.join(sorted(found))}{why}",
        status="unreadable",
    )


def _open_error(path: Path, exc: BaseException) -> DataError:
    reason = _reason(exc)
    if reason == "File end magic is invalid.":
        # what a recorder killed mid-pick leaves of an mcap file: no summary, no footer
        reason = ("an mcap file that stops before its footer, as a recording cut short "
                  "leaves it; `mcap recover` rewrites what it holds as a whole file")
    elif reason.startswith("Bag index looks damaged"):
        # a ROS 1 bag's index is its last part: a copy cut short loses it first
        reason = ("the ROS 1 bag's index, at its end, is damaged or cut off; `rosbag reindex` "
                  "rebuilds it from the messages")
    return DataError(f"{path}: cannot be read as a ROS bag ({reason})", status="unreadable")


def _check_wal(path: Path) -> None:
    """A .db3 beside a non-empty ``-wal`` file has messages sqlite has not yet written into
    it: a recorder in WAL mode (rosbag2's ``resilient`` preset) that was killed or is still
    recording. rosbags opens the database as immutable, so those messages would be missed
    without a word and the pick read from its first part."""
    try:
        files = [path] if path.is_file() else sorted(path.glob("*.db3"))
        wal = next((f for f in files if (w := f.with_name(f.name + "-wal")).is_file()
                    and w.stat().st_size > 0), None)
    except OSError:
        return  # reading the bag will say what is wrong
    if wal is not None:
        raise DataError(
            f"{path}: {wal.name}-wal holds messages not yet written into {wal.name} (a recorder "
            f"in sqlite's WAL mode was killed or is still recording); merge them first: "
            f"sqlite3 {wal.name} 'PRAGMA wal_checkpoint(TRUNCATE)'",
            status="unreadable",
        )


def read_bag_streams(path: str | Path, config: Config) -> BagStreams:
    """Read the wrench and pose streams of a pick bag, as recorded (no alignment).

    Parameters
    ----------
    path : str or Path
        A ROS 2 bag directory, a ``.db3`` or ``.mcap`` file, or a ROS 1 ``.bag`` file.
    config : Config
        Topic names (``config.ros``); frame names for ``tf_topic``.

    Returns
    -------
    BagStreams

    Raises
    ------
    DataError
        One line naming the file and the topic: ``missing_stream`` for an absent wrench
        topic or no pose source; ``unreadable`` for a corrupt or truncated file, an empty
        bag, a ``.db3`` beside a ``-wal`` file not merged into it, a topic with the wrong
        message type or fewer messages than ``metadata.yaml`` counts, header stamps that
        step back (a clock step), non-finite values, a bad quaternion or joint names that
        do not match a UR arm.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    ros = config.ros
    if not path.exists():
        raise DataError(f"{path}: no such file", status="unreadable")
    _check_wal(path)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except PedlocError:
        raise
    except Exception as exc:  # rosbags, sqlite (apsw), mcap, yaml, zstd and OS errors
        raise _open_error(path, exc) from None
    try:
        return _read_open(path, reader, ros)
    except PedlocError:
        raise
    except Exception as exc:  # corrupt data found while iterating or deserialising
        raise _open_error(path, exc) from None
    finally:
        with contextlib.suppress(Exception):  # closing a broken bag must not mask the error
            reader.close()


def _read_open(path: Path, reader: Any, ros: RosConfig) -> BagStreams:
    connections = list(reader.connections)
    by_topic: dict[str, list[Any]] = {}
    for conn in connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    types = {topic: {c.msgtype for c in conns} for topic, conns in by_topic.items()}
    found = _listing(sorted(by_topic))
    if not connections or reader.message_count == 0:
        raise DataError(f"{path}: empty bag (no messages)", status="unreadable")

    if ros.wrench_topic not in by_topic:
        raise DataError(
            f"{path}: topic {ros.wrench_topic}: not in the bag (found: {found})",
            status="missing_stream",
        )
    _check_type(path, ros.wrench_topic, types[ros.wrench_topic], (WRENCH_STAMPED,))

    # The pose source, in SPEC order, among the topics with messages (a recorder lists
    # every topic it saw advertised, published to or not); a joint-state topic is read
    # beside /tf in case /tf lacks the transform, and its problems only count if it is
    # then needed.
    held = {topic for topic, conns in by_topic.items() if sum(c.msgcount for c in conns)}
    sources = {ros.pose_topic, ros.tf_topic, ros.joint_states_topic}
    present = held if sources & held else set(by_topic)  # none has any: name the empty one
    wanted: dict[str, PoseSource] = {}
    joints_type_error: DataError | None = None
    if ros.pose_topic in present:
        _check_type(path, ros.pose_topic, types[ros.pose_topic], PLAIN_POSE_TYPES)
        wanted[ros.pose_topic] = "pose"
    else:
        if ros.tf_topic in present:
            _check_type(path, ros.tf_topic, types[ros.tf_topic], (TF_MESSAGE,))
            wanted[ros.tf_topic] = "tf"
        if ros.joint_states_topic in present:
            try:
                _check_type(path, ros.joint_states_topic, types[ros.joint_states_topic], (JOINT_STATE,))
                wanted[ros.joint_states_topic] = "joints"
            except DataError as exc:
                if not wanted:
                    raise
                joints_type_error = exc
    if not wanted:
        raise DataError(
            f"{path}: no pose stream: none of {ros.pose_topic} (TransformStamped or "
            f"PoseStamped), {ros.tf_topic} (TFMessage), {ros.joint_states_topic} "
            f"(JointState) is in the bag (found: {found})",
            status="missing_stream",
        )

    wrench = _Stream(ros.wrench_topic, WRENCH_STAMPED)
    streams = {topic: _Stream(topic, next(iter(types[topic]))) for topic in wanted}
    parent, child = _frame(ros.tf_parent), _frame(ros.tf_child)
    tf_pairs: set[tuple[str, str]] = set()
    mapper = (_JointMapper(path, ros.joint_states_topic, ros.joint_prefix)
              if ros.joint_states_topic in wanted else None)
    selected = [c for t in (ros.wrench_topic, *wanted) for c in by_topic[t]]
    pose_frames: set[str] = set()
    pose_children: set[str] = set()  # child_frame_id of TransformStamped on pose_topic
    wrench_frames: set[str] = set()
    for conn, receive_ns, raw in reader.messages(connections=selected):
        msg = reader.deserialize(raw, conn.msgtype)
        if conn.topic == ros.wrench_topic:
            number = wrench.count
            wrench.count += 1
            f, tau = msg.wrench.force, msg.wrench.torque
            wrench.stamps_ns.append(_stamp_ns(msg.header))
            wrench.values.append((f.x, f.y, f.z, tau.x, tau.y, tau.z))
            wrench.message.append(number)
            wrench.receive_ns.append(receive_ns)
            wrench_frames.add(_frame(msg.header.frame_id))
            continue
        stream = streams[conn.topic]
        number = stream.count
        stream.count += 1
        source = wanted[conn.topic]
        if source == "pose":
            if conn.msgtype == TRANSFORM_STAMPED:
                p, q = msg.transform.translation, msg.transform.rotation
                pose_children.add(_frame(msg.child_frame_id))
            else:
                p, q = msg.pose.position, msg.pose.orientation
            stream.stamps_ns.append(_stamp_ns(msg.header))
            stream.values.append((p.x, p.y, p.z, q.x, q.y, q.z, q.w))
            stream.message.append(number)
            stream.receive_ns.append(receive_ns)
            pose_frames.add(_frame(msg.header.frame_id))
        elif source == "tf":
            for tr in msg.transforms:
                pair = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
                if pair != (parent, child):
                    tf_pairs.add(pair)
                    continue
                p, q = tr.transform.translation, tr.transform.rotation
                stream.stamps_ns.append(_stamp_ns(tr.header))
                stream.values.append((p.x, p.y, p.z, q.x, q.y, q.z, q.w))
                stream.message.append(number)
                stream.receive_ns.append(receive_ns)
        else:
            assert mapper is not None
            joints = mapper(msg, number)
            if joints is not None:
                stream.stamps_ns.append(_stamp_ns(msg.header))
                stream.values.append(joints)
                stream.message.append(number)
                stream.receive_ns.append(receive_ns)
    if path.is_dir():
        _check_counts(path, by_topic, (wrench, *streams.values()))

    notes: list[str] = []
    if "base_link" in pose_frames:
        # frame names are not interpreted on pose_topic, but this one is the common slip:
        # a UR arm's {W} is `base`, which is `base_link` turned by pi about z (SPEC.md)
        notes.append(f"{ros.pose_topic}: poses in frame 'base_link' are taken as {{W}}; for a "
                     "UR arm {W} is 'base' (base_link turned by pi about z), so r_O comes out "
                     "in base_link, as the probes must be")
    if flange := sorted(pose_children & _FLANGE_FRAMES):
        # pose_topic is {S} itself; a UR flange or TCP pose there misses flange_to_sensor
        notes.append(f"{ros.pose_topic}: child_frame_id '{flange[0]}' names the arm's flange "
                     f"or TCP; the pose is read as that of the sensor frame {{S}} ([robot] "
                     f"flange_to_sensor goes with {ros.tf_topic} and {ros.joint_states_topic}, "
                     f"not {ros.pose_topic})")
    source_topic = next(iter(wanted))
    if wanted[source_topic] == "tf" and not streams[source_topic].stamps_ns:
        pairs = _listing([f"{a} -> {b}" for a, b in sorted(tf_pairs)])
        missing = (
            f"no transform {parent} -> {child} in {streams[source_topic].count} messages (found: {pairs})"
        )
        if joints_type_error is not None:
            raise joints_type_error
        if ros.joint_states_topic not in wanted:
            raise DataError(
                f"{path}: topic {ros.tf_topic}: {missing}; pedloc takes the one transform "
                f"tf_parent -> tf_child from this topic and chains none (nor /tf_static's): "
                f"name a pair it holds, and the rest of the way to {{S}} in [robot] "
                f"flange_to_sensor",
                status="missing_stream",
            )
        notes.append(f"{ros.tf_topic}: {missing}; pose from {ros.joint_states_topic}")
        source_topic = ros.joint_states_topic
    source = wanted[source_topic]
    pose = streams[source_topic]
    # frame names are not interpreted on wrench_topic (ATI's netft_rdt_driver labels its
    # sensor frame 'base_link' by default), but a wrench stamped in a frame of {W} may have
    # been rotated into it, as a UR controller's own TCP wrench is: said, not refused
    world = {*(f for f in pose_frames if f), *((parent,) if source == "tf" else ()),
             "base", "base_link"}
    if in_world := sorted(wrench_frames & world):
        notes.append(f"{ros.wrench_topic}: header.frame_id '{in_world[0]}' names a frame of "
                     "{W}; the wrench is read as in the sensor frame {S}, as pedloc needs it "
                     "(a wrench rotated into {W} must be rotated back into {S} first)")
    if source == "joints":
        assert mapper is not None
        if mapper.error is not None:
            raise mapper.error
        if not pose.stamps_ns and pose.count:
            raise DataError(
                f"{path}: topic {pose.topic}: no message names the arm's joints "
                f"(found: {_listing([' '.join(n) for n in mapper.seen])})",
                status="unreadable",
            )
        if mapper.skipped:
            notes.append(
                f"{pose.topic}: {mapper.skipped} messages without the arm's joints skipped "
                f"(names: {_listing([' '.join(n) for n in mapper.skipped_names])})"
            )

    return _finish(path, wrench, pose, source, tuple(notes))


def _check_counts(path: Path, by_topic: dict[str, list[Any]], streams: Sequence[_Stream]) -> None:
    """A ROS 2 bag directory's topics must give as many messages as metadata.yaml counts.

    rosbags matches each topic of metadata.yaml to the storage files' topic records by
    name, type and offered QoS profiles; where a tool rewrote the storage files (or
    metadata.yaml) and the profiles no longer agree, that topic's messages in that file
    are skipped without a word, and the pick would be read from part of its samples.
    """
    for stream in streams:
        counted = sum(c.msgcount for c in by_topic[stream.topic])
        if stream.count < counted:
            raise DataError(
                f"{path}: topic {stream.topic}: metadata.yaml counts {counted} messages, the "
                f"storage files gave {stream.count} (metadata.yaml no longer describes them: the "
                f"topic's offered_qos_profiles or its count differ; move metadata.yaml away "
                f"and rebuild it with `ros2 bag reindex`)",
                status="unreadable",
            )


def _first_bad_row(values: Array) -> int | None:
    bad = ~np.isfinite(values).all(axis=1)
    return int(np.flatnonzero(bad)[0]) if bad.any() else None


def _check_clock(path: Path, topic: str, stamps_ns: NDArray[np.int64],
                 message: NDArray[np.intp], receive_ns: NDArray[np.int64]) -> None:
    """Header stamps, in the order the messages were received, may go back by a little
    (jitter, sorted out by :mod:`.align`), not by more than :data:`~.align.GAP_FACTOR`
    median periods: that is the publisher's clock stepping back, after which its samples
    overlap those before in time and no ordering of them by stamp is the one they were
    taken in. (The receive time, not the bag's order: a split bag's files may be listed
    out of order, ``_10`` before ``_2``. Stamps met before are left out: duplicates.)"""
    order = np.argsort(receive_ns, kind="stable")
    # a stamp met before is a duplicate (two publishers, a relay), dropped by .align
    _, first = np.unique(stamps_ns[order], return_index=True)
    order = order[np.sort(first)]
    stamps_ns, message = stamps_ns[order], message[order]
    step = np.diff(stamps_ns)
    forward = step[step > 0]
    if forward.size < 2:
        return
    period_ns = float(np.median(forward))
    back = np.flatnonzero(-step > GAP_FACTOR * period_ns)
    if back.size:
        i = int(back[0])
        more = f" ({back.size} such steps)" if back.size > 1 else ""
        raise DataError(
            f"{path}: topic {topic}: message {message[i + 1]}: header stamp "
            f"{-step[i] / 1e6:.4g} ms earlier than message {message[i]}'s{more}: the clock "
            f"stepped back (more than {GAP_FACTOR:g}x the median period {period_ns / 1e6:.3g} "
            f"ms), so the samples after it cannot be put in order with those before",
            status="unreadable",
        )


def _unstamped_note(topic: str, stamps_ns: NDArray[np.int64]) -> tuple[str, ...]:
    """The note for messages whose header stamp is zero: never stamped (a node on sim time
    before the first /clock), so neither the time base nor the alignment may use them."""
    n = int(np.count_nonzero(stamps_ns == 0))
    if not n:
        return ()
    return (f"{topic}: {n} message{'s' if n > 1 else ''} with a zero header stamp dropped "
            f"(never stamped)",)


def _finish(
    path: Path, wrench: _Stream, pose: _Stream, source: PoseSource, notes: tuple[str, ...]
) -> BagStreams:
    """Check values and build :class:`BagStreams`."""
    if wrench.count == 0:
        raise DataError(f"{path}: topic {wrench.topic}: no messages", status="missing_stream")
    if pose.count == 0:
        raise DataError(f"{path}: topic {pose.topic}: no messages", status="missing_stream")
    # messages never stamped go first: a node that has no data yet may publish zeros
    w_ns = wrench.stamps()
    if not w_ns.any():
        raise DataError(
            f"{path}: topic {wrench.topic}: every header stamp is zero (pedloc's time base "
            f"is the wrench header stamp, not the bag's receive time)",
            status="unreadable",
        )
    p_ns = pose.stamps()
    if not p_ns.any():
        raise DataError(
            f"{path}: topic {pose.topic}: every header stamp is zero (pedloc aligns the pose "
            f"to the wrench by header stamps)",
            status="unreadable",
        )
    notes = (*notes, *_unstamped_note(wrench.topic, w_ns), *_unstamped_note(pose.topic, p_ns))
    stamped = w_ns != 0
    w = wrench.array(6)[stamped]
    w_message = np.asarray(wrench.message, dtype=np.intp)[stamped]
    w_ns = w_ns[stamped]
    _check_clock(path, wrench.topic, w_ns, w_message, wrench.receives()[stamped])
    if (i := _first_bad_row(w)) is not None:
        raise DataError(
            f"{path}: topic {wrench.topic}: message {w_message[i]}: wrench is not finite",
            status="unreadable",
        )
    width = 6 if source == "joints" else 7
    stamped = p_ns != 0
    values = pose.array(width)[stamped]
    message = np.asarray(pose.message, dtype=np.intp)[stamped]
    p_ns = p_ns[stamped]
    _check_clock(path, pose.topic, p_ns, message, pose.receives()[stamped])
    if (i := _first_bad_row(values[:, :3] if source != "joints" else values)) is not None:
        what = "joint position" if source == "joints" else "position"
        raise DataError(
            f"{path}: topic {pose.topic}: message {message[i]}: {what} is not finite",
            status="unreadable",
        )
    if source == "joints":
        from ..kinematics import UR_JOINT_NAMES, joint_out_of_range

        if (where := joint_out_of_range(values)) is not None:
            i, j = where
            raise DataError(
                f"{path}: topic {pose.topic}: message {message[i]}: {UR_JOINT_NAMES[j]}: expected "
                f"an angle within ±2π rad (joint angles are radians), found {values[i, j]:g}",
                status="unreadable",
            )
    else:
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # garbage from a corrupt bag
                values[:, 3:] = normalize_quaternions(values[:, 3:])
        except QuaternionError as exc:
            raise DataError(
                f"{path}: topic {pose.topic}: message {message[exc.index]}: {exc.reason}",
                status="unreadable",
            ) from None
    return BagStreams(
        path=path,
        wrench_topic=wrench.topic,
        wrench_stamp_ns=w_ns,
        wrench=w,
        pose_source=source,
        pose_topic=pose.topic,
        pose_msgtype=pose.msgtype,
        pose_stamp_ns=p_ns,
        pose=values,
        pose_message=message,
        pose_count=pose.count,
        notes=notes,
    )


def read_bag_pick(path: str | Path, config: Config) -> Pick:
    """Read a pick from a ROS bag (SPEC.md, "ROS bags").

    Parameters
    ----------
    path : str or Path
        A ROS 2 bag directory (sqlite3 or mcap storage, compressed or not), a bare
        ``.db3`` or ``.mcap`` file, or a ROS 1 ``.bag`` file.
    config : Config
        Topics and frames (``[ros]``), ``force_sign``, and for ``tf_topic`` or joint
        states ``[robot] model`` and ``flange_to_sensor``.

    Returns
    -------
    Pick
        One sample per distinct wrench stamp inside the pose stream's span, in stamp
        order; ``t`` from the earliest wrench header stamp. ``streams`` lists the wrench
        and pose topics; ``notes`` the out-of-order and duplicated stamps, gaps, and the
        leading and trailing wrench samples dropped outside the pose stream's span;
        ``pose_end_s`` the pose stream's last stamp when trailing samples were dropped
        (else None).

    Raises
    ------
    DataError
        See :func:`read_bag_streams`; also ``unreadable`` when the pose stream has fewer
        than 2 distinct stamps or does not overlap the wrench stream.
    ConfigError
        For joint states with an unknown ``[robot] model``.
    """
    raw = read_bag_streams(path, config)
    path = raw.path
    base_ns = int(raw.wrench_stamp_ns.min())
    wrench_t = (raw.wrench_stamp_ns - base_ns) / 1e9
    pose_t = (raw.pose_stamp_ns - base_ns) / 1e9
    report: AlignReport
    try:
        if raw.pose_source == "joints":
            from ..kinematics import get_robot_model, sensor_pose_from_joints

            config.require_robot(f"{path} (joint states on {raw.pose_topic})")
            try:
                model = get_robot_model(config.robot.model)
            except ConfigError as exc:
                where = config.path if config.path is not None else "dataset.toml"
                raise ConfigError(f"{where}: [robot] model: {exc}") from None
            _, joints, report = align_joints_to_wrench(wrench_t, pose_t, raw.pose)
            rot, pos = sensor_pose_from_joints(model, joints, config.robot.flange_to_sensor)
        else:
            _, rot, pos, report = align_pose_to_wrench(wrench_t, pose_t, raw.pose[:, :3], raw.pose[:, 3:])
            if raw.pose_source == "tf":
                config.require_robot(f"{path} (the flange pose on {raw.pose_topic})")
                offset = np.asarray(config.robot.flange_to_sensor, dtype=float)
                rot, pos = compose(rot, pos, rpy_to_matrix(offset[3:]), offset[:3])
    except AlignError as exc:
        raise DataError(f"{path}: topic {raw.pose_topic}: {exc}", status="unreadable") from None

    index = report.wrench_index
    w = raw.wrench[index]
    streams: tuple[StreamInfo, ...] = (
        stream_info(raw.wrench_topic, WRENCH_STAMPED, np.sort(wrench_t)),
        stream_info(raw.pose_topic, raw.pose_msgtype, np.sort(pose_t)),
    )
    notes = (*raw.notes, *report.notes(raw.wrench_topic, raw.pose_topic))
    return make_pick(
        wrench_t[index],
        w[:, :3],
        w[:, 3:],
        rot,
        pos,
        source=str(path),
        force_sign=config.signal.force_sign,
        row_label=f"topic {raw.wrench_topic}: sample",
        streams=streams,
        notes=notes,
        pose_end_s=report.pose_end_s if report.dropped_trailing else None,
    )
