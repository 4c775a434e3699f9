"""Frames: quaternions, poses, the wrench adjoint — hand-computed cases and round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pedloc.frames import (
    QuaternionError,
    compose,
    invert,
    matrix_to_quat,
    normalize_quaternions,
    quat_to_matrix,
    rpy_to_matrix,
    skew,
    slerp,
    transform_points,
    wrench_sensor_from_world,
    wrench_world_from_sensor,
)

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
quat = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


def test_quaternion_about_z_by_hand():
    # 90° about z: q = (0, 0, sin 45°, cos 45°); x -> y, y -> -x.
    s = np.sqrt(0.5)
    rot = quat_to_matrix([0.0, 0.0, s, s])
    np.testing.assert_allclose(rot, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_rpy_is_urdf_order():
    # R = Rz(yaw) Ry(pitch) Rx(roll): roll 90° then yaw 90° sends y -> z -> ... by hand:
    # Rx(90°) y = z; Rz(90°) z = z. Rx(90°) z = -y; Rz(90°)(-y) = x.
    rot = rpy_to_matrix([np.pi / 2, 0.0, np.pi / 2])
    np.testing.assert_allclose(rot @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rot @ [0, 0, 1], [1, 0, 0], atol=1e-15)


def test_normalize_quaternions_scales_near_unit():
    q = normalize_quaternions([[0.0, 0.0, 0.0, 1.005]])
    np.testing.assert_allclose(q, [[0, 0, 0, 1.0]])


@pytest.mark.parametrize(
    ("bad", "match"),
    [([0.0, 0.0, 0.0, 0.0], "zero"), ([np.nan, 0, 0, 1], "not finite"),
     ([0.0, 0.0, 0.0, 1.5], "norm 1.5 is off 1"), ([0.0, 0.0, 0.0, np.inf], "not finite")],
)
def test_bad_quaternions_rejected_with_index(bad, match):
    with pytest.raises(QuaternionError, match=match) as info:
        normalize_quaternions([[0, 0, 0, 1.0], bad])
    assert info.value.index == 1


@given(quat)
def test_quaternion_matrix_round_trip(q):
    q = q / np.linalg.norm(q)
    rot = quat_to_matrix(q)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    back = matrix_to_quat(rot)
    # q and −q are the same rotation.
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


@given(vec3, vec3, vec3, vec3, vec3)
def test_compose_inverse_round_trip(rpy1, p1, rpy2, p2, x):
    r1, r2 = rpy_to_matrix(rpy1), rpy_to_matrix(rpy2)
    r12, p12 = compose(r1, p1, r2, p2)
    # Composition acts as applying the inner pose, then the outer.
    np.testing.assert_allclose(transform_points(r12, p12, x),
                               transform_points(r1, p1, transform_points(r2, p2, x)), atol=1e-9)
    ri, pi = invert(r12, p12)
    eye, zero = compose(r12, p12, ri, pi)
    np.testing.assert_allclose(eye, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(zero, 0.0, atol=1e-9)


def test_skew_is_cross_product():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-2.0, 0.5, 4.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_wrench_adjoint_hand_computed():
    # {S} turned 90° about z and placed at p = (1, 0, 0) in {W}.
    rot = rpy_to_matrix([0.0, 0.0, np.pi / 2])
    pos = np.array([1.0, 0.0, 0.0])
    # A force of 2 N along x_S (= +y_W), no torque about {S}'s origin.
    f_w, tau_w = wrench_world_from_sensor(rot, pos, [2.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(f_w, [0.0, 2.0, 0.0], atol=1e-15)
    # About {W}'s origin: p × F = (1,0,0) × (0,2,0) = (0,0,2) N m.
    np.testing.assert_allclose(tau_w, [0.0, 0.0, 2.0], atol=1e-15)
    # A pure torque of 1 N m about z_S stays 1 N m about z_W.
    _, tau_w = wrench_world_from_sensor(rot, pos, [0, 0, 0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(tau_w, [0.0, 0.0, 1.0], atol=1e-15)


def test_wrench_adjoint_matches_point_of_application():
    # A force F_W applied at point q: its torque about any origin o is (q − o) × F.
    rng = np.random.default_rng(1)
    rot = rpy_to_matrix(rng.normal(size=3))
    pos = rng.normal(size=3)
    q_w = rng.normal(size=3)
    f_w = rng.normal(size=3)
    f_s = rot.T @ f_w
    tau_s = np.cross(rot.T @ (q_w - pos), f_s)  # about {S}'s origin, in {S}
    f_back, tau_back = wrench_world_from_sensor(rot, pos, f_s, tau_s)
    np.testing.assert_allclose(f_back, f_w, atol=1e-12)
    np.testing.assert_allclose(tau_back, np.cross(q_w, f_w), atol=1e-12)


@settings(max_examples=50)
@given(vec3, vec3, vec3, vec3)
def test_wrench_round_trip(rpy, p, f, tau):
    rot = rpy_to_matrix(rpy)
    f_w, tau_w = wrench_world_from_sensor(rot, p, f, tau)
    f_s, tau_s = wrench_sensor_from_world(rot, p, f_w, tau_w)
    np.testing.assert_allclose(f_s, f, atol=1e-9)
    np.testing.assert_allclose(tau_s, tau, atol=1e-9)


def test_wrench_adjoint_composes():
    # Moving a wrench A->B then B->C equals moving it A->C with the composed pose.
    rng = np.random.default_rng(2)
    r_ab, p_ab = rpy_to_matrix(rng.normal(size=3)), rng.normal(size=3)
    r_bc, p_bc = rpy_to_matrix(rng.normal(size=3)), rng.normal(size=3)
    f, tau = rng.normal(size=3), rng.normal(size=3)
    f_b, tau_b = wrench_world_from_sensor(r_bc, p_bc, f, tau)
    f_a, tau_a = wrench_world_from_sensor(r_ab, p_ab, f_b, tau_b)
    r_ac, p_ac = compose(r_ab, p_ab, r_bc, p_bc)
    f_a2, tau_a2 = wrench_world_from_sensor(r_ac, p_ac, f, tau)
    np.testing.assert_allclose(f_a, f_a2, atol=1e-12)
    np.testing.assert_allclose(tau_a, tau_a2, atol=1e-12)


def test_slerp_midpoint_and_keys():
    s = np.sqrt(0.5)
    keys = np.array([[0, 0, 0, 1.0], [0, 0, s, s]])  # 0° and 90° about z
    rots = slerp([0.0, 1.0], keys, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(rots[1], rpy_to_matrix([0, 0, np.pi / 4]), atol=1e-12)
    np.testing.assert_allclose(rots[2], quat_to_matrix(keys[1]), atol=1e-12)


def test_slerp_takes_the_short_way_across_a_quaternion_sign_flip():
    """q and -q are one rotation (a UR controller may report w < 0): 0° and 90° about z,
    the second key stored as (0, 0, -s, -s), still meet at 45°, not at -135°."""
    s = np.sqrt(0.5)
    keys = np.array([[0, 0, 0, 1.0], [0, 0, -s, -s]])
    rots = slerp([0.0, 1.0], keys, [0.5])
    np.testing.assert_allclose(rots[0], rpy_to_matrix([0, 0, np.pi / 4]), atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(keys[1]), quat_to_matrix(-keys[1]), atol=1e-15)
