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

The sensor wrench is what the environment exerts on the distal body: the stem force at
``p``, the weights at the centres of mass, minus mass × the hand's acceleration at each,
force and torque about {S}'s origin, in {S} (:func:`sensor_wrench`).
"""

from __future__ import annotations

from collections.abc import Callable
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
    "nominal_pull_to_threshold",
    "sensor_wrench",
    "simulate_batch",
]

#: Standard gravity in {W} (z up), m/s².
GRAVITY_W: Array = np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2])

_EYE3 = np.eye(3)
#: Newton's tolerances on the force (N) and moment (N m) residuals.
_TOL_FORCE = 1e-9
_TOL_MOMENT = 1e-11
_MAX_NEWTON = 40
#: Newton iterations with full steps before the real-tree equilibrium damps its steps.
_UNDAMPED = 8
#: After that, a step that cut the residual to below this fraction earns a full step.
_GOOD_PROGRESS = 0.3
#: Largest Newton step in deflection (m) and rotation (rad).
_MAX_STEP_W = 0.01
_MAX_STEP_TH = 0.2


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


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of (..., 3) arrays (cheaper than np.cross for small P)."""
    return (a[..., _NEXT] * b[..., _PREV] - a[..., _PREV] * b[..., _NEXT])


#: The cyclic successors and predecessors of the axes, for :func:`_cross`.
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def _rotate(theta: Array, v: Array) -> tuple[Array, Array]:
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


@dataclass
class _Grasp:
    """Per-pick grasp constants for the return map (internal)."""

    kt: Array  # K_t with rigid rows replaced by 1
    kr: Array  # K_r with rigid rows replaced by 1
    fy: Array
    h: Array
    sigma0: Array
    rigid_t: NDArray[np.bool_]
    rigid_r: NDArray[np.bool_]


def _residual(
    w: Array, th: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    plant: PlantBatch, grasp: _Grasp, k_eff: Array, slider: Array | None = None,
) -> tuple[Array, Array, Array, Array, Array, Array, Array, Array]:
    """Equilibrium residual (P, 6), Jacobian (P, 6, 6) and the pieces for the commit
    (the last: the friction slider's position e_s after this state, (P,))."""
    n = w.shape[0]
    b, jl = _rotate(th, plant.attach_offset_w)
    p = anchor + w + b
    d = plant.tree_w - p
    dn = np.sqrt(np.einsum("ij,ij->i", d, d))
    rest = plant.stem_rest_m
    taut = dn > rest
    dn_safe = np.where(dn > 0, dn, 1.0)
    coef = np.where(taut, k_eff * (dn - rest) / dn_safe, 0.0)
    # Ks = -dF/dp = k_eff [(1 - l/|D|) I + l D D^T / |D|^3] where taut.
    radial = np.where(taut, k_eff * rest / dn_safe**3, 0.0)
    slider = np.zeros(n) if slider is None else slider
    slider_new = slider
    fc = plant.stem_friction
    rub = taut & (fc > 0)
    if rub.any():
        # the friction element along the stem: tension T = k_eff e + f, f = clip(k_f (e -
        # e_s), +-F_c); Ks = T/|D| I + (dT/de - T/|D|) D D^T / |D|^2
        kf = plant.stem_friction_stiffness
        ext = dn - rest
        f_tr = kf * (ext - slider)
        sliding = np.abs(f_tr) > fc
        fric = np.clip(f_tr, -fc, fc)
        tension = np.maximum(k_eff * ext + fric, 0.0)
        d_tension = np.where(tension > 0, k_eff + np.where(sliding, 0.0, kf), 0.0)
        t_coef = tension / dn_safe
        coef = np.where(rub, t_coef, coef)
        radial = np.where(rub, (d_tension - t_coef) / dn_safe**2, radial)
        slider_new = np.where(rub & sliding, ext - fric / np.where(kf > 0, kf, 1.0), slider)
    force = coef[:, None] * d
    ks = (coef[:, None, None] * _EYE3 + radial[:, None, None] * (d[:, :, None] * d[:, None, :]))
    # Elastoplastic grasp, radial return about the settled load.
    sig_tr = grasp.kt[:, None] * (w - slip)
    s_tr = sig_tr - grasp.sigma0
    s_norm = np.sqrt(np.einsum("ij,ij->i", s_tr, s_tr))
    yield_ = grasp.fy + grasp.h * alpha
    plastic = (s_norm > yield_) & ~grasp.rigid_t
    s_safe = np.where(s_norm > 0, s_norm, 1.0)
    dgamma = np.where(plastic, (s_norm - yield_) / (grasp.kt + grasp.h), 0.0)
    nhat = s_tr / s_safe[:, None]
    sigma = sig_tr - (grasp.kt * dgamma)[:, None] * nhat
    beta = np.where(plastic, (s_norm - grasp.kt * dgamma) / s_safe, 1.0)
    gamma = np.where(plastic, grasp.h / (grasp.kt + grasp.h), 1.0)
    nn = nhat[:, :, None] * nhat[:, None, :]
    tangent = grasp.kt[:, None, None] * (beta[:, None, None] * (_EYE3 - nn)
                                         + gamma[:, None, None] * nn)
    r = np.empty((n, 6))
    r[:, :3] = force - sigma + grasp_mass_load(plant, acc)
    r[:, 3:] = _cross(b, force) - grasp.kr[:, None] * th
    sb = skew(b)
    db = -sb @ jl
    jac = np.empty((n, 6, 6))
    jac[:, :3, :3] = -ks - tangent
    jac[:, :3, 3:] = -ks @ db
    jac[:, 3:, :3] = -sb @ ks
    jac[:, 3:, 3:] = -skew(force) @ db - sb @ ks @ db - grasp.kr[:, None, None] * _EYE3
    if grasp.rigid_t.any():
        rt = grasp.rigid_t
        r[rt, :3] = w[rt]
        jac[rt, :3, :] = 0.0
        jac[rt, :3, :3] = _EYE3
    if grasp.rigid_r.any():
        rr = grasp.rigid_r
        r[rr, 3:] = th[rr]
        jac[rr, 3:, :] = 0.0
        jac[rr, 3:, 3:] = _EYE3
    return r, jac, force, p, dgamma, nhat, b, slider_new


