"""The spring model and its derivatives: a hand-computed case, finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pedloc.model import (
    StemModel,
    force_jacobian,
    mse,
    mse_and_gradient,
    mse_batch,
    mse_gradient,
    predicted_force,
    residuals,
    tension,
    tension_jacobian,
)

STEM = StemModel(stiffness=632.0, rest_length=0.08)


def test_force_by_hand():
    # Fruit at the origin, attachment 0.09 m straight up: 1 cm of stretch.
    # F = 632 N/m × 0.01 m = 6.32 N, pointing up, towards the attachment.
    f = predicted_force([0.0, 0.0, 0.09], [[0.0, 0.0, 0.0]], STEM)
    np.testing.assert_allclose(f, [[0.0, 0.0, 6.32]], atol=1e-12)
    # Compressed by 1 cm: pushes the fruit away (the constraint forbids it in a fit).
    f = predicted_force([0.0, 0.07, 0.0], [[0.0, 0.0, 0.0]], STEM)
    np.testing.assert_allclose(f, [[0.0, -6.32, 0.0]], atol=1e-12)
    assert tension([0.0, 0.07, 0.0], [[0, 0, 0.0]], STEM)[0] == pytest.approx(-0.01)


def test_mse_by_hand():
    fruit = np.zeros((2, 3))
    measured = np.array([[0.0, 0.0, 6.32], [0.0, 1.0, 6.32]])
    # Residuals (0,0,0) and (0,1,0): MSE = (0 + 1) / 2.
    assert mse([0.0, 0.0, 0.09], fruit, measured, STEM) == pytest.approx(0.5)


@pytest.mark.parametrize("n_picks", [1, 3])
def test_mse_batch_is_each_picks_mse(n_picks):
    """Picks of different lengths, stems and points, end to end: each pick's and point's
    J is the plain :func:`mse` (the hand-computed case is the first pick's first point)."""
    rng = np.random.default_rng(n_picks)
    counts = np.array([2, 7, 1][:n_picks], dtype=np.intp)
    fruit = [np.zeros((2, 3))] + [rng.normal(size=(c, 3)) * 0.05 for c in counts[1:]]
    force = [np.array([[0.0, 0.0, 6.32], [0.0, 1.0, 6.32]])] + [
        rng.normal(size=(c, 3)) * 3 for c in counts[1:]]
    stems = [STEM] + [StemModel(stiffness=500.0 + 100 * j, rest_length=0.06 + 0.01 * j)
                      for j in range(1, n_picks)]
    points = 0.1 * rng.normal(size=(n_picks, 2, 3))
    points[0, 0] = [0.0, 0.0, 0.09]
    got = mse_batch(points, np.concatenate(fruit).T, np.concatenate(force).T, counts,
                    np.array([s.stiffness for s in stems]),
                    np.array([s.rest_length for s in stems]))
    assert got.shape == (n_picks, 2)
    assert got[0, 0] == pytest.approx(0.5, rel=1e-12)
    for j in range(n_picks):
        for q in range(2):
            assert got[j, q] == pytest.approx(mse(points[j, q], fruit[j], force[j], stems[j]),
                                              rel=1e-9, abs=1e-12)


def _cloud(seed):
    rng = np.random.default_rng(seed)
    r_o = rng.normal(size=3) * 0.1
    fruit = r_o + rng.normal(size=(20, 3)) * 0.05
    force = rng.normal(size=(20, 3)) * 3
    return r_o, fruit, force


def _fd(fun, x, h=1e-7):
    cols = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_force_jacobian_matches_finite_differences(seed):
    r_o, fruit, _ = _cloud(seed)
    jac = force_jacobian(r_o, fruit, STEM)
    fd = _fd(lambda x: predicted_force(x, fruit, STEM), r_o)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(jac, np.swapaxes(jac, 1, 2), atol=1e-9)  # symmetric


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_mse_gradient_matches_finite_differences(seed):
    r_o, fruit, force = _cloud(seed)
    grad = mse_gradient(r_o, fruit, force, STEM)
    fd = _fd(lambda x: mse(x, fruit, force, STEM), r_o)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-3)
    value, grad2 = mse_and_gradient(r_o, fruit, force, STEM)
    assert value == pytest.approx(mse(r_o, fruit, force, STEM))
    np.testing.assert_allclose(grad2, grad, rtol=1e-12, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_tension_jacobian_matches_finite_differences(seed):
    r_o, fruit, _ = _cloud(seed)
    np.testing.assert_allclose(tension_jacobian(r_o, fruit),
                               _fd(lambda x: tension(x, fruit, STEM), r_o), rtol=1e-6, atol=1e-7)


def test_residuals_vanish_at_truth():
    r_o, fruit, _ = _cloud(3)
    force = predicted_force(r_o, fruit, STEM)
    np.testing.assert_allclose(residuals(r_o, fruit, force, STEM), 0.0, atol=1e-12)
    np.testing.assert_allclose(mse_gradient(r_o, fruit, force, STEM), 0.0, atol=1e-9)


def test_guess_on_the_fruit_is_finite():
    fruit = np.zeros((3, 3))
    assert np.isfinite(predicted_force([0.0, 0.0, 0.0], fruit, STEM)).all()
