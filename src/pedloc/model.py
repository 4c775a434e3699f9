r"""The paper's stem model: a linear spring between the tree-side point and the fruit.

With :math:`d_t = r_O - r_{a,t}` (from the fruit centre to the attachment point),

.. math::
    F_{pred,t} = k\,(\lVert d_t\rVert - l)\,\frac{d_t}{\lVert d_t\rVert},

the force the stem exerts on the fruit (and so, through a rigid grasp, on the hand).
The paper fits :math:`r_O` by minimising the MSE

.. math::
    J(r_O) = \frac{1}{n}\sum_t \lVert F_{meas,t} - F_{pred,t}\rVert^2
    \quad \text{s.t.} \quad c_t(r_O) = \lVert d_t\rVert - l \ge 0 \;\; \forall t .

Derivatives (all with respect to :math:`r_O`, :math:`u = d/\lVert d\rVert`):

.. math::
    \frac{\partial F_{pred}}{\partial r_O} = k\left[\left(1 - \frac{l}{\lVert d\rVert}\right) I
        + \frac{l}{\lVert d\rVert}\, u u^T\right], \qquad
    \nabla J = -\frac{2}{n}\sum_t \left(\frac{\partial F_{pred,t}}{\partial r_O}\right)^T e_t, \qquad
    \nabla c_t = u_t^T,

with :math:`e_t = F_{meas,t} - F_{pred,t}`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._typing import Array

__all__ = [
    "StemModel",
    "force_jacobian",
    "mse",
    "mse_and_gradient",
    "mse_batch",
    "mse_gradient",
    "predicted_force",
    "residuals",
    "tension",
    "tension_jacobian",
]

#: Distances below this (m) are treated as this, so that a guess on top of the fruit is finite.
_MIN_DISTANCE = 1e-9


@dataclass(frozen=True)
class StemModel:
    """The stem's spring parameters.

    Attributes
    ----------
    stiffness : float
        k, N/m.
    rest_length : float
        l, m: the attachment point's distance from the fruit centre at rest.
    """

    stiffness: float
    rest_length: float


def _geometry(r_o: ArrayLike, fruit_w: ArrayLike) -> tuple[Array, Array, Array]:
    d = np.asarray(r_o, dtype=float) - np.asarray(fruit_w, dtype=float)
    dist = np.maximum(np.linalg.norm(d, axis=-1), _MIN_DISTANCE)
    return d, dist, d / dist[..., None]


def predicted_force(r_o: ArrayLike, fruit_w: ArrayLike, stem: StemModel) -> Array:
    """F_pred at each sample, shape (n, 3), N.

    Parameters
    ----------
    r_o : array_like, shape (3,)
        Attachment point in {W}, m.
    fruit_w : array_like, shape (n, 3)
        Fruit centre r_a,t in {W} at each sample, m.
    stem : StemModel
    """
    _, dist, u = _geometry(r_o, fruit_w)
    return (stem.stiffness * (dist - stem.rest_length))[..., None] * u


def residuals(r_o: ArrayLike, fruit_w: ArrayLike, force_w: ArrayLike, stem: StemModel) -> Array:
    """e_t = F_meas,t − F_pred,t, shape (n, 3), N."""
    return np.asarray(force_w, dtype=float) - predicted_force(r_o, fruit_w, stem)


def mse(r_o: ArrayLike, fruit_w: ArrayLike, force_w: ArrayLike, stem: StemModel) -> float:
    """J(r_O) = mean over samples of ‖e_t‖², N²."""
    e = residuals(r_o, fruit_w, force_w, stem)
    return float(np.einsum("ij,ij->", e, e) / e.shape[0])


def mse_batch(points: Array, fruit: Array, force: Array, counts: NDArray[np.intp],
              stiffness: Array, rest_length: Array, *, force_sq_sums: Array | None = None
              ) -> Array:
    r"""J at q points for each of m picks, in one pass over all their samples, shape
    (m, q), N²: the :func:`mse` of every pick and point, for a solver that fits many.

    With :math:`\rho_t = l/\lVert d_t\rVert`, each sample's squared residual is expanded as
    :math:`\lVert e_t\rVert^2 = |F_t|^2 - 2k(1-\rho_t)\,F_t\cdot d_t
    + k^2(\lVert d_t\rVert - l)^2`, so the first sum, which does not depend on the point,
    is taken once for every point.

    Parameters
    ----------
    points : ndarray, shape (m, q, 3)
        Attachment points in {W}, q per pick, m.
    fruit, force : ndarray, shape (3, N)
        The fruit centre r_a,t (m) and the force (N) in {W}, component-major, the picks'
        samples end to end (N = ``counts.sum()``).
    counts : ndarray of int, shape (m,)
        Each pick's number of samples (at least one).
    stiffness, rest_length : ndarray, shape (m,)
        Each pick's k (N/m) and l (m).
    force_sq_sums : ndarray, shape (m,), optional
        Each pick's :math:`\sum_t |F_t|^2`, if the caller has it.
    """
    single = counts.size == 1
    starts = np.zeros(counts.size, dtype=np.intp)
    if not single:
        np.cumsum(counts[:-1], out=starts[1:])

    def sums(a: Array) -> Array:                # (..., N) -> (..., m)
        if single:
            return np.asarray(a.sum(axis=-1, keepdims=True))
        return np.asarray(np.add.reduceat(a, starts, axis=-1))

    def per_sample(a: Array) -> Array:          # (..., m) -> (..., N)
        return a if single else np.repeat(a, counts, axis=-1)

    if force_sq_sums is None:
        force_sq_sums = sums(np.einsum("kn,kn->n", force, force))
    d = per_sample(points.transpose(2, 1, 0)) - fruit[:, None]        # (3, q, N) r - r_a,t
    nd2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    ll = per_sample(rest_length)
    # sum_t |e_t|^2 = sum |F|^2 - 2k sum (1 - l/|d|) F.d + k^2 sum (|d| - l)^2
    nd = np.sqrt(np.maximum(nd2, 1e-18))
    fd = force[0] * d[0] + force[1] * d[1] + force[2] * d[2]            # (q, N)
    ext = nd - ll
    np.multiply(fd, 1.0 - ll / nd, out=fd)
    ext *= ext
    s_fd, s_ext2 = sums(fd).T, sums(ext).T                            # (m, q)
    kk = stiffness[:, None]
    e2 = force_sq_sums[:, None] - 2.0 * kk * s_fd + kk * kk * s_ext2
    return np.asarray(np.maximum(e2, 0.0) / counts[:, None])


def force_jacobian(r_o: ArrayLike, fruit_w: ArrayLike, stem: StemModel) -> Array:
    """∂F_pred,t/∂r_O at each sample, shape (n, 3, 3), N/m (symmetric)."""
    _, dist, u = _geometry(r_o, fruit_w)
    ratio = stem.rest_length / dist
    eye = np.eye(3)
    return stem.stiffness * (
        (1.0 - ratio)[..., None, None] * eye + ratio[..., None, None] * u[..., :, None] * u[..., None, :]
    )


def mse_gradient(r_o: ArrayLike, fruit_w: ArrayLike, force_w: ArrayLike, stem: StemModel) -> Array:
    """∇J(r_O), shape (3,), N²/m."""
    e = residuals(r_o, fruit_w, force_w, stem)
    jac = force_jacobian(r_o, fruit_w, stem)
    return -2.0 * np.einsum("tij,ti->j", jac, e) / e.shape[0]


def mse_and_gradient(
    r_o: ArrayLike, fruit_w: ArrayLike, force_w: ArrayLike, stem: StemModel
) -> tuple[float, Array]:
    """J and ∇J in one pass (what a solver wants)."""
    d, dist, u = _geometry(r_o, fruit_w)
    k, l = stem.stiffness, stem.rest_length
    e = np.asarray(force_w, dtype=float) - (k * (dist - l))[:, None] * u
    n = e.shape[0]
    # (∂F/∂r)^T e = k[(1 - l/|d|) e + (l/|d|) u (u·e)]
    ratio = l / dist
    ue = np.einsum("ij,ij->i", u, e)
    jte = k * ((1.0 - ratio)[:, None] * e + (ratio * ue)[:, None] * u)
    return float(np.einsum("ij,ij->", e, e) / n), -2.0 * jte.sum(axis=0) / n


def tension(r_o: ArrayLike, fruit_w: ArrayLike, stem: StemModel) -> Array:
    """c_t = ‖d_t‖ − l, shape (n,), m; ``>= 0`` where the stem is in tension."""
    _, dist, _ = _geometry(r_o, fruit_w)
    return dist - stem.rest_length


def tension_jacobian(r_o: ArrayLike, fruit_w: ArrayLike) -> Array:
    """∂c_t/∂r_O = u_t, shape (n, 3)."""
    _, _, u = _geometry(r_o, fruit_w)
    return u
