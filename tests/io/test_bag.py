"""Reading picks from ROS bags (pedloc.io.bag), with bags written by pedloc.io.bag_writer."""

from __future__ import annotations

import csv
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from pedloc.config import Config, RobotConfig, RosConfig, SignalConfig, read_config
from pedloc.errors import ConfigError, DataError
from pedloc.frames import matrix_to_quat, normalize_quaternions, quat_to_matrix
from pedloc.io import read_pick
from pedloc.io.bag import read_bag_pick
from pedloc.io.bag_writer import write_bag
from pedloc.io.csv_pick import read_csv_pick
from pedloc.io.csv_writer import write_joint_csv
from pedloc.kinematics import UR_JOINT_NAMES, sensor_pose_from_joints
from pedloc.pick import make_pick

from ..conftest import EXAMPLES

FLANGE = (0.01, -0.02, 0.0375, 0.1, -0.2, 0.3)
ROS = RosConfig(wrench_topic="/wrench", pose_topic="/tool_pose", joint_states_topic="/joint_states")
CONFIG = Config(robot=RobotConfig(model="ur5e", flange_to_sensor=FLANGE), ros=ROS)
TS2 = get_typestore(Stores.ROS2_HUMBLE)


# --- fixtures ------------------------------------------------------------------------------


def ns_grid(t):
    """Seconds rounded to whole nanoseconds, as bag stamps are."""
    return np.round(np.asarray(t) * 1e9) / 1e9


def jittered(n, rate_hz, jitter_s, seed, start_s=0.0):
    rng = np.random.default_rng(seed)
    t = start_s + np.arange(n) / rate_hz + rng.uniform(-jitter_s, jitter_s, n)
    t[0] = start_s
    return ns_grid(t)


def joints_at(t):
    """A smooth joint trajectory, linear in time (so linear interpolation is exact)."""
    q0 = np.array([0.2, -1.3, 1.6, -1.9, -1.5, 0.4])
    return q0 + np.outer(t, [0.05, 0.08, -0.06, 0.04, 0.07, -0.09])


def motion(t):
    """Constant-velocity translation and constant-rate rotation of {S} in {W}."""
    pos = np.array([0.5, 0.1, 0.4]) + np.outer(t, [0.02, -0.01, 0.03])
    rot = Rotation.from_euler("xyz", [0.3, -1.2, 0.4]) * Rotation.from_rotvec(np.outer(t, [0.2, -0.5, 0.3]))
    return pos, rot.as_quat()


def sample_pick(n=300, seed=0):
    """Wrench at jittered 500 Hz stamps and a pose (from joints) at the same stamps."""
    rng = np.random.default_rng(seed)
    t = jittered(n, 500.0, 4e-4, seed)
    force = rng.normal(0.0, 3.0, (n, 3))
    torque = rng.normal(0.0, 0.3, (n, 3))
    q = joints_at(t)
    rot, pos = sensor_pose_from_joints("ur5e", q, FLANGE)
    return {
        "t": t,
        "force": force,
        "torque": torque,
        "q": q,
        "rot": rot,
        "pos": pos,
        "quat": matrix_to_quat(rot),
    }


def expected(d, force_sign=1, rows=None):
    rows = np.arange(d["t"].size) if rows is None else rows
    return make_pick(
        d["t"][rows] - d["t"][rows].min(),
        d["force"][rows],
        d["torque"][rows],
        d["rot"][rows],
        d["pos"][rows],
        source="memory",
        force_sign=force_sign,
    )


def assert_same(pick, ref, atol=1e-9):
    assert pick.n_samples == ref.n_samples
    for name in ("stamp_s", "force_s", "torque_s", "sensor2world_rot", "sensor2world_pos"):
        np.testing.assert_allclose(getattr(pick, name), getattr(ref, name), rtol=0, atol=atol, err_msg=name)


def write(path, d, **kw):
    kw.setdefault("topics", ROS)
    kw.setdefault("flange_to_sensor", FLANGE)
    return write_bag(path, d["t"], d["force"], d["torque"], d["pos"], d["quat"], joints=d["q"], **kw)


def raw_ros2(path, topics, messages, storage=StoragePlugin.SQLITE3):
    """A ROS 2 bag from (topic, stamp_ns, message) triples, for malformed recordings."""
    with Writer2(path, version=9, storage_plugin=storage) as writer:
        conns = {t: writer.add_connection(t, mt, typestore=TS2) for t, mt in topics.items()}
        for topic, ns, msg in messages:
            writer.write(conns[topic], ns, TS2.serialize_cdr(msg, topics[topic]))
    return path


def header(ns, frame=""):
    time = TS2.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return TS2.types["std_msgs/msg/Header"](stamp=time, frame_id=frame)


def vec(x, y, z):
    return TS2.types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def wrench_msg(ns, fx=1.0):
    w = TS2.types["geometry_msgs/msg/Wrench"](force=vec(fx, 0.0, 0.0), torque=vec(0.0, 0.0, 0.0))
    return TS2.types["geometry_msgs/msg/WrenchStamped"](header=header(ns), wrench=w)


def pose_msg(ns, q=(0.0, 0.0, 0.0, 1.0)):
    t = TS2.types
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.3),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    return t["geometry_msgs/msg/PoseStamped"](header=header(ns, "base"), pose=pose)


def joint_msg(ns, names, position):
    empty = np.zeros(0)
    return TS2.types["sensor_msgs/msg/JointState"](
        header=header(ns),
        name=list(names),
        position=np.asarray(position, float),
        velocity=empty,
        effort=empty,
    )


START = 1_718_000_000 * 10**9
WRENCH, POSE, JOINTS = (
    "geometry_msgs/msg/WrenchStamped",
    "geometry_msgs/msg/PoseStamped",
    "sensor_msgs/msg/JointState",
)


# --- round trips ---------------------------------------------------------------------------

FORMS = [
    ("ros2", "sqlite3", False),
    ("ros2", "sqlite3", True),
    ("ros2", "mcap", False),
    ("ros2", "mcap", True),
    ("ros1", "sqlite3", False),
    ("ros1", "sqlite3", True),
]


