"""The equilibrium solved sample by sample: Newton's method with the exact Jacobian,
vectorised across picks, warm-started from the previous sample.

:func:`simulate_batch` steps a batch of picks through their pulls. Without the real-tree
terms the unknowns are the grasp's deflection and the fruit's rotation (six per pick,
:func:`residual`: the stem and branch in series, the grasp's return map inline); with
them, the node too (nine per pick, :func:`~pedloc.simulate.tree_float._tree_eval`). The
mechanics are described in :mod:`~pedloc.simulate.physics`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from ..frames import skew
from .grasp import Grasp, grasp_yield_at_start
from .physics import (
    _EYE3,
    PlantBatch,
    PullProfile,
    Trace,
    _cross,
    grasp_mass_load,
    pin_rows,
    rotate,
)
from .tree import TreeConsts, TreeState
from .tree_float import _tree_eval

__all__ = ["residual", "simulate_batch"]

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
#: The same for the real-tree unknowns (w, θ, q).
_STEP_CAPS = np.array([_MAX_STEP_W, _MAX_STEP_TH, _MAX_STEP_W])


def residual(
    w: Array, th: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    plant: PlantBatch, grasp: Grasp, k_eff: Array, slider: Array | None = None,
) -> tuple[Array, Array, Array, Array, Array, Array, Array, Array]:
    """Equilibrium residual (P, 6), Jacobian (P, 6, 6) and the pieces for the commit
    (the last: the friction slider's position e_s after this state, (P,))."""
    n = w.shape[0]
    b, jl = rotate(th, plant.attach_offset_w)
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
    pin_rows(r, jac, grasp.rigid_t, slice(0, 3), w)
    pin_rows(r, jac, grasp.rigid_r, slice(3, 6), th)
    return r, jac, force, p, dgamma, nhat, b, slider_new


def _solve_step(
    w: Array, th: Array, active: NDArray[np.bool_], anchor: Array, acc: Array, slip: Array,
    alpha: Array, plant: PlantBatch, grasp: Grasp, k_eff: Array, slider: Array,
) -> tuple[int, Array, Array, Array, Array, Array, Array, Array]:
    """Newton on the 6-unknown equilibrium of one step, `w` and `th` updated in place (all
    picks evaluated, the unconverged active ones updated): iterations, then the pieces of
    the last evaluation and the largest force and moment residuals per pick."""
    todo = active.copy()
    it = 0
    while True:
        r, jac, force, p, dgamma, nhat, _, slider_new = residual(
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
    consts: TreeConsts, state: TreeState, last: dict[str, Array],
) -> tuple[int, Array, Array]:
    """Newton on the 9-unknown equilibrium of one step for the picks `rows`.

    ``consts`` are those of `rows` (``TreeConsts.take(rows)``); ``x`` (P, 9) holds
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
    st = TreeState(slider=state.slider[sel], node_slip=state.node_slip[sel],
                   cavity_slip=state.cavity_slip[sel])
    an, ac, sl, al = anchor[sel], acc[sel], slip[sel], alpha[sel]
    y0 = grasp_yield_at_start(c, al, c.slide, c.step)  # slip history is fixed within a step
    xs = x[sel]
    best_merit = np.full(x.shape[0], np.inf)
    best_x = x.copy()
    best_res = np.zeros((x.shape[0], 2))
    prev_merit = np.full(x.shape[0], np.inf)
    it = 0
    while True:
        r, jac, pieces = _tree_eval(xs[:, :3], xs[:, 3:6], xs[:, 6:], an, ac, sl, al, c, st,
                                    y0)
        res_f = np.maximum(np.abs(r[:, :3]).max(axis=1), np.abs(r[:, 6:]).max(axis=1))
        res_m = np.abs(r[:, 3:6]).max(axis=1)
        todo = ~((res_f <= _TOL_FORCE) & (res_m <= _TOL_MOMENT))
        merit = np.maximum(res_f / _TOL_FORCE, res_m / _TOL_MOMENT)
        better = merit < best_merit[sel]
        if better.any():
            best_merit[sel[better]] = merit[better]
            best_x[sel[better]] = xs[better]
            best_res[sel[better], 0] = res_f[better]
            best_res[sel[better], 1] = res_m[better]
        stop = not todo.any() or it >= _MAX_NEWTON
        if stop or not todo.all():
            # the picks evaluated for the last time: their state and pieces
            fin = slice(None) if stop else ~todo
            out = sel[fin]
            for key, value in pieces.items():
                last[key][out] = value[fin]
            last["res_f"][out] = res_f[fin]
            last["res_m"][out] = res_m[fin]
            x[out] = xs[fin]
        if stop:
            break
        delta = -np.linalg.solve(jac[todo], r[todo][:, :, None])[:, :, 0]
        d3 = delta.reshape(-1, 3, 3)         # the steps in w, θ and q
        norms = np.sqrt(np.einsum("ijk,ijk->ij", d3, d3))
        scale = np.minimum(1.0, (_STEP_CAPS / np.maximum(norms, 1e-300)).min(axis=1))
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
            st = TreeState(slider=st.slider[keep], node_slip=st.node_slip[keep],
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
                TreeState(slider=state.slider[back], node_slip=state.node_slip[back],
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
    grasp = Grasp(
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
    tree_state = TreeState(slider=slider, node_slip=np.zeros((n, 3)),
                           cavity_slip=np.zeros((n, 3)))
    q = plant.tree_w.copy()
    q_prev = rec_q = q.copy()
    if general:
        consts = TreeConsts.of(plant, grasp)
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
            tree_state = TreeState(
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
