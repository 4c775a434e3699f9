"""Tests of pedloc.kinematics: UR forward kinematics, joint-name mapping and numerical IK."""

from __future__ import annotations

import csv
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from pedloc.errors import ConfigError
from pedloc.frames import rpy_to_matrix
from pedloc.kinematics import (
    UR_JOINT_NAMES,
    UR_MODELS,
    URModel,
    find_seed,
    forward_kinematics,
    get_robot_model,
    inverse_kinematics,
    joint_indices,
    joint_out_of_range,
    sensor_pose_from_joints,
    solve_trajectory,
)

from .conftest import EXAMPLES

Array = NDArray[np.float64]

# Universal Robots' published DH values (d1, a2, a3, d4, d5, d6), m, written out again
# here rather than read from the module under test.
PUBLISHED = {
    "ur3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "ur5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "ur10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "ur16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
}
MODELS = list(PUBLISHED)

angles = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False, allow_infinity=False)
joint_vectors = arrays(np.float64, (6,), elements=angles)


def zero_pose(d1: float, a2: float, a3: float, d4: float, d5: float, d6: float) -> tuple:
    """tool0 in base at q = 0, worked out by hand from standard DH.

    Each link is A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); with q = 0 only the
    translations and the twists act. Writing each DH frame's axes in base:

    - frame 0 = base: x0, y0, z0.
    - A1 = Tz(d1) Rx(pi/2): origin (0, 0, d1); Rx(pi/2) sends y -> z, z -> -y, so
      x1 = x0, y1 = z0, z1 = -y0.
    - A2 = Tx(a2): origin (a2, 0, d1), axes unchanged.
    - A3 = Tx(a3): origin (a2 + a3, 0, d1), axes unchanged (x3 = x0, y3 = z0, z3 = -y0).
    - A4 = Tz(d4) Rx(pi/2): d4 along z3 = -y0 gives (a2 + a3, -d4, d1); then
      x4 = x0, y4 = z3 = -y0, z4 = -y3 = -z0.
    - A5 = Tz(d5) Rx(-pi/2): d5 along z4 = -z0 gives (a2 + a3, -d4, d1 - d5); Rx(-pi/2)
      sends y -> -z, z -> y, so x5 = x0, y5 = -z4 = z0, z5 = y4 = -y0.
    - A6 = Tz(d6): d6 along z5 = -y0 gives (a2 + a3, -(d4 + d6), d1 - d5); axes as frame 5.

    So tool0 sits at (a2 + a3, -(d4 + d6), d1 - d5) with x6 = x0, y6 = z0, z6 = -y0:
    the arm stretched out along base -x (a2, a3 < 0), the flange facing base -y.
    """
    rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # columns x6 y6 z6
    pos = np.array([a2 + a3, -(d4 + d6), d1 - d5])
    return rot, pos


def poe_fk(d1: float, a2: float, a3: float, d4: float, d5: float, d6: float, q: Array) -> tuple:
    """tool0 in base by the product of exponentials (space frame), independent of DH.

    T(q) = exp([S1] q1) ... exp([S6] q6) M, with M the zero pose above and S_i the
    joint axes at q = 0 read off the same frames (joint i turns about z_{i-1} through
    the origin of frame i-1): a revolute joint about unit axis w through point c moves
    a pose by (R, (I - R) c) with R = exp([w] q).
    """
    axes = [
        ((0, 0, 1), (0, 0, 0)),  # shoulder pan: z0 through the base origin
        ((0, -1, 0), (0, 0, d1)),  # shoulder lift: z1 = -y0 through (0, 0, d1)
        ((0, -1, 0), (a2, 0, d1)),  # elbow: z2 = -y0
        ((0, -1, 0), (a2 + a3, 0, d1)),  # wrist 1: z3 = -y0
        ((0, 0, -1), (a2 + a3, -d4, d1)),  # wrist 2: z4 = -z0
        ((0, -1, 0), (a2 + a3, -d4, d1 - d5)),  # wrist 3: z5 = -y0
    ]
    rot, pos = np.eye(3), np.zeros(3)
    for (w, c), angle in zip(axes, q, strict=True):
        r = Rotation.from_rotvec(np.array(w, float) * angle).as_matrix()
        t = (np.eye(3) - r) @ np.array(c, float)
        rot, pos = rot @ r, rot @ t + pos
    m_rot, m_pos = zero_pose(d1, a2, a3, d4, d5, d6)
    return rot @ m_rot, rot @ m_pos + pos