@pytest.mark.parametrize(("bag_format", "storage", "compress"), FORMS)
@pytest.mark.parametrize("pose_message", ["transform", "pose", "joint_state", "tf"])
def test_round_trip_matches_the_in_memory_pick(tmp_path, bag_format, storage, compress, pose_message):
    d = sample_pick()
    path = tmp_path / ("pick.bag" if bag_format == "ros1" else "pick")
    write(
        path,
        d,
        bag_format=bag_format,
        storage=storage,
        compress=compress,
        pose_message=pose_message,
        tf_extra=True,
        receive_delay_s=7e-4,
        extra_joints={"gripper_finger_joint": 0.01},
    )
    pick = read_pick(path, CONFIG)
    assert_same(pick, expected(d))
    assert pick.notes == ()
    assert pick.pose_end_s is None
    assert pick.source == str(path)
    wrench_info, pose_info = pick.streams
    assert (wrench_info.name, wrench_info.kind, wrench_info.count) == (
        "/wrench",
        "geometry_msgs/msg/WrenchStamped",
        300,
    )
    assert wrench_info.rate_hz == pytest.approx(500.0, rel=0.05)
    assert (
        pose_info.name
        == {"transform": "/tool_pose", "pose": "/tool_pose", "joint_state": "/joint_states", "tf": "/tf"}[
            pose_message
        ]
    )
    assert (
        pose_info.kind
        == {
            "transform": "geometry_msgs/msg/TransformStamped",
            "pose": "geometry_msgs/msg/PoseStamped",
            "joint_state": "sensor_msgs/msg/JointState",
            "tf": "tf2_msgs/msg/TFMessage",
        }[pose_message]
    )


def test_coinciding_stamps_give_the_raw_pose_bit_for_bit(tmp_path):
    d = sample_pick()
    write(tmp_path / "pick", d, pose_message="pose")
    pick = read_bag_pick(tmp_path / "pick", CONFIG)
    assert np.array_equal(pick.sensor2world_pos, d["pos"])
    assert np.array_equal(pick.sensor2world_rot, quat_to_matrix(normalize_quaternions(d["quat"])))


def test_force_sign_is_applied(tmp_path):
    d = sample_pick()
    write(tmp_path / "pick", d)
    cfg = replace(CONFIG, signal=SignalConfig(force_sign=-1))
    assert_same(read_bag_pick(tmp_path / "pick", cfg), expected(d, force_sign=-1))


def test_time_base_is_the_first_wrench_header_stamp_not_the_receive_time(tmp_path):
    d = sample_pick()
    d["t"] = d["t"] + 5.0  # the recording starts 5 s after start_s
    write(tmp_path / "pick", d, receive_delay_s=0.25, start_s=1718000123.0)
    pick = read_bag_pick(tmp_path / "pick", CONFIG)
    assert pick.stamp_s[0] == 0.0
    np.testing.assert_allclose(pick.stamp_s, d["t"] - d["t"][0], rtol=0, atol=1e-9)


def test_bare_storage_files_read_like_their_bag_directory(tmp_path):
    d = sample_pick()
    for storage in ("sqlite3", "mcap"):
        bag = write(tmp_path / storage, d, storage=storage)
        (file,) = [p for p in bag.iterdir() if p.suffix in (".db3", ".mcap")]
        assert_same(read_pick(file, CONFIG), read_pick(bag, CONFIG), atol=0)


# --- different rates, jitter, out-of-order and duplicated stamps ---------------------------


@pytest.mark.parametrize("bag_format", ["ros2", "ros1"])
def test_pose_at_125_hz_beside_500_hz_wrench_is_interpolated_exactly(tmp_path, bag_format):
    t = jittered(500, 500.0, 4e-4, seed=1)
    pose_t = jittered(128, 125.0, 1e-3, seed=2, start_s=-0.003)
    assert not np.isin(t, pose_t).any()
    pos, quat = motion(pose_t)
    rng = np.random.default_rng(4)
    force, torque = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    path = tmp_path / ("p.bag" if bag_format == "ros1" else "p")
    write_bag(
        path,
        t,
        force,
        torque,
        pos,
        quat,
        pose_message="pose",
        pose_stamps_s=pose_t,
        bag_format=bag_format,
        topics=ROS,
    )
    pick = read_bag_pick(path, CONFIG)
    assert pick.n_samples == 500
    assert pick.notes == ()
    pos_true, quat_true = motion(pick.stamp_s + t[0])
    np.testing.assert_allclose(pick.sensor2world_pos, pos_true, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pick.sensor2world_rot, quat_to_matrix(quat_true), rtol=0, atol=1e-9)
    np.testing.assert_allclose(pick.force_s, force, rtol=0, atol=0)
    assert pick.streams[1].rate_hz == pytest.approx(125.0, rel=0.05)
    assert pick.streams[1].count == 128


def test_joint_states_at_125_hz_are_interpolated_then_put_through_fk(tmp_path):
    d = sample_pick(n=400)
    write(tmp_path / "p", d, pose_message="joint_state", pose_every=4, pose_offset_s=1e-4)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    keep = (d["t"] >= d["t"][0] + 1e-4) & (d["t"] <= d["t"][::4][-1] + 1e-4)
    assert pick.n_samples == int(keep.sum())
    # joints linear in time: interpolation is exact, so the pose is FK at the wrench stamps
    # (of the joints recorded 1e-4 s earlier: the joint stamps are shifted by that)
    rot, pos = sensor_pose_from_joints("ur5e", joints_at(d["t"][keep] - 1e-4), FLANGE)
    assert_same(
        pick, make_pick(d["t"][keep] - d["t"][0], d["force"][keep], d["torque"][keep], rot, pos, source="x")
    )
    assert pick.stamp_s[0] > 0.0
    assert pick.notes[0] == (
        "/wrench: 1 leading wrench samples dropped (before /joint_states starts at t = 0.000100 s)"
    )
    assert pick.notes[1].startswith(
        "/wrench: 3 trailing wrench samples dropped (after /joint_states ends at t = "
    )
    assert pick.pose_end_s == pytest.approx(d["t"][::4][-1] - d["t"][0] + 1e-4, abs=1e-9)


