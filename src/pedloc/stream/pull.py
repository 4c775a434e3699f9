r"""What the streaming localiser buffers: the pushed samples, and the pull's rows in {W}.

:class:`SampleBuffers` holds every pushed sample (capacity doubles when full).
:class:`WorldRows` holds, from the pull's start on, each sample's tared wrench and fruit
centre in {W}, filled as the samples come, so that at the threshold only the fit is left;
:meth:`WorldRows.window` hands the batch's :class:`~pedloc.window.Window` of them without
copying (views of rows that never change again), and :meth:`WorldRows.flat` the fused
method's layout of the same rows with the sums it takes over them, kept as they came.
:class:`JointPoses` is a joint push's forward kinematics in floats, :func:`rotation_row`
a pose push's rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..config import SignalConfig
from ..frames import (
    normalize_quaternions,
    quat_to_matrix,
    rpy_to_matrix,
    transform_points,
    wrench_world_from_sensor,
)
from ..kinematics import URModel, sensor_pose_from_joints
from ..model import StemModel
from ..solvers.fused.signal import Flat, Running
from ..window import Window, kept_samples

__all__ = ["NO_SATURATION", "JointPoses", "SampleBuffers", "WorldRows", "frozen",
           "rotation_row"]

#: No sample left out (a clean window's mask).
NO_SATURATION = np.zeros(0, dtype=bool)
#: One window's first sample in a :class:`~pedloc.solvers.fused.signal.Flat`.
_FIRST = np.zeros(1, dtype=np.intp)
_FIRST.flags.writeable = False


def frozen(a: Array) -> Array:
    """`a` made read-only (a window's arrays may be views of the localiser's buffers)."""
    a.flags.writeable = False
    return a


def rotation_row(quaternion: tuple[float, ...]) -> tuple[float, ...]:
    """The rotation of a quaternion ``x, y, z, w`` (any norm: it is normalised), its 9
    entries row by row: one sample's :func:`~pedloc.frames.quat_to_matrix` in floats."""
    x, y, z, w = quaternion[:4]
    k = 2.0 / (x * x + y * y + z * z + w * w)
    return (1.0 - k * (y * y + z * z), k * (x * y - z * w), k * (x * z + y * w),
            k * (x * y + z * w), 1.0 - k * (x * x + z * z), k * (y * z - x * w),
            k * (x * z - y * w), k * (y * z + x * w), 1.0 - k * (x * x + y * y))