def urdf_fk_ur5e(q: Array) -> tuple:
    """UR5e tool0 in ``base`` from the ROS description, a third source of the geometry.

    Joint origins (xyz, rpy) of Universal_Robots_ROS2_Description's nominal
    ``config/ur5e/default_kinematics.yaml``; ``urdf/ur_macro.xacro`` puts the chain on
    ``base_link_inertia`` (``base_link`` turned by pi about z, the same turn as
    ``base_link -> base``), and adds wrist_3_link -> flange rpy (0, -pi/2, -pi/2) and
    flange -> tool0 rpy (pi/2, 0, pi/2). Each joint turns about its own z.
    """
    pi = np.pi
    origins = [
        ((0, 0, 0.1625), (0, 0, 0)),
        ((0, 0, 0), (pi / 2, 0, 0)),
        ((-0.425, 0, 0), (0, 0, 0)),
        ((-0.3922, 0, 0.1333), (0, 0, 0)),
        ((0, -0.0997, 0), (pi / 2, 0, 0)),
        ((0, 0.0996, 0), (pi / 2, pi, pi)),
    ]
    rot, pos = np.eye(3), np.zeros(3)
    for (xyz, rpy), angle in zip(origins, q, strict=True):
        pos = rot @ np.array(xyz, float) + pos
        rot = rot @ rpy_to_matrix(rpy) @ Rotation.from_rotvec([0, 0, angle]).as_matrix()
    rot = rot @ rpy_to_matrix([0, -pi / 2, -pi / 2]) @ rpy_to_matrix([pi / 2, 0, pi / 2])
    return rot, pos


def assert_pose_close(rot: Array, pos: Array, rot_ref: Array, pos_ref: Array, tol: float) -> None:
    np.testing.assert_allclose(pos, pos_ref, rtol=0, atol=tol)
    rot_err = Rotation.from_matrix(rot @ np.swapaxes(rot_ref, -1, -2)).magnitude()
    assert np.max(rot_err) < tol


# ---------------------------------------------------------------------------------------
# Models


def test_models_match_published_dh() -> None:
    assert set(UR_MODELS) == set(PUBLISHED)
    for name, (d1, a2, a3, d4, d5, d6) in PUBLISHED.items():
        robot = UR_MODELS[name]
        assert robot.d == (d1, 0.0, 0.0, d4, d5, d6)
        assert robot.a == (0.0, a2, a3, 0.0, 0.0, 0.0)
        np.testing.assert_allclose(robot.alpha, [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0])


def test_get_robot_model_is_case_insensitive() -> None:
    assert get_robot_model("UR5e") is UR_MODELS["ur5e"]
    assert get_robot_model(" ur10E ") is UR_MODELS["ur10e"]
    assert get_robot_model(UR_MODELS["ur3e"]) is UR_MODELS["ur3e"]


def test_unknown_model_is_a_config_error() -> None:
    with pytest.raises(
        ConfigError, match=r"^unknown robot model 'ur7e': expected one of ur3e, ur5e, ur10e, ur16e$"
    ):
        get_robot_model("ur7e")
    with pytest.raises(ConfigError, match="unknown robot model 'ur5'"):
        forward_kinematics("ur5", np.zeros((1, 6)))


def test_urmodel_is_frozen_and_checks_lengths() -> None:
    robot = UR_MODELS["ur5e"]
    with pytest.raises(AttributeError):
        robot.name = "x"  # type: ignore[misc]
    with pytest.raises(ValueError, match="d needs 6 values"):
        URModel(name="bad", d=(0.1,), a=(0.0,) * 6)


