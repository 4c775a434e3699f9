r"""The real-tree equilibrium of :mod:`~pedloc.simulate.tree` for a few picks, in plain
floats, and :func:`_tree_eval`, the evaluation the Newton loop calls.

Half of the real-tree Newton iterations are on one or two picks (the last ones of a step
still converging); on arrays that small numpy's per-call cost is nearly the whole cost.
:func:`tree_eval_rows` computes the same residual, exact Jacobian and commit pieces as
:func:`~pedloc.simulate.tree.tree_eval_arrays`, pick by pick, with 3-vectors and 3x3
matrices as tuples of Python floats (matrices row-major, nine entries); the two agree to
rounding (a test compares them).
"""

from __future__ import annotations

import math

import numpy as np

from .._typing import Array
from .grasp import _LOCAL_ITERATIONS, _RESTICK, grasp_yield_at_start
from .physics import GRAVITY_W
from .tree import TreeConsts, TreeState, tree_eval_arrays

__all__ = ["tree_eval_rows"]

V = tuple[float, float, float]
M = tuple[float, float, float, float, float, float, float, float, float]

_I: M = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
_G = tuple(float(v) for v in GRAVITY_W)


def _v(a: Array) -> V:
    x, y, z = a.tolist()
    return (x, y, z)


def _dot(a: V, b: V) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: V, b: V) -> V:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _skew(v: V) -> M:
    return (0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)


def _mm(a: M, b: M) -> M:
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def _mv(a: M, v: V) -> V:
    return (a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
            a[6] * v[0] + a[7] * v[1] + a[8] * v[2])


def _outer(a: V, b: V) -> M:
    return (a[0] * b[0], a[0] * b[1], a[0] * b[2], a[1] * b[0], a[1] * b[1], a[1] * b[2],
            a[2] * b[0], a[2] * b[1], a[2] * b[2])


def _lin(*terms: tuple[float, M]) -> M:
    """Σ s_k A_k (two to four terms)."""
    if len(terms) == 2:
        (s, a), (t, b) = terms
        return tuple([s * x + t * y for x, y in zip(a, b, strict=True)])  # type: ignore[return-value]
    if len(terms) == 3:
        (s, a), (t, b), (u, c) = terms
        return tuple([s * x + t * y + u * z  # type: ignore[return-value]
                      for x, y, z in zip(a, b, c, strict=True)])
    (s, a), (t, b), (u, c), (v, d) = terms
    return tuple([s * x + t * y + u * z + v * o  # type: ignore[return-value]
                  for x, y, z, o in zip(a, b, c, d, strict=True)])


def _neg(a: M) -> M:
    return tuple([-x for x in a])  # type: ignore[return-value]


def _add(a: M, b: M) -> M:
    return tuple([x + y for x, y in zip(a, b, strict=True)])  # type: ignore[return-value]


def _sub(a: M, b: M) -> M:
    return tuple([x - y for x, y in zip(a, b, strict=True)])  # type: ignore[return-value]


def _scale(s: float, a: M) -> M:
    return tuple([s * x for x in a])  # type: ignore[return-value]


def _staircase(alpha: float, slide: float, step: float) -> tuple[float, float]:
    """:func:`~pedloc.simulate.grasp._staircase` of one pick."""
    if not slide > 0:
        return 0.0, 0.0
    x = alpha / slide
    k = math.floor(x)
    t = min(max((x - k - (1.0 - _RESTICK)) / _RESTICK, 0.0), 1.0)
    return step * (k + t * t * (3.0 - 2.0 * t)), step * 6.0 * t * (1.0 - t) / (_RESTICK * slide)


def _pivot(phi: V, kb: float, mf: float, kst: float, s: V) -> tuple[V, M, V]:
    """:func:`~pedloc.simulate.tree._pivot` of one pick: m, dm/dφ, the slip after."""
    tr = (kst * (phi[0] - s[0]), kst * (phi[1] - s[1]), kst * (phi[2] - s[2]))
    tn = math.sqrt(_dot(tr, tr))
    if not mf > 0:
        return (kb * phi[0], kb * phi[1], kb * phi[2]), _scale(kb, _I), s
    if not tn > mf:
        m = (kb * phi[0] + tr[0], kb * phi[1] + tr[1], kb * phi[2] + tr[2])
        return m, _scale(kb + kst, _I), s
    nh = (tr[0] / tn, tr[1] / tn, tr[2] / tn)
    fric = (mf * nh[0], mf * nh[1], mf * nh[2])
    slid = kst * mf / tn
    dm = _lin((kb + slid, _I), (-slid, _outer(nh, nh)))
    kst_safe = kst if kst > 0 else 1.0
    s_new = (phi[0] - fric[0] / kst_safe, phi[1] - fric[1] / kst_safe,
             phi[2] - fric[2] / kst_safe)
    return (kb * phi[0] + fric[0], kb * phi[1] + fric[1], kb * phi[2] + fric[2]), dm, s_new