#: Fraction of each stick-slip period over which the grasp re-sticks (the rest: a plateau).
_RESTICK = 0.2
_LOCAL_ITERATIONS = 60


def _staircase(alpha: Array, slide: Array, step: Array) -> tuple[Array, Array]:
    r"""The stick-slip hardening :math:`\Delta f\,S(\alpha/\delta)` and its derivative.

    ``S`` is a smooth staircase: flat (a slip plateau) for the first ``1 - _RESTICK`` of
    each period, then a C¹ rise by one (the grasp re-sticks). ``slide = 0``: zero.
    """
    on = slide > 0
    if not on.any():
        zero = np.zeros(np.broadcast(alpha, slide).shape)
        return zero, zero.copy()
    sl = np.where(on, slide, 1.0)
    x = alpha / sl
    k = np.floor(x)
    t = np.clip((x - k - (1.0 - _RESTICK)) / _RESTICK, 0.0, 1.0)
    y = np.where(on, step * (k + t * t * (3.0 - 2.0 * t)), 0.0)
    dy = np.where(on, step * 6.0 * t * (1.0 - t) / (_RESTICK * sl), 0.0)
    return y, dy


def _yield0(grasp: _Grasp | _TreeConsts, alpha: Array, slide: Array, step: Array) -> Array:
    """The grasp's yield at the start of a step, ``f_y + H α + Δf S(α/δ)``, N, (P,)."""
    stair0, _ = _staircase(alpha, slide, step)
    return np.asarray(grasp.fy + grasp.h * alpha + stair0)


def _return_map(
    w: Array, slip: Array, alpha: Array, grasp: _Grasp | _TreeConsts, slide: Array,
    step: Array, yield0: Array | None = None,
) -> tuple[Array, Array, Array, Array]:
    """The grasp's radial return with yield ``f_y + H α + Δf S(α/δ)``: σ, its consistent
    tangent dσ/dw (P, 3, 3), the slip increment Δγ and its direction (P, 3).

    ``yield0``: that yield, when already computed for this step (:func:`_yield0`)."""
    sig_tr = grasp.kt[:, None] * (w - slip)
    s_tr = sig_tr - grasp.sigma0
    s_norm = np.sqrt(np.einsum("ij,ij->i", s_tr, s_tr))
    yield_ = _yield0(grasp, alpha, slide, step) if yield0 is None else yield0
    plastic = (s_norm > yield_) & ~grasp.rigid_t
    excess = np.where(plastic, s_norm - yield_, 0.0)
    dgamma = excess / (grasp.kt + grasp.h)
    slope = grasp.h.copy()
    stairs = np.flatnonzero(plastic & (slide > 0))
    if stairs.size:
        # s_norm - K_t Δγ - Y(α + Δγ) = 0, decreasing in Δγ: safeguarded Newton, on the
        # picks that slip on a staircase only
        tol = 1e-13 * max(1.0, float(s_norm.max()))
        kt, fy, h = grasp.kt[stairs], grasp.fy[stairs], grasp.h[stairs]
        al, sn, sd, sp = alpha[stairs], s_norm[stairs], slide[stairs], step[stairs]
        dg = dgamma[stairs]
        lo, hi = np.zeros_like(dg), excess[stairs] / kt
        for _ in range(_LOCAL_ITERATIONS):
            stair, dstair = _staircase(al + dg, sd, sp)
            f = sn - kt * dg - (fy + h * (al + dg) + stair)
            if np.abs(f).max() <= tol:
                break
            lo = np.where(f > 0, dg, lo)
            hi = np.where(f < 0, dg, hi)
            trial = dg + f / (kt + h + dstair)
            dg = np.where((trial > lo) & (trial < hi), trial, 0.5 * (lo + hi))
        _, dstair = _staircase(al + dg, sd, sp)
        dgamma[stairs] = dg
        slope[stairs] = h + dstair
    s_safe = np.where(s_norm > 0, s_norm, 1.0)
    nhat = s_tr / s_safe[:, None]
    sigma = sig_tr - (grasp.kt * dgamma)[:, None] * nhat
    beta = np.where(plastic, (s_norm - grasp.kt * dgamma) / s_safe, 1.0)
    gamma = np.where(plastic, slope / (grasp.kt + slope), 1.0)
    nn = nhat[:, :, None] * nhat[:, None, :]
    tangent = grasp.kt[:, None, None] * (beta[:, None, None] * (_EYE3 - nn)
                                         + gamma[:, None, None] * nn)
    return sigma, tangent, dgamma, nhat