def test_out_of_order_and_duplicated_stamps_are_sorted_dropped_and_noted(tmp_path):
    d = sample_pick(n=200)
    order = np.arange(200)
    order[[50, 51]] = [51, 50]  # a swapped pair
    stamps = d["t"][order].copy()
    stamps[120] = stamps[119]  # a duplicated stamp (its message is dropped)
    receive = np.sort(d["t"]) + 5e-4  # received in this order
    pose_stamps = d["t"].copy()
    pose_stamps[[80, 81]] = pose_stamps[[81, 80]]
    pose_stamps[150] = pose_stamps[149]
    pose_pos, pose_quat = d["pos"].copy(), d["quat"].copy()
    pose_pos[[80, 81]], pose_quat[[80, 81]] = pose_pos[[81, 80]], pose_quat[[81, 80]]
    write_bag(
        tmp_path / "p",
        stamps,
        d["force"][order],
        d["torque"][order],
        pose_pos,
        pose_quat,
        pose_message="transform",
        pose_stamps_s=pose_stamps,
        wrench_receive_s=receive,
        pose_receive_s=receive,
        topics=ROS,
    )
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert "/wrench: 1 out-of-order stamp (sorted by header stamp)" in pick.notes
    assert "/wrench: 1 duplicated stamp (dropped; the first message kept)" in pick.notes
    assert "/tool_pose: 1 out-of-order stamp (sorted by header stamp)" in pick.notes
    assert "/tool_pose: 1 duplicated stamp (dropped; the first message kept)" in pick.notes
    # wrench 120 (a copy of 119's stamp) is gone; pose 150 is dropped, so the pose at
    # stamp 150 is interpolated from 149 and 151
    rows = np.delete(np.arange(200), 120)
    ref = expected(d, rows=rows)
    assert np.all(np.diff(pick.stamp_s) > 0)
    np.testing.assert_allclose(pick.force_s, ref.force_s, rtol=0, atol=0)
    at = np.flatnonzero(rows != 150)
    np.testing.assert_allclose(pick.sensor2world_pos[at], ref.sensor2world_pos[at], atol=1e-12)
    mid = np.flatnonzero(rows == 150)[0]
    np.testing.assert_allclose(pick.sensor2world_pos[mid], ref.sensor2world_pos[mid], atol=1e-6)


@pytest.mark.parametrize("stream", ["wrench", "pose"])
def test_a_clock_stepping_back_is_refused_not_sorted_into_the_samples_before(tmp_path, stream):
    # a driver whose clock steps back 50 ms (25 periods) twice: sorted by stamp, the
    # samples after each step were interleaved with those before (on an example pick two
    # 30 ms steps took the fit's MSE from 0.33 to 29 N², its status still ok)
    d = sample_pick(n=120)
    stepped = d["t"] - 0.05 * ((np.arange(120) >= 60).astype(float) + (np.arange(120) >= 90))
    received = d["t"] + 5e-4
    wrench_t, pose_t = (stepped, d["t"]) if stream == "wrench" else (d["t"], stepped)
    write_bag(tmp_path / "p", wrench_t, d["force"], d["torque"], d["pos"], d["quat"],
              pose_stamps_s=pose_t, wrench_receive_s=received, pose_receive_s=received,
              topics=ROS)
    topic = "/wrench" if stream == "wrench" else "/tool_pose"
    with pytest.raises(DataError, match=(
        rf"^\S*/p: topic {topic}: message 60: header stamp 4\d\.\d+ ms earlier than message "
        r"59's \(2 such steps\): the clock stepped back \(more than 3x the median period 1\.\d+ ms\), "
        r"so the samples after it cannot be put in order with those before$"
    )) as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "unreadable"


