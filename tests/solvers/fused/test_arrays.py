"""The fused method's stacked solves: LAPACK for one pick's matrices, numpy for a batch's,
the same answers, and NaN (not an exception) for a singular matrix."""

from __future__ import annotations

import numpy as np

from pedloc.solvers.fused.arrays import eigh, eigvalsh, solve


def _spd(rng: np.random.Generator, m: int, k: int) -> np.ndarray:
    a = rng.normal(size=(m, k, k))
    return a @ a.transpose(0, 2, 1) + k * np.eye(k)


def test_direct_and_batched_solves_agree() -> None:
    rng = np.random.default_rng(0)
    a, b = _spd(rng, 6, 14), rng.normal(size=(6, 14, 4))
    batched = solve(a, b)
    np.testing.assert_allclose(a @ batched, b, rtol=0, atol=1e-12)
    for j in range(6):
        np.testing.assert_allclose(solve(a[j:j + 1], b[j:j + 1])[0], batched[j], rtol=1e-12)
    # a symmetric but indefinite matrix falls back to LU
    indefinite = np.diag([1.0, -2.0, 3.0])[None]
    np.testing.assert_allclose(solve(indefinite, np.ones((1, 3, 1)))[0, :, 0],
                               [1.0, -0.5, 1 / 3])


def test_a_singular_matrix_gives_nan_for_its_pick_alone() -> None:
    rng = np.random.default_rng(1)
    for m in (1, 2, 5):
        a, b = _spd(rng, m, 3), rng.normal(size=(m, 3, 1))
        a[0] = 0.0
        x = solve(a, b)
        assert np.isnan(x[0]).all()
        assert np.isfinite(x[1:]).all()


def test_eigenvalues_direct_and_batched_agree() -> None:
    rng = np.random.default_rng(2)
    a = _spd(rng, 8, 3)
    np.testing.assert_allclose(eigvalsh(a[:2]), np.linalg.eigvalsh(a[:2]), rtol=1e-12)
    np.testing.assert_allclose(eigvalsh(a), np.linalg.eigvalsh(a), rtol=1e-12)


def test_eigen_decompositions_direct_and_batched_agree() -> None:
    rng = np.random.default_rng(3)
    a = _spd(rng, 8, 3)
    for stack in (a[:2], a):
        vals, vecs = eigh(stack)
        np.testing.assert_allclose(vals, np.linalg.eigvalsh(stack), rtol=1e-12)
        # A V = V diag(w), V orthonormal
        np.testing.assert_allclose(stack @ vecs, vecs * vals[:, None, :], atol=1e-12)
        np.testing.assert_allclose(vecs.transpose(0, 2, 1) @ vecs,
                                   np.broadcast_to(np.eye(3), stack.shape), atol=1e-12)