def _axial(
    d: Array, rest: Array, k: Array, fc: Array, kf: Array, slider: Array,
) -> tuple[Array, Array, Array, Array]:
    """The tension-only stem from p to q (``d = q - p``) with its friction along itself:
    force on the fruit (P, 3), dF/dd (P, 3, 3), the friction slider after, and |d|."""
    dn = np.sqrt(np.einsum("ij,ij->i", d, d))
    taut = dn > rest
    dn_safe = np.where(dn > 0, dn, 1.0)
    ext = dn - rest
    if not (fc > 0).any():
        # no friction along the stem (the common case): the tension-only spring alone
        tension = np.where(taut, np.maximum(k * ext, 0.0), 0.0)
        t_coef = tension / dn_safe
        radial = (np.where(tension > 0, k, 0.0) - t_coef) / dn_safe**2
        ks = (t_coef[:, None, None] * _EYE3
              + radial[:, None, None] * (d[:, :, None] * d[:, None, :]))
        return t_coef[:, None] * d, ks, slider, dn
    kf_safe = np.where(kf > 0, kf, 1.0)
    f_tr = kf * (ext - slider)
    rub = taut & (fc > 0)
    sliding = rub & (np.abs(f_tr) > fc)
    fric = np.where(rub, np.clip(f_tr, -fc, fc), 0.0)
    tension = np.where(taut, np.maximum(k * ext + fric, 0.0), 0.0)
    d_tension = np.where(tension > 0, k + np.where(rub & ~sliding, kf, 0.0), 0.0)
    t_coef = tension / dn_safe
    radial = (d_tension - t_coef) / dn_safe**2
    ks = t_coef[:, None, None] * _EYE3 + radial[:, None, None] * (d[:, :, None] * d[:, None, :])
    slider_new = np.where(sliding, ext - fric / kf_safe, slider)
    return t_coef[:, None] * d, ks, slider_new, dn


def _pivot(phi: Array, kb: Array, mf: Array, kst: Array, s: Array) -> tuple[Array, Array, Array]:
    """A bending spring ``kb φ`` in parallel with a Coulomb friction moment (strength
    ``mf``, stick stiffness ``kst``, radial return): the moment m (P, 3), dm/dφ (P, 3, 3)
    and the friction's slip after."""
    tr = kst[:, None] * (phi - s)
    tn = np.sqrt(np.einsum("ij,ij->i", tr, tr))
    rubs = mf > 0
    slides = rubs & (tn > mf)
    tn_safe = np.where(tn > 0, tn, 1.0)
    nh = tr / tn_safe[:, None]
    fric = np.where(rubs[:, None], np.where(slides[:, None], mf[:, None] * nh, tr), 0.0)
    stick = np.where(rubs & ~slides, kst, 0.0)
    slid = np.where(slides, kst * mf / tn_safe, 0.0)
    dm = ((kb + stick + slid)[:, None, None] * _EYE3
          - slid[:, None, None] * (nh[:, :, None] * nh[:, None, :]))
    kst_safe = np.where(kst > 0, kst, 1.0)
    s_new = np.where(slides[:, None], phi - fric / kst_safe[:, None], s)
    return kb[:, None] * phi + fric, dm, s_new


@dataclass
class _TreeState:
    """What the real-tree terms carry from step to step: the sliders (internal)."""

    slider: Array      # friction along the stem, (P,)
    node_slip: Array   # the node friction's slip, (P, 3)
    cavity_slip: Array  # the cavity friction's slip, (P, 3)


def _skew(v: Array) -> Array:
    """``[v]x`` of rows ``(..., 3)`` in two numpy calls (cheaper than frames.skew here)."""
    out = np.zeros((*v.shape[:-1], 9))
    out[..., [7, 2, 3]] = v
    out[..., [5, 6, 1]] = -v
    return out.reshape(*v.shape[:-1], 3, 3)


