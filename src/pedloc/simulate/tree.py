r"""The real-tree terms of the equilibrium: the stem's end moments and friction, and the
branch holding the node.

With any of them on, the stem's tree-side end, the node q, is a further unknown (nine per
pick with the fruit's deflection and rotation): the branch holds it with a stiffness
matrix :math:`K_b` (rigid rows: q = r_O), the stem is the tension-only spring from the
fruit-side end p to q, with a Coulomb friction along itself, and bending springs with
Coulomb frictions at the node and at the cavity load the stem's ends
(:func:`residual_tree` gives the equations). :func:`tree_eval_arrays` evaluates the residual
and its exact Jacobian on constants prepared once per batch (:class:`TreeConsts`); the
grasp's law is :mod:`~pedloc.simulate.grasp`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._typing import Array
from .grasp import Grasp, _return_map
from .physics import _EYE3, GRAVITY_W, PlantBatch, _cross, _skew, pin_rows

__all__ = ["TreeConsts", "TreeState", "residual_tree", "tree_eval_arrays"]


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
class TreeState:
    """What the real-tree terms carry from step to step: the sliders of the frictions
    along the stem (m, (P,)), at the node and at the cavity (rad, (P, 3))."""

    slider: Array      # friction along the stem, (P,)
    node_slip: Array   # the node friction's slip, (P, 3)
    cavity_slip: Array  # the cavity friction's slip, (P, 3)


@dataclass(frozen=True)
class TreeConsts:
    """Everything the 9-unknown residual needs that does not change during a pull, one
    row per pick, computed once per batch; :meth:`take` selects rows."""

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
    def of(cls, plant: PlantBatch, grasp: Grasp) -> TreeConsts:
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

    def take(self, rows: NDArray[np.intp]) -> TreeConsts:
        """These constants for `rows` only."""
        return TreeConsts(**{f: getattr(self, f)[rows] for f in self.__dataclass_fields__})

    @property
    def grasp(self) -> Grasp:
        return Grasp(kt=self.kt, kr=self.kr, fy=self.fy, h=self.h, sigma0=self.sigma0,
                     rigid_t=self.rigid_t, rigid_r=self.rigid_r)


def residual_tree(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    plant: PlantBatch, grasp: Grasp, state: TreeState,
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
    return tree_eval_arrays(w, th, q, anchor, acc, slip, alpha, TreeConsts.of(plant, grasp),
                            state)


def tree_eval_arrays(
    w: Array, th: Array, q: Array, anchor: Array, acc: Array, slip: Array, alpha: Array,
    c: TreeConsts, state: TreeState, yield0: Array | None = None,
) -> tuple[Array, Array, dict[str, Array]]:
    """:func:`residual_tree` on constants prepared once (:class:`TreeConsts`), vectorised
    across the picks; ``yield0`` the grasp's yield at the step's start when already known
    (:func:`grasp_yield_at_start`). :func:`~pedloc.simulate.tree_float._tree_eval` dispatches between
    this and the plain-float form."""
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
    pin_rows(r, jac, c.rigid_t, slice(0, 3), w)
    pin_rows(r, jac, c.rigid_r, slice(3, 6), th)
    pin_rows(r, jac, c.branch_rigid, slice(6, 9), q - c.tree_w)
    pieces = {"force": force, "p": p, "dgamma": dgamma, "nhat": nhat, "slider": slider_new,
              "node_slip": slips[:, 0], "cavity_slip": slips[:, 1], "moment": moment}
    return r, jac, pieces
