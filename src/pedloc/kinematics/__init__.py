"""Kinematics of Universal Robots e-Series arms: forward (:mod:`.forward`: the DH model,
joint names, the pose of {S} from joint angles) and inverse (:mod:`.inverse`)."""

from .forward import (
    JOINT_RANGE_RAD,
    UR_JOINT_NAMES,
    UR_MODELS,
    URModel,
    forward_kinematics,
    get_robot_model,
    joint_indices,
    joint_out_of_range,
    sensor_pose_from_joints,
)
from .inverse import find_seed, inverse_kinematics, solve_trajectory

__all__ = [
    "JOINT_RANGE_RAD",
    "UR_JOINT_NAMES",
    "UR_MODELS",
    "URModel",
    "find_seed",
    "forward_kinematics",
    "get_robot_model",
    "inverse_kinematics",
    "joint_indices",
    "joint_out_of_range",
    "sensor_pose_from_joints",
    "solve_trajectory",
]