# ---------------------------------------------------------------------------------------
# Forward kinematics


@pytest.mark.parametrize("model", MODELS)
def test_fk_zero_configuration(model: str) -> None:
    rot, pos = forward_kinematics(model, np.zeros((1, 6)))
    rot_ref, pos_ref = zero_pose(*PUBLISHED[model])
    assert rot.shape == (1, 3, 3)
    assert pos.shape == (1, 3)
    np.testing.assert_allclose(rot[0], rot_ref, atol=1e-15)
    np.testing.assert_allclose(pos[0], pos_ref, atol=1e-15)


def test_fk_zero_configuration_ur5e_numbers() -> None:
    _, pos = forward_kinematics("ur5e", np.zeros(6))
    np.testing.assert_allclose(pos, [-0.8172, -0.2329, 0.0628], atol=1e-12)


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=40, deadline=None)
@given(q=joint_vectors)
def test_fk_matches_product_of_exponentials(model: str, q: Array) -> None:
    rot, pos = forward_kinematics(model, q[None])
    rot_ref, pos_ref = poe_fk(*PUBLISHED[model], q)
    np.testing.assert_allclose(rot[0], rot_ref, atol=1e-12)
    np.testing.assert_allclose(pos[0], pos_ref, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(q=joint_vectors)
def test_fk_matches_ros_description_ur5e(q: Array) -> None:
    rot, pos = forward_kinematics("ur5e", q)
    rot_ref, pos_ref = urdf_fk_ur5e(q)
    np.testing.assert_allclose(rot, rot_ref, atol=1e-12)
    np.testing.assert_allclose(pos, pos_ref, atol=1e-12)


def test_fk_is_vectorised_over_any_batch_shape() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (2, 5, 6))
    rot, pos = forward_kinematics("ur10e", q)
    assert rot.shape == (2, 5, 3, 3)
    assert pos.shape == (2, 5, 3)
    for i, j in np.ndindex(2, 5):
        rot_ij, pos_ij = poe_fk(*PUBLISHED["ur10e"], q[i, j])
        np.testing.assert_allclose(rot[i, j], rot_ij, atol=1e-12)
        np.testing.assert_allclose(pos[i, j], pos_ij, atol=1e-12)
    # orthonormal, right-handed
    np.testing.assert_allclose(
        rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)


def test_fk_rejects_wrong_joint_count() -> None:
    with pytest.raises(ValueError, match=r"6 values per sample, got shape \(3, 5\)"):
        forward_kinematics("ur5e", np.zeros((3, 5)))


def test_sensor_pose_applies_urdf_rpy() -> None:
    rng = np.random.default_rng(4)
    q = rng.uniform(-np.pi, np.pi, (7, 6))
    offset = np.array([0.01, -0.02, 0.0375, 0.3, -0.2, 1.1])
    roll, pitch, yaw = offset[3:]
    c, s = np.cos, np.sin
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    rot_ts = rz @ ry @ rx
    rot, pos = sensor_pose_from_joints("ur5e", q, offset)
    tool_rot, tool_pos = forward_kinematics("ur5e", q)
    np.testing.assert_allclose(rot, tool_rot @ rot_ts, atol=1e-12)
    np.testing.assert_allclose(pos, tool_pos + tool_rot @ offset[:3], atol=1e-12)


def test_sensor_pose_rejects_bad_offset() -> None:
    with pytest.raises(ValueError, match=r"flange_to_sensor needs 6 values .* got shape \(3,\)"):
        sensor_pose_from_joints("ur5e", np.zeros((1, 6)), [0.0, 0.0, 0.1])


# ---------------------------------------------------------------------------------------
# Joint names

ALPHABETICAL = sorted(UR_JOINT_NAMES)


