"""Small stacked-array helpers of ``--method fused``: products over the last axes, per-bin
dot and cross products of component-major arrays, and stacked solves.

The solves use public LAPACK alone: one pick's matrices go straight to
``scipy.linalg.lapack`` (a 14 x 14 Cholesky solve, ``dposv``, costs less than
``np.linalg.solve``'s checks; every matrix the fit solves with is a symmetric normal
matrix, and one that is not positive definite falls back to LU, ``dgesv``), a batch's
stacks to ``np.linalg.solve`` / ``np.linalg.eigvalsh`` (their checks paid once for the
whole stack). A singular matrix gives NaN, not an exception: the pick's estimate is then
NaN and the rest of the batch is unaffected.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from ..._typing import Array

__all__ = ["TINY", "cross", "cross_rolled", "diagonal", "dot", "eigh", "eigvalsh", "matvec",
           "sigmoid", "solve", "vecdot"]

#: Guards divisions and square roots against zero.
TINY = 1e-12

#: Stacks up to this size are solved matrix by matrix through LAPACK directly.
_DIRECT_UP_TO = 2


def vecdot(a: Array, b: Array) -> Array:
    """Dot products along the last axis (``np.vecdot`` where numpy has it)."""
    return np.asarray(np.einsum("...i,...i->...", a, b))


def matvec(a: Array, v: Array) -> Array:
    """Matrix-vector products over the last two axes of `a` (``np.matvec`` where numpy
    has it)."""
    return np.asarray((a @ v[..., None])[..., 0])


if hasattr(np, "vecdot"):
    vecdot = np.vecdot  # type: ignore[assignment]
if hasattr(np, "matvec"):
    matvec = np.matvec  # type: ignore[assignment]


def solve(a: Array, b: Array) -> Array:
    """Stacked linear solves with symmetric matrices: `a` (m, k, k), `b` (m, k, r), the
    solutions (m, k, r)."""
    if a.shape[0] <= _DIRECT_UP_TO:
        return _solve_each(a, b)
    try:
        return np.asarray(np.linalg.solve(a, b))
    except np.linalg.LinAlgError:   # some pick's matrix is singular: NaN for that one
        return _solve_each(a, b)


def _solve_each(a: Array, b: Array) -> Array:
    out = np.empty((a.shape[0], *b.shape[1:]))
    for j in range(out.shape[0]):
        _, x, info = lapack.dposv(a[j], b[j])
        if info != 0:        # not positive definite: LU with partial pivoting
            _, _, x, info = lapack.dgesv(a[j], b[j])
        out[j] = x if info == 0 else np.nan
    return out


def eigvalsh(a: Array) -> Array:
    """Eigenvalues of stacked symmetric matrices (m, k, k), ascending, (m, k)."""
    if a.shape[0] > 2 * _DIRECT_UP_TO:
        return np.asarray(np.linalg.eigvalsh(a))
    out = np.empty(a.shape[:-1])
    for j in range(a.shape[0]):
        w, _, info = lapack.dsyevd(a[j], compute_v=0, lower=1)
        out[j] = w if info == 0 else np.nan
    return out


def eigh(a: Array) -> tuple[Array, Array]:
    """Eigenvalues (m, k), ascending, and eigenvectors (m, k, k), in columns, of stacked
    symmetric matrices (m, k, k)."""
    if a.shape[0] > 2 * _DIRECT_UP_TO:
        w, v = np.linalg.eigh(a)
        return np.asarray(w), np.asarray(v)
    vals, vecs = np.empty(a.shape[:-1]), np.empty(a.shape)
    for j in range(a.shape[0]):
        w, v, info = lapack.dsyevd(a[j], compute_v=1, lower=1)
        vals[j], vecs[j] = (w, v) if info == 0 else (np.nan, np.nan)
    return vals, vecs


def diagonal(a: Array) -> Array:
    """A writable view of the diagonals of contiguous stacked (k, k) matrices, (m, k)."""
    assert a.flags.c_contiguous      # else reshape would copy and writes be lost
    k = a.shape[-1]
    return a.reshape(-1, k * k)[:, :: k + 1]


def sigmoid(x: Array) -> Array:
    """The logistic function, 1 / (1 + e^-x)."""
    return np.asarray(0.5 + 0.5 * np.tanh(0.5 * x))


def dot(a: Array, b: Array) -> Array:
    """Per-bin dot products of (m, 3, n) arrays, (m, n)."""
    if a.size < 4096:       # small: a product and a sum cost less than einsum's set-up
        return np.asarray((a * b).sum(axis=1))
    return np.asarray(np.einsum("mkn,mkn->mn", a, b))


def cross(a: Array, b: Array, out: Array | None = None) -> Array:
    """Per-bin cross products of (m, 3, n) arrays (either may broadcast), (m, 3, n)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a1, b2, out=out[:, 0])
    out[:, 0] -= a2 * b1
    np.multiply(a2, b0, out=out[:, 1])
    out[:, 1] -= a0 * b2
    np.multiply(a0, b1, out=out[:, 2])
    out[:, 2] -= a1 * b0
    return out


def cross_rolled(a: Array, b: Array, out: Array | None = None) -> Array:
    """Per-bin cross products of (m, 5, n) rolled arrays (rows x, y, z, x, y; see
    :class:`~pedloc.solvers.fused.bins.Packed`), (m, 3, n)."""
    out = np.multiply(a[:, 1:4], b[:, 2:5], out=out)
    out -= a[:, 2:5] * b[:, 1:4]
    return out