def test_a_split_bag_whose_files_are_listed_out_of_order_reads_as_recorded(tmp_path):
    # rosbags reads a split bag's files in metadata.yaml's order, which a tool sorting
    # names as text gives as _10 before _2: the stamps in bag order jump back by a whole
    # file, in receive order they do not
    from ruamel.yaml import YAML

    ns = START + np.arange(40) * 2_000_000
    msgs = [(t, int(s), wrench_msg(int(s)) if t == "/wrench" else pose_msg(int(s)))
            for s in ns for t in ("/wrench", "/tool_pose")]
    yaml = YAML(typ="safe")
    path, files, metas = tmp_path / "p", [], []
    path.mkdir()
    for i, part in enumerate((msgs[:40], msgs[40:])):
        bag = raw_ros2(tmp_path / f"part{i}", {"/wrench": WRENCH, "/tool_pose": POSE}, part)
        files.append((_storage_file(bag)).rename(path / f"p_{2 + 8 * i}.db3").name)
        metas.append(yaml.load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"])
    meta = metas[0]
    meta["relative_file_paths"] = files[::-1]  # p_10.db3, p_2.db3
    meta["files"] = []
    meta["message_count"] = 80
    meta["duration"]["nanoseconds"] = int(ns[-1] - ns[0])
    for topic in meta["topics_with_message_count"]:
        topic["message_count"] = 40
    with (path / "metadata.yaml").open("w") as f:
        yaml.dump({"rosbag2_bagfile_information": meta}, f)
    pick = read_bag_pick(path, CONFIG)
    np.testing.assert_allclose(pick.stamp_s, (ns - ns[0]) / 1e9, rtol=0, atol=0)


def test_gaps_in_the_pose_stream_are_noted(tmp_path):
    d = sample_pick(n=300)
    keep = np.r_[0:100, 140:300]
    write_bag(
        tmp_path / "p",
        d["t"],
        d["force"],
        d["torque"],
        d["pos"][keep],
        d["quat"][keep],
        pose_stamps_s=d["t"][keep],
        topics=ROS,
    )
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert pick.n_samples == 300
    (note,) = pick.notes
    assert note.startswith("/tool_pose: 1 gap longer than 3x the median period")
    assert f"at t = {d['t'][99] - d['t'][0]:.4f} s" in note


# --- joint states: order, extra joints, prefixes ---------------------------------------------


def test_joint_order_and_extra_joints_do_not_change_the_pose(tmp_path):
    d = sample_pick(n=120)
    gripper = {"robotiq_85_left_knuckle_joint": 0.3}
    rng = np.random.default_rng(7)
    shuffled = [list(rng.permutation([*UR_JOINT_NAMES, *gripper])) for _ in range(5)]
    picks = []
    for i, names in enumerate(["ur", "alphabetical", shuffled]):
        write(tmp_path / f"p{i}", d, pose_message="joint_state", joint_names=names, extra_joints=gripper)
        picks.append(read_bag_pick(tmp_path / f"p{i}", CONFIG))
    assert_same(picks[0], expected(d))
    for other in picks[1:]:
        assert_same(other, picks[0], atol=0)


def test_prefixed_joint_names_are_matched(tmp_path):
    d = sample_pick(n=50)
    names = [[f"ur_{n}" for n in sorted(UR_JOINT_NAMES)]]
    write(tmp_path / "p", d, pose_message="joint_state", joint_names=names)
    assert_same(read_bag_pick(tmp_path / "p", CONFIG), expected(d))


def test_joint_states_without_arm_joints_are_skipped_and_noted(tmp_path):
    ns = START + np.arange(20) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    for i, s in enumerate(ns):
        q = joints_at(np.array([i * 0.002]))[0]
        msgs.append(("/joint_states", int(s) + 1, joint_msg(int(s), UR_JOINT_NAMES, q)))
        msgs.append(("/joint_states", int(s) + 2, joint_msg(int(s), ["finger_joint"], [0.2])))
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert pick.n_samples == 20
    assert pick.notes == (
        "/joint_states: 20 messages without the arm's joints skipped (names: finger_joint)",
    )


def test_other_joint_states_with_an_empty_position_array_are_skipped(tmp_path):
    # sensor_msgs/JointState lets any of its arrays be empty: a gripper driver publishing
    # only its joints' velocity on /joint_states must not make the arm's states unreadable
    ns = START + np.arange(20) * 2_000_000
    order = np.argsort(UR_JOINT_NAMES)
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    for i, s in enumerate(ns):
        q = joints_at(np.array([i * 0.002]))[0]
        msgs.append(("/joint_states", int(s) + 1, joint_msg(int(s), sorted(UR_JOINT_NAMES), q[order])))
        gripper = joint_msg(int(s), ["finger_joint"], [])
        gripper.velocity = np.array([0.1])
        msgs.append(("/joint_states", int(s) + 2, gripper))
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    rot, pos = sensor_pose_from_joints("ur5e", joints_at((ns - ns[0]) / 1e9), FLANGE)
    np.testing.assert_allclose(pick.sensor2world_pos, pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pick.sensor2world_rot, rot, rtol=0, atol=1e-12)
    assert pick.notes == (
        "/joint_states: 20 messages without the arm's joints skipped (names: finger_joint)",
    )


def test_joint_csv_and_joint_state_bag_give_the_same_pick(tmp_path):
    d = sample_pick(n=100)
    write_joint_csv(tmp_path / "p.csv", d["t"] - d["t"][0], d["force"], d["torque"], d["q"])
    write(tmp_path / "p", d, pose_message="joint_state")
    from_csv = read_csv_pick(tmp_path / "p.csv", CONFIG)
    assert_same(from_csv, read_bag_pick(tmp_path / "p", CONFIG), atol=1e-12)
    with (tmp_path / "p.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "fx", "fy", "fz", "tx", "ty", "tz", "q1", "q2", "q3", "q4", "q5", "q6"]
    assert float(rows[1][7]) == d["q"][0, 0]


# --- /tf ---------------------------------------------------------------------------------------


def test_tf_picks_the_configured_frames_and_composes_flange_to_sensor(tmp_path):
    d = sample_pick(n=80)
    topics = replace(ROS, tf_parent="/base", tf_child="tool0_controller")  # ROS 1-style slash
    write(tmp_path / "p", d, pose_message="tf", tf_extra=True, topics=topics)
    cfg = replace(CONFIG, ros=topics)
    assert_same(read_bag_pick(tmp_path / "p", cfg), expected(d))


def test_tf_without_the_transform_is_a_missing_stream(tmp_path):
    d = sample_pick(n=40)
    write(tmp_path / "p", d, pose_message="tf", tf_extra=True)
    cfg = replace(CONFIG, ros=replace(ROS, tf_child="flange"))
    with pytest.raises(
        DataError,
        match=(
            r"^\S*/p: topic /tf: no transform base -> flange in 40 messages "
            r"\(found: base -> tool0_controller, base_link -> base\); pedloc takes the one "
            r"transform tf_parent -> tf_child from this topic and chains none \(nor "
            r"/tf_static's\): name a pair it holds, and the rest of the way to \{S\} in "
            r"\[robot\] flange_to_sensor$"
        ),
    ) as info:
        read_bag_pick(tmp_path / "p", cfg)
    assert info.value.status == "missing_stream"


def test_tf_without_the_transform_falls_back_to_joint_states(tmp_path):
    ns = START + np.arange(30) * 2_000_000
    tf_type = "tf2_msgs/msg/TFMessage"
    tr = TS2.types["geometry_msgs/msg/TransformStamped"](
        header=header(int(ns[0]), "world"),
        child_frame_id="base",
        transform=TS2.types["geometry_msgs/msg/Transform"](
            translation=vec(0.0, 0.0, 0.0),
            rotation=TS2.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    msgs += [
        (
            "/joint_states",
            int(s),
            joint_msg(int(s), UR_JOINT_NAMES, joints_at(np.array([(s - ns[0]) / 1e9]))[0]),
        )
        for s in ns
    ]
    msgs += [("/tf", int(ns[0]), TS2.types[tf_type](transforms=[tr]))]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS, "/tf": tf_type}, msgs)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert pick.n_samples == 30
    assert pick.notes == (
        "/tf: no transform base -> tool0_controller in 1 messages (found: world -> base); "
        "pose from /joint_states",
    )


# --- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("frame", "world"), [("base", "base"), ("/base_link", "base"),
                                              ("world", "world")])