def positions_in(names: list[str]) -> Array:
    """Fake JointState positions: UR joint k holds k + 1, anything else -1."""
    lookup = {joint: k + 1.0 for k, joint in enumerate(UR_JOINT_NAMES)}
    return np.array([next((v for j, v in lookup.items() if n.endswith(j)), -1.0) for n in names])


def test_joint_indices_ur_order_is_identity() -> None:
    np.testing.assert_array_equal(joint_indices(list(UR_JOINT_NAMES)), np.arange(6))


def test_joint_indices_alphabetical_as_the_drivers_publish() -> None:
    assert ALPHABETICAL[0] == "elbow_joint"
    idx = joint_indices(ALPHABETICAL)
    assert [ALPHABETICAL[i] for i in idx] == list(UR_JOINT_NAMES)
    np.testing.assert_array_equal(idx, [2, 1, 0, 3, 4, 5])


@given(st.permutations([*UR_JOINT_NAMES, "finger_joint", "robotiq_85_left_knuckle_joint"]))
def test_joint_indices_shuffled_with_gripper_joints(names: list[str]) -> None:
    idx = joint_indices(names)
    assert idx.shape == (6,)
    np.testing.assert_array_equal(positions_in(names)[idx], np.arange(1.0, 7.0))


@pytest.mark.parametrize("prefix", ["ur_", "robot1/", "arm::"])
def test_joint_indices_with_tf_prefix(prefix: str) -> None:
    names = ["gripper_finger_joint", *(prefix + j for j in reversed(UR_JOINT_NAMES))]
    idx = joint_indices(names)
    assert [names[i] for i in idx] == [prefix + j for j in UR_JOINT_NAMES]
    np.testing.assert_array_equal(idx, [6, 5, 4, 3, 2, 1])
    with pytest.raises(ValueError, match="joint names lack shoulder_pan_joint"):
        joint_indices(names, prefix_ok=False)


def test_joint_indices_missing_joints() -> None:
    names = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "finger_joint",
    ]
    with pytest.raises(
        ValueError,
        match=(
            r"^joint names lack elbow_joint, wrist_3_joint: found \['shoulder_pan_joint', "
            r"'shoulder_lift_joint', 'wrist_1_joint', 'wrist_2_joint', 'finger_joint'\]$"
        ),
    ):
        joint_indices(names)


def test_joint_indices_rejects_ambiguity_and_mixed_prefixes() -> None:
    two_arms = [p + j for p in ("left_", "right_") for j in UR_JOINT_NAMES]
    with pytest.raises(
        ValueError,
        match=(
            r"joint 'shoulder_pan_joint' is ambiguous: it matches "
            r"\['left_shoulder_pan_joint', 'right_shoulder_pan_joint'\]"
        ),
    ):
        joint_indices(two_arms)
    idx = joint_indices(two_arms, prefix="right_")
    np.testing.assert_array_equal(idx, np.arange(6, 12))
    with pytest.raises(ValueError, match="joint names lack left_elbow_joint"):
        joint_indices([n for n in two_arms if n != "left_elbow_joint"], prefix="left_")
    mixed = ["a_" + j for j in UR_JOINT_NAMES[:3]] + ["b_" + j for j in UR_JOINT_NAMES[3:]]
    with pytest.raises(ValueError, match="UR joints carry different prefixes"):
        joint_indices(mixed)
    with pytest.raises(ValueError, match="'elbow_joint' is ambiguous"):
        joint_indices([*UR_JOINT_NAMES, "elbow_joint"])


def test_joint_indices_exact_name_wins_over_prefixed() -> None:
    names = ["other_elbow_joint", *UR_JOINT_NAMES]
    np.testing.assert_array_equal(joint_indices(names), np.arange(1, 7))


# ---------------------------------------------------------------------------------------
# Inverse kinematics