def _return_map(
    w: V, slip: V, alpha: float, kt: float, fy: float, h: float, sigma0: V, rigid: bool,
    slide: float, step: float, yield0: float,
) -> tuple[V, M, float, V]:
    """:func:`~pedloc.simulate.grasp._return_map` of one pick: σ, dσ/dw, Δγ, its direction."""
    sig_tr = (kt * (w[0] - slip[0]), kt * (w[1] - slip[1]), kt * (w[2] - slip[2]))
    s_tr = (sig_tr[0] - sigma0[0], sig_tr[1] - sigma0[1], sig_tr[2] - sigma0[2])
    s_norm = math.sqrt(_dot(s_tr, s_tr))
    plastic = s_norm > yield0 and not rigid
    excess = s_norm - yield0 if plastic else 0.0
    dgamma = excess / (kt + h)
    slope = h
    if plastic and slide > 0:
        # the safeguarded local Newton of the array form, on this pick
        tol = 1e-13 * max(1.0, s_norm)
        lo, hi, dg = 0.0, excess / kt, dgamma
        for _ in range(_LOCAL_ITERATIONS):
            stair, dstair = _staircase(alpha + dg, slide, step)
            f = s_norm - kt * dg - (fy + h * (alpha + dg) + stair)
            if abs(f) <= tol:
                break
            if f > 0:
                lo = dg
            if f < 0:
                hi = dg
            trial = dg + f / (kt + h + dstair)
            dg = trial if lo < trial < hi else 0.5 * (lo + hi)
        _, dstair = _staircase(alpha + dg, slide, step)
        dgamma = dg
        slope = h + dstair
    s_safe = s_norm if s_norm > 0 else 1.0
    nhat = (s_tr[0] / s_safe, s_tr[1] / s_safe, s_tr[2] / s_safe)
    kd = kt * dgamma
    sigma = (sig_tr[0] - kd * nhat[0], sig_tr[1] - kd * nhat[1], sig_tr[2] - kd * nhat[2])
    beta = (s_norm - kd) / s_safe if plastic else 1.0
    gamma = slope / (kt + slope) if plastic else 1.0
    nn = _outer(nhat, nhat)
    tangent = _lin((kt * beta, _I), (kt * (gamma - beta), nn))
    return sigma, tangent, dgamma, nhat


