"""Aligning a pose or joint stream to the wrench stamps (pedloc.io.align)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pedloc.frames import quat_to_matrix
from pedloc.io.align import (
    GAP_FACTOR,
    AlignError,
    align_joints_to_wrench,
    align_pose_to_wrench,
    clean_stamps,
    interpolate_linear,
    interpolate_pose,
)


def motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity translation and constant-rate rotation: both exact to interpolate."""
    pos = np.array([0.5, 0.1, 0.4]) + np.outer(t, [0.02, -0.01, 0.03])
    rot = Rotation.from_euler("xyz", [0.3, -1.2, 0.4]) * Rotation.from_rotvec(np.outer(t, [0.2, -0.5, 0.3]))
    return pos, rot.as_quat()


def test_clean_stamps_sorts_and_drops_duplicates_keeping_the_first():
    t = np.array([0.0, 0.2, 0.1, 0.3, 0.3, 0.4, 0.2])
    index, report = clean_stamps(t)
    assert index.tolist() == [0, 2, 1, 3, 5]
    assert report.count == 7
    assert report.out_of_order == 2  # 0.2 -> 0.1 and 0.4 -> 0.2
    assert report.duplicates == 2
    assert report.median_period_s == pytest.approx(0.1)
    assert report.gaps == ()


def test_clean_stamps_finds_gaps():
    t = np.r_[np.arange(10) * 0.01, 0.09 + 0.05, 0.15]
    _, report = clean_stamps(t)
    assert len(report.gaps) == 1
    start, length = report.gaps[0]
    assert start == pytest.approx(0.09)
    assert length == pytest.approx(0.05)
    assert length > GAP_FACTOR * report.median_period_s
    (note,) = report.notes("/tool_pose")
    assert note.startswith("/tool_pose: 1 gap longer than 3x the median period 10 ms")


def test_interpolate_linear_is_exact_at_keys_and_linear_between():
    keys = np.array([0.0, 0.1, 0.25, 0.4])
    vals = np.array([[1.0, 2.0], [1.1, 2.5], [0.7, 3.0], [0.3, -1.0]])
    out = interpolate_linear(keys, vals, keys)
    assert np.array_equal(out, vals)  # bit for bit, the last key too
    mid = interpolate_linear(keys, vals, [0.05, 0.325])
    np.testing.assert_allclose(mid, [[1.05, 2.25], [0.5, 1.0]], rtol=0, atol=1e-15)


def test_interpolate_linear_rejects_queries_outside_the_span():
    with pytest.raises(ValueError, match="inside the key stamps' span"):
        interpolate_linear([0.0, 1.0], [[0.0], [1.0]], [1.5])


def test_interpolate_pose_is_exact_for_constant_rate_motion():
    keys = np.linspace(0.0, 1.0, 126)
    pos, quat = motion(keys)
    query = np.sort(np.random.default_rng(3).uniform(0.0, 1.0, 500))
    rot_q, pos_q = interpolate_pose(keys, pos, quat, query)
    pos_true, quat_true = motion(query)
    np.testing.assert_allclose(pos_q, pos_true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot_q, quat_to_matrix(quat_true), rtol=0, atol=1e-12)


def test_interpolate_pose_returns_raw_samples_at_keys():
    keys = np.array([0.0, 0.004, 0.008, 0.012])
    pos, quat = motion(keys)
    rot_q, pos_q = interpolate_pose(keys, pos, -quat, keys)  # the sign does not matter
    assert np.array_equal(pos_q, pos)
    assert np.array_equal(rot_q, quat_to_matrix(-quat))


def test_align_drops_wrench_outside_the_pose_span():
    wrench_t = np.arange(100) * 0.002
    pose_t = np.arange(0.01, 0.15, 0.008)
    pos, quat = motion(pose_t)
    keep, rot, pos_k, report = align_pose_to_wrench(wrench_t, pose_t, pos, quat)
    inside = (wrench_t >= pose_t[0]) & (wrench_t <= pose_t[-1])
    assert np.array_equal(keep, inside)
    assert report.dropped_leading == 5
    assert report.dropped_trailing == int(np.count_nonzero(wrench_t > pose_t[-1]))
    assert report.kept == rot.shape[0] == pos_k.shape[0] == int(inside.sum())
    assert report.pose_end_s == pose_t[-1]
    pos_true, quat_true = motion(wrench_t[keep])
    np.testing.assert_allclose(pos_k, pos_true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot, quat_to_matrix(quat_true), rtol=0, atol=1e-12)
    notes = report.notes("/wrench", "/tool_pose")
    assert notes[0] == (
        "/wrench: 5 leading wrench samples dropped (before /tool_pose starts at t = 0.010000 s)"
    )
    assert notes[1].startswith("/wrench: 26 trailing wrench samples dropped (after /tool_pose")


