"""Writing pick CSVs (SPEC.md), in pose form and in joint form.

For tests, and for ``pedloc simulate --format csv`` / ``joint-csv``; bags are written by
:mod:`pedloc.io.bag_writer`. A pick is given as samples: the wrench in {S} and either the
pose of {S} in {W} or the joint angles; :func:`pedloc.io.csv_pick.read_csv_pick` reads
either form back.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .._typing import Array
from .csv_pick import JOINT_COLUMNS, POSE_COLUMNS

__all__ = ["ROUND_TRIP_FORMAT", "write_joint_csv", "write_pose_csv"]

#: printf format that reads back to the same float64 (17 significant digits).
ROUND_TRIP_FORMAT = "%.17g"


def _shaped(name: str, value: ArrayLike, shape: tuple[int, ...]) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} needs shape {shape}, got {arr.shape}")
    return arr


def _write(path: str | Path, columns: Sequence[str], float_format: str, stamps_s: ArrayLike,
           *blocks: tuple[str, ArrayLike, int]) -> Path:
    """Write the stamps, then each named block of `width` columns, under `columns`."""
    path = Path(path)
    t = np.asarray(stamps_s, dtype=float).reshape(-1)
    table = np.column_stack([t, *(_shaped(name, value, (t.size, width))
                                  for name, value, width in blocks)])
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        np.savetxt(fh, table, fmt=float_format, delimiter=",", header=",".join(columns),
                   comments="")
    return path


def write_pose_csv(
    path: str | Path,
    stamps_s: ArrayLike,
    force_s: ArrayLike,
    torque_s: ArrayLike,
    sensor2world_pos: ArrayLike,
    sensor2world_quat: ArrayLike,
    *,
    float_format: str = ROUND_TRIP_FORMAT,
) -> Path:
    """Write a pick CSV in pose form: ``t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw`` (SPEC.md).

    Parameters
    ----------
    path : str or Path
    stamps_s : array_like, shape (n,)
        s from the recording's start.
    force_s, torque_s : array_like, shape (n, 3)
        N, N m, in {S} (torque about {S}'s origin).
    sensor2world_pos : array_like, shape (n, 3)
        Position of {S} in {W}, m.
    sensor2world_quat : array_like, shape (n, 4)
        Orientation of {S} in {W}, quaternion x y z w.
    float_format : str
        printf format of every number (by default, one that reads back to the same float64).

    Returns
    -------
    Path
        `path`.
    """
    return _write(path, POSE_COLUMNS, float_format, stamps_s, ("force_s", force_s, 3),
                  ("torque_s", torque_s, 3), ("sensor2world_pos", sensor2world_pos, 3),
                  ("sensor2world_quat", sensor2world_quat, 4))


def write_joint_csv(
    path: str | Path,
    stamps_s: ArrayLike,
    force_s: ArrayLike,
    torque_s: ArrayLike,
    joints: ArrayLike,
) -> Path:
    """Write a pick CSV in joint form: ``t,fx,fy,fz,tx,ty,tz,q1,...,q6`` (SPEC.md).

    Every value is written with 17 significant digits, so it reads back to the same
    float64.

    Parameters
    ----------
    path : str or Path
    stamps_s : array_like, shape (n,)
        s from the recording's start.
    force_s, torque_s : array_like, shape (n, 3)
        N, N m, in {S}.
    joints : array_like, shape (n, 6)
        UR joint order, rad.

    Returns
    -------
    Path
        `path`.
    """
    return _write(path, JOINT_COLUMNS, ROUND_TRIP_FORMAT, stamps_s, ("force_s", force_s, 3),
                  ("torque_s", torque_s, 3), ("joints", joints, 6))