def test_a_wrench_stamped_in_a_frame_of_the_world_is_read_as_in_s_with_a_note(tmp_path, frame,
                                                                              world):
    # a UR controller's own TCP wrench is in base orientation; ATI's netft_rdt_driver labels
    # its sensor frame 'base_link' by default: read as recorded, but said
    ns = START + np.arange(30) * 2_000_000
    w = TS2.types["geometry_msgs/msg/Wrench"](force=vec(1.0, 0.0, 0.0), torque=vec(0.0, 0.0, 0.0))
    msgs = [("/wrench", int(s), TS2.types[WRENCH](header=header(int(s), frame), wrench=w)) for s in ns]
    poses = [pose_msg(int(s)) for s in ns]
    for p in poses:
        p.header.frame_id = world
    msgs += [("/tool_pose", int(s), p) for s, p in zip(ns, poses, strict=True)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    np.testing.assert_array_equal(pick.force_s, np.tile([1.0, 0.0, 0.0], (30, 1)))
    assert pick.notes == (
        f"/wrench: header.frame_id '{frame.lstrip('/')}' names a frame of {{W}}; the wrench is "
        "read as in the sensor frame {S}, as pedloc needs it (a wrench rotated into {W} must be "
        "rotated back into {S} first)",
    )


@pytest.mark.parametrize("child", ["tool0", "/tool0_controller"])
def test_a_flange_pose_on_the_pose_topic_is_read_as_s_with_a_note(tmp_path, child):
    # pose_topic is {S} in {W}: a flange pose recorded there gets no flange_to_sensor
    d = sample_pick(n=30)
    write(tmp_path / "p", d, sensor_frame=child)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert_same(pick, expected(d))
    assert pick.notes == (
        f"/tool_pose: child_frame_id '{child.lstrip('/')}' names the arm's flange or TCP; the "
        "pose is read as that of the sensor frame {S} ([robot] flange_to_sensor goes with /tf "
        "and /joint_states, not /tool_pose)",
    )


def test_missing_wrench_topic(tmp_path):
    write(tmp_path / "p", sample_pick(n=20))
    cfg = replace(CONFIG, ros=replace(ROS, wrench_topic="/ft/wrench"))
    with pytest.raises(
        DataError, match=(r"^\S*/p: topic /ft/wrench: not in the bag \(found: /tool_pose, /wrench\)$")
    ) as info:
        read_bag_pick(tmp_path / "p", cfg)
    assert info.value.status == "missing_stream"


def test_no_pose_stream(tmp_path):
    write(tmp_path / "p", sample_pick(n=20), topics=replace(ROS, pose_topic="/other"))
    with pytest.raises(
        DataError,
        match=(
            r"^\S*/p: no pose stream: none of /tool_pose \(TransformStamped or PoseStamped\), "
            r"/tf \(TFMessage\), /joint_states \(JointState\) is in the bag "
            r"\(found: /other, /wrench\)$"
        ),
    ) as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "missing_stream"


@pytest.mark.parametrize(("topic", "msgtype"), [("/wrench", "geometry_msgs/msg/Wrench"),
                                                 ("/tool_pose", "geometry_msgs/msg/Pose")])
def test_a_message_type_without_a_header_says_the_header_stamp_is_needed(tmp_path, topic, msgtype):
    types = {"/wrench": WRENCH, "/tool_pose": POSE, topic: msgtype}  # one without its header

    def message(t, ns):
        msg = wrench_msg(ns) if t == "/wrench" else pose_msg(ns)
        return msg if types[t].endswith("Stamped") else msg.wrench if t == "/wrench" else msg.pose

    stamps = START + np.arange(10) * 2_000_000
    raw_ros2(tmp_path / "p", types, [(t, int(s), message(t, int(s))) for s in stamps for t in types])
    with pytest.raises(DataError, match=(
        rf"^\S*/p: topic {topic}: expected .*Stamped, found {msgtype} \(a {msgtype.rsplit('/', 1)[1]} has no "
        r"header stamp: pedloc times each sample by its header stamp, never the bag's receive "
        r"time\)$"
    )) as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "unreadable"


@pytest.mark.parametrize(
    ("ros", "match"),
    [
        (
            replace(ROS, wrench_topic="/tool_pose"),
            r"topic /tool_pose: expected geometry_msgs/msg/WrenchStamped, "
            r"found geometry_msgs/msg/TransformStamped$",
        ),
        (
            replace(ROS, pose_topic="/wrench"),
            r"topic /wrench: expected geometry_msgs/msg/TransformStamped or "
            r"geometry_msgs/msg/PoseStamped, found geometry_msgs/msg/WrenchStamped$",
        ),
        (
            replace(ROS, pose_topic="/none", joint_states_topic="/tool_pose"),
            r"topic /tool_pose: expected sensor_msgs/msg/JointState, "
            r"found geometry_msgs/msg/TransformStamped$",
        ),
        (
            replace(ROS, pose_topic="/none", tf_topic="/tool_pose"),
            r"topic /tool_pose: expected tf2_msgs/msg/TFMessage, "
            r"found geometry_msgs/msg/TransformStamped$",
        ),
    ],
)
def test_wrong_message_type(tmp_path, ros, match):
    write(tmp_path / "p", sample_pick(n=20))
    with pytest.raises(DataError, match=r"^\S*/p: " + match) as info:
        read_bag_pick(tmp_path / "p", replace(CONFIG, ros=ros))
    assert info.value.status == "unreadable"


@pytest.mark.parametrize("with_connections", [True, False])
def test_empty_ros2_bag(tmp_path, with_connections):
    topics = {"/wrench": WRENCH, "/tool_pose": POSE} if with_connections else {}
    raw_ros2(tmp_path / "p", topics, [])
    with pytest.raises(DataError, match=r"^\S*/p: empty bag \(no messages\)$") as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "unreadable"


def test_empty_ros1_bag(tmp_path):
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(tmp_path / "p.bag") as writer:
        writer.add_connection("/wrench", WRENCH, typestore=ts1)
    with pytest.raises(DataError, match=r"^\S*/p\.bag: empty bag \(no messages\)$"):
        read_bag_pick(tmp_path / "p.bag", CONFIG)


def _storage_file(bag: Path) -> Path:
    if bag.is_file():
        return bag
    (file,) = [p for p in bag.iterdir() if p.suffix in (".db3", ".mcap")]
    return file


@pytest.mark.parametrize(
    ("bag_format", "storage", "compress"),
    [
        ("ros2", "sqlite3", False),
        ("ros2", "mcap", True),
        ("ros2", "mcap", False),
        ("ros1", "sqlite3", False),
        ("ros1", "sqlite3", True),
    ],
)
@pytest.mark.parametrize("keep", [0.0, 0.3, 0.9, 0.995])
def test_truncated_bags_are_unreadable(tmp_path, bag_format, storage, compress, keep):
    path = tmp_path / ("p.bag" if bag_format == "ros1" else "p")
    write(path, sample_pick(n=100), bag_format=bag_format, storage=storage, compress=compress)
    file = _storage_file(path)
    data = file.read_bytes()
    file.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(DataError, match=r"^\S*/p(\.bag)?: cannot be read as a ROS bag \(.+\)$") as info:
        read_pick(path, CONFIG)
    assert info.value.status == "unreadable"
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_corrupt_chunks_are_unreadable(tmp_path, storage):
    path = write(tmp_path / "p", sample_pick(n=200), storage=storage, compress=True)
    file = _storage_file(path)
    data = bytearray(file.read_bytes())
    data[len(data) // 3 : len(data) // 3 + 64] = bytes(range(64))
    file.write_bytes(bytes(data))
    # a zstd frame without a checksum may decode to garbage that only the values betray
    with pytest.raises(
        DataError, match=(r"^\S*/p: (cannot be read as a ROS bag \(.+\)|topic /\w+: message \d+: .+)$")
    ) as info:
        read_bag_pick(path, CONFIG)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [("::: not yaml [", "metadata key is missing"), (None, "database files are missing")],
)
def test_broken_bag_directory(tmp_path, text, match):
    path = write(tmp_path / "p", sample_pick(n=20))
    if text is None:
        _storage_file(path).unlink()
    else:
        (path / "metadata.yaml").write_text(text)
    with pytest.raises(DataError, match=r"^\S*/p: cannot be read as a ROS bag \(.*" + match):
        read_bag_pick(path, CONFIG)


QOS_PROFILE = {
    "history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile",
    "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0},
    "liveliness": "automatic", "liveliness_lease_duration": {"sec": 0, "nsec": 0},
    "avoid_ros_namespace_conventions": False,
}


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_metadata_whose_qos_profiles_differ_from_the_storage_files_is_refused(tmp_path, storage):
    # a tool that rewrites the storage files (dropping their QoS profiles) beside the
    # metadata.yaml it kept: rosbags then yields none of the topic's messages
    from ruamel.yaml import YAML

    path = write(tmp_path / "p", sample_pick(n=20), storage=storage)
    yaml = YAML(typ="safe")
    meta = yaml.load((path / "metadata.yaml").read_text())
    for topic in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if topic["topic_metadata"]["name"] == "/wrench":
            topic["topic_metadata"]["offered_qos_profiles"] = [QOS_PROFILE]
    with (path / "metadata.yaml").open("w") as f:
        yaml.dump(meta, f)
    with pytest.raises(DataError, match=(
        r"^\S*/p: topic /wrench: metadata\.yaml counts 20 messages, the storage files gave 0 "
        r"\(metadata\.yaml no longer describes them: the topic's offered_qos_profiles or its "
        r"count differ; move metadata\.yaml away and rebuild it with `ros2 bag reindex`\)$"
    )) as info:
        read_bag_pick(path, CONFIG)
    assert info.value.status == "unreadable"


def test_a_bag_folder_without_metadata_says_how_to_read_it(tmp_path):
    # what a recorder killed mid-pick leaves: the storage file, no metadata.yaml
    path = write(tmp_path / "p", sample_pick(n=20))
    whole = read_pick(path, CONFIG)
    (path / "metadata.yaml").unlink()
    storage = _storage_file(path)
    with pytest.raises(DataError, match=rf"^\S*/p: a directory without metadata\.yaml is not a ROS 2 "
                                        rf"bag \(name its {storage.name} itself, or restore "
                                        rf"metadata\.yaml with `ros2 bag reindex`\)$"):
        read_pick(path, CONFIG)
    assert_same(read_pick(storage, CONFIG), whole, atol=0)


def test_an_mcap_file_cut_short_says_how_to_recover_it(tmp_path):
    # a recorder killed mid-pick: the chunks are written, the summary and footer are not
    path = write(tmp_path / "p", sample_pick(n=20), storage="mcap")
    file = _storage_file(path)
    data = file.read_bytes()
    file.write_bytes(data[: data.index(b"\x0f" + (4).to_bytes(8, "little"))])  # before DataEnd
    with pytest.raises(DataError, match=(
        r"^\S*/p\.mcap: cannot be read as a ROS bag \(an mcap file that stops before its "
        r"footer, as a recording cut short leaves it; `mcap recover` rewrites what it holds as "
        r"a whole file\)$"
    )):
        read_pick(file, CONFIG)


def test_a_ros1_bag_cut_short_says_its_index_can_be_rebuilt(tmp_path):
    path = write(tmp_path / "p.bag", sample_pick(n=20), bag_format="ros1")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])
    with pytest.raises(DataError, match=(
        r"^\S*/p\.bag: cannot be read as a ROS bag \(the ROS 1 bag's index, at its end, is "
        r"damaged or cut off; `rosbag reindex` rebuilds it from the messages\)$"
    )):
        read_pick(path, CONFIG)


