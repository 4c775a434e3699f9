r"""Rotations, poses and the wrench adjoint.

Conventions (SPEC.md): right-handed frames, quaternions stored ``x, y, z, w``, a pose
``(R, p)`` of frame {B} in frame {A} maps a point from {B} to {A} as ``x_A = R x_B + p``.
Names carry the frames: ``sensor2world`` is the pose of {S} in {W}.

All functions are vectorised: a leading batch shape ``(...)`` is carried through.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation, Slerp

from ._typing import Array

__all__ = [
    "QuaternionError",
    "compose",
    "invert",
    "matrix_to_quat",
    "normalize_quaternions",
    "quat_to_matrix",
    "rpy_to_matrix",
    "skew",
    "slerp",
    "transform_points",
    "wrench_sensor_from_world",
    "wrench_world_from_sensor",
]

#: A quaternion whose norm is off 1 by more than this is rejected (SPEC.md: 1 %).
QUAT_NORM_TOLERANCE = 0.01


class QuaternionError(ValueError):
    """A quaternion is zero, non-finite or far from unit norm.

    Attributes
    ----------
    index : int
        Index (along the first axis) of the first offending quaternion.
    """

    def __init__(self, index: int, reason: str) -> None:
        super().__init__(reason)
        self.index = index
        self.reason = reason


def normalize_quaternions(q: ArrayLike, *, tolerance: float = QUAT_NORM_TOLERANCE) -> Array:
    """Validate and normalise quaternions ``x, y, z, w``.

    Parameters
    ----------
    q : array_like, shape (n, 4) or (4,)
    tolerance : float
        Largest accepted ``| |q| - 1 |``.

    Returns
    -------
    ndarray, same shape as `q`
        ``q / |q|``.

    Raises
    ------
    QuaternionError
        For the first quaternion that is non-finite, zero or off unit norm by more than
        `tolerance`; its ``index`` says which.
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape[-1] != 4:
        raise ValueError(f"quaternions need 4 components, got shape {arr.shape}")
    flat = arr.reshape(-1, 4)
    finite = np.isfinite(flat).all(axis=1)
    norm = np.linalg.norm(np.where(finite[:, None], flat, 0.0), axis=1)
    bad_finite = np.flatnonzero(~finite)
    bad_zero = np.flatnonzero(finite & (norm == 0.0))
    bad_norm = np.flatnonzero(finite & (np.abs(norm - 1.0) > tolerance))
    firsts = []
    if bad_finite.size:
        firsts.append((int(bad_finite[0]), "quaternion is not finite"))
    if bad_zero.size:
        firsts.append((int(bad_zero[0]), "quaternion is zero"))
    if bad_norm.size:
        i = int(bad_norm[0])
        if not (bad_zero.size and bad_zero[0] == i):
            firsts.append((i, f"quaternion norm {norm[i]:.4g} is off 1 by more than {tolerance:g}"))
    if firsts:
        index, reason = min(firsts)
        raise QuaternionError(index, reason)
    return (flat / norm[:, None]).reshape(arr.shape)


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrices from unit quaternions ``x, y, z, w``.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    arr = np.asarray(q, dtype=float)
    mats = Rotation.from_quat(arr.reshape(-1, 4)).as_matrix()
    return mats.reshape((*arr.shape[:-1], 3, 3))


def matrix_to_quat(rot: ArrayLike) -> Array:
    """Unit quaternions ``x, y, z, w`` (``w >= 0``) from rotation matrices, shape (..., 3, 3)."""
    arr = np.asarray(rot, dtype=float)
    quats = Rotation.from_matrix(arr.reshape(-1, 3, 3)).as_quat(canonical=True)
    return quats.reshape((*arr.shape[:-2], 4))


def rpy_to_matrix(rpy: ArrayLike) -> Array:
    """Rotation from roll, pitch, yaw (rad) as in URDF: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Parameters
    ----------
    rpy : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    arr = np.asarray(rpy, dtype=float)
    # Lower-case axes in scipy are extrinsic: x first, then y, then z about the fixed
    # axes, which is the URDF product Rz Ry Rx.
    mats = Rotation.from_euler("xyz", arr.reshape(-1, 3)).as_matrix()
    return mats.reshape((*arr.shape[:-1], 3, 3))


def skew(v: ArrayLike) -> Array:
    """The cross-product matrix ``[v]x`` with ``[v]x w = v x w``; shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def compose(
    rot_ab: ArrayLike, pos_ab: ArrayLike, rot_bc: ArrayLike, pos_bc: ArrayLike
) -> tuple[Array, Array]:
    """Pose of {C} in {A} from the pose of {B} in {A} and of {C} in {B}.

    ``R_ac = R_ab R_bc``, ``p_ac = R_ab p_bc + p_ab``. Shapes ``(..., 3, 3)`` and ``(..., 3)``.
    """
    rot_ab = np.asarray(rot_ab, dtype=float)
    pos_ab = np.asarray(pos_ab, dtype=float)
    rot_bc = np.asarray(rot_bc, dtype=float)
    pos_bc = np.asarray(pos_bc, dtype=float)
    rot_ac = rot_ab @ rot_bc
    pos_ac = np.einsum("...ij,...j->...i", rot_ab, pos_bc) + pos_ab
    return rot_ac, pos_ac


