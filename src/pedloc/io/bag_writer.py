"""Writing picks the way robots record them: ROS 2 and ROS 1 bags (CSV: :mod:`.csv_writer`).

For tests, and for ``pedloc simulate --format``. A pick is given as samples at the wrench
stamps: the wrench in {S}, the pose of {S} in {W}, and optionally the joint angles; the
pose stream can be thinned (every k-th sample), get stamps of its own, or be shifted, so
that the reader's alignment (:mod:`pedloc.io.align`) has work to do.

Bags are written with rosbags' writers and type stores (ROS 2 Humble for ROS 2 bags,
ROS 1 Noetic for ROS 1 bags), with their message definitions embedded, the way
:func:`pedloc.io.bag.read_bag_pick` reads them back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import Array
from ..config import RosConfig
from ..frames import (
    compose,
    invert,
    matrix_to_quat,
    normalize_quaternions,
    quat_to_matrix,
    rpy_to_matrix,
)
from .bag import JOINT_STATE, POSE_STAMPED, TF_MESSAGE, TRANSFORM_STAMPED, WRENCH_STAMPED

__all__ = [
    "BagFormat",
    "BagMessage",
    "JointNames",
    "MessageBuilder",
    "PoseMessage",
    "Storage",
    "write_bag",
    "write_ros2_messages",
]

#: ``transform``: TransformStamped on ``pose_topic``; ``pose``: PoseStamped on
#: ``pose_topic``; ``tf``: TFMessage on ``tf_topic`` (``tool0`` in {W}); ``joint_state``:
#: JointState on ``joint_states_topic``.
PoseMessage = Literal["transform", "pose", "tf", "joint_state"]
BagFormat = Literal["ros2", "ros1"]
Storage = Literal["sqlite3", "mcap"]
#: ``"ur"`` (the controller's order), ``"alphabetical"`` (as the UR ROS drivers publish),
#: or name lists cycled through message by message (each a permutation of the six UR
#: joint names, possibly prefixed, and of the `extra_joints`).
JointNames = Literal["ur", "alphabetical"] | Sequence[Sequence[str]]

_MSGTYPES: dict[str, str] = {
    "transform": TRANSFORM_STAMPED,
    "pose": POSE_STAMPED,
    "tf": TF_MESSAGE,
    "joint_state": JOINT_STATE,
}
_NS = 1_000_000_000
# An unrelated transform that ``tf_extra`` puts first in every TFMessage: base_link -> base
# is a turn by pi about z in the UR description.
_BASE_LINK_TO_BASE_QUAT = (0.0, 0.0, 1.0, 0.0)


@dataclass(frozen=True)
class BagMessage:
    """One message to write: its receive time (ns), topic and rosbags message object."""

    receive_ns: int
    topic: str
    msg: Any


def _as(name: str, value: ArrayLike, shape: tuple[int, ...]) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} needs shape {shape}, got {arr.shape}")
    return arr


def _to_ns(start_ns: int, rel_s: Array) -> NDArray[np.int64]:
    """Absolute integer stamps (ns) from seconds after `start_ns`."""
    out = start_ns + np.round(rel_s * 1e9).astype(np.int64)
    if (out < 0).any():
        raise ValueError("stamps before 1970 (negative absolute time) cannot be written")
    return out


class MessageBuilder:
    """Message construction from one type store (ROS 2 or ROS 1 headers).

    `typestore` is a rosbags type store (anything with its ``types`` mapping).
    """

    def __init__(self, typestore: Any, *, ros1: bool) -> None:
        self.types = typestore.types
        self.ros1 = ros1
        self.seq: dict[str, int] = {}

    def header(self, stamp_ns: int, frame_id: str, topic: str) -> Any:
        time = self.types["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // _NS), nanosec=int(stamp_ns % _NS)
        )
        header = self.types["std_msgs/msg/Header"]
        if self.ros1:
            seq = self.seq.get(topic, 0)
            self.seq[topic] = seq + 1
            return header(seq=seq, stamp=time, frame_id=frame_id)
        return header(stamp=time, frame_id=frame_id)

    def vector(self, v: Array) -> Any:
        return self.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quaternion(self, q: Array) -> Any:
        return self.types["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
        )

    def wrench(self, header: Any, f: Array, tau: Array) -> Any:
        t = self.types
        wrench = t["geometry_msgs/msg/Wrench"](force=self.vector(f), torque=self.vector(tau))
        return t[WRENCH_STAMPED](header=header, wrench=wrench)

    def transform(self, header: Any, child: str, p: Array, q: Array) -> Any:
        t = self.types
        tr = t["geometry_msgs/msg/Transform"](translation=self.vector(p), rotation=self.quaternion(q))
        return t[TRANSFORM_STAMPED](header=header, child_frame_id=child, transform=tr)

    def pose(self, header: Any, p: Array, q: Array) -> Any:
        t = self.types
        point = t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        pose = t["geometry_msgs/msg/Pose"](position=point, orientation=self.quaternion(q))
        return t[POSE_STAMPED](header=header, pose=pose)

    def tf(self, transforms: list[Any]) -> Any:
        return self.types[TF_MESSAGE](transforms=transforms)

    def joint_state(self, header: Any, names: Sequence[str], position: Array) -> Any:
        empty = np.zeros(0, dtype=np.float64)
        return self.types[JOINT_STATE](
            header=header,
            name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=empty,
            effort=empty,
        )


def _joint_name_lists(
    joint_names: JointNames, extra: Mapping[str, float]
) -> list[tuple[list[str], NDArray[np.intp]]]:
    """Name lists and, for each, where UR joint k goes in the position array."""
    from ..kinematics import UR_JOINT_NAMES, joint_indices

    if isinstance(joint_names, str):
        if joint_names not in ("ur", "alphabetical"):
            raise ValueError(f"joint_names: expected 'ur', 'alphabetical' or name lists, got {joint_names!r}")
        names = [*UR_JOINT_NAMES, *extra]
        lists = [sorted(names) if joint_names == "alphabetical" else names]
    else:
        lists = [[str(n) for n in names] for names in joint_names]
        if not lists:
            raise ValueError("joint_names: no name lists given")
    out = []
    for names in lists:
        index = joint_indices(names)
        others = set(names) - {names[i] for i in index}
        unknown = others - set(extra)
        if unknown:
            raise ValueError(f"joint_names: no value for {sorted(unknown)} (give extra_joints)")
        out.append((names, index))
    return out


def write_bag(
    path: str | Path,
    stamps_s: ArrayLike,
    force_s: ArrayLike,
    torque_s: ArrayLike,
    sensor_pos: ArrayLike,
    sensor_quat: ArrayLike,
    *,
    joints: ArrayLike | None = None,
    pose_message: PoseMessage = "transform",
    bag_format: BagFormat = "ros2",
    storage: Storage = "sqlite3",
    compress: bool = False,
    version: Literal[8, 9] = 9,
    start_s: float = 1718000000.0,
    pose_every: int = 1,
    pose_stamps_s: ArrayLike | None = None,
    pose_offset_s: float = 0.0,
    receive_delay_s: float = 0.0,
    wrench_receive_s: ArrayLike | None = None,
    pose_receive_s: ArrayLike | None = None,
    topics: RosConfig | None = None,
    world_frame: str | None = None,
    sensor_frame: str = "ft_sensor",
    flange_to_sensor: ArrayLike = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    tf_extra: bool = False,
    joint_names: JointNames = "alphabetical",
    extra_joints: Mapping[str, float] | None = None,
) -> Path:
    """Write a pick as a ROS 2 or ROS 1 bag.

    Parameters
    ----------
    path : str or Path
        The bag: a directory for ROS 2, a ``.bag`` file for ROS 1. Must not exist.
    stamps_s : array_like, shape (n,)
        Wrench stamps, s after `start_s` (written as integer nanoseconds).
    force_s, torque_s : array_like, shape (n, 3)
        The wrench in {S} (N, N m), as recorded.
    sensor_pos : array_like, shape (n, 3) or (m, 3)
        Position of {S} in {W}, m: at `stamps_s`, or at `pose_stamps_s` when given.
    sensor_quat : array_like, shape (n, 4) or (m, 4)
        Orientation of {S} in {W}, ``x, y, z, w``; same samples. Written as given (the
        reader normalises), after checking they are unit quaternions to 1 %.
    joints : array_like, shape (n, 6) or (m, 6), optional
        Joint angles in UR order (rad), needed for ``pose_message="joint_state"``.
    pose_message : {"transform", "pose", "tf", "joint_state"}
        How the pose is recorded; ``tf`` writes ``tool0`` in {W}, i.e. the pose of {S}
        composed with the inverse of `flange_to_sensor`, as ``tf_parent -> tf_child``.
    bag_format : {"ros2", "ros1"}
    storage : {"sqlite3", "mcap"}
        ROS 2 storage plugin.
    compress : bool
        mcap: zstd-compressed chunks; sqlite3: zstd per message; ROS 1: lz4 chunks.
    version : {8, 9}
        ROS 2 bag format version.
    start_s : float
        Absolute time (s since the epoch) of stamp 0.
    pose_every : int
        Write the pose (or joints) of every k-th sample only (0, k, 2k, ...).
    pose_stamps_s : array_like, shape (m,), optional
        The pose stream's own stamps (s after `start_s`); then `sensor_pos`,
        `sensor_quat` and `joints` hold m samples at these stamps.
    pose_offset_s : float
        Added to every pose stamp.
    receive_delay_s : float
        Bag receive time minus header stamp, for both streams (unless given below).
    wrench_receive_s, pose_receive_s : array_like, optional
        Bag receive times (s after `start_s`), one per written message; use them to
        write header stamps out of order (the bag is ordered by receive time).
    topics : RosConfig, optional
        Topic and tf frame names (defaults: ``ur_robot_driver``'s).
    world_frame : str, optional
        ``header.frame_id`` of the pose messages (default ``topics.tf_parent``).
    sensor_frame : str
        ``frame_id`` of the wrench and ``child_frame_id`` of TransformStamped.
    flange_to_sensor : array_like, shape (6,)
        {S} in ``tool0`` (x, y, z, roll, pitch, yaw), for ``tf``.
    tf_extra : bool
        Put an unrelated transform (``base_link -> base``) first in every TFMessage.
    joint_names : "ur", "alphabetical" or sequence of name lists
        Joint order in JointState messages (see :data:`JointNames`).
    extra_joints : mapping of str to float, optional
        Other joints (e.g. a gripper's) and their constant positions, in every message.

    Returns
    -------
    Path
        `path`.

    Raises
    ------
    ValueError
        For inconsistent shapes or options.
    pedloc.frames.QuaternionError
        For a zero, non-finite or far from unit quaternion.
    rosbags.rosbag2.WriterError, rosbags.rosbag1.WriterError
        If `path` exists.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    path = Path(path)
    ros = topics if topics is not None else RosConfig()
    t = _as("stamps_s", stamps_s, (np.asarray(stamps_s).shape[0],))
    n = t.size
    force = _as("force_s", force_s, (n, 3))
    torque = _as("torque_s", torque_s, (n, 3))
    if pose_message not in _MSGTYPES:
        raise ValueError(f"pose_message: expected one of {sorted(_MSGTYPES)}, got {pose_message!r}")
    if pose_every < 1:
        raise ValueError(f"pose_every must be >= 1, got {pose_every}")

    pose_t = t if pose_stamps_s is None else np.asarray(pose_stamps_s, dtype=float).reshape(-1)
    m = pose_t.size
    pos = _as("sensor_pos", sensor_pos, (m, 3))
    quat = _as("sensor_quat", sensor_quat, (m, 4))
    normalize_quaternions(quat)  # validate; the values are written as given
    q_joints = None if joints is None else _as("joints", joints, (m, 6))
    if pose_message == "joint_state" and q_joints is None:
        raise ValueError("pose_message='joint_state' needs joints")
    pick = np.arange(0, m, pose_every)
    pose_t = pose_t[pick] + pose_offset_s
    pos, quat = pos[pick], quat[pick]
    q_joints = None if q_joints is None else q_joints[pick]

    start_ns = round(start_s * _NS)
    w_ns = _to_ns(start_ns, t)
    p_ns = _to_ns(start_ns, pose_t)
    w_recv = _to_ns(
        start_ns,
        t + receive_delay_s if wrench_receive_s is None else _as("wrench_receive_s", wrench_receive_s, (n,)),
    )
    p_recv = _to_ns(
        start_ns,
        pose_t + receive_delay_s
        if pose_receive_s is None
        else _as("pose_receive_s", pose_receive_s, (pose_t.size,)),
    )

    ros1 = bag_format == "ros1"
    if bag_format not in ("ros1", "ros2"):
        raise ValueError(f"bag_format: expected 'ros2' or 'ros1', got {bag_format!r}")
    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if TF_MESSAGE not in typestore.fielddefs:
        typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    build = MessageBuilder(typestore, ros1=ros1)
    parent = world_frame if world_frame is not None else ros.tf_parent

    messages = [
        BagMessage(
            int(w_recv[i]),
            ros.wrench_topic,
            build.wrench(build.header(int(w_ns[i]), sensor_frame, ros.wrench_topic), force[i], torque[i]),
        )
        for i in range(n)
    ]
    if pose_message == "joint_state":
        assert q_joints is not None
        extra = dict(extra_joints or {})
        lists = _joint_name_lists(joint_names, extra)
        pose_topic = ros.joint_states_topic
        for i in range(pose_t.size):
            names, index = lists[i % len(lists)]
            position = np.array([extra.get(name, 0.0) for name in names])
            position[index] = q_joints[i]
            header = build.header(int(p_ns[i]), "", pose_topic)
            messages.append(BagMessage(int(p_recv[i]), pose_topic,
                                       build.joint_state(header, names, position)))
    elif pose_message == "tf":
        offset = np.asarray(flange_to_sensor, dtype=float).reshape(6)
        inv_rot, inv_pos = invert(rpy_to_matrix(offset[3:]), offset[:3])
        tool_rot, tool_pos = compose(quat_to_matrix(quat), pos, inv_rot, inv_pos)
        tool_quat = matrix_to_quat(tool_rot)
        pose_topic = ros.tf_topic
        base_link_quat = np.array(_BASE_LINK_TO_BASE_QUAT)
        for i in range(pose_t.size):
            transforms = []
            if tf_extra:
                transforms.append(
                    build.transform(
                        build.header(int(p_ns[i]), "base_link", pose_topic),
                        "base",
                        np.zeros(3),
                        base_link_quat,
                    )
                )
            transforms.append(
                build.transform(
                    build.header(int(p_ns[i]), parent, pose_topic),
                    ros.tf_child,
                    tool_pos[i],
                    tool_quat[i],
                )
            )
            messages.append(BagMessage(int(p_recv[i]), pose_topic, build.tf(transforms)))
    else:
        pose_topic = ros.pose_topic
        for i in range(pose_t.size):
            header = build.header(int(p_ns[i]), parent, pose_topic)
            msg = (
                build.transform(header, sensor_frame, pos[i], quat[i])
                if pose_message == "transform"
                else build.pose(header, pos[i], quat[i])
            )
            messages.append(BagMessage(int(p_recv[i]), pose_topic, msg))
    messages.sort(key=lambda x: x.receive_ns)

    msgtypes = {ros.wrench_topic: WRENCH_STAMPED, pose_topic: _MSGTYPES[pose_message]}
    if ros1:
        _write_ros1(path, typestore, msgtypes, messages, compress=compress)
    else:
        write_ros2_messages(path, typestore, msgtypes, messages, storage=storage, compress=compress,
                            version=version)
    return path


def _write_messages(writer: Any, typestore: Any, msgtypes: Mapping[str, str],
                    messages: Sequence[BagMessage], serialize: Any) -> None:
    """One connection per topic, then every message at its receive time (an open rosbags
    writer of either ROS version; `serialize` is its typestore's CDR or ROS 1 encoder)."""
    conns = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
             for topic, msgtype in msgtypes.items()}
    for item in messages:
        conn = conns[item.topic]
        writer.write(conn, item.receive_ns, serialize(item.msg, conn.msgtype))


def write_ros2_messages(
    path: Path,
    typestore: Any,
    msgtypes: Mapping[str, str],
    messages: Sequence[BagMessage],
    *,
    storage: Storage,
    compress: bool,
    version: Literal[8, 9],
) -> None:
    """Write `messages` (in order) as a ROS 2 bag at `path`, one connection per topic of
    `msgtypes` (topic -> message type name), with rosbags' writer."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    if storage not in ("sqlite3", "mcap"):
        raise ValueError(f"storage: expected 'sqlite3' or 'mcap', got {storage!r}")
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=version, storage_plugin=plugin)
    if compress:
        mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer:
        _write_messages(writer, typestore, msgtypes, messages, typestore.serialize_cdr)


def _write_ros1(
    path: Path,
    typestore: Any,
    msgtypes: Mapping[str, str],
    messages: Sequence[BagMessage],
    *,
    compress: bool,
) -> None:
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    if compress:
        writer.set_compression(Writer.CompressionFormat.LZ4)
    with writer:
        _write_messages(writer, typestore, msgtypes, messages, typestore.serialize_ros1)