def test_a_ros1_recording_left_active_says_how_to_read_it(tmp_path):
    path = write(tmp_path / "p.bag", sample_pick(n=20), bag_format="ros1")
    active = path.rename(tmp_path / "p.bag.active")
    with pytest.raises(DataError, match=(
        r"^\S*/p\.bag\.active: a ROS 1 recording cut short \(`rosbag record` names its bag "
        r"\.bag\.active until it stops\): `rosbag reindex` it and name it \.bag$"
    )) as info:
        read_pick(active, CONFIG)
    assert info.value.status == "unreadable"


def test_a_db3_beside_its_unmerged_write_ahead_log_is_refused(tmp_path):
    # a recorder in sqlite's WAL mode (rosbag2's resilient preset), killed: the last
    # messages are in p.db3-wal only, which rosbags (opening the file immutable) missed,
    # and the pick was read from the first 50 of its 120 messages
    import sqlite3

    db = _storage_file(write(tmp_path / "p", sample_pick(n=60)))
    con = sqlite3.connect(db)
    late = con.execute("SELECT * FROM messages WHERE id > 50").fetchall()
    con.execute("DELETE FROM messages WHERE id > 50")
    con.commit()
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA wal_autocheckpoint=0")
    con.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", late)
    con.commit()
    killed = tmp_path / "killed"
    killed.mkdir()
    for name in (db.name, f"{db.name}-wal"):  # copied before the connection closes
        shutil.copy(db.with_name(name), killed / name)
    con.close()
    with pytest.raises(DataError, match=(
        r"^\S*/killed/p\.db3: p\.db3-wal holds messages not yet written into p\.db3 \(a "
        r"recorder in sqlite's WAL mode was killed or is still recording\); merge them first: "
        r"sqlite3 p\.db3 'PRAGMA wal_checkpoint\(TRUNCATE\)'$"
    )) as info:
        read_pick(killed / "p.db3", CONFIG)
    assert info.value.status == "unreadable"


def test_garbage_ros1_file(tmp_path):
    (tmp_path / "p.bag").write_bytes(bytes(range(256)) * 20)
    with pytest.raises(DataError, match=r"^\S*/p\.bag: cannot be read as a ROS bag"):
        read_pick(tmp_path / "p.bag", CONFIG)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match=r"^\S*/nothing\.bag: no such file$"):
        read_bag_pick(tmp_path / "nothing.bag", CONFIG)