def test_align_sorts_unordered_wrench_and_reports_both_streams():
    wrench_t = np.array([0.0, 0.002, 0.006, 0.004, 0.004, 0.008])
    pose_t = np.array([0.0, 0.004, 0.002, 0.008, 0.008])
    pos, quat = motion(pose_t)
    keep, rot, pos_k, report = align_pose_to_wrench(wrench_t, pose_t, pos, quat)
    assert keep.tolist() == [True, True, True, True, False, True]
    assert report.wrench_index.tolist() == [0, 1, 3, 2, 5]
    assert (report.wrench.out_of_order, report.wrench.duplicates) == (1, 1)
    assert (report.pose.out_of_order, report.pose.duplicates) == (1, 1)
    assert report.exact == 4  # 0.006 lies between pose samples
    pos_true, _ = motion(wrench_t[report.wrench_index])
    np.testing.assert_allclose(pos_k, pos_true, rtol=0, atol=1e-12)
    assert np.array_equal(pos_k[[0, 1, 2, 4]], pos[[0, 2, 1, 3]])
    notes = report.notes("/w", "/p")
    assert "/w: 1 out-of-order stamp (sorted by header stamp)" in notes
    assert "/w: 1 duplicated stamp (dropped; the first message kept)" in notes
    assert "/p: 1 out-of-order stamp (sorted by header stamp)" in notes
    assert "/p: 1 duplicated stamp (dropped; the first message kept)" in notes


def test_align_joints_linear():
    wrench_t = np.arange(50) * 0.002
    joint_t = np.arange(0, 0.1, 0.008)
    joints = np.outer(joint_t, np.arange(1.0, 7.0)) + 0.1
    keep, q, report = align_joints_to_wrench(wrench_t, joint_t, joints)
    np.testing.assert_allclose(q, np.outer(wrench_t[keep], np.arange(1.0, 7.0)) + 0.1, atol=1e-14)
    assert report.dropped_trailing == int(np.count_nonzero(wrench_t > joint_t[-1]))
    assert report.notes() == (report.notes()[0],)  # only the trailing drop
    assert "trailing" in report.notes()[0]


@pytest.mark.parametrize(
    ("pose_t", "match"),
    [
        ([], "no messages; at least 2 distinct stamps"),
        ([0.1], "1 message with 1 distinct stamp; at least 2"),
        ([0.1, 0.1], "2 messages with 1 distinct stamp; at least 2"),
        ([2.0, 3.0], r"the pose stream \(t = 2.0000 .. 3.0000 s\) does not overlap the wrench"),
        ([1.7e9, 1.7e9 + 1], r"\(t = 0.0000 .. 0.9000 s\); they are 1.7e\+09 s apart: stamped "
                             r"by different clocks \(the wall clock, sim time from /clock, a "
                             r"clock counting from boot\)\?$"),
    ],
)
def test_align_errors(pose_t, match):
    pose_t = np.asarray(pose_t, dtype=float)
    pos, quat = motion(pose_t)
    with pytest.raises(AlignError, match=match):
        align_pose_to_wrench(np.arange(10) * 0.1, pose_t, pos.reshape(-1, 3), quat.reshape(-1, 4))


def test_align_rejects_an_empty_wrench_stream():
    pos, quat = motion(np.array([0.0, 1.0]))
    with pytest.raises(AlignError, match="the wrench stream is empty"):
        align_pose_to_wrench([], [0.0, 1.0], pos, quat)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(0, 10_000), min_size=2, max_size=40, unique=True),
    st.lists(st.integers(0, 10_000), min_size=1, max_size=60),
)
def test_coinciding_stamps_come_through_bit_for_bit(pose_ns, extra_ns):
    pose_t = np.array(sorted(pose_ns)) * 1e-4
    wrench_t = np.r_[pose_t, np.array(extra_ns) * 1e-4]
    pos, quat = motion(pose_t)
    keep, rot, pos_k, report = align_pose_to_wrench(wrench_t, pose_t, pos, quat)
    at = np.searchsorted(pose_t, wrench_t[report.wrench_index])
    exact = at < pose_t.size
    exact[exact] = pose_t[at[exact]] == wrench_t[report.wrench_index][exact]
    assert np.array_equal(pos_k[exact], pos[at[exact]])
    assert np.array_equal(rot[exact], quat_to_matrix(quat)[at[exact]])
    assert keep[: pose_t.size].all()
    assert np.all(np.diff(wrench_t[report.wrench_index]) > 0)
