r"""Forward kinematics of Universal Robots e-Series arms.

The pose of ``tool0`` (z out of the flange) in the controller's ``base`` frame, which is
pedloc's world frame {W} (SPEC.md; in the ROS description ``base`` is ``base_link`` turned
by :math:`\pi` about z), from Universal Robots' published standard Denavit–Hartenberg
parameters. Each joint contributes

.. math::
    A_i(q_i) = R_z(q_i)\, T_z(d_i)\, T_x(a_i)\, R_x(\alpha_i),
    \qquad T^{\mathrm{base}}_{\mathrm{tool0}} = A_1 A_2 \cdots A_6 ,

with all joint offsets zero, so the controller's joint angles go in unchanged.

The DH values (and the α twists ``[π/2, 0, 0, π/2, -π/2, 0]``) were checked against:

- Universal Robots, "DH Parameters for calculations of kinematics and dynamics"
  (https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/):
  UR3e, UR5e, UR10e;
- the ROS ``ur_kinematics`` package, ``ur_kin.cpp``
  (https://docs.ros.org/en/api/ur_kinematics/html/ur__kin_8cpp_source.html), ``UR16e_PARAMS``:
  UR16e ``d1 = 0.1807, a2 = -0.4784, a3 = -0.36, d4 = 0.17415, d5 = 0.11985,
  d6 = 0.11655``;
- tesseract_kinematics ``types.h`` (``URParameters``), which repeats the UR3e, UR5e and
  UR10e values.

Joint order is UR's: shoulder pan, shoulder lift, elbow, wrist 1, wrist 2, wrist 3
(:data:`UR_JOINT_NAMES`); :func:`joint_indices` maps a ``sensor_msgs/JointState`` name
list onto it. The inverse problem is :mod:`pedloc.kinematics.inverse`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pedloc.errors import ConfigError
from pedloc.frames import compose, rpy_to_matrix

from .._typing import Array

__all__ = [
    "JOINT_RANGE_RAD",
    "UR_JOINT_NAMES",
    "UR_MODELS",
    "URModel",
    "forward_kinematics",
    "get_robot_model",
    "joint_indices",
    "joint_out_of_range",
    "sensor_pose_from_joints",
]

#: UR joint names in the controller's joint order (``q1 .. q6`` of a joint-form pick).
UR_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

#: How far a UR e-Series joint turns from zero, rad: ±360° (the UR3e's wrist 3 turns
#: without end, so wrist 3 is not checked). An angle beyond it is not in radians.
JOINT_RANGE_RAD = 2 * np.pi
#: Slack on :data:`JOINT_RANGE_RAD` for a controller reporting an angle at its limit.
_JOINT_RANGE_SLACK_RAD = 0.01

_HALF_PI = np.pi / 2
_UR_ALPHA = (_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0)


@dataclass(frozen=True)
class URModel:
    """Standard DH parameters of one UR arm, ``base`` to ``tool0``.

    Attributes
    ----------
    name : str
        Lower-case model name, e.g. ``"ur5e"``.
    d : tuple of 6 float
        Link offsets :math:`d_i` along :math:`z_{i-1}`, m.
    a : tuple of 6 float
        Link lengths :math:`a_i` along :math:`x_i`, m (``a2``, ``a3`` negative, as UR
        publishes them).
    alpha : tuple of 6 float
        Link twists :math:`\\alpha_i` about :math:`x_i`, rad.
    """

    name: str
    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...] = _UR_ALPHA

    def __post_init__(self) -> None:
        for field in ("d", "a", "alpha"):
            if len(getattr(self, field)) != 6:
                raise ValueError(f"URModel {self.name!r}: {field} needs 6 values")


def _ur(name: str, d1: float, a2: float, a3: float, d4: float, d5: float, d6: float) -> URModel:
    return URModel(name=name, d=(d1, 0.0, 0.0, d4, d5, d6), a=(0.0, a2, a3, 0.0, 0.0, 0.0))


#: The supported arms by lower-case name (sources in the module docstring).
UR_MODELS: dict[str, URModel] = {
    m.name: m
    for m in (
        _ur("ur3e", 0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
        _ur("ur5e", 0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
        _ur("ur10e", 0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
        _ur("ur16e", 0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
    )
}


def get_robot_model(name: str | URModel) -> URModel:
    """The :class:`URModel` called `name` (case-insensitive); a model is returned as is.

    Raises
    ------
    ConfigError
        For a name not in :data:`UR_MODELS`; the message lists the known models.
    """
    if isinstance(name, URModel):
        return name
    key = str(name).strip().lower()
    try:
        return UR_MODELS[key]
    except KeyError:
        known = ", ".join(UR_MODELS)
        raise ConfigError(f"unknown robot model {name!r}: expected one of {known}") from None


def _joints_array(joints: ArrayLike) -> Array:
    arr = np.asarray(joints, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise ValueError(f"joint angles need 6 values per sample, got shape {arr.shape}")
    return arr


def _chain(robot: URModel, q: Array) -> Array:
    """Poses of DH frames 0..6 in ``base``: shape (m, 7, 4, 4) from joints (m, 6)."""
    m = q.shape[0]
    frames = np.empty((m, 7, 4, 4))
    frames[:, 0] = np.eye(4)
    cos_q, sin_q = np.cos(q), np.sin(q)
    link = np.zeros((m, 4, 4))
    link[:, 3, 3] = 1.0
    for i in range(6):
        c, s = cos_q[:, i], sin_q[:, i]
        ca, sa = np.cos(robot.alpha[i]), np.sin(robot.alpha[i])
        link[:, 0, 0] = c
        link[:, 0, 1] = -s * ca
        link[:, 0, 2] = s * sa
        link[:, 0, 3] = robot.a[i] * c
        link[:, 1, 0] = s
        link[:, 1, 1] = c * ca
        link[:, 1, 2] = -c * sa
        link[:, 1, 3] = robot.a[i] * s
        link[:, 2, 1] = sa
        link[:, 2, 2] = ca
        link[:, 2, 3] = robot.d[i]
        frames[:, i + 1] = frames[:, i] @ link
    return frames


def forward_kinematics(model: str | URModel, joints: ArrayLike) -> tuple[Array, Array]:
    """Pose of ``tool0`` in ``base`` ({W}) from joint angles.

    Parameters
    ----------
    model : str or URModel
        ``"ur3e"``, ``"ur5e"``, ``"ur10e"`` or ``"ur16e"`` (case-insensitive).
    joints : array_like, shape (n, 6) or (..., 6)
        Joint angles in UR order (:data:`UR_JOINT_NAMES`), rad.

    Returns
    -------
    tool2base_rot : ndarray, shape (n, 3, 3)
        Rotation of ``tool0`` in ``base`` (columns: tool0's axes).
    tool2base_pos : ndarray, shape (n, 3)
        Position of ``tool0``'s origin (the flange centre) in ``base``, m.

    Raises
    ------
    ConfigError
        For an unknown model.
    ValueError
        If `joints` does not end in an axis of 6.
    """
    robot = get_robot_model(model)
    q = _joints_array(joints)
    frames = _chain(robot, q.reshape(-1, 6))[:, 6]
    batch = q.shape[:-1]
    return frames[:, :3, :3].reshape((*batch, 3, 3)), frames[:, :3, 3].reshape((*batch, 3))


def sensor_pose_from_joints(
    model: str | URModel, joints: ArrayLike, flange_to_sensor: ArrayLike
) -> tuple[Array, Array]:
    """Pose of the F/T sensor frame {S} in {W} from joint angles.

    Forward kinematics gives ``tool0`` in {W}; `flange_to_sensor` is the fixed pose of {S}
    in ``tool0``, as in URDF: ``[x, y, z, roll, pitch, yaw]`` with
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Parameters
    ----------
    model : str or URModel
    joints : array_like, shape (n, 6) or (..., 6)
        Joint angles in UR order, rad.
    flange_to_sensor : array_like, shape (6,)
        x, y, z (m) and roll, pitch, yaw (rad) of {S} in ``tool0``.

    Returns
    -------
    sensor2world_rot : ndarray, shape (n, 3, 3)
    sensor2world_pos : ndarray, shape (n, 3)
        m.
    """
    offset = np.asarray(flange_to_sensor, dtype=float)
    if offset.shape != (6,):
        raise ValueError(
            f"flange_to_sensor needs 6 values [x, y, z, roll, pitch, yaw], got shape {offset.shape}"
        )
    tool2world_rot, tool2world_pos = forward_kinematics(model, joints)
    return compose(tool2world_rot, tool2world_pos, rpy_to_matrix(offset[3:]), offset[:3])


def joint_out_of_range(joints: ArrayLike) -> tuple[int, int] | None:
    """The first (sample, joint) whose angle lies beyond the arm's range, if any.

    Parameters
    ----------
    joints : array_like, shape (n, 6)
        Joint angles in UR order, rad.

    Returns
    -------
    (int, int) or None
        Sample and joint index (0 = shoulder pan) of the first angle of joints 1-5 beyond
        ±:data:`JOINT_RANGE_RAD`: joint angles in degrees (-90 for a shoulder lift) land
        there, as no UR joint turns farther than 360°.
    """
    q = _joints_array(joints).reshape(-1, 6)[:, :5]
    beyond = np.abs(q) > JOINT_RANGE_RAD + _JOINT_RANGE_SLACK_RAD
    if not beyond.any():
        return None
    sample, joint = np.argwhere(beyond)[0]
    return int(sample), int(joint)


def joint_indices(
    names: Sequence[str], *, prefix_ok: bool = True, prefix: str | None = None
) -> NDArray[np.intp]:
    """Where each UR joint sits in a ``sensor_msgs/JointState`` name list.

    ``positions[joint_indices(msg.name)]`` puts a message's positions in UR order. The
    list may be in any order (the UR ROS drivers publish it alphabetically) and hold
    other joints (a gripper's).

    Parameters
    ----------
    names : sequence of str
        The message's ``name`` field.
    prefix_ok : bool
        Also match names that end in a UR joint name behind a tf prefix
        (``ur_shoulder_pan_joint``, ``robot1/shoulder_pan_joint``). An exact name wins
        over prefixed ones; the six joints found must share one prefix.
    prefix : str, optional
        Match only ``prefix + joint name`` (e.g. ``"left_"`` for one arm of two).

    Returns
    -------
    ndarray of int, shape (6,)
        Index into `names` of shoulder pan, shoulder lift, elbow, wrist 1, 2 and 3.

    Raises
    ------
    ValueError
        When a UR joint is missing (the message names the missing joints and the names
        found), matches several names, or the six matches carry different prefixes.
    """
    found = [str(n) for n in names]
    indices = np.empty(6, dtype=np.intp)
    prefixes: list[str] = []
    missing: list[str] = []
    for k, joint in enumerate(UR_JOINT_NAMES):
        if prefix is not None:
            hits = [i for i, n in enumerate(found) if n == prefix + joint]
        else:
            hits = [i for i, n in enumerate(found) if n == joint]
            if not hits and prefix_ok:
                hits = [i for i, n in enumerate(found) if n.endswith(joint)]
        if not hits:
            missing.append(prefix + joint if prefix else joint)
            continue
        if len(hits) > 1:
            matched = [found[i] for i in hits]
            raise ValueError(
                f"joint {joint!r} is ambiguous: it matches {matched} in the joint names "
                f"{found} (choose one arm by its prefix: [ros] joint_prefix in dataset.toml, "
                f"or --joint-prefix)"
            )
        indices[k] = hits[0]
        prefixes.append(found[hits[0]][: -len(joint)])
    if missing:
        raise ValueError(f"joint names lack {', '.join(missing)}: found {found}")
    if len(set(prefixes)) > 1:
        picked = [found[i] for i in indices]
        raise ValueError(f"UR joints carry different prefixes: matched {picked} in {found}")
    return indices