def _tree_eval_one(
    w: V, th: V, q: V, anchor: V, acc: V, slip: V, alpha: float, c: dict[str, object],
    slider: float, node_slip: V, cavity_slip: V, yield0: float,
) -> tuple[list[float], list[list[float]], dict[str, object]]:
    """The residual (9), Jacobian (9 x 9) and commit pieces of one pick."""
    f = float
    # exp([θ]x) of b0 and e0, and J_l(θ)
    phi2 = _dot(th, th)
    if phi2 < 1e-6:
        ca = 1 - phi2 / 6 + phi2 * phi2 / 120
        cb = 0.5 - phi2 / 24 + phi2 * phi2 / 720
        cc = 1 / 6 - phi2 / 120 + phi2 * phi2 / 5040
    else:
        ps = math.sqrt(phi2)
        p2 = ps * ps
        sin_ps, cos_ps = math.sin(ps), math.cos(ps)
        ca, cb, cc = sin_ps / ps, (1 - cos_ps) / p2, (ps - sin_ps) / (p2 * ps)
    b0: V = c["b0"]  # type: ignore[assignment]
    e0: V = c["e0"]  # type: ignore[assignment]

    def rot(v: V) -> V:
        txv = _cross(th, v)
        ttx = _cross(th, txv)
        return (v[0] + ca * txv[0] + cb * ttx[0], v[1] + ca * txv[1] + cb * ttx[1],
                v[2] + ca * txv[2] + cb * ttx[2])

    b, a = rot(b0), rot(e0)
    kth = _skew(th)
    jl = _lin((1.0, _I), (cb, kth), (cc, _mm(kth, kth)))
    p = (anchor[0] + w[0] + b[0], anchor[1] + w[1] + b[1], anchor[2] + w[2] + b[2])
    d = (q[0] - p[0], q[1] - p[1], q[2] - p[2])
    # the tension-only stem with its friction along itself
    rest, k, fc, kf = f(c["rest"]), f(c["k"]), f(c["fc"]), f(c["kf"])  # type: ignore[arg-type]
    dn = math.sqrt(_dot(d, d))
    taut = dn > rest
    dn_safe = dn if dn > 0 else 1.0
    ext = dn - rest
    slider_new = slider
    d_tension = 0.0
    tension = 0.0
    if taut:
        rub = fc > 0
        fric = 0.0
        sticks = False
        if rub:
            f_tr = kf * (ext - slider)
            sliding = abs(f_tr) > fc
            sticks = not sliding
            fric = min(max(f_tr, -fc), fc)
            if sliding:
                slider_new = ext - fric / (kf if kf > 0 else 1.0)
        tension = max(k * ext + fric, 0.0)
        if tension > 0:
            d_tension = k + (kf if sticks else 0.0)
    t_coef = tension / dn_safe
    radial = (d_tension - t_coef) / dn_safe**2
    ks = _lin((t_coef, _I), (radial, _outer(d, d)))
    force_a = (t_coef * d[0], t_coef * d[1], t_coef * d[2])
    e = (d[0] / dn_safe, d[1] / dn_safe, d[2] / dn_safe)
    proj = _sub(_I, _outer(e, e))
    pkb: tuple[float, float] = c["pivot_kb"]  # type: ignore[assignment]
    pmf: tuple[float, float] = c["pivot_mf"]  # type: ignore[assignment]
    pks: tuple[float, float] = c["pivot_kst"]  # type: ignore[assignment]
    mm0, aa0, slip_n = _pivot(_cross(e0, e), pkb[0], pmf[0], pks[0], node_slip)
    mm1, aa1, slip_c = _pivot(_cross(a, e), pkb[1], pmf[1], pks[1], cavity_slip)
    u = min(max(2.0 * dn / rest - 1.0, 0.0), 1.0)
    fade = u * u * (3.0 - 2.0 * u)
    dfade = 6.0 * u * (1.0 - u) * 2.0 / rest
    raw = (mm0[0] + mm1[0], mm0[1] + mm1[1], mm0[2] + mm1[2])
    m_c = (fade * mm1[0], fade * mm1[1], fade * mm1[2])
    m = (fade * mm0[0] + m_c[0], fade * mm0[1] + m_c[1], fade * mm0[2] + m_c[2])
    a_n, a_c = _scale(fade, aa0), _scale(fade, aa1)
    se, sa, sm, sb = _skew(e), _skew(a), _skew(m), _skew(b)
    exm = _cross(e, m)
    inv = 1.0 / dn_safe
    inv_l = inv if taut else 1.0 / rest
    force = (force_a[0] - exm[0] * inv_l, force_a[1] - exm[1] * inv_l,
             force_a[2] - exm[2] * inv_l)
    ac_sa = _mm(a_c, sa)
    inner = _sub(sm, _mm(se, _add(_mm(a_n, c["skew_e0"]), ac_sa)))  # type: ignore[arg-type]
    exr = _cross(e, raw)
    g = _lin((1.0, ks), (inv * inv_l, _mm(inner, proj)),
             (inv_l * inv_l if taut else 0.0, _outer(exm, e)),
             (-inv_l * dfade, _outer(exr, e)))
    ac_se = _mm(a_c, se)
    ga = _scale(inv_l, _mm(se, ac_se))
    em = _dot(e, m_c)
    moment = (m_c[0] - em * e[0], m_c[1] - em * e[1], m_c[2] - em * e[2])
    er = _dot(e, mm1)   # the cavity's moment before the fade
    raw_proj = (mm1[0] - er * e[0], mm1[1] - er * e[1], mm1[2] - er * e[2])
    dmd = _lin((inv, _mm(_lin((1.0, _mm(proj, ac_sa)), (-em, _I), (-1.0, _outer(e, m_c))),
                         proj)),
               (dfade, _outer(raw_proj, e)))
    dma = _neg(_mm(proj, ac_se))
    kt, kr = f(c["kt"]), f(c["kr"])  # type: ignore[arg-type]
    sigma, tangent, dgamma, nhat = _return_map(
        w, slip, alpha, kt, f(c["fy"]), f(c["h"]), c["sigma0"],  # type: ignore[arg-type]
        bool(c["rigid_t"]), f(c["slide"]), f(c["step"]), yield0)  # type: ignore[arg-type]
    db = _neg(_mm(sb, jl))
    da = _neg(_mm(sa, jl))
    df_dth = _add(_neg(_mm(g, db)), _mm(ga, da))
    dm_dth = _add(_neg(_mm(dmd, db)), _mm(dma, da))
    sbg = _mm(sb, g)
    mass = f(c["fruit_mass"])  # type: ignore[arg-type]
    kbm: M = c["kb"]  # type: ignore[assignment]
    tree_w: V = c["tree_w"]  # type: ignore[assignment]
    bxf = _cross(b, force)
    held = _mv(kbm, (tree_w[0] - q[0], tree_w[1] - q[1], tree_w[2] - q[2]))
    r = [force[i] - sigma[i] + mass * (_G[i] - acc[i]) for i in range(3)]
    r += [bxf[i] + moment[i] - kr * th[i] for i in range(3)]
    r += [held[i] - force[i] for i in range(3)]
    blocks = (
        (_sub(_neg(g), tangent), df_dth, g),
        (_sub(_neg(sbg), dmd),
         _lin((-1.0, _mm(_skew(force), db)), (1.0, _mm(sb, df_dth)), (1.0, dm_dth),
              (-kr, _I)),
         _add(sbg, dmd)),
        (g, _neg(df_dth), _sub(_neg(kbm), g)),
    )
    jac = [[blk[3 * i + j] for blk in row for j in range(3)] for row in blocks for i in range(3)]
    eye_rows = [[1.0 if j == i else 0.0 for j in range(9)] for i in range(9)]
    if c["rigid_t"]:
        r[:3] = list(w)
        jac[:3] = eye_rows[:3]
    if c["rigid_r"]:
        r[3:6] = list(th)
        jac[3:6] = eye_rows[3:6]
    if c["branch_rigid"]:
        r[6:] = [q[i] - tree_w[i] for i in range(3)]
        jac[6:] = eye_rows[6:]
    pieces = {"force": force, "p": p, "dgamma": dgamma, "nhat": nhat, "slider": slider_new,
              "node_slip": slip_n, "cavity_slip": slip_c, "moment": moment}
    return r, jac, pieces