@dataclass(frozen=True)
class _TreeConsts:
    """Everything the 9-unknown residual needs that does not change during a pull, one
    row per pick, computed once per batch (internal); :meth:`take` selects rows."""

    tree_w: Array
    rest: Array
    k: Array
    fc: Array
    kf: Array
    b0: Array            # attach offset at rest
    e0: Array            # stem direction at rest
    skew_e0: Array
    kb: Array            # K_b, rigid rows the identity
    branch_rigid: NDArray[np.bool_]
    pivot_kb: Array      # (P, 2): node, cavity bending
    pivot_mf: Array      # (P, 2): node, cavity friction
    pivot_kst: Array     # (P, 2): stick stiffness
    slide: Array
    step: Array
    kt: Array
    kr: Array
    fy: Array
    h: Array
    sigma0: Array
    rigid_t: NDArray[np.bool_]
    rigid_r: NDArray[np.bool_]
    fruit_mass: Array
    b0_e0: Array         # (P, 2, 3): b0 and e0, rotated together

    @classmethod
    def of(cls, plant: PlantBatch, grasp: _Grasp) -> _TreeConsts:
        t = plant.tree
        assert t is not None
        return cls(
            tree_w=plant.tree_w, rest=plant.stem_rest_m, k=plant.stem_stiffness,
            fc=plant.stem_friction, kf=plant.stem_friction_stiffness, b0=plant.attach_offset_w,
            e0=t.stem_dir0_w, skew_e0=_skew(t.stem_dir0_w), kb=t.branch_matrix_safe,
            branch_rigid=t.branch_rigid,
            pivot_kb=np.stack([t.node_bending, t.cavity_bending], axis=1),
            pivot_mf=np.stack([t.node_friction, t.cavity_friction], axis=1),
            pivot_kst=np.stack([t.pivot_stick, t.pivot_stick], axis=1),
            slide=t.stick_slip_slide, step=t.stick_slip_step, kt=grasp.kt, kr=grasp.kr,
            fy=grasp.fy, h=grasp.h, sigma0=grasp.sigma0, rigid_t=grasp.rigid_t,
            rigid_r=grasp.rigid_r, fruit_mass=plant.fruit_mass_kg,
            b0_e0=np.stack([plant.attach_offset_w, t.stem_dir0_w], axis=1))

    def take(self, rows: NDArray[np.intp]) -> _TreeConsts:
        """These constants for `rows` only."""
        return _TreeConsts(**{f: getattr(self, f)[rows] for f in self.__dataclass_fields__})

    @property
    def grasp(self) -> _Grasp:
        return _Grasp(kt=self.kt, kr=self.kr, fy=self.fy, h=self.h, sigma0=self.sigma0,
                      rigid_t=self.rigid_t, rigid_r=self.rigid_r)


def _residual_tree(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    plant: PlantBatch, grasp: _Grasp, state: _TreeState,
) -> tuple[Array, Array, dict[str, Array]]:
    r"""Equilibrium residual (P, 9) and Jacobian (P, 9, 9) in (w, θ, q) with the real-tree
    terms, and the pieces for the commit.

    With ``e = (q - p)/|q - p|`` and the cavity's rest direction carried by the fruit
    ``a = exp([θ]x) e0``, the pivots see :math:`φ_n = e_0 \times e` and
    :math:`φ_c = a \times e`; their moments on the stem are :math:`-P m_n`, :math:`-P m_c`
    (``P = I - e e^T``: a pivot carries no torsion), so the stem, massless, loads the fruit
    with :math:`F = F_\text{axial} - e \times (m_n + m_c)/L` at p (lever
    :math:`L = \max(|q - p|, l_s)`; the moments fade out as |q - p| falls from l_s to
    l_s/2) and the moment :math:`P m_c`; the branch holds the node, :math:`K_b (r_O - q) = F`.
    """
    return _tree_eval(w, th, q, anchor, acc, slip, alpha, _TreeConsts.of(plant, grasp), state)