@pytest.mark.parametrize(
    ("pose_slice", "match"),
    [
        (
            slice(0, 1),
            r"topic /tool_pose: 1 message with 1 distinct stamp; at least 2 distinct "
            r"stamps are needed to interpolate$",
        ),
        (
            slice(40, 60),
            r"topic /tool_pose: the pose stream \(t = 0\.0\d+ \.\. 0\.\d+ s\) does "
            r"not overlap the wrench stream \(t = 0\.0000 \.\. 0\.07\d+ s\)$",
        ),
    ],
)
def test_pose_stream_too_short(tmp_path, pose_slice, match):
    d = sample_pick(n=60)
    write_bag(
        tmp_path / "p",
        d["t"][:40],
        d["force"][:40],
        d["torque"][:40],
        d["pos"][pose_slice],
        d["quat"][pose_slice],
        pose_stamps_s=d["t"][pose_slice],
        topics=ROS,
    )
    with pytest.raises(DataError, match=r"^\S*/p: " + match) as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "unreadable"


def test_joint_names_that_do_not_match_the_robot(tmp_path):
    names = [n.replace("elbow_joint", "elbow") for n in sorted(UR_JOINT_NAMES)]
    ns = START + np.arange(5) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    msgs += [("/joint_states", int(s), joint_msg(int(s), names, np.zeros(6))) for s in ns]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    with pytest.raises(
        DataError, match=(r"^\S*/p: topic /joint_states: message 0: joint names lack elbow_joint: found \[")
    ) as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "unreadable"


def test_writer_refuses_joint_names_without_the_arm(tmp_path):
    with pytest.raises(ValueError, match="joint names lack elbow_joint"):
        write(
            tmp_path / "p",
            sample_pick(n=5),
            pose_message="joint_state",
            joint_names=[
                [
                    "shoulder_pan_joint",
                    "shoulder_lift_joint",
                    "elbow",
                    "wrist_1_joint",
                    "wrist_2_joint",
                    "wrist_3_joint",
                ]
            ],
        )


def test_joint_state_with_fewer_positions_than_names(tmp_path):
    ns = START + np.arange(5) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    msgs += [
        ("/joint_states", int(s), joint_msg(int(s), UR_JOINT_NAMES, np.zeros(6 - (i == 3))))
        for i, s in enumerate(ns)
    ]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    with pytest.raises(
        DataError, match=(r"^\S*/p: topic /joint_states: message 3: 5 positions for 6 joint names$")
    ):
        read_bag_pick(tmp_path / "p", CONFIG)


def test_joint_states_in_degrees_are_refused(tmp_path):
    ns = START + np.arange(5) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    q = joints_at(np.zeros(1))[0]
    msgs += [("/joint_states", int(s), joint_msg(int(s), UR_JOINT_NAMES, np.degrees(q) if i == 3 else q))
             for i, s in enumerate(ns)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    with pytest.raises(DataError, match=r"^\S*/p: topic /joint_states: message 3: shoulder_pan_joint: "
                                        r"expected an angle within ±2π rad \(joint angles are "
                                        r"radians\), found 11\.4592$"):
        read_bag_pick(tmp_path / "p", CONFIG)


def test_unknown_robot_model(tmp_path):
    write(tmp_path / "p", sample_pick(n=20), pose_message="joint_state")
    cfg = replace(CONFIG, robot=RobotConfig(model="ur7"))
    with pytest.raises(ConfigError, match=r"\[robot\] model: unknown robot model 'ur7'"):
        read_bag_pick(tmp_path / "p", cfg)


@pytest.mark.parametrize(
    ("quat", "match"),
    [
        ((0.0, 0.0, 0.0, 0.0), "quaternion is zero"),
        ((0.0, 0.0, 0.0, 1.5), "quaternion norm 1.5 is off 1 by more than 0.01"),
        ((0.0, float("nan"), 0.0, 1.0), "quaternion is not finite"),
    ],
)
def test_bad_quaternion_names_topic_and_message(tmp_path, quat, match):
    ns = START + np.arange(10) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    msgs += [
        ("/tool_pose", int(s), pose_msg(int(s), quat if i == 7 else (0.0, 0.0, 0.0, 1.0)))
        for i, s in enumerate(ns)
    ]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    with pytest.raises(DataError, match=r"^\S*/p: topic /tool_pose: message 7: " + match):
        read_bag_pick(tmp_path / "p", CONFIG)


def test_non_finite_wrench(tmp_path):
    ns = START + np.arange(10) * 2_000_000
    msgs = [
        ("/wrench", int(s), wrench_msg(int(s), float("inf") if i == 4 else 1.0)) for i, s in enumerate(ns)
    ]
    msgs += [("/tool_pose", int(s), pose_msg(int(s))) for s in ns]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    with pytest.raises(DataError, match=r"^\S*/p: topic /wrench: message 4: wrench is not finite$"):
        read_bag_pick(tmp_path / "p", CONFIG)


def test_unstamped_wrench(tmp_path):
    msgs = [("/wrench", START + i, wrench_msg(0)) for i in range(10)]
    msgs += [("/tool_pose", START + i, pose_msg(START + i)) for i in range(10)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    with pytest.raises(DataError, match=r"^\S*/p: topic /wrench: every header stamp is zero"):
        read_bag_pick(tmp_path / "p", CONFIG)


def test_messages_never_stamped_are_dropped_not_taken_as_the_time_base(tmp_path):
    # a node on sim time publishes stamp 0 until the first /clock: those messages must not
    # become t = 0 (the rest would sit 1.7e9 s later) nor a pose sample to interpolate from
    ns = START + np.arange(20) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(0 if i < 2 else int(s), fx=float(i))) for i, s in enumerate(ns)]
    # a default ROS 1 pose is zeros: its quaternion too
    msgs += [("/tool_pose", int(s), pose_msg(0, (0.0,) * 4) if i == 0 else pose_msg(int(s)))
             for i, s in enumerate(ns)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    np.testing.assert_allclose(pick.stamp_s, (ns[2:] - ns[2]) / 1e9, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pick.force_s[:, 0], np.arange(2, 20))
    assert pick.notes == (
        "/wrench: 2 messages with a zero header stamp dropped (never stamped)",
        "/tool_pose: 1 message with a zero header stamp dropped (never stamped)",
    )


def test_topic_without_messages(tmp_path):
    msgs = [("/wrench", START + i, wrench_msg(START + i)) for i in range(10)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE}, msgs)
    with pytest.raises(DataError, match=r"^\S*/p: topic /tool_pose: no messages$") as info:
        read_bag_pick(tmp_path / "p", CONFIG)
    assert info.value.status == "missing_stream"


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_a_pose_topic_without_messages_gives_way_to_the_next_pose_source(tmp_path, storage):
    # `ros2 bag record -a` lists every topic it saw advertised: an empty /tool_pose must not
    # hide the joint states the arm did publish
    ns = START + np.arange(20) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    q = joints_at((ns - ns[0]) / 1e9)
    msgs += [("/joint_states", int(s), joint_msg(int(s), UR_JOINT_NAMES, q[i])) for i, s in enumerate(ns)]
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/tool_pose": POSE, "/joint_states": JOINTS}, msgs,
             storage=storage)
    pick = read_bag_pick(tmp_path / "p", CONFIG)
    assert [s.name for s in pick.streams] == ["/wrench", "/joint_states"]
    _, pos = sensor_pose_from_joints("ur5e", q, FLANGE)
    np.testing.assert_allclose(pick.sensor2world_pos, pos, rtol=0, atol=1e-12)