_VECTORS = ("tree_w", "b0", "e0", "sigma0")
_SCALARS = ("rest", "k", "fc", "kf", "slide", "step", "kt", "kr", "fy", "h", "fruit_mass",
            "rigid_t", "rigid_r", "branch_rigid")


def _row_consts(c: TreeConsts, i: int) -> dict[str, object]:
    """Pick i's constants as floats and tuples (made once per constants and pick)."""
    cache: dict[int, dict[str, object]] = c.__dict__.setdefault("_float_rows", {})
    if i in cache:
        return cache[i]
    row: dict[str, object] = {name: _v(getattr(c, name)[i]) for name in _VECTORS}
    row.update({name: getattr(c, name)[i].item() for name in _SCALARS})
    row["kb"] = tuple(c.kb[i].ravel().tolist())
    row["skew_e0"] = tuple(c.skew_e0[i].ravel().tolist())
    for name in ("pivot_kb", "pivot_mf", "pivot_kst"):
        row[name] = tuple(getattr(c, name)[i].tolist())
    cache[i] = row
    return row


def tree_eval_rows(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    c: TreeConsts, state: TreeState, yield0: Array,
) -> tuple[Array, Array, dict[str, Array]]:
    """:func:`~pedloc.simulate.tree.tree_eval_arrays` pick by pick in plain floats (for a
    few picks; ``yield0`` as there, required)."""
    n = w.shape[0]
    rs, jacs = [], []
    pieces: dict[str, list[object]] = {}
    wl, tl, ql, anl, acl, sll = (x.tolist() for x in (w, th, q, anchor, acc, slip))
    al, yl, sdl = alpha.tolist(), yield0.tolist(), state.slider.tolist()
    nsl, csl = state.node_slip.tolist(), state.cavity_slip.tolist()
    for i in range(n):
        r, jac, pc = _tree_eval_one(
            tuple(wl[i]), tuple(tl[i]), tuple(ql[i]), tuple(anl[i]), tuple(acl[i]),
            tuple(sll[i]), al[i], _row_consts(c, i), sdl[i], tuple(nsl[i]), tuple(csl[i]),
            yl[i])
        rs.append(r)
        jacs.append(jac)
        for key, value in pc.items():
            pieces.setdefault(key, []).append(value)
    return (np.array(rs), np.array(jacs),
            {key: np.array(value, dtype=float) for key, value in pieces.items()})


#: Up to this many picks the equilibrium is evaluated pick by pick in plain floats, where
#: numpy's per-call cost would dominate (about 0.3 ms a pick against 1.4 ms an array call).
_FLOAT_ROWS = 4


def _tree_eval(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    c: TreeConsts, state: TreeState, yield0: Array | None = None,
) -> tuple[Array, Array, dict[str, Array]]:
    """:func:`~pedloc.simulate.tree.tree_eval_arrays`, in plain floats for up to
    ``_FLOAT_ROWS`` picks."""
    if w.shape[0] <= _FLOAT_ROWS:
        y0 = grasp_yield_at_start(c, alpha, c.slide, c.step) if yield0 is None else yield0
        return tree_eval_rows(w, th, q, anchor, acc, slip, alpha, c, state, y0)
    return tree_eval_arrays(w, th, q, anchor, acc, slip, alpha, c, state, yield0)