def _tree_eval(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    c: _TreeConsts, state: _TreeState, yield0: Array | None = None,
) -> tuple[Array, Array, dict[str, Array]]:
    """:func:`_residual_tree` on constants prepared once (:class:`_TreeConsts`); ``yield0``
    the grasp's yield at the step's start when already known (:func:`_yield0`)."""
    n = w.shape[0]
    # exp([θ]x) of b0 and e0 with one set of coefficients, and J_l(θ)
    phi2 = np.einsum("ij,ij->i", th, th)
    small = phi2 < 1e-6
    ps = np.sqrt(np.where(small, 1.0, phi2))
    p2 = ps * ps
    sin_ps, cos_ps = np.sin(ps), np.cos(ps)
    ca = np.where(small, 1 - phi2 / 6 + phi2 * phi2 / 120, sin_ps / ps)
    cb = np.where(small, 0.5 - phi2 / 24 + phi2 * phi2 / 720, (1 - cos_ps) / p2)
    cc = np.where(small, 1 / 6 - phi2 / 120 + phi2 * phi2 / 5040, (ps - sin_ps) / (p2 * ps))
    v2 = c.b0_e0                                              # (n, 2, 3)
    th2 = th[:, None, :]
    txv = _cross(th2, v2)
    both = v2 + ca[:, None, None] * txv + cb[:, None, None] * _cross(th2, txv)
    b, a = both[:, 0], both[:, 1]
    kth = _skew(th)
    jl = _EYE3 + cb[:, None, None] * kth + cc[:, None, None] * (kth @ kth)
    p = anchor + w + b
    d = q - p
    force_a, ks, slider_new, dn = _axial(d, c.rest, c.k, c.fc, c.kf, state.slider)
    dn_safe = np.where(dn > 0, dn, 1.0)
    e = d / dn_safe[:, None]
    ee = e[:, :, None] * e[:, None, :]
    proj = _EYE3 - ee
    # both pivots in one call: rows (node, cavity) per pick
    phis = _cross(np.stack([c.e0, a], axis=1), e[:, None, :])
    mm, aa, slips = _pivot(phis.reshape(2 * n, 3), c.pivot_kb.reshape(-1),
                           c.pivot_mf.reshape(-1), c.pivot_kst.reshape(-1),
                           np.stack([state.node_slip, state.cavity_slip], axis=1).reshape(-1, 3))
    mm, aa, slips = mm.reshape(n, 2, 3), aa.reshape(n, 2, 3, 3), slips.reshape(n, 2, 3)
    # The pivots fade out as the fruit is pushed towards the node (|d| from l_s to l_s/2),
    # where the stem's direction, and with it the moments, would be undefined.
    rest = c.rest
    u = np.clip(2.0 * dn / rest - 1.0, 0.0, 1.0)
    fade = u * u * (3.0 - 2.0 * u)
    dfade = 6.0 * u * (1.0 - u) * 2.0 / rest
    raw = mm[:, 0] + mm[:, 1]
    raw_c = mm[:, 1]
    m_c = fade[:, None] * raw_c
    m = fade[:, None] * mm[:, 0] + m_c
    a_n, a_c = fade[:, None, None] * aa[:, 0], fade[:, None, None] * aa[:, 1]
    sk = _skew(np.stack([e, a, m, b], axis=1))
    se, sa, sm, sb = sk[:, 0], sk[:, 1], sk[:, 2], sk[:, 3]
    exm = _cross(e, m)
    inv = 1.0 / dn_safe
    # the moments' lever: the stem's length, at least its rest length (a slack stem is
    # bowed, not shorter, and the fruit pushed towards the node must not see 1/|d| blow up)
    taut = dn > rest
    inv_l = np.where(taut, inv, 1.0 / rest)
    force = force_a - exm * inv_l[:, None]
    ac_sa = a_c @ sa
    g = (ks + (sm - se @ (a_n @ c.skew_e0 + ac_sa)) @ proj * (inv * inv_l)[:, None, None]
         + np.where(taut, inv_l * inv_l, 0.0)[:, None, None] * (exm[:, :, None] * e[:, None, :]))
    g = g - (_cross(e, raw) * (inv_l * dfade)[:, None])[:, :, None] * e[:, None, :]
    ac_se = a_c @ se
    ga = se @ ac_se * inv_l[:, None, None]
    em = np.einsum("ij,ij->i", e, m_c)
    moment = m_c - em[:, None] * e
    dmd = ((proj @ ac_sa - em[:, None, None] * _EYE3 - e[:, :, None] * m_c[:, None, :])
           @ proj) * inv[:, None, None]
    raw_proj = raw_c - np.einsum("ij,ij->i", e, raw_c)[:, None] * e
    dmd = dmd + (raw_proj * dfade[:, None])[:, :, None] * e[:, None, :]
    dma = -proj @ ac_se
    sigma, tangent, dgamma, nhat = _return_map(w, slip, alpha, c, c.slide, c.step, yield0)
    db = -sb @ jl
    da = -sa @ jl
    df_dth = -g @ db + ga @ da
    dm_dth = -dmd @ db + dma @ da
    sbg = sb @ g
    r = np.empty((n, 9))
    r[:, :3] = force - sigma + c.fruit_mass[:, None] * (GRAVITY_W - acc)
    r[:, 3:6] = _cross(b, force) + moment - c.kr[:, None] * th
    r[:, 6:] = np.einsum("nij,nj->ni", c.kb, c.tree_w - q) - force
    jac = np.empty((n, 9, 9))
    jac[:, :3, :3] = -g - tangent
    jac[:, :3, 3:6] = df_dth
    jac[:, :3, 6:] = g
    jac[:, 3:6, :3] = -sbg - dmd
    jac[:, 3:6, 3:6] = -_skew(force) @ db + sb @ df_dth + dm_dth - c.kr[:, None, None] * _EYE3
    jac[:, 3:6, 6:] = sbg + dmd
    jac[:, 6:, :3] = g
    jac[:, 6:, 3:6] = -df_dth
    jac[:, 6:, 6:] = -c.kb - g
    if c.rigid_t.any():
        rt = c.rigid_t
        r[rt, :3] = w[rt]
        jac[rt, :3, :] = 0.0
        jac[rt, :3, :3] = _EYE3
    if c.rigid_r.any():
        rr = c.rigid_r
        r[rr, 3:6] = th[rr]
        jac[rr, 3:6, :] = 0.0
        jac[rr, 3:6, 3:6] = _EYE3
    if c.branch_rigid.any():
        rb = c.branch_rigid
        r[rb, 6:] = q[rb] - c.tree_w[rb]
        jac[rb, 6:, :] = 0.0
        jac[rb, 6:, 6:] = _EYE3
    pieces = {"force": force, "p": p, "dgamma": dgamma, "nhat": nhat, "slider": slider_new,
              "node_slip": slips[:, 0], "cavity_slip": slips[:, 1], "moment": moment}
    return r, jac, pieces


