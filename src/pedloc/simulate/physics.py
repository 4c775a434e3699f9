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

Array = NDArray[np.float64]

#: Standard gravity in {W} (z up), m/s².
GRAVITY_W: Array = np.array([0.0, 0.0, -9.80665])

_EYE3 = np.eye(3)
#: Newton's tolerances on the force (N) and moment (N m) residuals.
_TOL_FORCE = 1e-9
_TOL_MOMENT = 1e-11
_MAX_NEWTON = 40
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
    """

    fruit_w: Array
    attach_w: Array
    stem_force_w: Array
    rotation_w: Array
    slip_w: Array
    deflection_w: Array
    residual: Array
    iterations: NDArray[np.int64]


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of (P, 3) arrays (cheaper than np.cross for small P)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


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


def grasp_mass_load(plant: PlantBatch, acc_w: Array) -> Array:
    """Weight plus d'Alembert load on the fruit, m_f (g - a), N, shape (P, 3)."""
    return np.asarray(plant.fruit_mass_kg[:, None] * (GRAVITY_W - acc_w))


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
    active = np.ones(n, dtype=bool)
    n_samples = np.zeros(n, dtype=np.int64)
    thr_index = np.full(n, -1, dtype=np.int64)
    thr_time = np.full(n, np.inf)
    rec: dict[str, list[Array]] = {k: [] for k in
                                   ("fruit", "attach", "force", "rot", "slip", "defl", "res")}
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
        todo = active.copy()
        it = 0
        while True:
            r, jac, force, p, dgamma, nhat, b, slider_new = _residual(
                w, th, anchor, acc, slip, alpha, plant, grasp, k_eff, slider)
            res_f = np.abs(r[:, :3]).max(axis=1)
            res_m = np.abs(r[:, 3:]).max(axis=1)
            todo &= ~((res_f <= _TOL_FORCE) & (res_m <= _TOL_MOMENT))
            if not todo.any() or it >= _MAX_NEWTON:
                break
            delta = -np.linalg.solve(jac[todo], r[todo][:, :, None])[:, :, 0]
            nw = np.linalg.norm(delta[:, :3], axis=1)
            nt = np.linalg.norm(delta[:, 3:], axis=1)
            scale = np.minimum(1.0, np.minimum(_MAX_STEP_W / np.maximum(nw, 1e-300),
                                               _MAX_STEP_TH / np.maximum(nt, 1e-300)))
            delta *= scale[:, None]
            w[todo] += delta[:, :3]
            th[todo] += delta[:, 3:]
            it += 1
        iters.append(it)
        w_prev, th_prev = rec_w, rec_th
        rec_w, rec_th = w.copy(), th.copy()
        # Commit the slip of this step.
        dgamma = np.where(active, dgamma, 0.0)
        slip = slip + dgamma[:, None] * nhat
        alpha = alpha + dgamma
        slider = np.where(active, slider_new, slider)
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