class JointPoses:
    r"""One sample's pose of {S} in {W} from its joint angles, in floats: what
    :func:`~pedloc.kinematics.sensor_pose_from_joints` computes for an array of samples
    (the same chain :math:`A_1 \cdots A_6` of UR's DH transforms, then the fixed pose of
    {S} in ``tool0``), for a joint push during the pull, where the array form's fixed cost
    would be twenty times this one sample's arithmetic.

    Parameters
    ----------
    robot : URModel
    flange_to_sensor : array_like, shape (6,)
        x, y, z (m) and roll, pitch, yaw (rad) of {S} in ``tool0``.
    """

    def __init__(self, robot: URModel, flange_to_sensor: Array) -> None:
        offset = np.asarray(flange_to_sensor, dtype=float)
        self.robot = robot
        self.flange_to_sensor = offset
        self._links = tuple((float(d), float(a), math.cos(alpha), math.sin(alpha))
                            for d, a, alpha in zip(robot.d, robot.a, robot.alpha, strict=True))
        self._flange_rot = tuple(rpy_to_matrix(offset[3:]).ravel().tolist())
        self._flange_pos = tuple(offset[:3].tolist())

    def __call__(self, q: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, float, float]]:
        """The rotation's 9 entries row by row and the position (m) of {S} in {W} for the
        joint angles `q` (UR order, rad)."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
        px = py = pz = 0.0
        for (d, a, ca, sa), qi in zip(self._links, q, strict=True):
            # T <- T A_i, A_i = [[c, -s ca, s sa, a c], [s, c ca, -c sa, a s], [0, sa, ca, d]]
            c, s = math.cos(qi), math.sin(qi)
            ac, as_, m01, m02, m11, m12 = a * c, a * s, -s * ca, s * sa, c * ca, -c * sa
            px, py, pz = (px + r00 * ac + r01 * as_ + r02 * d, py + r10 * ac + r11 * as_ + r12 * d,
                          pz + r20 * ac + r21 * as_ + r22 * d)
            r00, r01, r02 = (r00 * c + r01 * s, r00 * m01 + r01 * m11 + r02 * sa,
                             r00 * m02 + r01 * m12 + r02 * ca)
            r10, r11, r12 = (r10 * c + r11 * s, r10 * m01 + r11 * m11 + r12 * sa,
                             r10 * m02 + r11 * m12 + r12 * ca)
            r20, r21, r22 = (r20 * c + r21 * s, r20 * m01 + r21 * m11 + r22 * sa,
                             r20 * m02 + r21 * m12 + r22 * ca)
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = self._flange_rot
        x, y, z = self._flange_pos
        return ((r00 * f00 + r01 * f10 + r02 * f20, r00 * f01 + r01 * f11 + r02 * f21,
                 r00 * f02 + r01 * f12 + r02 * f22, r10 * f00 + r11 * f10 + r12 * f20,
                 r10 * f01 + r11 * f11 + r12 * f21, r10 * f02 + r11 * f12 + r12 * f22,
                 r20 * f00 + r21 * f10 + r22 * f20, r20 * f01 + r21 * f11 + r22 * f21,
                 r20 * f02 + r21 * f12 + r22 * f22),
                (px + r00 * x + r01 * y + r02 * z, py + r10 * x + r11 * y + r12 * z,
                 pz + r20 * x + r21 * y + r22 * z))

    def chunk(self, q: Array) -> tuple[Array, Array]:
        """The rotations (k, 3, 3) and positions (k, 3) of {S} in {W} for the joint angles
        `q`, shape (k, 6): :func:`~pedloc.kinematics.sensor_pose_from_joints`."""
        return sensor_pose_from_joints(self.robot, q, self.flange_to_sensor)


class _Views:
    """Arrays that are views of the others, named in ``_VIEWS``: a copy or a pickle would
    make each an array of its own (rows written to one no longer seen in the other), so
    they are left out of the state and made again (:meth:`_views`) from the copy's."""

    _VIEWS: tuple[str, ...] = ()

    def _views(self) -> None:
        raise NotImplementedError

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        for name in self._VIEWS:
            del state[name]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._views()


@dataclass
class SampleBuffers(_Views):
    """Growing per-sample arrays (capacity doubles), and the rows turned into poses."""

    _VIEWS = ("rot_flat",)
    capacity: int
    #: rows [0, ready) have rot and pos (an aligned push writes them as it comes)
    ready: int = field(init=False, default=0)
    stamp_s: Array = field(init=False)
    force_s: Array = field(init=False)
    torque_s: Array = field(init=False)
    raw: Array = field(init=False)          # quaternion or joint angles, as pushed
    rot: Array = field(init=False)
    rot_flat: Array = field(init=False)     # rot's rows of 9 (a view)
    pos: Array = field(init=False)

    def __post_init__(self) -> None:
        c = self.capacity
        self.stamp_s = np.empty(c)
        self.force_s = np.empty((c, 3))
        self.torque_s = np.empty((c, 3))
        self.raw = np.empty((c, 6))
        self.rot = np.empty((c, 3, 3))
        self.pos = np.empty((c, 3))
        self._views()

    def _views(self) -> None:
        self.rot_flat = self.rot.reshape(self.capacity, 9)     # rot's rows of 9

    def grow(self) -> None:
        """Double the capacity, keeping the rows."""
        c = self.capacity * 2
        for name in ("stamp_s", "force_s", "torque_s", "raw", "rot", "pos"):
            old = getattr(self, name)
            new = np.empty((c, *old.shape[1:]))
            new[: self.capacity] = old
            setattr(self, name, new)
        self.capacity = c
        self._views()

    def poses(self, upto: int, joints: JointPoses | None) -> None:
        """Rotation and position for rows [ready, upto), in one vectorised chunk: from the
        quaternions pushed, or by forward kinematics (`joints`) from the joint angles."""
        lo = self.ready
        if upto <= lo:
            return
        if joints is None:
            self.rot[lo:upto] = quat_to_matrix(normalize_quaternions(self.raw[lo:upto, :4]))
        else:
            self.rot[lo:upto], self.pos[lo:upto] = joints.chunk(self.raw[lo:upto])
        self.ready = upto