def grasp_mass_load(plant: PlantBatch, acc_w: Array) -> Array:
    """Weight plus d'Alembert load on the fruit, m_f (g - a), N, shape (P, 3)."""
    return np.asarray(plant.fruit_mass_kg[:, None] * (GRAVITY_W - acc_w))


def _solve_step(
    w: Array, th: Array, active: NDArray[np.bool_], anchor: Array, acc: Array, slip: Array,
    alpha: Array, plant: PlantBatch, grasp: _Grasp, k_eff: Array, slider: Array,
) -> tuple[int, Array, Array, Array, Array, Array, Array, Array]:
    """Newton on the 6-unknown equilibrium of one step, `w` and `th` updated in place (all
    picks evaluated, the unconverged active ones updated): iterations, then the pieces of
    the last evaluation and the largest force and moment residuals per pick."""
    todo = active.copy()
    it = 0
    while True:
        r, jac, force, p, dgamma, nhat, _, slider_new = _residual(
            w, th, anchor, acc, slip, alpha, plant, grasp, k_eff, slider)
        res_f = np.abs(r[:, :3]).max(axis=1)
        res_m = np.abs(r[:, 3:6]).max(axis=1)
        todo &= ~((res_f <= _TOL_FORCE) & (res_m <= _TOL_MOMENT))
        if not todo.any() or it >= _MAX_NEWTON:
            break
        delta = -np.linalg.solve(jac[todo], r[todo][:, :, None])[:, :, 0]
        nw = np.linalg.norm(delta[:, :3], axis=1)
        nt = np.linalg.norm(delta[:, 3:6], axis=1)
        scale = np.minimum(1.0, np.minimum(_MAX_STEP_W / np.maximum(nw, 1e-300),
                                           _MAX_STEP_TH / np.maximum(nt, 1e-300)))
        delta *= scale[:, None]
        w[todo] += delta[:, :3]
        th[todo] += delta[:, 3:6]
        it += 1
    return it, force, p, dgamma, nhat, slider_new, res_f, res_m