def well_conditioned(model: str, q: Array) -> bool:
    """Away from singularities: the smallest singular value of a finite-difference Jacobian."""
    rot, pos = forward_kinematics(model, q)
    jac = np.empty((6, 6))
    for k in range(6):
        step = np.zeros(6)
        step[k] = 1e-6
        rot_k, pos_k = forward_kinematics(model, q + step)
        jac[:3, k] = (pos_k - pos) / 1e-6
        jac[3:, k] = Rotation.from_matrix(rot_k @ rot.T).as_rotvec() / 1e-6
    return bool(np.linalg.svd(jac, compute_uv=False)[-1] > 0.02)


@pytest.mark.parametrize("model", MODELS)
# Most random joint vectors are near a singularity and are filtered out on purpose; older
# Hypothesis releases call that an unhealthy strategy.
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(q=joint_vectors, nudge=arrays(np.float64, (6,), elements=st.floats(-0.15, 0.15)))
def test_ik_round_trip_from_a_nearby_seed(model: str, q: Array, nudge: Array) -> None:
    assume(well_conditioned(model, q))
    rot, pos = forward_kinematics(model, q[None])
    solution = inverse_kinematics(model, rot, pos, q + nudge)
    assert solution.shape == (1, 6)
    assert_pose_close(*forward_kinematics(model, solution), rot, pos, tol=1e-9)


def workspace_targets() -> tuple[Array, Array]:
    """Fruit-picking targets for tool0: x 0.4-0.8 m, |y| < 0.3 m, z 0.2-0.7 m, within reach."""
    rng = np.random.default_rng(7)
    pos = np.column_stack(
        [rng.uniform(0.4, 0.8, 12), rng.uniform(-0.3, 0.3, 12), rng.uniform(0.2, 0.7, 12)]
    )
    # keep the UR5e's flange within ~0.8 m of the shoulder
    pos = pos[np.linalg.norm(pos - [0, 0, 0.1625], axis=1) < 0.8]
    # approach from below (tool z up, as in the example picks), level (tool z along +x),
    # and in between, each tilted and turned a little
    base = np.array([[0.0, 0.0, 0.0], [0.0, np.pi / 2, 0.0], [0.0, np.pi / 4, 0.0]])
    rpy = base[np.arange(len(pos)) % 3] + rng.uniform(-0.4, 0.4, (len(pos), 3))
    return rpy_to_matrix(rpy), pos


def test_find_seed_and_ik_in_the_picking_workspace() -> None:
    rot, pos = workspace_targets()
    assert len(pos) >= 6
    seeds = np.array([find_seed("ur5e", r, p) for r, p in zip(rot, pos, strict=True)])
    assert np.all(np.abs(seeds) <= np.pi)
    assert_pose_close(*forward_kinematics("ur5e", seeds), rot, pos, tol=1e-9)
    # all targets at once, each seeded from a slightly wrong start, same branch back
    solution = inverse_kinematics("ur5e", rot, pos, seeds + 0.05)
    assert_pose_close(*forward_kinematics("ur5e", solution), rot, pos, tol=1e-9)
    np.testing.assert_allclose(solution, seeds, atol=1e-6)


def test_solve_trajectory_follows_a_pull() -> None:
    rot0, pos0 = rpy_to_matrix([0.1, -0.05, 0.2]), np.array([0.6, 0.1, 0.45])
    n = 300
    s = np.linspace(0.0, 1.0, n)
    pos = pos0 + s[:, None] * np.array([-0.03, 0.02, -0.05])  # a 6 cm pull down and back
    rot = Rotation.from_rotvec(s[:, None] * [0.0, 0.25, 0.1]).as_matrix() @ rot0
    seed = find_seed("ur5e", rot[0], pos[0])
    joints = solve_trajectory("ur5e", rot, pos, seed)
    assert joints.shape == (n, 6)
    np.testing.assert_allclose(joints[0], seed, atol=1e-6)
    assert_pose_close(*forward_kinematics("ur5e", joints), rot, pos, tol=1e-9)
    assert np.abs(np.diff(joints, axis=0)).max() < 0.01  # continuous, one branch


