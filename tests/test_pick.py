"""make_pick, the front door every reader's arrays go through: the pose's rotation."""

from __future__ import annotations

import numpy as np
import pytest

from pedloc.errors import DataError
from pedloc.frames import rpy_to_matrix
from pedloc.pick import make_pick

N = 20


def _make(rot: np.ndarray) -> None:
    t = np.arange(N) * 0.002
    make_pick(t, np.zeros((N, 3)), np.zeros((N, 3)), rot, np.zeros((N, 3)), source="p.csv",
              row_offset=2)


def _rotations() -> np.ndarray:
    return np.tile(rpy_to_matrix([0.3, -0.2, 2.0]), (N, 1, 1))


def test_a_mirrored_frame_is_refused() -> None:
    """z flipped: orthonormal, but det -1 (a left-handed {S})."""
    rot = _rotations()
    rot[7] = rot[7] @ np.diag([1.0, 1.0, -1.0])
    with pytest.raises(DataError, match=r"^p\.csv: row 9: rotation is left-handed \(det -1, "
                                        r"expected \+1"):
        _make(rot)


@pytest.mark.parametrize(("scale", "off"), [(1.5, "1.25"), (1.006, "0.012")])
def test_a_matrix_that_is_not_a_rotation_is_refused(scale: float, off: str) -> None:
    """R scaled by c: R^T R - I = (c^2 - 1) I, 1.25 at 1.5 and 0.012 at 1.006."""
    rot = _rotations()
    rot[3] *= scale
    with pytest.raises(DataError, match=rf"^p\.csv: row 5: rotation is not orthonormal "
                                        rf"\(\|R\^T R - I\| up to {off}, expected at most 0.01\)"):
        _make(rot)


def test_a_rotation_that_is_not_finite_is_refused() -> None:
    rot = _rotations()
    rot[11, 0, 2] = np.nan
    with pytest.raises(DataError, match=r"^p\.csv: row 13: rotation is not finite$"):
        _make(rot)


def test_a_rotation_rounded_to_single_precision_is_taken() -> None:
    _make(_rotations().astype(np.float32).astype(float))
    _make(_rotations() * 1.004)          # R^T R - I = 0.008 I, within 0.01


def test_a_checked_pick_is_not_checked_again_but_a_replaced_one_is(tmp_path):
    """make_pick marks what it checked, so window_for does not copy and re-check a reader's
    (possibly huge) pick; dataclasses.replace gives an unchecked copy, checked again."""
    import dataclasses

    import pedloc
    from pedloc.errors import DataError

    n = 10
    pick = make_pick(np.arange(n) * 0.01, np.zeros((n, 3)), np.zeros((n, 3)),
                     np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)), source="p.csv")
    assert pick.checked
    assert pedloc.api._checked_pick(pick) is pick
    short = dataclasses.replace(pick, force_s=np.zeros((n - 1, 3)))
    assert not short.checked
    with pytest.raises(DataError, match=r"^p\.csv: force has shape \(9, 3\), expected \(10, 3\)"):
        pedloc.api._checked_pick(short)