def _solve_tree_step(
    x: Array, rows: NDArray[np.intp], anchor: Array, acc: Array, slip: Array, alpha: Array,
    consts: _TreeConsts, state: _TreeState, last: dict[str, Array],
) -> tuple[int, Array, Array]:
    """Newton on the 9-unknown equilibrium of one step for the picks `rows`.

    ``consts`` are those of `rows` (``_TreeConsts.take(rows)``); ``x`` (P, 9) holds
    (w, θ, q), the predicted state, and is updated in place for `rows`;
    ``last`` holds full-size arrays of the pieces of each pick's last evaluation (those of
    `rows` are replaced). Only the picks still unconverged are evaluated (the equilibria
    of different picks are independent). Steps are capped in size; after ``_UNDAMPED``
    iterations they are halved: the frictions' stick-slide switches and the stem's slack
    end can make full steps cycle about a kink, and half steps break the cycle.

    Returns
    -------
    iterations : int
        Newton updates, at most ``_MAX_NEWTON``.
    res_f, res_m : ndarray, shape (P,)
        The largest force (grasp, stem and branch) and moment residuals, N and N m
        (``last["res_f"]``, ``last["res_m"]``; rows not in `rows` keep theirs).
    """
    sel = rows
    c = consts
    st = _TreeState(slider=state.slider[sel], node_slip=state.node_slip[sel],
                    cavity_slip=state.cavity_slip[sel])
    an, ac, sl, al = anchor[sel], acc[sel], slip[sel], alpha[sel]
    y0 = _yield0(c, al, c.slide, c.step)     # the slip history is fixed within a step
    xs = x[sel]
    best_merit = np.full(x.shape[0], np.inf)
    best_x = x.copy()
    best_res = np.zeros((x.shape[0], 2))
    prev_merit = np.full(x.shape[0], np.inf)
    it = 0
    while True:
        r, jac, pieces = _tree_eval(xs[:, :3], xs[:, 3:6], xs[:, 6:], an, ac, sl, al, c, st,
                                    y0)
        for key, value in pieces.items():
            last[key][sel] = value
        res_f = np.maximum(np.abs(r[:, :3]).max(axis=1), np.abs(r[:, 6:]).max(axis=1))
        res_m = np.abs(r[:, 3:6]).max(axis=1)
        last["res_f"][sel] = res_f
        last["res_m"][sel] = res_m
        todo = ~((res_f <= _TOL_FORCE) & (res_m <= _TOL_MOMENT))
        x[sel] = xs
        merit = np.maximum(res_f / _TOL_FORCE, res_m / _TOL_MOMENT)
        better = merit < best_merit[sel]
        best_merit[sel[better]] = merit[better]
        best_x[sel[better]] = xs[better]
        best_res[sel[better], 0] = res_f[better]
        best_res[sel[better], 1] = res_m[better]
        if not todo.any() or it >= _MAX_NEWTON:
            break
        delta = -np.linalg.solve(jac[todo], r[todo][:, :, None])[:, :, 0]
        nw = np.linalg.norm(delta[:, :3], axis=1)
        nt = np.linalg.norm(delta[:, 3:6], axis=1)
        nq = np.linalg.norm(delta[:, 6:], axis=1)
        scale = np.minimum(np.minimum(1.0, np.minimum(_MAX_STEP_W / np.maximum(nw, 1e-300),
                                                      _MAX_STEP_TH / np.maximum(nt, 1e-300))),
                           _MAX_STEP_W / np.maximum(nq, 1e-300))
        if it >= _UNDAMPED:
            # half steps, unless the last one made good progress (then the cycle is
            # broken and the full Newton step converges quadratically again)
            progress = merit[todo] < _GOOD_PROGRESS * prev_merit[sel[todo]]
            scale = scale * np.where(progress, 1.0, 0.5)
        prev_merit[sel] = merit
        if not todo.all():
            # carry on with the unconverged picks only
            keep = np.flatnonzero(todo)
            sel = sel[keep]
            c = c.take(keep)
            st = _TreeState(slider=st.slider[keep], node_slip=st.node_slip[keep],
                            cavity_slip=st.cavity_slip[keep])
            an, ac, sl, al, xs = an[keep], ac[keep], sl[keep], al[keep], xs[keep]
            y0 = y0[keep]
        xs = xs + scale[:, None] * delta
        it += 1
    if todo.any():
        # unconverged within the cap (cycling about a kink): keep the best state seen
        worse = np.flatnonzero(todo)
        worse = worse[merit[worse] > best_merit[sel[worse]]]
        if worse.size:
            back = sel[worse]
            x[back] = best_x[back]
            _, _, pieces = _tree_eval(
                x[back, :3], x[back, 3:6], x[back, 6:], anchor[back], acc[back], slip[back],
                alpha[back], consts.take(np.flatnonzero(np.isin(rows, back))),
                _TreeState(slider=state.slider[back], node_slip=state.node_slip[back],
                           cavity_slip=state.cavity_slip[back]))
            for key, value in pieces.items():
                last[key][back] = value
            last["res_f"][back] = best_res[back, 0]
            last["res_m"][back] = best_res[back, 1]
    return it, last["res_f"], last["res_m"]