class WorldRows(_Views):
    r"""The pull's samples from its start on, tared and in {W}.

    Parameters
    ----------
    start : int
        The pull's first sample (index in the pushed stream).
    tare_force_s, tare_torque_s : ndarray, shape (3,)
        The still hand's mean wrench in {S}, subtracted from every row.
    fruit_in_sensor : ndarray, shape (3,)
        r_a in {S}, m.
    n_still : int
        Samples the tare averaged.
    """

    _VIEWS = ("cols",)

    def __init__(self, start: int, tare_force_s: Array, tare_torque_s: Array,
                 fruit_in_sensor: Array, n_still: int, capacity: int = 1024) -> None:
        self.start = start
        self.tare_force_s = frozen(np.array(tare_force_s, dtype=float))    # shared by windows
        self.tare_torque_s = frozen(np.array(tare_torque_s, dtype=float))
        self.fruit_in_sensor = fruit_in_sensor
        self.n_still = n_still
        self.tare_f = tuple(float(v) for v in self.tare_force_s)
        self.tare_tau = tuple(float(v) for v in self.tare_torque_s)
        self._fruit_t = tuple(float(v) for v in fruit_in_sensor)
        # force, torque, fruit centre and sensor position in {W}, component-major: the
        # fused method's layout (:class:`~pedloc.solvers.fused.signal.Flat`), so a fit
        # reads the rows in place; below them (rows 12-17), kept as the rows come for the
        # same fit (its Running), the second differences of (F, R tau_S) in {W}, column j
        # holding the one centred on row j - 1: one buffer, so a push writes one column
        self._data = np.empty((18, capacity))
        self._views()
        self.end = start             # rows [start, end) are filled
        self._flat_consts: tuple[Array, Array, Array, Array] | None = None
        # and the sums of their absolute values, of the positions' absolute third
        # differences and of |F|^2; the last rows' (F, R tau_S) and positions, for the next
        self._abs_d2 = [0.0] * 6
        self._abs_d3 = [0.0] * 3
        self._force_sq = 0.0
        self._tail_w: list[tuple[float, ...]] = []
        self._tail_p: list[tuple[float, ...]] = []

    def _views(self) -> None:
        self.cols = self._data[:12].reshape(4, 3, self._data.shape[1])     # rows 0-11

    @property
    def force_w(self) -> Array:
        """(capacity, 3) tared force in {W} per row (a view), N."""
        return self.cols[0].T  # type: ignore[no-any-return]

    @property
    def torque_w(self) -> Array:
        """(capacity, 3) tared torque about {W}'s origin per row (a view), N m."""
        return self.cols[1].T  # type: ignore[no-any-return]

    @property
    def fruit_w(self) -> Array:
        """(capacity, 3) fruit centre r_a in {W} per row (a view), m."""
        return self.cols[2].T  # type: ignore[no-any-return]

    def reserve(self, rows: int) -> None:
        """Room for `rows` rows (the filled ones kept)."""
        have = self.cols.shape[2]
        if rows <= have:
            return
        used = self.end - self.start
        size = max(rows, 2 * have)
        new = np.empty((18, size))
        new[:, :used] = self._data[:, :used]
        self._data = new
        self._views()

    def fill(self, rot: Array, pos: Array, force_s: Array, torque_s: Array) -> None:
        """Append rows in one vectorised chunk: poses (k, 3, 3), (k, 3), wrench (k, 3) as
        pushed (untared)."""
        k = rot.shape[0]
        lo = self.end - self.start
        self.reserve(lo + k)
        w = slice(lo, lo + k)
        tau_s = torque_s - self.tare_torque_s
        force_w, torque_w = wrench_world_from_sensor(rot, pos, force_s - self.tare_force_s, tau_s)
        c = self.cols
        c[0, :, w], c[1, :, w] = force_w.T, torque_w.T
        c[2, :, w] = transform_points(rot, pos, self.fruit_in_sensor).T
        c[3, :, w] = pos.T
        self.end += k
        # the running sums over the chunk, the differences reaching back into the rows before
        self._force_sq += float(np.einsum("ki,ki->", force_w, force_w))
        wrench = np.concatenate((np.reshape(self._tail_w, (-1, 6)),
                                 np.hstack((force_w, (rot @ tau_s[..., None])[..., 0]))))
        if wrench.shape[0] >= 3:
            d2 = wrench[2:] - wrench[1:-1] - wrench[1:-1] + wrench[:-2]
            c0 = lo - len(self._tail_w) + 2
            self._data[12:, c0:c0 + d2.shape[0]] = d2.T
            self._abs_d2 = [a + b for a, b in zip(self._abs_d2, np.abs(d2).sum(axis=0).tolist(),
                                                  strict=True)]
        self._tail_w = [tuple(r) for r in wrench[-2:].tolist()]
        p = np.concatenate((np.reshape(self._tail_p, (-1, 3)), pos))
        if p.shape[0] >= 4:
            d3 = np.abs(p[3:] - p[:-3] + 3.0 * (p[1:-2] - p[2:-1])).sum(axis=0).tolist()
            self._abs_d3 = [a + b for a, b in zip(self._abs_d3, d3, strict=True)]
        self._tail_p = [tuple(r) for r in p[-3:].tolist()]

    def append(self, rot: tuple[float, ...], position_w: tuple[float, float, float],
               force_s: tuple[float, float, float], torque_s: tuple[float, float, float]) -> None:
        r"""Append one row, as it comes: the rotation's 9 entries row by row, the position,
        the wrench as pushed (untared).

        One sample's arithmetic, the same maps as the vectorised
        :func:`~pedloc.frames.wrench_world_from_sensor` (:math:`F_W = R F_S`,
        :math:`\tau_W = R \tau_S + p \times F_W`, tared in {S} first) and
        :func:`~pedloc.frames.transform_points` (:math:`r_a = R\,r_{a,S} + p`): a numpy
        call per sample would cost more than all of it.
        """
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        px, py, pz = position_w
        a, b, c = self.tare_f
        fx, fy, fz = force_s[0] - a, force_s[1] - b, force_s[2] - c
        a, b, c = self.tare_tau
        tx, ty, tz = torque_s[0] - a, torque_s[1] - b, torque_s[2] - c
        gx = r00 * fx + r01 * fy + r02 * fz
        gy = r10 * fx + r11 * fy + r12 * fz
        gz = r20 * fx + r21 * fy + r22 * fz
        sx = r00 * tx + r01 * ty + r02 * tz          # R tau_S: the torque about the sensor
        sy = r10 * tx + r11 * ty + r12 * tz
        sz = r20 * tx + r21 * ty + r22 * tz
        a, b, c = self._fruit_t
        j = self.end - self.start
        self.reserve(j + 1)
        # the running sums (flat's Running): the differences in floats, as
        # robust_sigma and noise_span take them over the window
        self._force_sq += gx * gx + gy * gy + gz * gz
        w = (gx, gy, gz, sx, sy, sz)
        tail = self._tail_w
        if len(tail) == 2:
            w2, w1 = tail
            d0 = gx - w1[0] - w1[0] + w2[0]
            d1 = gy - w1[1] - w1[1] + w2[1]
            d2 = gz - w1[2] - w1[2] + w2[2]
            d3 = sx - w1[3] - w1[3] + w2[3]
            d4 = sy - w1[4] - w1[4] + w2[4]
            d5 = sz - w1[5] - w1[5] + w2[5]
            q = self._abs_d2
            q[0] += abs(d0)
            q[1] += abs(d1)
            q[2] += abs(d2)
            q[3] += abs(d3)
            q[4] += abs(d4)
            q[5] += abs(d5)
            self._tail_w = [w1, w]
        else:
            d0 = d1 = d2 = d3 = d4 = d5 = 0.0      # none yet (never read)
            tail.append(w)
        ptail = self._tail_p
        if len(ptail) == 3:
            p3, p2, p1 = ptail
            e = self._abs_d3
            e[0] += abs(px - p3[0] + 3.0 * (p2[0] - p1[0]))
            e[1] += abs(py - p3[1] + 3.0 * (p2[1] - p1[1]))
            e[2] += abs(pz - p3[2] + 3.0 * (p2[2] - p1[2]))
            self._tail_p = [p2, p1, position_w]
        else:
            ptail.append(position_w)
        self._data[:, j] = (
            gx, gy, gz,
            sx + py * gz - pz * gy, sy + pz * gx - px * gz, sz + px * gy - py * gx,
            r00 * a + r01 * b + r02 * c + px, r10 * a + r11 * b + r12 * c + py,
            r20 * a + r21 * b + r22 * c + pz,
            px, py, pz, d0, d1, d2, d3, d4, d5)
        self.end += 1

    def window_ahead(self, end: int, samples: SampleBuffers,
                     signal: SignalConfig) -> Window | None:
        """The clean window through `end` before its last rows have come (None if it would
        be too short): room is made now in `samples` and here, so that no buffer moves
        before those rows are written in place."""
        if end + 1 - self.start < signal.min_window_samples:
            return None
        while end >= samples.capacity:
            samples.grow()
        self.reserve(end + 1 - self.start)
        return self.window(end, NO_SATURATION, samples, signal)

    def flat(self, end: int, samples: SampleBuffers, stem: StemModel) -> Flat:
        """The clean window through `end` laid out as the fused method lays a window's
        samples (:func:`~pedloc.solvers.fused.signal.flatten`: the same values), as views
        of these rows: what its fit would otherwise copy, written as each row came."""
        consts = self._flat_consts
        if consts is None:                   # the pull's first row's, and the stem's
            consts = self._flat_consts = (frozen(self.cols[2, :, :1].T.copy()),
                                          frozen(samples.rot[self.start:self.start + 1].copy()),
                                          frozen(np.array([float(stem.stiffness)])),
                                          frozen(np.array([float(stem.rest_length)])))
        origin, rot0, k0, l0 = consts
        n = end + 1 - self.start
        running = None
        if self.end == end + 1 and n >= 3:    # the sums run over exactly these rows
            running = Running(d2=frozen(self._data[12:, 2:n]), abs_d2=np.array(self._abs_d2),
                              abs_d3=np.array(self._abs_d3), force_sq=self._force_sq)
        return Flat(samples=frozen(self.cols[:, :, :n]),
                    stamp=frozen(samples.stamp_s[self.start:end + 1]), starts=_FIRST,
                    counts=np.array([n], dtype=np.intp), origin=origin, rot0=rot0, k0=k0, l0=l0,
                    running=running)

    def window(self, end: int, saturated: NDArray[np.bool_], samples: SampleBuffers,
               signal: SignalConfig) -> Window:
        """The window from the pull's start to `end` (inclusive) without the `saturated`
        samples (a mask over those rows; an empty mask: none): what the batch window holds.

        A clean window's arrays are views, so it may be built before its last rows are
        written (their room reserved): they are written in place."""
        start = self.start
        b = samples
        n = end + 1 - start
        kept: NDArray[np.intp] | slice
        sl: NDArray[np.intp] | slice
        left_out: tuple[int, ...] = ()
        if not saturated.any():            # nothing left out: views (rows never change)
            if n < signal.min_window_samples:    # its error
                kept_samples(np.zeros(n, dtype=bool), b.stamp_s[start:end + 1], signal,
                             where="stream")
            kept, sl = slice(0, n), slice(start, end + 1)
        else:
            found = kept_samples(saturated, b.stamp_s[start:end + 1], signal, where="stream")
            kept, sl = found, start + found
            left_out = tuple(int(j) for j in start + np.flatnonzero(saturated))
        c = self.cols
        return Window(
            stamp_s=frozen(b.stamp_s[sl]), force_w=frozen(c[0][:, kept].T),
            torque_w=frozen(c[1][:, kept].T), fruit_w=frozen(c[2][:, kept].T),
            sensor2world_rot=frozen(b.rot[sl]), sensor2world_pos=frozen(b.pos[sl]),
            start_index=start, end_index=end, tare_force_s=self.tare_force_s,
            tare_torque_s=self.tare_torque_s, n_still=self.n_still, pull_start_given=False,
            fruit_in_sensor=self.fruit_in_sensor, saturated_index=left_out)
