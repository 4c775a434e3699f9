r"""Inverse kinematics of Universal Robots e-Series arms, on :mod:`.forward`'s model.

:func:`inverse_kinematics` is a damped least-squares (Levenberg–Marquardt) solver on the
forward kinematics, used to write joint-angle recordings of simulated picks;
:func:`find_seed` finds an elbow-up start for a first target and :func:`solve_trajectory`
follows a trajectory from it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from .._typing import Array
from .forward import _HALF_PI, URModel, _chain, _joints_array, get_robot_model

__all__ = ["find_seed", "inverse_kinematics", "solve_trajectory"]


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