def test_ik_out_of_reach_raises() -> None:
    rot = np.eye(3)[None]
    with pytest.raises(ValueError, match=r"did not converge for 1 of 1 targets \(first: target 0"):
        inverse_kinematics("ur5e", rot, [[2.0, 0.0, 0.5]], np.zeros(6))
    with pytest.raises(
        ValueError, match=r"no inverse kinematics solution .* out of reach of the ur3e"
    ):
        find_seed("ur3e", np.eye(3), [0.9, 0.0, 0.3])
    rot_t, pos_t = workspace_targets()
    pos_t = pos_t.copy()
    pos_t[3] = [3.0, 0.0, 0.0]
    seed = find_seed("ur5e", rot_t[0], pos_t[0])
    with pytest.raises(ValueError, match="trajectory target 3 did not converge"):
        solve_trajectory("ur5e", rot_t, pos_t, seed, max_jump=10.0)


def test_ik_rejects_malformed_targets() -> None:
    with pytest.raises(ValueError, match="target 0: rot is not a rotation matrix"):
        inverse_kinematics("ur5e", 2 * np.eye(3)[None], np.zeros((1, 3)), np.zeros(6))
    with pytest.raises(ValueError, match=r"seed needs shape \(6,\) or \(2, 6\)"):
        inverse_kinematics("ur5e", np.stack([np.eye(3)] * 2), np.zeros((2, 3)), np.zeros((3, 6)))


# ---------------------------------------------------------------------------------------
# The example recording


def load_pick_009() -> tuple[Array, dict, Array]:
    with (EXAMPLES / "dataset.toml").open("rb") as fh:
        config = tomllib.load(fh)
    with (EXAMPLES / "trials.csv").open(newline="") as fh:
        trial = next(r for r in csv.DictReader(fh) if r["trial"] == "pick_009")
    probe = np.array([float(trial[k]) for k in ("probe_x", "probe_y", "probe_z")])
    with (EXAMPLES / trial["file"]).open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = [[float(r[f"q{k}"]) for k in range(1, 7)] for r in reader]
    return np.array(rows), config, probe


def test_pick_009_fruit_lies_a_stem_length_from_the_probe() -> None:
    joints, config, probe = load_pick_009()
    assert config["robot"]["model"] == "ur5e"
    rot, pos = sensor_pose_from_joints("ur5e", joints[0], config["robot"]["flange_to_sensor"])
    fruit = rot @ np.array(config["model"]["fruit_in_sensor"]) + pos
    distance = np.linalg.norm(fruit - probe)
    # measured: 0.0838 m against a 0.075 m rest length
    assert abs(distance - config["model"]["rest_length"]) < 0.03
    # the same joints read as if FK gave base_link (base turned back by pi) miss by > 1 m
    flip = np.diag([-1.0, -1.0, 1.0])
    assert np.linalg.norm(flip @ fruit - probe) > 1.0


def test_pick_009_ik_reproduces_the_recorded_joints() -> None:
    joints, _, _ = load_pick_009()
    rot, pos = forward_kinematics("ur5e", joints)
    np.testing.assert_allclose(find_seed("ur5e", rot[0], pos[0]), joints[0], atol=1e-6)
    np.testing.assert_allclose(solve_trajectory("ur5e", rot, pos, joints[0]), joints, atol=1e-6)


def test_joint_out_of_range_finds_degrees_among_radians():
    q = np.tile([0.4, -2.2, -1.8, -0.75, -1.5, 1.9], (4, 1))
    assert joint_out_of_range(q) is None
    q[2, 1] = -90.0  # a shoulder lift in degrees
    q[3, 0] = 45.0
    assert joint_out_of_range(q) == (2, 1)
    at_limit = np.array([[2 * np.pi, -2 * np.pi, 0.0, 0.0, 0.0, 0.0]])
    assert joint_out_of_range(at_limit) is None
    endless_wrist_3 = np.array([[0.0, -1.5, 1.5, 0.0, 0.0, 40.0]])  # the UR3e's turns on
    assert joint_out_of_range(endless_wrist_3) is None