def invert(rot_ab: ArrayLike, pos_ab: ArrayLike) -> tuple[Array, Array]:
    """Pose of {A} in {B} from the pose of {B} in {A}: ``(R^T, -R^T p)``."""
    rot_ab = np.asarray(rot_ab, dtype=float)
    pos_ab = np.asarray(pos_ab, dtype=float)
    rot_ba = np.swapaxes(rot_ab, -1, -2)
    pos_ba = -np.einsum("...ij,...j->...i", rot_ba, pos_ab)
    return rot_ba, pos_ba


def transform_points(rot_ab: ArrayLike, pos_ab: ArrayLike, points_b: ArrayLike) -> Array:
    """Points given in {B}, expressed in {A}: ``x_A = R_ab x_B + p_ab``; shape (..., 3)."""
    rot_ab = np.asarray(rot_ab, dtype=float)
    return np.einsum("...ij,...j->...i", rot_ab, np.asarray(points_b, dtype=float)) + pos_ab


def wrench_world_from_sensor(
    sensor2world_rot: ArrayLike,
    sensor2world_pos: ArrayLike,
    force_s: ArrayLike,
    torque_s: ArrayLike,
) -> tuple[Array, Array]:
    r"""Move a wrench from {S} (torque about {S}'s origin) to {W} (torque about {W}'s origin).

    The adjoint map of the pose :math:`(R, p)` of {S} in {W}:

    .. math::
        F_W = R F_S, \qquad \tau_W = R \tau_S + p \times R F_S .

    Parameters
    ----------
    sensor2world_rot : array_like, shape (..., 3, 3)
    sensor2world_pos : array_like, shape (..., 3)
    force_s, torque_s : array_like, shape (..., 3)

    Returns
    -------
    force_w, torque_w : ndarray, shape (..., 3)
    """
    rot = np.asarray(sensor2world_rot, dtype=float)
    pos = np.asarray(sensor2world_pos, dtype=float)
    force_w = np.einsum("...ij,...j->...i", rot, np.asarray(force_s, dtype=float))
    torque_w = np.einsum("...ij,...j->...i", rot, np.asarray(torque_s, dtype=float))
    torque_w = torque_w + np.cross(pos, force_w)
    return force_w, torque_w


def wrench_sensor_from_world(
    sensor2world_rot: ArrayLike,
    sensor2world_pos: ArrayLike,
    force_w: ArrayLike,
    torque_w: ArrayLike,
) -> tuple[Array, Array]:
    r"""Inverse of :func:`wrench_world_from_sensor`.

    .. math::
        F_S = R^T F_W, \qquad \tau_S = R^T (\tau_W - p \times F_W) .
    """
    rot = np.asarray(sensor2world_rot, dtype=float)
    pos = np.asarray(sensor2world_pos, dtype=float)
    force_w = np.asarray(force_w, dtype=float)
    torque_w = np.asarray(torque_w, dtype=float)
    rot_t = np.swapaxes(rot, -1, -2)
    force_s = np.einsum("...ij,...j->...i", rot_t, force_w)
    torque_s = np.einsum("...ij,...j->...i", rot_t, torque_w - np.cross(pos, force_w))
    return force_s, torque_s


def slerp(
    stamps_s: ArrayLike, quats: ArrayLike, query_s: ArrayLike
) -> Array:
    """Spherical linear interpolation of rotations at query times.

    Parameters
    ----------
    stamps_s : array_like, shape (m,)
        Strictly increasing key times.
    quats : array_like, shape (m, 4)
        Unit quaternions ``x, y, z, w`` at the key times.
    query_s : array_like, shape (n,)
        Query times inside ``[stamps_s[0], stamps_s[-1]]``.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        Interpolated rotation matrices.
    """
    key_rots = Rotation.from_quat(np.asarray(quats, dtype=float))
    return Slerp(np.asarray(stamps_s, dtype=float), key_rots)(np.asarray(query_s, float)).as_matrix()