# --- the example recordings --------------------------------------------------------------------

EXAMPLE_BAGS = {
    "pick_001": (1322, "/joint_states", "sensor_msgs/msg/JointState"),
    "pick_004": (1030, "/tool_pose", "geometry_msgs/msg/PoseStamped"),
    "pick_005": (415, "/tool_pose", "geometry_msgs/msg/TransformStamped"),
    "pick_006": (501, "/tool_pose", "geometry_msgs/msg/PoseStamped"),
    "pick_007": (505, "/tool_pose", "geometry_msgs/msg/TransformStamped"),
}


@pytest.fixture(scope="module")
def example_trials():
    with (EXAMPLES / "trials.csv").open() as f:
        return {row["trial"]: row for row in csv.DictReader(f)}


@pytest.mark.parametrize("trial", sorted(EXAMPLE_BAGS))
def test_example_bags(example_trials, trial):
    config = read_config(EXAMPLES / "dataset.toml")
    row = example_trials[trial]
    pick = read_pick(EXAMPLES / row["file"], config)
    count, pose_topic, pose_type = EXAMPLE_BAGS[trial]
    assert pick.n_samples == count
    assert pick.notes == ()
    assert pick.pose_end_s is None
    assert pick.stamp_s[0] == 0.0
    assert np.all(np.diff(pick.stamp_s) > 0)
    for arr in (pick.force_s, pick.torque_s, pick.sensor2world_rot, pick.sensor2world_pos):
        assert np.isfinite(arr).all()
    assert [(s.name, s.kind) for s in pick.streams] == [
        ("/wrench", "geometry_msgs/msg/WrenchStamped"),
        (pose_topic, pose_type),
    ]
    assert pick.streams[0].rate_hz == pytest.approx(500.0, rel=0.02)
    fruit = pick.sensor2world_rot[0] @ np.asarray(config.model.fruit_in_sensor)
    fruit = fruit + pick.sensor2world_pos[0]
    probe = np.array([float(row[k]) for k in ("probe_x", "probe_y", "probe_z")])
    assert np.linalg.norm(fruit - probe) == pytest.approx(0.075, abs=0.03)


def test_example_bag_storage_file_alone(tmp_path):
    config = read_config(EXAMPLES / "dataset.toml")
    bag = EXAMPLES / "picks" / "pick_007"
    shutil.copy(bag / "pick_007.mcap", tmp_path / "pick_007.mcap")
    assert_same(read_pick(tmp_path / "pick_007.mcap", config), read_pick(bag, config), atol=0)


@pytest.mark.parametrize("pose_message", ["pose", "transform"])
def test_poses_in_base_link_are_read_as_given_with_a_note(tmp_path, pose_message):
    """A UR arm's {W} is `base` (base_link turned by pi about z): poses stamped in
    base_link are read as they are (frame names are not interpreted on pose_topic) but
    the pick says so; poses in `base` carry no note."""
    d = sample_pick()
    write(tmp_path / "link", d, pose_message=pose_message, world_frame="/base_link")
    write(tmp_path / "base", d, pose_message=pose_message, world_frame="base")
    link, base = read_bag_pick(tmp_path / "link", CONFIG), read_bag_pick(tmp_path / "base", CONFIG)
    assert np.array_equal(link.sensor2world_pos, base.sensor2world_pos)
    assert [n for n in link.notes if "base_link" in n] == [
        f"{ROS.pose_topic}: poses in frame 'base_link' are taken as {{W}}; for a UR arm {{W}} "
        "is 'base' (base_link turned by pi about z), so r_O comes out in base_link, as the "
        "probes must be"]
    assert not [n for n in base.notes if "base_link" in n]


def test_one_arm_of_two_is_chosen_by_its_joint_prefix(tmp_path):
    """Two arms in one JointState: the exact names are missing and every UR joint matches
    twice, so the reader asks for the arm's prefix; with [ros] joint_prefix it reads that
    arm's joints, whatever the other arm's are."""
    ns = START + np.arange(20) * 2_000_000
    msgs = [("/wrench", int(s), wrench_msg(int(s))) for s in ns]
    names = [*(f"left_{n}" for n in UR_JOINT_NAMES), *(f"right_{n}" for n in UR_JOINT_NAMES)]
    qs = joints_at(ns * 1e-9 - ns[0] * 1e-9)
    only_left = list(msgs)
    for s, q in zip(ns, qs, strict=True):
        msgs.append(("/joint_states", int(s) + 1, joint_msg(int(s), names, [*q, *(q + 0.3)])))
        only_left.append(("/joint_states", int(s) + 1, joint_msg(int(s), names[:6], q)))
    raw_ros2(tmp_path / "p", {"/wrench": WRENCH, "/joint_states": JOINTS}, msgs)
    with pytest.raises(DataError, match=r"topic /joint_states: message 0: joint "
                                        r"'shoulder_pan_joint' is ambiguous: .*\(choose one "
                                        r"arm by its prefix: \[ros\] joint_prefix in "
                                        r"dataset\.toml, or --joint-prefix\)$"):
        read_bag_pick(tmp_path / "p", CONFIG)
    raw_ros2(tmp_path / "left", {"/wrench": WRENCH, "/joint_states": JOINTS}, only_left)
    cfg = replace(CONFIG, ros=replace(CONFIG.ros, joint_prefix="left_"))
    got, want = read_bag_pick(tmp_path / "p", cfg), read_bag_pick(tmp_path / "left", CONFIG)
    np.testing.assert_array_equal(got.sensor2world_pos, want.sensor2world_pos)
    np.testing.assert_array_equal(got.sensor2world_rot, want.sensor2world_rot)
