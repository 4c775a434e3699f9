r"""Quasi-static mechanics of a grasped fruit on a stem, solved sample by sample.

The distal body is the gripper (rigidly on the sensor) and the fruit (held by a compliant
grasp). The hand's motion is prescribed: a straight pull along ``direction_w`` (= -z_S)
with a smooth speed ramp; the hand does not rotate during the pull. At every sample the
fruit's six degrees of freedom relative to the hand — the grasp deflection ``w`` (its
centre relative to the grasp anchor, in {W}) and its rotation vector ``θ`` (in {W},
relative to its orientation at rest) — satisfy the fruit's quasi-static equilibrium with
d'Alembert loads from the prescribed hand acceleration ``a``:

.. math::
    F_\text{stem}(p) - \sigma(w) + m_f (g - a) = 0, \qquad
    (p - c) \times F_\text{stem}(p) - K_r \theta = 0,

with the fruit centre :math:`c = \text{anchor} + w`, the stem's fruit-side end
:math:`p = c + \exp([\theta]_\times) b_0` (``b0`` from the centre to the surface point that
faced the tree at rest; zero when the stem is attached at the centre), and

* the stem, a tension-only linear spring (stiffness k, rest length ``l_s``) in series with
  the branch, an isotropic zero-length spring (stiffness ``k_b``) holding its tree-side
  end at its unloaded position :math:`r_O`. The massless node between them lies on the line
  :math:`r_O p`, so the pair is one tension-only spring from :math:`r_O` to ``p`` of
  stiffness :math:`k k_b / (k + k_b)`:
  :math:`F_\text{stem} = k_\text{eff} (|D| - l_s)_+ D/|D|`, :math:`D = r_O - p`; the loaded
  tree-side point is :math:`q = r_O - F_\text{stem}/k_b`;
* friction in the proxy's spring mechanism (the paper's third assumption: no energy
  lost), a Coulomb slider of strength :math:`F_c` behind a stick spring :math:`k_f`, in
  parallel with that spring along the stem: the tension is
  :math:`k_\text{eff}\,e + \mathrm{clip}(k_f (e - e_s), \pm F_c)` with the extension
  :math:`e = |D| - l_s > 0` and the slider's position :math:`e_s` (moved where the clip
  binds, like the grasp's slip); the stem stays a two-force member, its law gains a
  hysteresis;
* the grasp, a translational elastoplastic element: the force the fruit exerts on the
  hand :math:`\sigma = K_t (w - w_p)`, with slip :math:`w_p` and accumulated slip
  :math:`\alpha`; yield :math:`|\sigma - \sigma_0| \le f_y + H \alpha` about the settled
  load :math:`\sigma_0 = m_f g` (radial return, isotropic hardening ``H``); and a linear
  rotational spring :math:`K_r`. ``inf`` stiffness makes the element rigid.

Newton's method with the exact (consistent) Jacobian, vectorised across picks, warm-started
from the previous sample; one Python loop over time steps.

This module holds the batch's data (:class:`PullProfile`, :class:`PlantBatch`,
:class:`TreeTerms`, :class:`Trace`) and the sensor wrench; the laws and the solver live
beside it: :mod:`~pedloc.simulate.grasp` (the grasp's elastoplastic return map and its
stick-slip staircase), :mod:`~pedloc.simulate.tree` (the real-tree terms: the stem's end
moments, its friction, the branch holding the node) and :mod:`~pedloc.simulate.equilibrium`
(Newton per sample, :func:`~pedloc.simulate.equilibrium.simulate_batch`).

The sensor wrench is what the environment exerts on the distal body: the stem force at
``p``, the weights at the centres of mass, minus mass × the hand's acceleration at each,
force and torque about {S}'s origin, in {S} (:func:`sensor_wrench`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..constants import STANDARD_GRAVITY_M_S2
from ..frames import skew

__all__ = [
    "GRAVITY_W",
    "PlantBatch",
    "PullProfile",
    "Trace",
    "TreeTerms",
    "grasp_mass_load",
    "nominal_pull_to_threshold",
    "pin_rows",
    "rotate",
    "sensor_wrench",
]

#: Standard gravity in {W} (z up), m/s².
GRAVITY_W: Array = np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2])

_EYE3 = np.eye(3)


@dataclass(frozen=True)
class PullProfile:
    """The prescribed hand motion of each pick: still, then a straight pull.

    The speed ramps up as a raised cosine over ``ramp_s`` (continuous acceleration), then
    stays at ``speed_m_s``; ``ramp_s = 0`` is constant speed from the start (no
    acceleration is applied).

    Attributes
    ----------
    start_s : ndarray, shape (P,)
        When the pull begins, s.
    ramp_s : ndarray, shape (P,)
        Ramp duration, s.
    speed_m_s : ndarray, shape (P,)
        Cruise speed, m/s.
    direction_w : ndarray, shape (P, 3)
        Unit direction the hand moves in, in {W} (-z_S).
    """

    start_s: Array
    ramp_s: Array
    speed_m_s: Array
    direction_w: Array

    def along(self, t_s: float | Array) -> tuple[Array, Array, Array]:
        """Displacement (m), speed (m/s) and acceleration (m/s²) along the pull at `t_s`.

        Parameters
        ----------
        t_s : float or ndarray broadcastable to (P,)

        Returns
        -------
        s, v, a : ndarray, shape (P,) (or the broadcast shape)
        """
        tau = np.maximum(np.asarray(t_s, dtype=float) - self.start_s, 0.0)
        ramp = self.ramp_s
        vc = self.speed_m_s
        in_ramp = tau < ramp
        safe = np.where(ramp > 0, ramp, 1.0)
        x = np.pi * np.minimum(tau, ramp) / safe
        s_ramp = vc * (tau / 2 - safe / (2 * np.pi) * np.sin(x))
        s = np.where(in_ramp, s_ramp, vc * (tau - ramp / 2))
        v = np.where(in_ramp, vc * (1 - np.cos(x)) / 2, np.where(tau > 0, vc, 0.0))
        a = np.where(in_ramp, vc * np.pi / (2 * safe) * np.sin(x), 0.0)
        return s, v, a

    def time_at(self, distance_m: float) -> Array:
        """When the hand has moved `distance_m` (beyond the ramp), s, shape (P,)."""
        return np.asarray(self.start_s + self.ramp_s / 2 + distance_m / self.speed_m_s)


@dataclass(frozen=True)
class TreeTerms:
    """The real-tree terms of the equilibrium, one row per pick, in {W}.

    With them the node q (the stem's tree-side end) is an unknown: the branch holds it
    with a stiffness matrix :math:`K_b` (rigid rows: q = r_O), the stem is the
    tension-only spring from p to q, and bending springs and Coulomb frictions at the
    node (against the stem's rest direction) and at the cavity (against that direction
    carried by the fruit) load the stem's ends.

    Attributes
    ----------
    stem_dir0_w : ndarray, shape (P, 3)
        e0, the stem's unit direction at rest (fruit-side end towards r_O).
    branch_matrix : ndarray, shape (P, 3, 3)
        K_b, N/m.
    branch_rigid : ndarray of bool, shape (P,)
        q stays at r_O.
    node_bending, cavity_bending : ndarray, shape (P,)
        N m/rad.
    node_friction, cavity_friction : ndarray, shape (P,)
        Coulomb friction moments, N m.
    pivot_stick : ndarray, shape (P,)
        The frictions' stick stiffness, N m/rad.
    stick_slip_slide, stick_slip_step : ndarray, shape (P,)
        The grasp's staircase hardening: slide per plateau (m) and load gained per
        re-stick (N); 0: the grasp's linear hardening.
    """

    stem_dir0_w: Array
    branch_matrix: Array
    branch_rigid: NDArray[np.bool_]
    node_bending: Array
    cavity_bending: Array
    node_friction: Array
    cavity_friction: Array
    pivot_stick: Array
    stick_slip_slide: Array
    stick_slip_step: Array

    @property
    def branch_matrix_safe(self) -> Array:
        """K_b with the rigid picks' rows replaced by the identity (they are pinned)."""
        return np.where(self.branch_rigid[:, None, None], _EYE3, self.branch_matrix)


@dataclass(frozen=True)
class PlantBatch:
    """What the equilibrium needs, one row per pick, in {W}.

    Attributes
    ----------
    tree_w : ndarray, shape (P, 3)
        r_O, the stem's tree-side point unloaded, m.
    stem_stiffness : ndarray, shape (P,)
        True k, N/m.
    branch_stiffness : ndarray, shape (P,)
        k_b, N/m (``inf``: rigid).
    stem_rest_m : ndarray, shape (P,)
        The spring's rest length from r_O to the fruit-side end, m.
    attach_offset_w : ndarray, shape (P, 3)
        b0: fruit centre to the stem's fruit-side end at rest, m.
    fruit_mass_kg, gripper_mass_kg : ndarray, shape (P,)
    grasp_stiffness : ndarray, shape (P,)
        K_t, N/m (``inf``: rigid).
    grasp_rot_stiffness : ndarray, shape (P,)
        K_r, N m/rad (``inf``: rigid).
    slip_threshold : ndarray, shape (P,)
        f_y, N (``inf``: never slips).
    slip_hardening : ndarray, shape (P,)
        H, N/m.
    stem_friction : ndarray, shape (P,)
        F_c, the spring mechanism's Coulomb friction along the stem, N (0: none).
    stem_friction_stiffness : ndarray, shape (P,)
        k_f, the stiffness of its stick phase, N/m.
    anchor0_w : ndarray, shape (P, 3)
        The grasp anchor (where the fruit centre would sit without load) at t = 0, m.
    tree : TreeTerms, optional
        The real-tree terms (end moments, a branch stiffness matrix, stick-slip); none:
        the stem and branch are one tension-only spring, as without them.
    """

    tree_w: Array
    stem_stiffness: Array
    branch_stiffness: Array
    stem_rest_m: Array
    attach_offset_w: Array
    fruit_mass_kg: Array
    gripper_mass_kg: Array
    grasp_stiffness: Array
    grasp_rot_stiffness: Array
    slip_threshold: Array
    slip_hardening: Array
    stem_friction: Array
    stem_friction_stiffness: Array
    anchor0_w: Array
    tree: TreeTerms | None = None

    @property
    def general(self) -> bool:
        """Whether the real-tree terms are on (the 9-unknown equilibrium with the node)."""
        return self.tree is not None

    @property
    def n(self) -> int:
        """Number of picks."""
        return int(self.tree_w.shape[0])

    @property
    def series_stiffness(self) -> Array:
        """Stem and branch in series, k k_b / (k + k_b), N/m, shape (P,)."""
        return np.asarray(self.stem_stiffness / (1.0 + self.stem_stiffness / self.branch_stiffness))

    @property
    def settled_load_w(self) -> Array:
        """σ0: the grasp load at rest (the fruit's weight on the hand), N, shape (P, 3)."""
        return self.fruit_mass_kg[:, None] * GRAVITY_W

    @property
    def settled_deflection_w(self) -> Array:
        """w0: the grasp deflection at rest, σ0 / K_t (0 for a rigid grasp), m, shape (P, 3)."""
        rigid = np.isinf(self.grasp_stiffness)
        kt = np.where(rigid, 1.0, self.grasp_stiffness)
        return np.where(rigid[:, None], 0.0, self.settled_load_w / kt[:, None])


@dataclass(frozen=True)
class Trace:
    """The solved state at every step of a batch, shape (P, n_steps, ...).

    Attributes
    ----------
    fruit_w : ndarray, shape (P, n, 3)
        Fruit centre c, m.
    attach_w : ndarray, shape (P, n, 3)
        The stem's fruit-side end p, m.
    stem_force_w : ndarray, shape (P, n, 3)
        Force of the stem on the fruit, N.
    rotation_w : ndarray, shape (P, n, 3)
        Fruit rotation vector θ relative to rest, rad.
    slip_w : ndarray, shape (P, n, 3)
        Plastic slip w_p of the fruit in the hand, m.
    deflection_w : ndarray, shape (P, n, 3)
        Total grasp deflection w (elastic + slip), m.
    residual : ndarray, shape (P, n)
        Largest equilibrium residual left, N (force) or N m (moment).
    iterations : ndarray, shape (n,)
        Newton iterations per step.
    node_w : ndarray, shape (P, n, 3), optional
        The stem's tree-side end q (with the real-tree terms), m.
    stem_moment_w : ndarray, shape (P, n, 3), optional
        The pure moment the stem's cavity end exerts on the fruit, N m.
    """

    fruit_w: Array
    attach_w: Array
    stem_force_w: Array
    rotation_w: Array
    slip_w: Array
    deflection_w: Array
    residual: Array
    iterations: NDArray[np.int64]
    node_w: Array | None = None
    stem_moment_w: Array | None = None



def pin_rows(r: Array, jac: Array, rows: NDArray[np.bool_], block: slice, value: Array) -> None:
    """Hold the unknowns of `block` rigid on the picks `rows` (a boolean mask), in place:
    their residual becomes `value` (the unknowns' offset from where they are held) and
    their Jacobian rows the identity on the block, so Newton puts them there in one step."""
    if rows.any():
        r[rows, block] = value[rows]
        jac[rows, block, :] = 0.0
        jac[rows, block, block] = _EYE3


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of (..., 3) arrays (cheaper than np.cross for small P)."""
    return (a[..., _NEXT] * b[..., _PREV] - a[..., _PREV] * b[..., _NEXT])


#: The cyclic successors and predecessors of the axes, for :func:`_cross`.
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def rotate(theta: Array, v: Array) -> tuple[Array, Array]:
    r"""``exp([θ]x) v`` and the left Jacobian ``J_l(θ)`` of SO(3), rows (P, 3), (P, 3, 3).

    ``d(exp([θ]x) v)/dθ = -[exp([θ]x) v]x J_l(θ)``.
    """
    phi2 = np.einsum("ij,ij->i", theta, theta)
    phi = np.sqrt(phi2)
    small = phi < 1e-3
    ps = np.where(small, 1.0, phi)
    p2 = ps * ps
    a = np.where(small, 1 - phi2 / 6 + phi2 * phi2 / 120, np.sin(ps) / ps)
    b = np.where(small, 0.5 - phi2 / 24 + phi2 * phi2 / 720, (1 - np.cos(ps)) / p2)
    c = np.where(small, 1 / 6 - phi2 / 120 + phi2 * phi2 / 5040, (ps - np.sin(ps)) / (p2 * ps))
    txv = _cross(theta, v)
    rotated = v + a[:, None] * txv + b[:, None] * _cross(theta, txv)
    k = skew(theta)
    jl = _EYE3 + b[:, None, None] * k + c[:, None, None] * (k @ k)
    return rotated, jl


def _skew(v: Array) -> Array:
    """``[v]x`` of rows ``(..., 3)`` in two numpy calls (cheaper than frames.skew here)."""
    out = np.zeros((*v.shape[:-1], 9))
    out[..., [7, 2, 3]] = v
    out[..., [5, 6, 1]] = -v
    return out.reshape(*v.shape[:-1], 3, 3)


def grasp_mass_load(plant: PlantBatch, acc_w: Array) -> Array:
    """Weight plus d'Alembert load on the fruit, m_f (g - a), N, shape (P, 3)."""
    return np.asarray(plant.fruit_mass_kg[:, None] * (GRAVITY_W - acc_w))


def sensor_wrench(
    sensor2world_rot: Array,
    sensor2world_pos: Array,
    *,
    attach_w: Array,
    stem_force_w: Array,
    fruit_w: Array,
    fruit_mass_kg: float,
    gripper_com_w: Array,
    gripper_mass_kg: float,
    acc_w: Array,
    stem_moment_w: Array | None = None,
) -> tuple[Array, Array]:
    r"""The wrench the environment exerts on the distal body, in {S}, about {S}'s origin.

    .. math::
        F = F_\text{stem} + (m_f + m_g)(g - a), \\
        \tau = (p - o) \times F_\text{stem} + (c - o) \times m_f (g - a)
               + (c_g - o) \times m_g (g - a),

    with ``o`` {S}'s origin, ``p`` the stem's fruit-side end, ``c`` the fruit centre,
    ``c_g`` the gripper's centre of mass, ``a`` the hand's acceleration; then
    :math:`F_S = R^T F`, :math:`\tau_S = R^T \tau`.

    Parameters
    ----------
    sensor2world_rot : ndarray, shape (3, 3) or (n, 3, 3)
    sensor2world_pos : ndarray, shape (n, 3)
    attach_w, stem_force_w, fruit_w, gripper_com_w, acc_w : ndarray, shape (n, 3)
        In {W}: m, N, m, m, m/s².
    fruit_mass_kg, gripper_mass_kg : float
    stem_moment_w : ndarray, shape (n, 3), optional
        A pure moment of the stem on the fruit (its cavity end's bending), N m.

    Returns
    -------
    force_s, torque_s : ndarray, shape (n, 3)
        N, N m.
    """
    load = GRAVITY_W - acc_w
    force_w = stem_force_w + (fruit_mass_kg + gripper_mass_kg) * load
    torque_w = (_cross(attach_w - sensor2world_pos, stem_force_w)
                + _cross(fruit_w - sensor2world_pos, fruit_mass_kg * load)
                + _cross(gripper_com_w - sensor2world_pos, gripper_mass_kg * load))
    if stem_moment_w is not None:
        torque_w = torque_w + stem_moment_w
    rot = np.asarray(sensor2world_rot, dtype=float)
    if rot.ndim == 2:
        return force_w @ rot, torque_w @ rot
    return (np.einsum("nji,nj->ni", rot, force_w), np.einsum("nji,nj->ni", rot, torque_w))


def nominal_pull_to_threshold(
    stem_dir_w: Array, pull_dir_w: Array, *, rest_length_m: float, stiffness_n_m: float,
    threshold_n: float,
) -> Array:
    r"""Hand travel at which the nominal model (rigid grasp, stem at the fruit centre, k and
    l nominal) reaches the threshold.

    With the fruit moving by ``x`` along the pull ``-n`` and the stem at rest along ``u``,
    :math:`|l u + x n| = l + F/k` gives
    :math:`x = -l\,(u\cdot n) + \sqrt{l^2 (u\cdot n)^2 + (l + F/k)^2 - l^2}`.

    Parameters
    ----------
    stem_dir_w : ndarray, shape (P, 3)
        Unit stem directions u, fruit towards the tree.
    pull_dir_w : ndarray, shape (P, 3)
        Unit directions the hand moves in (-n).

    Returns
    -------
    ndarray, shape (P,)
        m.
    """
    c = -np.einsum("ij,ij->i", stem_dir_w, pull_dir_w)
    big = rest_length_m + threshold_n / stiffness_n_m
    lc = rest_length_m * c
    return np.asarray(-lc + np.sqrt(lc * lc + big * big - rest_length_m**2))