def simulate_batch(
    plant: PlantBatch,
    profile: PullProfile,
    *,
    dt_s: float,
    threshold_n: float,
    pull_distance_m: float,
    post_threshold_s: Array,
    on_finished: Callable[[int], None] | None = None,
) -> tuple[Trace, NDArray[np.int64], NDArray[np.int64]]:
    """Solve the fruit's equilibrium at every sample until each pick's recording ends.

    A pick's recording ends at the first sample at least ``post_threshold_s`` after its
    tared force first reached ``threshold_n`` (noise-free: stem force minus the distal
    body's mass × acceleration), or at the last sample before the hand has moved
    ``pull_distance_m``, whichever is first.

    Parameters
    ----------
    plant : PlantBatch
    profile : PullProfile
    dt_s : float
        Sample period, s (samples at ``i * dt_s``).
    threshold_n : float
        Tension threshold, N.
    pull_distance_m : float
        The pull's length, m.
    post_threshold_s : ndarray, shape (P,)
        How long to record past the threshold, s.
    on_finished : callable, optional
        Called with the number of picks whose recording just ended, once per step.

    Returns
    -------
    trace : Trace
        The state at every step (steps past a pick's end hold its last state).
    n_samples : ndarray of int, shape (P,)
        Samples in each pick's recording.
    threshold_index : ndarray of int, shape (P,)
        The first sample whose tared |F| reaches the threshold, or -1 if the pull ended
        first (the pick does not reach it within ``pull_distance_m``).
    """
    n = plant.n
    rigid_t = np.isinf(plant.grasp_stiffness)
    rigid_r = np.isinf(plant.grasp_rot_stiffness)
    grasp = _Grasp(
        kt=np.where(rigid_t, 1.0, plant.grasp_stiffness),
        kr=np.where(rigid_r, 1.0, plant.grasp_rot_stiffness),
        fy=np.where(rigid_t, np.inf, plant.slip_threshold),
        h=plant.slip_hardening.astype(float),
        sigma0=plant.settled_load_w,
        rigid_t=rigid_t,
        rigid_r=rigid_r,
    )
    k_eff = plant.series_stiffness
    total_mass = plant.fruit_mass_kg + plant.gripper_mass_kg
    t_end = profile.time_at(pull_distance_m)
    w = plant.settled_deflection_w.copy()
    th = np.zeros((n, 3))
    slip = np.zeros((n, 3))
    alpha = np.zeros(n)
    slider = np.zeros(n)
    general = plant.general
    tree_state = _TreeState(slider=slider, node_slip=np.zeros((n, 3)),
                            cavity_slip=np.zeros((n, 3)))
    q = plant.tree_w.copy()
    q_prev = rec_q = q.copy()
    if general:
        consts = _TreeConsts.of(plant, grasp)
        rows_consts = (np.arange(n), consts)
        last: dict[str, Array] = {
            key: np.zeros((n, 3)) for key in ("force", "p", "nhat", "node_slip",
                                              "cavity_slip", "moment")}
        last.update({key: np.zeros(n) for key in ("dgamma", "slider", "res_f", "res_m")})
    active = np.ones(n, dtype=bool)
    n_samples = np.zeros(n, dtype=np.int64)
    thr_index = np.full(n, -1, dtype=np.int64)
    thr_time = np.full(n, np.inf)
    rec: dict[str, list[Array]] = {k: [] for k in
                                   ("fruit", "attach", "force", "rot", "slip", "defl", "res",
                                    "node", "moment")}
    iters: list[int] = []
    w_prev, th_prev = w.copy(), th.copy()
    rec_w, rec_th = w.copy(), th.copy()
    t_stop = np.full(n, np.inf)  # a finished pick stays where its recording ended
    step = 0
    while active.any():
        t = step * dt_s
        s, _, acc_s = profile.along(np.minimum(t, t_stop))
        anchor = plant.anchor0_w + s[:, None] * profile.direction_w
        acc = acc_s[:, None] * profile.direction_w
        if step >= 2:
            # Predictor: extrapolate the last two solutions (the hand moves smoothly).
            w = np.where(active[:, None], 2 * w - w_prev, w)
            th = np.where(active[:, None], 2 * th - th_prev, th)
            if general:
                q = np.where(active[:, None], 2 * q - q_prev, q)
        if general:
            x = np.concatenate([w, th, q], axis=1)
            rows = np.flatnonzero(active)
            if rows.size != rows_consts[0].size:   # picks only ever finish
                rows_consts = (rows, consts.take(rows))
            it, res_f, res_m = _solve_tree_step(x, rows, anchor, acc, slip, alpha,
                                                rows_consts[1], tree_state, last)
            w, th, q = x[:, :3].copy(), x[:, 3:6].copy(), x[:, 6:].copy()
            pieces = last
            # copies: `last` is refilled in place at every step
            force, p = last["force"].copy(), last["p"].copy()
            dgamma, nhat, slider_new = last["dgamma"], last["nhat"], last["slider"]
        else:
            it, force, p, dgamma, nhat, slider_new, res_f, res_m = _solve_step(
                w, th, active, anchor, acc, slip, alpha, plant, grasp, k_eff, slider)
        iters.append(it)
        w_prev, th_prev = rec_w, rec_th
        rec_w, rec_th = w.copy(), th.copy()
        # Commit the slip of this step.
        dgamma = np.where(active, dgamma, 0.0)
        slip = slip + dgamma[:, None] * nhat
        alpha = alpha + dgamma
        slider = np.where(active, slider_new, slider)
        if general:
            q_prev, rec_q = rec_q, q.copy()
            tree_state = _TreeState(
                slider=slider,
                node_slip=np.where(active[:, None], pieces["node_slip"], tree_state.node_slip),
                cavity_slip=np.where(active[:, None], pieces["cavity_slip"],
                                     tree_state.cavity_slip))
            rec["node"].append(rec_q)
            rec["moment"].append(pieces["moment"].copy())
        rec["fruit"].append(anchor + w)
        rec["attach"].append(p)
        rec["force"].append(force)
        rec["rot"].append(rec_th)
        rec["slip"].append(slip)
        rec["defl"].append(rec_w)
        rec["res"].append(np.maximum(res_f, res_m))
        # Threshold and end of recording.
        tared = force - total_mass[:, None] * acc
        reached = np.sqrt(np.einsum("ij,ij->i", tared, tared)) >= threshold_n
        new = active & reached & (thr_index < 0)
        thr_index[new] = step
        thr_time[new] = t
        next_t = (step + 1) * dt_s
        done = active & ((t >= thr_time + post_threshold_s) | (next_t > t_end))
        n_samples[done] = step + 1
        t_stop[done] = t
        active &= ~done
        if on_finished is not None:
            on_finished(int(done.sum()))
        step += 1

    def stack(key: str) -> Array:
        return np.stack(rec[key], axis=1)

    trace = Trace(
        fruit_w=stack("fruit"),
        attach_w=stack("attach"),
        stem_force_w=stack("force"),
        rotation_w=stack("rot"),
        slip_w=stack("slip"),
        deflection_w=stack("defl"),
        residual=stack("res"),
        iterations=np.asarray(iters, dtype=np.int64),
        node_w=stack("node") if general else None,
        stem_moment_w=stack("moment") if general else None,
    )
    return trace, n_samples, thr_index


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
