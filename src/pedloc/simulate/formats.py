"""Recording forms a simulated pick can be written in (``pedloc simulate --format``).

Every form SPEC.md allows, so that every reader is exercised on realistic picks:

==================  =====================================================================
name                what is written
==================  =====================================================================
``csv``             pick CSV, pose form (the default)
``joint-csv``       pick CSV, joint form (UR joint order; inverse kinematics of the pose)
``sqlite3-*``       ROS 2 bag directory, sqlite3 storage
``mcap-*``          ROS 2 bag directory, mcap storage (zstd-compressed chunks)
``ros1-*``          ROS 1 ``.bag``
==================  =====================================================================

with ``*`` the pose stream: ``transform`` (``geometry_msgs/msg/TransformStamped`` on
``pose_topic``), ``pose`` (``PoseStamped``), ``tf`` (``tf2_msgs/msg/TFMessage`` on
``/tf``: ``tool0_controller`` in ``base`` as ``ur_robot_driver`` publishes it, beside an
unrelated transform) or ``joints`` (``sensor_msgs/msg/JointState`` in the UR driver's
alphabetical order, with a gripper joint). ``all`` cycles through every form.
In bags, ``pose_every = k`` records the pose stream at 1/k of the wrench rate, so that
readers must interpolate.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..config import RosConfig
from ..errors import ConfigError
from ..frames import compose, invert, quat_to_matrix, rpy_to_matrix
from ..io.csv_writer import write_joint_csv, write_pose_csv
from .result import NominalModel, SimPick

__all__ = ["FLOAT_FORMAT", "FORMATS", "expand_formats", "joints_for", "write_pick",
           "write_pick_csv"]

_POSE_MESSAGES = {"transform": "transform", "pose": "pose", "tf": "tf", "joints": "joint_state"}
_CONTAINERS = ("sqlite3", "mcap", "ros1")

#: Every recording form, in the order ``all`` cycles through them.
FORMATS: tuple[str, ...] = ("csv", "joint-csv") + tuple(
    f"{c}-{p}" for c in _CONTAINERS for p in _POSE_MESSAGES
)

#: printf format of every number a simulated pose-form CSV holds (1 nm, 10 nN, 10 ns at the
#: magnitudes involved).
FLOAT_FORMAT = "%.9g"

#: A gripper joint the UR driver's JointState would not have, but a real robot's may.
_GRIPPER = {"gripper_finger_joint": 0.42}


def expand_formats(spec: str | Sequence[str]) -> tuple[str, ...]:
    """The forms named by ``--format`` (comma-separated, or ``all``).

    Raises
    ------
    ConfigError
        For an unknown form, listing the known ones.
    """
    names = spec.split(",") if isinstance(spec, str) else list(spec)
    out: list[str] = []
    for name in (n.strip() for n in names):
        if name == "all":
            out.extend(FORMATS)
        elif name in FORMATS:
            out.append(name)
        else:
            raise ConfigError(f"--format: unknown form {name!r}, expected all or one of "
                              f"{', '.join(FORMATS)}")
    if not out:
        raise ConfigError("--format: no form given")
    return tuple(out)


def ros_config(nominal: NominalModel) -> RosConfig:
    """The topics the dataset.toml of `nominal` names."""
    return RosConfig(wrench_topic=nominal.wrench_topic, pose_topic=nominal.pose_topic,
                     joint_states_topic=nominal.joint_states_topic)


def joints_for(pick: SimPick, nominal: NominalModel) -> NDArray[np.float64]:
    """Joint angles (n, 6) that put {S} where the pick recorded it (numerical IK).

    Raises
    ------
    ConfigError
        If the pick's poses are out of the robot's reach.
    """
    from ..kinematics import find_seed, solve_trajectory

    rot_ws = quat_to_matrix(pick.sensor2world_quat)
    flange = np.asarray(nominal.flange_to_sensor, dtype=float)
    rot_fs, pos_fs = invert(rpy_to_matrix(flange[3:]), flange[:3])
    rot_wf, pos_wf = compose(rot_ws, pick.sensor2world_pos, rot_fs, pos_fs)
    try:
        seed = find_seed(nominal.robot_model, rot_wf[0], pos_wf[0])
        return solve_trajectory(nominal.robot_model, rot_wf, pos_wf, seed)
    except ValueError as exc:
        raise ConfigError(f"--format: {pick.trial}: no joint solution for the simulated poses "
                          f"({exc})") from None


def write_pick_csv(pick: SimPick, path: str | Path) -> None:
    """Write one pick as a pose-form CSV (SPEC.md), numbers as :data:`FLOAT_FORMAT`."""
    write_pose_csv(path, pick.stamps_s, pick.force_s, pick.torque_s, pick.sensor2world_pos,
                   pick.sensor2world_quat, float_format=FLOAT_FORMAT)


def write_pick(pick: SimPick, form: str, picks_dir: Path, nominal: NominalModel, *,
               pose_every: int = 1) -> str:
    """Write one pick in `form` under `picks_dir`; returns its path relative to the dataset.

    Parameters
    ----------
    pick : SimPick
    form : str
        One of :data:`FORMATS`.
    picks_dir : Path
        The dataset's ``picks`` folder.
    nominal : NominalModel
        Robot model, ``flange_to_sensor`` and topics, as ``dataset.toml`` states them.
    pose_every : int
        Bags only: record the pose stream at every k-th wrench sample.
    """
    from ..io.bag_writer import write_bag

    if form == "csv":
        write_pick_csv(pick, picks_dir / f"{pick.trial}.csv")
        return f"picks/{pick.trial}.csv"
    if form == "joint-csv":
        write_joint_csv(picks_dir / f"{pick.trial}.csv", pick.stamps_s, pick.force_s,
                        pick.torque_s, joints_for(pick, nominal))
        return f"picks/{pick.trial}.csv"
    container, pose = form.split("-", 1)
    message = _POSE_MESSAGES[pose]
    joints = joints_for(pick, nominal) if message == "joint_state" else None
    ros1 = container == "ros1"
    rel = f"picks/{pick.trial}.bag" if ros1 else f"picks/{pick.trial}"
    write_bag(
        picks_dir.parent / rel, pick.stamps_s, pick.force_s, pick.torque_s,
        pick.sensor2world_pos, pick.sensor2world_quat,
        joints=joints, pose_message=message,  # type: ignore[arg-type]
        bag_format="ros1" if ros1 else "ros2",
        storage="mcap" if container == "mcap" else "sqlite3",
        compress=container == "mcap",
        pose_every=pose_every, topics=ros_config(nominal),
        flange_to_sensor=nominal.flange_to_sensor, tf_extra=message == "tf",
        joint_names="alphabetical", extra_joints=_GRIPPER if joints is not None else None,
    )
    return rel
