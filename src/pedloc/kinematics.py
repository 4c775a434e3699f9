r"""Forward and inverse kinematics of Universal Robots e-Series arms.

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
list onto it. :func:`inverse_kinematics` is a damped least-squares (Levenberg–Marquardt)
solver on the same forward kinematics, used to write joint-angle recordings of simulated
picks; :func:`find_seed` finds an elbow-up start for a first target and
:func:`solve_trajectory` follows a trajectory from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from pedloc.errors import ConfigError
from pedloc.frames import compose, rpy_to_matrix

from ._typing import Array

__all__ = [
    "UR_JOINT_NAMES",
    "UR_MODELS",
    "URModel",
    "find_seed",
    "forward_kinematics",
    "get_robot_model",
    "inverse_kinematics",
    "joint_indices",
    "sensor_pose_from_joints",
    "solve_trajectory",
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
                f"{found} (pass prefix= to choose one arm)"
            )
        indices[k] = hits[0]
        prefixes.append(found[hits[0]][: -len(joint)])
    if missing:
        raise ValueError(f"joint names lack {', '.join(missing)}: found {found}")
    if len(set(prefixes)) > 1:
        picked = [found[i] for i in indices]
        raise ValueError(f"UR joints carry different prefixes: matched {picked} in {found}")
    return indices


# ---------------------------------------------------------------------------------------
# Inverse kinematics


def _pose_error(
    rot: Array, pos: Array, target_rot: Array, target_pos: Array
) -> tuple[Array, Array, Array]:
    """Error twist [dp; dw] in ``base`` taking (rot, pos) to the target: shapes (m, 6), (m,)x2.

    ``dw = log(R_target R^T)`` as a rotation vector, so ``R_target = exp([dw]x) R``.
    """
    err = np.empty((pos.shape[0], 6))
    err[:, :3] = target_pos - pos
    err[:, 3:] = Rotation.from_matrix(target_rot @ np.swapaxes(rot, -1, -2)).as_rotvec()
    return err, np.linalg.norm(err[:, :3], axis=1), np.linalg.norm(err[:, 3:], axis=1)


def _jacobian(frames: Array) -> Array:
    """Geometric Jacobian in ``base``: rows [v; w], shape (m, 6, 6), from DH frames."""
    z_axes = frames[:, :6, :3, 2]
    origins = frames[:, :6, :3, 3]
    tip = frames[:, 6, None, :3, 3]
    jac = np.empty((frames.shape[0], 6, 6))
    jac[:, :3, :] = np.swapaxes(np.cross(z_axes, tip - origins), 1, 2)
    jac[:, 3:, :] = np.swapaxes(z_axes, 1, 2)
    return jac


def _solve_ik(
    robot: URModel,
    target_rot: Array,
    target_pos: Array,
    seed: Array,
    *,
    tol_pos: float,
    tol_rot: float,
    max_iter: int,
) -> tuple[Array, NDArray[np.bool_], Array, Array]:
    """Levenberg–Marquardt on flat arrays; returns joints, converged, |dp|, |dw|."""
    q = seed.copy()
    frames = _chain(robot, q)
    err, e_pos, e_rot = _pose_error(
        frames[:, 6, :3, :3], frames[:, 6, :3, 3], target_rot, target_pos
    )
    cost = np.einsum("ij,ij->i", err, err)
    damping = np.full(q.shape[0], 1e-3)
    done = (e_pos < tol_pos) & (e_rot < tol_rot)
    for _ in range(max_iter):
        active = np.flatnonzero(~done & (damping < 1e12))
        if active.size == 0:
            break
        jac = _jacobian(frames[active])
        jac_t = np.swapaxes(jac, 1, 2)
        normal = jac_t @ jac + damping[active, None, None] * np.eye(6)
        rhs = np.einsum("mij,mj->mi", jac_t, err[active])
        q_try = q[active] + np.linalg.solve(normal, rhs[..., None])[..., 0]
        frames_try = _chain(robot, q_try)
        err_try, pos_try, rot_try = _pose_error(
            frames_try[:, 6, :3, :3],
            frames_try[:, 6, :3, 3],
            target_rot[active],
            target_pos[active],
        )
        cost_try = np.einsum("ij,ij->i", err_try, err_try)
        better = cost_try < cost[active]
        keep = active[better]
        q[keep] = q_try[better]
        frames[keep] = frames_try[better]
        err[keep] = err_try[better]
        cost[keep] = cost_try[better]
        e_pos[keep] = pos_try[better]
        e_rot[keep] = rot_try[better]
        damping[keep] = np.maximum(damping[keep] * 0.2, 1e-15)
        damping[active[~better]] *= 10.0
        done = (e_pos < tol_pos) & (e_rot < tol_rot)
    return q, done, e_pos, e_rot


def _targets(rot: ArrayLike, pos: ArrayLike) -> tuple[Array, Array, tuple[int, ...]]:
    target_rot = np.asarray(rot, dtype=float)
    target_pos = np.asarray(pos, dtype=float)
    if target_rot.shape[-2:] != (3, 3) or target_pos.shape[-1:] != (3,):
        raise ValueError(
            f"targets need rot shape (n, 3, 3) and pos shape (n, 3), "
            f"got {target_rot.shape} and {target_pos.shape}"
        )
    batch = target_pos.shape[:-1]
    if target_rot.shape[:-2] != batch:
        raise ValueError(
            f"rot shape {target_rot.shape} and pos shape {target_pos.shape} differ in length"
        )
    flat_rot = target_rot.reshape(-1, 3, 3)
    flat_pos = target_pos.reshape(-1, 3)
    if not (np.isfinite(flat_rot).all() and np.isfinite(flat_pos).all()):
        raise ValueError("targets must be finite")
    gram = flat_rot @ np.swapaxes(flat_rot, 1, 2)
    off = np.abs(gram - np.eye(3)).max(axis=(1, 2)) if flat_rot.size else np.zeros(0)
    bad = np.flatnonzero((off > 1e-6) | (np.linalg.det(flat_rot) < 0))
    if bad.size:
        raise ValueError(f"target {int(bad[0])}: rot is not a rotation matrix")
    return flat_rot, flat_pos, batch


def inverse_kinematics(
    model: str | URModel,
    rot: ArrayLike,
    pos: ArrayLike,
    seed: ArrayLike,
    *,
    tol_pos: float = 1e-9,
    tol_rot: float = 1e-9,
    max_iter: int = 100,
) -> Array:
    r"""Joint angles that put ``tool0`` at target poses in ``base``, by damped least squares.

    Levenberg–Marquardt on :func:`forward_kinematics`, all targets at once: with the
    geometric Jacobian :math:`J` (in ``base``) and the error twist
    :math:`e = [p^\ast - p;\ \log(R^\ast R^\top)]`, each step is
    :math:`\Delta q = (J^\top J + \lambda I)^{-1} J^\top e`, kept if it lowers
    :math:`|e|^2` (then :math:`\lambda` shrinks) and refused otherwise (:math:`\lambda`
    grows), per target. The solution is the one the seed leads to: seed each target near
    the configuration wanted (:func:`find_seed` for a first target, the previous sample's
    solution along a trajectory, as :func:`solve_trajectory` does). Near a singularity
    (wrist 2 at 0 or π, the elbow straight, the wrist centre on the shoulder pan axis)
    convergence is slow and may need more than `max_iter` iterations.

    Parameters
    ----------
    model : str or URModel
    rot : array_like, shape (n, 3, 3) or (..., 3, 3)
        Target rotations of ``tool0`` in ``base``.
    pos : array_like, shape (n, 3) or (..., 3)
        Target positions of ``tool0`` in ``base``, m.
    seed : array_like, shape (6,) or (n, 6)
        Start joint angles, rad: one for all targets or one per target.
    tol_pos : float
        Largest accepted position error, m.
    tol_rot : float
        Largest accepted rotation error, rad.
    max_iter : int
        Iteration cap.

    Returns
    -------
    ndarray, shape (n, 6)
        Joint angles in UR order, rad (not wrapped: continuous from the seed).

    Raises
    ------
    ValueError
        If a target does not converge (out of reach, or a poor seed); the message names
        the first such target and its remaining error. Also for malformed shapes.
    """
    robot = get_robot_model(model)
    target_rot, target_pos, batch = _targets(rot, pos)
    start = _joints_array(seed)
    try:
        start = np.broadcast_to(start, (target_pos.shape[0], 6)).astype(float)
    except ValueError:
        raise ValueError(
            f"seed needs shape (6,) or ({target_pos.shape[0]}, 6), got {start.shape}"
        ) from None
    if target_pos.shape[0] == 0:
        return start.reshape((*batch, 6))
    q, done, e_pos, e_rot = _solve_ik(
        robot, target_rot, target_pos, start, tol_pos=tol_pos, tol_rot=tol_rot, max_iter=max_iter
    )
    failed = np.flatnonzero(~done)
    if failed.size:
        i = int(failed[0])
        raise ValueError(
            f"inverse kinematics did not converge for {failed.size} of {done.size} targets "
            f"(first: target {i}, position error {e_pos[i]:.3g} m, rotation error "
            f"{e_rot[i]:.3g} rad): out of reach or a poor seed"
        )
    return q.reshape((*batch, 6))


def _elbow_up(robot: URModel, q: Array) -> NDArray[np.bool_]:
    """Whether the elbow lies above the shoulder–wrist line, per configuration (m, 6)."""
    origins = _chain(robot, q)[:, :, :3, 3]
    shoulder, elbow, wrist = origins[:, 1], origins[:, 2], origins[:, 3]
    span = wrist - shoulder
    t = np.einsum("ij,ij->i", elbow - shoulder, span) / np.einsum("ij,ij->i", span, span)
    return np.asarray(elbow[:, 2] > shoulder[:, 2] + t * span[:, 2])


def _wrap(q: Array) -> Array:
    return np.asarray((q + np.pi) % (2 * np.pi) - np.pi)


def find_seed(model: str | URModel, rot: ArrayLike, pos: ArrayLike) -> Array:
    """An elbow-up joint solution for one target, to seed a trajectory.

    Tries 32 standard postures (shoulder pan facing the target or turned away by
    :math:`\\pi`, shoulder lift -3π/4 or -π/4, elbow and both wrist joints ±π/2) at once
    and keeps, among those that converge, the best by, in this order: elbow up (the elbow
    above the shoulder–wrist line), shoulder pan within π/2 of the target's heading
    ``atan2(y, x)`` (as in the example recordings), clear of the wrist singularity
    (:math:`|\\sin q_5| > 0.1`), wrist 2 below zero (as in UR's home posture
    ``[0, -π/2, π/2, -π/2, -π/2, 0]``), then the least travel from the posture it started
    from.

    Parameters
    ----------
    model : str or URModel
    rot : array_like, shape (3, 3)
        Target rotation of ``tool0`` in ``base``.
    pos : array_like, shape (3,)
        Target position of ``tool0`` in ``base``, m.

    Returns
    -------
    ndarray, shape (6,)
        Joint angles in UR order wrapped to [-π, π), rad; ``forward_kinematics`` of them
        reaches the target to 1e-9 m and 1e-9 rad.

    Raises
    ------
    ValueError
        If no posture converges (the target is out of reach).
    """
    robot = get_robot_model(model)
    target_rot, target_pos, batch = _targets(rot, pos)
    if batch != ():
        raise ValueError(f"find_seed takes one target, got {target_pos.shape[0]}")
    heading = float(np.arctan2(target_pos[0, 1], target_pos[0, 0]))
    grids = np.meshgrid(
        heading + np.array([0.0, np.pi]),
        [-3 * np.pi / 4, -np.pi / 4],
        [-_HALF_PI, _HALF_PI],
        [-_HALF_PI, _HALF_PI],
        [-_HALF_PI, _HALF_PI],
        [0.0],
        indexing="ij",
    )
    postures = np.stack([g.ravel() for g in grids], axis=1)
    m = postures.shape[0]
    q, done, _, _ = _solve_ik(
        robot,
        np.repeat(target_rot, m, axis=0),
        np.repeat(target_pos, m, axis=0),
        postures,
        tol_pos=1e-9,
        tol_rot=1e-9,
        max_iter=200,
    )
    if not done.any():
        raise ValueError(
            f"no inverse kinematics solution for the target at {target_pos[0].tolist()} m: "
            f"out of reach of the {robot.name}?"
        )
    travel = np.linalg.norm(_wrap(q - postures), axis=1)
    facing = np.abs(_wrap(q[:, 0] - heading)) < _HALF_PI
    rank = (
        (~done) * 16.0
        + (~_elbow_up(robot, q)) * 8.0
        + (~facing) * 4.0
        + (np.abs(np.sin(q[:, 4])) <= 0.1) * 2.0
        + (np.sin(q[:, 4]) > 0.0) * 1.0
        + travel / (travel.max() + 1.0)
    )
    return _wrap(q[int(np.argmin(rank))])


def solve_trajectory(
    model: str | URModel,
    rot: ArrayLike,
    pos: ArrayLike,
    seed: ArrayLike,
    *,
    max_jump: float = 0.5,
    tol_pos: float = 1e-9,
    tol_rot: float = 1e-9,
    max_iter: int = 100,
) -> Array:
    """Joint angles along a trajectory of ``tool0`` poses, each continuous with the one before.

    The first target is solved from `seed`; then all remaining targets are solved at once,
    seeded with the first one's solution, and the leading run of them that converged
    without a joint jumping more than `max_jump` from its predecessor is accepted. The
    rest are solved again, seeded with the last accepted solution, so a smooth trajectory
    takes one or two vectorised passes and the solution never switches branch.

    Parameters
    ----------
    model : str or URModel
    rot : array_like, shape (n, 3, 3)
        Target rotations of ``tool0`` in ``base``, in time order.
    pos : array_like, shape (n, 3)
        Target positions of ``tool0`` in ``base``, m.
    seed : array_like, shape (6,)
        Start for the first target (e.g. from :func:`find_seed`), rad.
    max_jump : float
        Largest accepted change of any joint between consecutive targets, rad.
    tol_pos, tol_rot, max_iter
        As in :func:`inverse_kinematics`.

    Returns
    -------
    ndarray, shape (n, 6)
        Joint angles in UR order, rad.

    Raises
    ------
    ValueError
        If a target does not converge from its predecessor's solution, or needs a jump
        larger than `max_jump`.
    """
    robot = get_robot_model(model)
    target_rot, target_pos, batch = _targets(rot, pos)
    if len(batch) != 1:
        raise ValueError(f"a trajectory needs rot (n, 3, 3) and pos (n, 3), got pos {(*batch, 3)}")
    start = _joints_array(seed)
    if start.shape != (6,):
        raise ValueError(f"seed needs shape (6,), got {start.shape}")
    n = target_pos.shape[0]
    joints = np.empty((n, 6))
    if n == 0:
        return joints
    joints[:1] = inverse_kinematics(
        robot,
        target_rot[:1],
        target_pos[:1],
        start,
        tol_pos=tol_pos,
        tol_rot=tol_rot,
        max_iter=max_iter,
    )
    first = 1
    while first < n:
        previous = joints[first - 1]
        q, done, e_pos, e_rot = _solve_ik(
            robot,
            target_rot[first:],
            target_pos[first:],
            np.tile(previous, (n - first, 1)),
            tol_pos=tol_pos,
            tol_rot=tol_rot,
            max_iter=max_iter,
        )
        steps = np.abs(np.diff(np.vstack([previous, q]), axis=0)).max(axis=1)
        good = done & (steps <= max_jump)
        run = good.size if good.all() else int(np.argmin(good))
        if run == 0:
            if not done[0]:
                reason = (
                    f"did not converge from the previous solution (position error "
                    f"{e_pos[0]:.3g} m, rotation error {e_rot[0]:.3g} rad)"
                )
            else:
                reason = f"needs a joint jump of {steps[0]:.3g} rad > max_jump {max_jump:g}"
            raise ValueError(f"trajectory target {first} {reason}")
        joints[first : first + run] = q[:run]
        first += run
    return joints
