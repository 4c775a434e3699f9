"""The stem's direction (r_a0 to r_O) and its 95 % cone, on every method's estimate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pedloc.solvers import METHODS
from pedloc.solvers.fused.uncertainty import CHI2_3_95, direction_radius95_deg

from ..synthetic import R_O, STEM, make_window


def test_cone_by_hand() -> None:
    # stem along x, 5 cm; only the across-x variances turn it: the larger is 4e-6 m^2, and
    # the cone holds the shadow of radius95's chi2_3 ellipsoid: atan(sqrt(7.81 * 4e-6) / 0.05)
    stem = np.array([[0.05, 0.0, 0.0]])
    cov = np.diag([9e-4, 4e-6, 1e-6])[None]
    expected = math.degrees(math.atan(math.sqrt(CHI2_3_95 * 4e-6) / 0.05))
    assert expected == pytest.approx(6.3803, abs=1e-3)
    assert direction_radius95_deg(stem, cov)[0] == pytest.approx(expected, rel=1e-9)
    # a rotated copy gives the same cone
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    assert direction_radius95_deg((rot @ stem[0])[None], (rot @ cov[0] @ rot.T)[None])[0] \
        == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("method", ["fused", "paper"])
def test_direction_in_world_and_s0(method: str) -> None:
    window = make_window(angle_deg=30.0)
    est = METHODS[method].fit(window, STEM)
    truth = (R_O - window.fruit0_w) / np.linalg.norm(R_O - window.fruit0_w)
    u = est.stem_direction_w
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert math.degrees(math.acos(min(1.0, float(u @ truth)))) < 0.1
    # {S0}: the same direction in the sensor's axes at sample 0 (a rotation, no shift)
    rot0 = window.sensor2world_rot[0]
    np.testing.assert_allclose(rot0 @ est.stem_direction_s0, u, atol=1e-12)
    if method == "fused":
        assert est.direction_radius95_deg is not None
        assert 0.0 < est.direction_radius95_deg < 5.0
    else:
        assert est.direction_radius95_deg is None


def test_direction_in_the_json_record() -> None:
    from pedloc.cli import estimate_record

    est = METHODS["fused"].fit(make_window(angle_deg=30.0), STEM)
    record = estimate_record(est)
    np.testing.assert_allclose(record["stem_direction_w"], est.stem_direction_w)
    np.testing.assert_allclose(record["stem_direction_s0"], est.stem_direction_s0)
    assert record["direction_radius95_deg"] == pytest.approx(est.direction_radius95_deg)
    paper = estimate_record(METHODS["paper"].fit(make_window(angle_deg=30.0), STEM))
    assert paper["direction_radius95_deg"] is None


def test_estimate_in_s0_by_hand() -> None:
    """{S0} turned 90° about z_W (x_S0 = y_W) at p0 = (1, 2, 3) m, the fruit at (0, 0, 0.12) m
    in {S}, so r_a0 = (1, 2, 3.12) m. r_O = (1, 3, 3.5) m in {W} is R^T (r_O - p0) =
    R^T (0, 1, 0.5) = (1, 0, 0.5) m in {S0}; the stem direction (0, 1, 0.38) / 1.0698 in
    {W} is (1, 0, 0.38) / 1.0698 in {S0}'s axes."""
    from pedloc.solvers.base import make_estimate

    window = make_window(angle_deg=0.0, n=12)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    pos = np.array([1.0, 2.0, 3.0])
    turned = dataclasses.replace(window, sensor2world_rot=np.tile(rot, (12, 1, 1)),
                                 sensor2world_pos=np.tile(pos, (12, 1)),
                                 fruit_w=np.tile([1.0, 2.0, 3.12], (12, 1)))
    est = make_estimate("paper", np.array([1.0, 3.0, 3.5]), turned, STEM, iterations=0,
                        restarts=0, runtime_s=0.0, converged=True)
    np.testing.assert_allclose(est.position_s0, [1.0, 0.0, 0.5], atol=1e-15)
    norm = math.sqrt(1.0 + 0.38**2)
    assert norm == pytest.approx(1.0698, abs=1e-4)
    np.testing.assert_allclose(est.stem_direction_w, [0.0, 1.0 / norm, 0.38 / norm], atol=1e-15)
    np.testing.assert_allclose(est.stem_direction_s0, [1.0 / norm, 0.0, 0.38 / norm], atol=1e-15)
