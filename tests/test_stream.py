"""The streaming localiser: states, running estimates, the stop, and equality with the batch fit."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pedloc
from pedloc.config import Config, ModelConfig, RobotConfig
from pedloc.errors import ConfigError, DataError
from pedloc.io.bag import read_bag_streams
from pedloc.pick import make_pick
from pedloc.simulate import SimParams, simulate_dataset
from pedloc.stream import STOP_CONSECUTIVE, StreamEvent, StreamingLocalizer, push_pick
from pedloc.stream.pull import SampleBuffers, WorldRows, rotation_row


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> pedloc.Dataset:
    """Three simulated picks: pose CSV, joint CSV, and an mcap bag with a 4x slower pose."""
    root = tmp_path_factory.mktemp("stream") / "ds"
    simulate_dataset(root, n_success=3, n_failed=0, seed=0, progress=False,
                     formats=("csv", "joint-csv", "mcap-pose"), pose_every=4)
    return pedloc.read_dataset(root)


@pytest.fixture(scope="module")
def noisy(tmp_path_factory: pytest.TempPathFactory) -> pedloc.Dataset:
    """Two simulated pose-CSV picks with pose noise (σ 50 µm per axis, 0.1 mrad)."""
    root = tmp_path_factory.mktemp("stream_noisy") / "ds"
    simulate_dataset(root, n_success=2, n_failed=0, seed=3, progress=False,
                     params=SimParams(pose_noise_m=5e-5, orientation_noise_rad=1e-4))
    return pedloc.read_dataset(root)


def _csv(ds: pedloc.Dataset, i: int) -> tuple[Path, np.ndarray]:
    path = ds.pick_path(ds.trials[i])
    return path, np.loadtxt(path, delimiter=",", skiprows=1)


def test_pose_pushes_pass_the_states_and_end_on_the_batch_window(sim: pedloc.Dataset) -> None:
    path, data = _csv(sim, 0)
    batch = pedloc.localize(path, sim.config)
    loc = StreamingLocalizer(sim.config)
    states: list[str] = []
    events: list[StreamEvent] = []
    for row in data:
        events.extend(loc.push(row[0], row[1:4], row[4:7], row[7:10], row[10:14]))
        states.append(loc.state)
        if loc.state == "done":
            break
    seen = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    assert seen == ["waiting", "still", "pulling", "done"]
    kinds = [e.kind for e in events]
    assert kinds[:2] == ["still", "pull_start"]
    assert kinds[-1] == "threshold"
    assert set(kinds[2:-1]) == {"estimate"}
    w = batch.window
    assert events[1].index == w.start_index
    # the final comes on the very sample that crosses the threshold
    assert len(states) == w.end_index + 1
    assert events[-1].index == w.end_index
    assert events[-1].force_n >= sim.config.signal.tension_threshold
    assert loc.final is events[-1].estimate
    assert loc.final is not None, "a threshold event leaves the final estimate"
    assert np.linalg.norm(loc.final.position_w - batch.position_w) <= 1e-4
    assert loc.final.window.n_samples == w.n_samples
    # running estimates at 20 Hz of stamps, each on the window so far
    running = [e for e in events if e.kind == "estimate"]
    assert len(running) == pytest.approx(w.duration_s * 20, abs=2)
    stamps = np.array([e.stamp_s for e in running])
    # (the first may come early: when the hand's motion is first seen, some way into the pull)
    assert np.diff(stamps)[1:] == pytest.approx(0.05, abs=0.005)
    radii: list[float] = []
    for e in running:
        assert e.estimate is not None
        assert e.estimate.window.end_index == e.index
        assert e.estimate.radius95_cm is not None
        assert e.estimate.quality is not None
        radii.append(e.estimate.radius95_cm)
    assert radii[-1] < radii[0]


def _estimate(event: StreamEvent) -> pedloc.Estimate:
    """The Estimate an estimate or stop event carries."""
    assert event.estimate is not None, "an estimate event carries its estimate"
    return event.estimate


def _radius(estimate: pedloc.Estimate) -> float:
    """radius95_cm, which every fused estimate reports."""
    assert estimate.radius95_cm is not None, "fused reports a radius"
    return estimate.radius95_cm


def _same_as_batch(pick: pedloc.Pick | Path, config: pedloc.Config,
                   loc: StreamingLocalizer | None = None) -> pedloc.Estimate:
    """Stream `pick` (unless `loc` has already streamed it to its threshold) and check the
    final against the batch fit: the same window, r_O within 0.1 mm."""
    batch = pedloc.localize(pick, config)
    if loc is None:
        assert not isinstance(pick, Path)
        loc = StreamingLocalizer(config)
        kinds = [e.kind for e in push_pick(loc, pick)]
        assert kinds[-1] == "threshold", loc.message
    assert loc.final is not None, "a threshold event leaves the final estimate"
    w, got = batch.window, loc.final.window
    assert (got.start_index, got.end_index) == (w.start_index, w.end_index)
    assert got.saturated_index == w.saturated_index
    np.testing.assert_allclose(got.tare_force_s, w.tare_force_s, atol=1e-12)
    for name in ("stamp_s", "force_w", "torque_w", "fruit_w", "sensor2world_rot",
                 "sensor2world_pos"):
        np.testing.assert_allclose(getattr(got, name), getattr(w, name), atol=1e-9, err_msg=name)
    assert np.linalg.norm(loc.final.position_w - batch.position_w) <= 1e-4
    return batch


@pytest.mark.parametrize("i", [0, 1])
def test_pose_noise_gives_the_batch_start_and_estimate(noisy: pedloc.Dataset, i: int) -> None:
    pick = pedloc.read_pick(noisy.pick_path(noisy.trials[i]), noisy.config)
    step = np.linalg.norm(np.diff(pick.sensor2world_pos[:50], axis=0), axis=1)
    assert np.median(step) > 2e-5            # the still hand's position really is noisy
    _same_as_batch(pick, noisy.config)


@pytest.mark.parametrize("capacity", [4, 1024])
def test_the_window_built_ahead_is_the_batch_window(sim: pedloc.Dataset, capacity: int,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The threshold's window is built on the sample before, its last row written in place
    after; with buffers of 4 rows they grow all along the pull, and around it."""
    import pedloc.stream.localizer as localizer

    monkeypatch.setattr(localizer, "WorldRows", functools.partial(WorldRows, capacity=capacity))
    monkeypatch.setattr(localizer, "SampleBuffers", lambda _: SampleBuffers(capacity))
    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    batch = _same_as_batch(pick, sim.config)
    assert batch.window.saturated_index == ()        # the clean window, the one built ahead
    # joint pushes: the rows come in one chunk at the threshold, into the same room
    jpath, data = _csv(sim, 1)
    jloc = StreamingLocalizer(sim.config)
    kinds = []
    for row in data:
        kinds += [e.kind for e in jloc.push_joints(row[0], row[1:4], row[4:7], row[7:13])]
        if jloc.state == "done":
            break
    assert kinds[-1] == "threshold", jloc.message
    _same_as_batch(jpath, sim.config, jloc)


def test_the_threshold_finds_its_window_built_on_the_sample_before(
        sim: pedloc.Dataset, noisy: pedloc.Dataset, monkeypatch: pytest.MonkeyPatch) -> None:
    """Near the threshold the force's noise makes most of a sample's rise: the window
    through the next sample is built ahead whenever the noise could take it there, so
    the threshold's push only writes its row and fits."""
    built: list[pedloc.Window] = []
    original = WorldRows.window_ahead

    def window_ahead(self: WorldRows, *args: Any) -> pedloc.Window | None:
        window = original(self, *args)
        if window is not None:
            built.append(window)
        return window

    monkeypatch.setattr(WorldRows, "window_ahead", window_ahead)
    for ds in (sim, noisy):
        for i in range(2):
            pick = pedloc.read_pick(_csv(ds, i)[0], ds.config)
            built.clear()
            loc = StreamingLocalizer(ds.config, estimate_hz=0)
            assert [e.kind for e in push_pick(loc, pick)][-1] == "threshold"
            assert loc.final is not None
            assert any(w is loc.final.window for w in built)


def test_a_saturated_spike_neither_ends_the_window_nor_enters_the_fit(sim: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    w = pedloc.localize(pick, sim.config).window
    force = pick.force_s.copy()
    mid = (w.start_index + w.end_index) // 2
    force[mid] = (2000.0, -1500.0, 900.0)             # far above the threshold: a spike
    force[w.start_index - 20] = (0.0, 0.0, 800.0)      # and one on the still hand
    spiked = dataclasses.replace(pick, force_s=force)
    batch = _same_as_batch(spiked, sim.config)
    assert batch.window.saturated_index == (mid,)
    assert batch.window.end_index == w.end_index
    # with a rated range the rule is the range, and the stream follows it too
    rated = dataclasses.replace(sim.config, signal=dataclasses.replace(
        sim.config.signal, force_range_n=1000.0))
    assert _same_as_batch(spiked, rated).window.saturated_index == (mid,)


def test_a_long_still_hand_changes_nothing(sim: pedloc.Dataset) -> None:
    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    dt = float(np.median(np.diff(pick.stamp_s)))
    k = 5000                                           # ten more seconds of the still hand
    rows = np.arange(k) % 50                           # its first 0.1 s, repeated
    longer = dataclasses.replace(
        pick, stamp_s=np.concatenate((np.arange(k) * dt, pick.stamp_s + k * dt)),
        force_s=np.concatenate((pick.force_s[rows], pick.force_s)),
        torque_s=np.concatenate((pick.torque_s[rows], pick.torque_s)),
        sensor2world_rot=np.concatenate((pick.sensor2world_rot[rows], pick.sensor2world_rot)),
        sensor2world_pos=np.concatenate((pick.sensor2world_pos[rows], pick.sensor2world_pos)))
    assert _same_as_batch(longer, sim.config).window.start_index > k


def test_each_pull_sample_is_moved_to_the_world_frame_as_it_comes() -> None:
    """Hand-computed: {S} turned 90° about z and at p = (1, 2, 3) m; F_S = (1, 0, 0) N (tared)
    gives F_W = (0, 1, 0) N and τ_W = p × F_W = (-3, 0, 1) N m; the fruit at (0, 0, 0.12) in
    {S} lies at (1, 2, 3.12) m."""
    h = np.sqrt(0.5)
    rows = WorldRows(0, np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0, 0, 0.12]), 10)
    # a pose push's quaternion (x, y, z, w), unnormalised (norm 2), to its rotation's row
    r = rotation_row((0.0, 0.0, 2 * h, 2 * h))
    rot = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    np.testing.assert_allclose(np.reshape(r, (3, 3)), rot, atol=1e-15)
    rows.append(r, (1.0, 2.0, 3.0), (1.0, 0.0, 1.0), (0.0, 0.0, 0.0))  # untared F_S
    # the same row, and a second, through the vectorised chunk
    rows.fill(np.array([rot, rot], dtype=float), np.array([[1.0, 2, 3]] * 2),
              np.array([[1.0, 0, 1]] * 2), np.zeros((2, 3)))
    assert rows.end == 3
    for j in range(3):
        np.testing.assert_allclose(rows.force_w[j], (0, 1, 0), atol=1e-15)
        np.testing.assert_allclose(rows.torque_w[j], (-3, 0, 1), atol=1e-15)
        np.testing.assert_allclose(rows.fruit_w[j], (1, 2, 3.12), atol=1e-15)


def _buffers_holding(pick: pedloc.Pick, n: int) -> SampleBuffers:
    """Sample buffers grown from a small capacity to hold the pick's first `n` stamps and
    poses."""
    buf = SampleBuffers(4)
    while buf.capacity < n:
        buf.grow()
    buf.stamp_s[:n], buf.rot[:n], buf.pos[:n] = (pick.stamp_s[:n], pick.sensor2world_rot[:n],
                                                 pick.sensor2world_pos[:n])
    return buf


def test_the_fused_fit_reads_the_rows_where_they_were_written(sim: pedloc.Dataset) -> None:
    """The pull's rows in {W} are laid out as the fused method lays out a window's samples,
    so its fit at the threshold reads them in place: the same values as flattening the
    window, and the same estimate as the fit of the window itself (and of the batch's)."""
    from pedloc.solvers.fused import FusedMethod
    from pedloc.solvers.fused.options import DEFAULT_OPTIONS
    from pedloc.solvers.fused.signal import flatten

    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    batch = pedloc.localize(pick, sim.config)
    w, stem = batch.window, batch.stem
    s, n = w.start_index, w.end_index + 1
    buf = _buffers_holding(pick, n)
    rows = WorldRows(s, w.tare_force_s, w.tare_torque_s,
                     np.asarray(sim.config.model.fruit_in_sensor, dtype=float), w.n_still,
                     capacity=4)                       # it grows as the rows come
    half = (s + n) // 2
    for lo, hi in ((s, half), (half, n)):
        rows.fill(pick.sensor2world_rot[lo:hi], pick.sensor2world_pos[lo:hi],
                  pick.force_s[lo:hi], pick.torque_s[lo:hi])
    window = rows.window(w.end_index, np.zeros(0, dtype=bool), buf, sim.config.signal)
    flat, copied = rows.flat(w.end_index, buf, stem), flatten([window], [stem])
    for name in ("samples", "stamp", "starts", "counts", "origin", "rot0", "k0", "l0"):
        np.testing.assert_array_equal(getattr(flat, name), getattr(copied, name), err_msg=name)
    assert not flat.samples.flags.writeable         # views of the rows, read-only
    in_place = FusedMethod().fit_flat(flat, window, stem, DEFAULT_OPTIONS)
    np.testing.assert_allclose(in_place.position_w, FusedMethod().fit(window, stem).position_w,
                               rtol=0, atol=1e-12)
    assert in_place.radius95_cm == pytest.approx(batch.radius95_cm, rel=1e-9)
    assert np.linalg.norm(in_place.position_w - batch.position_w) <= 1e-9


def test_the_sums_kept_as_rows_come_are_the_fused_methods_own(sim: pedloc.Dataset) -> None:
    """The sums the fused method forms over a window's samples (the wrench's second
    differences, the positions' third differences, |F|^2) are kept as the rows come, one
    at a time or in chunks, and give the same noise levels and accelerations."""
    from pedloc.frames import matrix_to_quat
    from pedloc.solvers.fused.options import DEFAULT_OPTIONS
    from pedloc.solvers.fused.signal import flatten, sample_noise
    from pedloc.solvers.fused.spring import paper_terms

    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    w = pedloc.localize(pick, sim.config).window
    s, n = w.start_index, w.end_index + 1
    buf = _buffers_holding(pick, n)
    fruit = np.asarray(sim.config.model.fruit_in_sensor, dtype=float)
    one, chunks = (WorldRows(s, w.tare_force_s, w.tare_torque_s, fruit, w.n_still, capacity=4)
                   for _ in range(2))
    quats = matrix_to_quat(pick.sensor2world_rot)
    for i in range(s, n):                                  # one at a time, as pushed
        one.append(rotation_row(tuple(quats[i])), tuple(pick.sensor2world_pos[i]),
                   tuple(pick.force_s[i]), tuple(pick.torque_s[i]))
    for lo, hi in ((s, s + 1), (s + 1, s + 3), (s + 3, n)):    # chunks of 1, 2 and the rest
        chunks.fill(pick.sensor2world_rot[lo:hi], pick.sensor2world_pos[lo:hi],
                    pick.force_s[lo:hi], pick.torque_s[lo:hi])
    stem = pedloc.StemModel(stiffness=sim.config.model.stiffness,
                            rest_length=sim.config.model.rest_length)
    window = one.window(w.end_index, np.zeros(0, dtype=bool), buf, sim.config.signal)
    copied = flatten([window], [stem])
    fresh = sample_noise(copied, DEFAULT_OPTIONS)
    for rows in (one, chunks):
        flat = rows.flat(w.end_index, buf, stem)
        assert flat.running is not None
        np.testing.assert_allclose(flat.samples, copied.samples, rtol=0, atol=1e-12)
        kept = sample_noise(flat, DEFAULT_OPTIONS)
        np.testing.assert_allclose(kept.sigma, fresh.sigma, rtol=1e-9)
        np.testing.assert_allclose(kept.force_var, fresh.force_var, rtol=1e-9)
        np.testing.assert_allclose(paper_terms(flat).nf2sum, paper_terms(copied).nf2sum,
                                   rtol=1e-12)
    # and a window that is not the rows written so far has its sums formed by the fit
    assert one.flat(w.end_index - 1, buf, stem).running is None


def test_unknown_fused_options_are_refused_when_the_localiser_is_built(
        sim: pedloc.Dataset) -> None:
    with pytest.raises(ConfigError, match="unknown option 'max_bin'"):
        StreamingLocalizer(sim.config, max_bin=10)
    with pytest.raises(ConfigError, match="max_bins"):
        StreamingLocalizer(sim.config, max_bins=-1)


@pytest.mark.parametrize("model", ["ur3e", "ur5e", "ur10e", "ur16e"])
def test_a_joint_pushs_pose_in_floats_is_the_readers_forward_kinematics(model: str) -> None:
    """A joint push during the pull gets its pose from the same DH chain as the joint-form
    readers (pedloc.kinematics.sensor_pose_from_joints), in floats; and by hand: all joints
    at zero put a UR5e's tool0 at (a2 + a3, -(d4 + d6), d1 - d5) with the sensor 5 cm out."""
    from pedloc.kinematics import get_robot_model, sensor_pose_from_joints
    from pedloc.stream.pull import JointPoses

    robot = get_robot_model(model)
    flange = np.array([0.01, -0.02, 0.05, 0.3, -0.2, 1.1])
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, size=(20, 6))
    rot, pos = sensor_pose_from_joints(robot, q, flange)
    poses = JointPoses(robot, flange)
    for k, joints in enumerate(q.tolist()):
        r, p = poses(tuple(joints))
        np.testing.assert_allclose(np.reshape(r, (3, 3)), rot[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(p, pos[k], rtol=0, atol=1e-14)
    if model == "ur5e":
        r, p = JointPoses(robot, np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]))((0.0,) * 6)
        # tool0's z (the flange's normal) points along -y of base at zero joints
        np.testing.assert_allclose(p, (-0.425 - 0.3922, -(0.1333 + 0.0996) - 0.05,
                                       0.1625 - 0.0997), atol=1e-12)
        np.testing.assert_allclose(np.reshape(r, (3, 3))[:, 2], (0.0, -1.0, 0.0), atol=1e-12)


def test_the_paper_method_fits_at_the_threshold_only(sim: pedloc.Dataset) -> None:
    path, _ = _csv(sim, 0)
    pick = pedloc.read_pick(path, sim.config)
    batch = pedloc.localize(pick, sim.config, method="paper")
    loc = StreamingLocalizer(sim.config, "paper")
    kinds = [e.kind for e in push_pick(loc, pick)]
    assert kinds == ["still", "pull_start", "threshold"]
    assert loc.final is not None, "a threshold event leaves the final estimate"
    assert np.linalg.norm(loc.final.position_w - batch.position_w) <= 1e-4


def test_joint_pushes_go_through_the_readers_kinematics(sim: pedloc.Dataset) -> None:
    path, data = _csv(sim, 1)
    batch = pedloc.localize(path, sim.config)
    loc = StreamingLocalizer(sim.config)
    for row in data:
        loc.push_joints(row[0], row[1:4], row[4:7], row[7:13])
        if loc.state == "done":
            break
    assert loc.final is not None
    assert loc.final.window.end_index == batch.window.end_index
    assert np.linalg.norm(loc.final.position_w - batch.position_w) <= 1e-4


def test_a_slower_pose_stream_is_interpolated_as_the_bag_reader_does(sim: pedloc.Dataset) -> None:
    path = sim.pick_path(sim.trials[2])
    batch = pedloc.localize(path, sim.config)
    raw = read_bag_streams(path, sim.config)
    base = int(raw.wrench_stamp_ns.min())
    wt = (raw.wrench_stamp_ns - base) / 1e9
    pt = (raw.pose_stamp_ns - base) / 1e9
    assert pt.size < wt.size / 3            # the pose really is slower
    merged = sorted([(t, 0, i) for i, t in enumerate(wt)] + [(t, 1, i) for i, t in enumerate(pt)])
    loc = StreamingLocalizer(sim.config)
    for t, kind, i in merged:
        if kind == 0:
            loc.push_wrench(t, raw.wrench[i, :3], raw.wrench[i, 3:])
        else:
            loc.push_pose(t, raw.pose[i, :3], raw.pose[i, 3:])
        if loc.state == "done":
            break
    assert loc.final is not None
    w = batch.window
    assert (loc.final.window.start_index, loc.final.window.end_index) == (w.start_index, w.end_index)
    np.testing.assert_allclose(loc.final.window.sensor2world_pos, w.sensor2world_pos, atol=1e-12)
    assert np.linalg.norm(loc.final.position_w - batch.position_w) <= 1e-4


def test_a_wrench_waits_for_the_pose_after_it(sim: pedloc.Dataset) -> None:
    loc = StreamingLocalizer(sim.config)
    q = (0.0, 0.0, 0.0, 1.0)
    loc.push_wrench(0.000, (0, 0, 1), (0, 0, 0))     # before any pose: dropped later
    loc.push_pose(0.001, (0, 0, 0), q)
    loc.push_wrench(0.002, (0, 0, 1), (0, 0, 0))
    assert loc.n_samples == 0
    loc.push_pose(0.004, (0.002, 0, 0), q)
    assert loc.n_samples == 1
    assert loc.dropped == 1
    assert loc.pick().sensor2world_pos[0] == pytest.approx((0.002 / 3, 0, 0))   # linear


def test_early_stop_comes_before_the_threshold_on_a_sure_estimate(sim: pedloc.Dataset) -> None:
    path, _ = _csv(sim, 0)
    pick = pedloc.read_pick(path, sim.config)
    batch = pedloc.localize(pick, sim.config)
    loc = StreamingLocalizer(sim.config, stop_radius_cm=25.0, stop_min_force_n=1.0)
    events = push_pick(loc, pick)
    kinds = [e.kind for e in events]
    assert kinds[-1] == "stop"
    assert "threshold" not in kinds
    stop = events[-1]
    assert loc.stopped
    assert loc.state == "done"
    assert loc.final is stop.estimate
    assert stop.index < batch.window.end_index
    assert stop.force_n >= 1.0
    running = [e for e in events if e.kind == "estimate"]
    # the stop's radius holds the last two running estimates' spheres about the newest
    assert STOP_CONSECUTIVE == 2
    last, newest = (_estimate(e) for e in running[-2:])
    stop_est = _estimate(stop)
    r_last, r_newest, r_stop = (_radius(e) for e in (last, newest, stop_est))
    assert np.array_equal(stop_est.position_w, newest.position_w)
    gap_cm = 100 * float(np.linalg.norm(newest.position_w - last.position_w))
    held = max(r_newest, r_last + gap_cm)
    assert r_stop == pytest.approx(held)
    assert r_stop >= r_newest
    assert held < 25.0
    for e in running[-2:]:
        assert e.force_n >= 1.0
    # the look before them did not hold: the stop came on the first look that did
    prev = _estimate(running[-3])
    assert max(r_last, _radius(prev)
               + 100 * float(np.linalg.norm(last.position_w - prev.position_w))) >= 25.0 or \
        running[-3].force_n < 1.0
    # nothing is taken after the stop
    assert loc.push(99.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1)) == ()


def _joint_pushes(loc: StreamingLocalizer, data: np.ndarray) -> list[StreamEvent]:
    events: list[StreamEvent] = []
    for row in data:
        events.extend(loc.push_joints(row[0], row[1:4], row[4:7], row[7:13]))
        if loc.state == "done":
            break
    return events + list(loc.finish())


def _timeline(events: list[StreamEvent]) -> list[tuple[str, int, float, float]]:
    return [(e.kind, e.index, e.stamp_s, e.force_n) for e in events]


def test_reset_readies_the_localiser_for_the_next_pick(sim: pedloc.Dataset) -> None:
    """A robot node that keeps one localiser for its picks: once done, pushes are ignored
    (the node may go on feeding it after the stop) until reset(); the next pick then gives
    what a new localiser gives, pushed any way, and the last pick's final is left as it
    was (its window's arrays are views of the buffers: the next pick must not write there)."""
    pick = pedloc.read_pick(_csv(sim, 0)[0], sim.config)
    loc = StreamingLocalizer(sim.config, stop_radius_cm=25.0)
    assert push_pick(loc, pick)[-1].kind == "stop"
    kept, estimates = loc.final, loc.estimates
    assert kept is not None
    names = ("stamp_s", "force_w", "torque_w", "fruit_w", "sensor2world_rot", "sensor2world_pos")
    before = {name: getattr(kept.window, name).copy() for name in names}
    n_estimates = len(estimates)
    assert push_pick(loc, pick) == []                 # done: ignored
    loc.reset()
    assert (loc.state, loc.final, loc.stopped, loc.status, loc.message, loc.estimates,
            loc.n_samples, loc.dropped, loc.pull_start_index) == (
                "waiting", None, False, "ok", "", [], 0, 0, None)
    # the next pick by joint pushes (another recording), as a new localiser takes it
    _, data = _csv(sim, 1)
    got = _joint_pushes(loc, data)
    fresh = StreamingLocalizer(sim.config, stop_radius_cm=25.0)
    want = _joint_pushes(fresh, data)
    assert _timeline(got) == _timeline(want)
    assert got[-1].kind == "stop"
    assert loc.final is not None
    assert fresh.final is not None
    assert np.array_equal(loc.final.position_w, fresh.final.position_w)
    assert loc.final.radius95_cm == fresh.final.radius95_cm
    # what the last pick gave is as it was
    for name in names:
        np.testing.assert_array_equal(getattr(kept.window, name), before[name], err_msg=name)
    assert len(estimates) == n_estimates
    # a reset during the pull drops what was pushed so far
    loc.reset()
    for row in data:
        loc.push_joints(row[0], row[1:4], row[4:7], row[7:13])
        if loc.state == "pulling":
            break
    assert loc.state == "pulling"
    loc.reset()
    assert _timeline(_joint_pushes(loc, data)) == _timeline(want)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_localiser_copied_during_the_pull_goes_on_as_the_original(
        sim: pedloc.Dataset, how: str) -> None:
    """The pull's buffers are views of one another (the rotations' rows of 9, the fused
    layout of the rows in {W}, the window built ahead of the threshold): a copy or a
    pickle made each an array of its own, so a localiser sent to another process during
    the pull wrote its rows where its fit did not read them (a wrong or non-finite final)."""
    import copy
    import pickle

    path, data = _csv(sim, 0)
    batch = pedloc.localize(path, sim.config)
    end = batch.window.end_index
    names = ("stamp_s", "force_w", "torque_w", "fruit_w", "sensor2world_rot", "sensor2world_pos")

    def pushed(loc: StreamingLocalizer, rows: np.ndarray) -> StreamingLocalizer:
        for row in rows:
            loc.push(row[0], row[1:4], row[4:7], row[7:10], row[10:14])
            if loc.state == "done":
                break
        return loc

    want = pushed(StreamingLocalizer(sim.config), data)
    assert want.final is not None
    for at in (batch.window.start_index + 40, end - 1):     # mid-pull; the window built ahead
        loc = pushed(StreamingLocalizer(sim.config), data[: at + 1])
        assert loc.state == "pulling"
        loc = copy.deepcopy(loc) if how == "deepcopy" else pickle.loads(pickle.dumps(loc))
        pushed(loc, data[at + 1:])
        assert loc.final is not None, loc.message
        assert np.array_equal(loc.final.position_w, want.final.position_w)
        for name in names:
            np.testing.assert_array_equal(getattr(loc.final.window, name),
                                          getattr(want.final.window, name), err_msg=name)


def test_no_stop_below_the_minimum_force(sim: pedloc.Dataset) -> None:
    path, _ = _csv(sim, 0)
    pick = pedloc.read_pick(path, sim.config)
    free = [e for e in push_pick(StreamingLocalizer(sim.config), pick) if e.kind == "estimate"]
    floor = 0.5 * (free[-3].force_n + free[-2].force_n)    # only the last two are above it
    assert free[-2].force_n > floor > max(e.force_n for e in free[:-2])
    loc = StreamingLocalizer(sim.config, stop_radius_cm=1000.0, stop_min_force_n=floor)
    events = push_pick(loc, pick)
    assert events[-1].kind == "stop"
    assert events[-1].index == free[-1].index
    assert events[-1].force_n > floor


def test_a_hand_that_never_moves_ends_without_an_estimate(sim: pedloc.Dataset) -> None:
    loc = StreamingLocalizer(sim.config)
    kinds = []
    for i in range(200):
        kinds += [e.kind for e in loc.push(i * 0.002, (0, 0, 1), (0, 0, 0), (0.5, 0, 0.3),
                                           (0, 0, 0, 1))]
    assert kinds == ["still"]
    assert loc.state == "still"
    (event,) = loc.finish()
    assert event.kind == "error"
    assert event.status == "threshold_not_reached"
    assert loc.final is None


def test_bad_input_is_named(sim: pedloc.Dataset) -> None:
    loc = StreamingLocalizer(sim.config)
    with pytest.raises(DataError, match=r"t = 0.0 s: quaternion norm 2, expected 1"):
        loc.push(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 2))
    with pytest.raises(DataError, match=r"t = 0.0 s: stamp, force or torque is not finite"):
        loc.push(0.0, (float("nan"), 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))
    loc.push(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))
    assert loc.push(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1)) == ()
    assert loc.dropped == 1
    with pytest.raises(DataError, match="push_joints after pose pushes"):
        loc.push_joints(0.1, (0, 0, 0), (0, 0, 0), (0,) * 6)
    with pytest.raises(ConfigError, match=r"stop_radius_cm = -1\.0: expected a positive number"):
        StreamingLocalizer(sim.config, stop_radius_cm=-1.0)
    with pytest.raises(ConfigError, match="unknown method 'nope'"):
        StreamingLocalizer(sim.config, "nope")


def test_evaluate_stream_adds_the_streaming_columns(sim: pedloc.Dataset, tmp_path: Path) -> None:
    import csv

    from pedloc.cli import main
    from pedloc.evaluate.stream import STREAM_COLUMNS

    out = tmp_path / "ev"
    assert main(["evaluate", str(sim.root), "--out", str(out), "--stream", "--no-figures",
                 "--no-progress", "--stop-radius-cm", "25"]) == 0
    with (out / "estimates.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    for row, trial in zip(rows, sim.trials, strict=True):
        assert row["status"] == "ok"
        assert all(row[c] != "" for c in STREAM_COLUMNS)
        batch = pedloc.localize(sim.pick_path(trial), sim.config)
        assert row["stopped"] == "true"
        assert float(row["stop_time_s"]) < batch.window.duration_s
        assert 1.0 <= float(row["stop_force_n"]) < 5.0
        assert float(row["push_us_median"]) <= float(row["push_us_p99"])
        assert float(row["final_latency_us"]) > 0
    assert main(["evaluate", str(sim.root), "--out", str(tmp_path / "x"),
                 "--stop-radius-cm", "2"]) == 2


def test_the_stream_figure_is_drawn(sim: pedloc.Dataset, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import dataclasses

    from pedloc.evaluate.stream import stream_figure

    from . import figure_checks

    one = dataclasses.replace(sim, trials=sim.trials[:1])     # a few seconds of fits
    with figure_checks.capture(monkeypatch) as figures:
        out = stream_figure(one, tmp_path / "stream_stop.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figure_checks.problems(figures[0]) == []


def test_the_stop_radius_holds_the_last_two_spheres() -> None:
    """Hand-computed: estimates 1 cm apart with radii 1.5 and 1.2 cm hold a sphere of
    max(1.2, 1.5 + 1) = 2.5 cm about the newer; R = 3 stops on it, R = 2.5 does not."""
    from types import SimpleNamespace

    from pedloc.stream import StopRule

    def est(x_cm: float, r_cm: float | None) -> Any:
        return SimpleNamespace(position_w=np.array([x_cm / 100, 0.0, 0.0]), radius95_cm=r_cm)

    rule = StopRule(3.0, min_force_n=1.0)
    assert rule.look(est(0.0, 1.5), 2.0) is None          # one look is not enough
    assert rule.look(est(1.0, 1.2), 2.0) == pytest.approx(2.5)
    strict = StopRule(2.5, min_force_n=1.0)
    strict.look(est(0.0, 1.5), 2.0)
    assert strict.look(est(1.0, 1.2), 2.0) is None        # not below R
    # a look below the minimum force, or without a radius, starts the count again
    for broken in ((est(0.5, 0.1), 0.5), (est(0.5, None), 2.0)):
        rule = StopRule(3.0, min_force_n=1.0)
        rule.look(est(0.0, 1.5), 2.0)
        assert rule.look(*broken) is None
        assert rule.look(est(1.0, 1.2), 2.0) is None
        assert rule.look(est(1.0, 1.2), 2.0) == pytest.approx(1.2)


#: The straight pulls below: the stem's k and l, the fruit 12 cm along z_S.
LINE_CONFIG = Config(model=ModelConfig(632.0, 0.08, (0.0, 0.0, 0.12)))


def _straight_pull(still_s: float = 0.5, speed: float = 0.02) -> pedloc.Pick:
    """{S} unturned, still for `still_s`, then moving along -z_W at `speed` (m/s) for up to
    1.5 s; the force along z grows 400 N/m with the travel, over a bias."""
    t = np.arange(0.0, 1.5, 0.002)
    s = speed * np.clip(t - still_s, 0.0, None)
    pos = np.column_stack([np.full_like(t, 0.5), np.zeros_like(t), 0.4 - s])
    force = np.column_stack([np.zeros_like(t), np.zeros_like(t), 400.0 * s]) + (0.5, -1.0, -7.0)
    return make_pick(t, force, np.zeros_like(force), np.tile(np.eye(3), (t.size, 1, 1)), pos,
                     source="synthetic.csv")


@pytest.mark.parametrize(("still_s", "speed"), [(0.0, 0.03), (0.01, 0.1), (0.04, 0.1)])
def test_a_hand_that_moves_within_the_reference_period_gets_the_batch_answer(
        still_s: float, speed: float) -> None:
    """The still hand's reference is the median over the first 0.1 s; a hand that moved
    1 mm from it within that time gets the batch's answer from the stream (here: too few
    still samples to tare on), not one from a reference taken over fewer samples."""
    pick = _straight_pull(still_s, speed)
    with pytest.raises(pedloc.WindowError) as info:
        pedloc.localize(pick, LINE_CONFIG)
    assert info.value.status == "no_still_segment"
    loc = StreamingLocalizer(LINE_CONFIG)
    events = push_pick(loc, pick)
    assert (events[-1].kind, events[-1].status) == ("error", "no_still_segment")
    assert "still sample(s) before the pull" in events[-1].message


def test_a_sample_whose_square_overflows_is_a_spike_in_the_stream_too() -> None:
    """1e200 N in one still sample and one pull sample: its square overflows a float (as
    x ** 2 it raised OverflowError); the batch leaves both out, and so does the stream."""
    pick = _straight_pull()
    force = pick.force_s.copy()
    force[[100, 400]] = (0.0, 1e200, 0.0)
    spiked = dataclasses.replace(pick, force_s=force)
    assert _same_as_batch(spiked, LINE_CONFIG).window.saturated_index == (400,)


def test_a_run_of_spikes_is_left_out_as_the_batch_leaves_it_out() -> None:
    """Twenty samples of 10 kN mid-pull: the stream ends on the same clean sample."""
    pick = _straight_pull()
    force = pick.force_s.copy()
    force[400:420] = (0.0, 0.0, 1e4)
    spiked = dataclasses.replace(pick, force_s=force)
    assert _same_as_batch(spiked, LINE_CONFIG).window.saturated_index == tuple(range(400, 420))


@pytest.mark.parametrize("lag", [1, 10, 70])
def test_a_wrench_stream_that_lags_the_pose_stream_finds_its_poses(lag: int) -> None:
    """Each wrench sample comes `lag` pose messages after the pose of its stamp (topics
    from two nodes): its pose is still there to interpolate (the aligner once kept the
    last two of every 64, so a lag of 10 raised ValueError and one of 70 lost the still
    hand)."""
    pick = _straight_pull()
    quats = pedloc.frames.matrix_to_quat(pick.sensor2world_rot)
    loc = StreamingLocalizer(LINE_CONFIG)
    n = pick.n_samples
    for i in range(n + lag):
        if i < n:
            loc.push_pose(pick.stamp_s[i], pick.sensor2world_pos[i], quats[i])
        if 0 <= i - lag < n:
            j = i - lag
            loc.push_wrench(pick.stamp_s[j], pick.force_s[j], pick.torque_s[j])
        if loc.state == "done":
            break
    assert loc.state == "done", loc.message
    assert loc.dropped == 0
    _same_as_batch(pick, LINE_CONFIG, loc)


def test_a_malformed_push_is_named() -> None:
    """Vectors of the wrong length or not numbers: pedloc's one-line error naming the
    sample and the field (they raised bare unpacking errors)."""
    loc = StreamingLocalizer(LINE_CONFIG)
    cases: list[tuple[tuple[Any, ...], str]] = [
        ((0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 1)),
         r"^sample at t = 0\.0 s: quaternion: expected 4 numbers, found \(0, 0, 1\)$"),
        ((0.0, (0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1)),
         r"^sample at t = 0\.0 s: force: expected 3 numbers, found \(0, 0\)$"),
        ((0.0, (0, 0, 0), (0, 0, "x"), (0, 0, 0), (0, 0, 0, 1)),
         r"^sample at t = 0\.0 s: torque: expected 3 numbers, found \(0, 0, 'x'\)$"),
        ((0.0, (0, 0, 0), (0, 0, 0), None, (0, 0, 0, 1)),
         r"^sample at t = 0\.0 s: position: expected 3 numbers, found None$"),
        (("soon", (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1)),
         r"^sample: stamp: expected a number, found 'soon'$"),
    ]
    for args, match in cases:
        with pytest.raises(DataError, match=match):
            loc.push(*args)
    assert loc.n_samples == 0
    loc.push(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(DataError, match=r"^sample after t = 0\.0 s: stamp is not finite$"):
        loc.push(float("nan"), (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))   # not dropped
    assert loc.dropped == 0
    aligned = StreamingLocalizer(LINE_CONFIG)
    with pytest.raises(DataError, match=r"^sample at t = 0\.0 s: force: expected 3 numbers"):
        aligned.push_wrench(0.0, (0, 0, 0, 0), (0, 0, 0))
    with pytest.raises(DataError, match=r"^sample at t = 0\.0 s: quaternion: expected 4 numbers"):
        aligned.push_pose(0.0, (0, 0, 0), (0, 0, 1))
    with pytest.raises(DataError, match=r"^sample at t = 0\.0 s: joints: expected 6 numbers"):
        StreamingLocalizer(dataclasses.replace(LINE_CONFIG, robot=RobotConfig("ur5e", (0.0,) * 6))
                           ).push_joints(0.0, (0, 0, 0), (0, 0, 0), (0, "a"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"\[robot\]: missing; push_joints needs the arm's"):
        StreamingLocalizer(LINE_CONFIG).push_joints(0.0, (0, 0, 0), (0, 0, 0), (0,) * 6)


def test_poses_kept_for_a_wrench_stream_that_stopped_are_bounded(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Poses newer than the last wrench sample are kept for wrench samples yet to come,
    but not without end (here at most 100, trimmed by halves)."""
    from pedloc.stream import align

    monkeypatch.setattr(align, "_MAX_POSES", 100)
    aligner = align.PoseAligner()
    aligner.add_pose(0.0, (0, 0, 0), (0, 0, 0, 1))
    aligner.add_wrench(0.0005, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for i in range(1, 1000):
        aligner.add_pose(i * 0.001, (0, 0, 0), (0, 0, 0, 1))
        assert len(list(aligner.ready())) == (1 if i == 1 else 0)
    assert len(aligner._pose_t) <= 200


@pytest.mark.parametrize("method", ["fused", "paper"])
def test_stem_overrides_are_checked_for_every_method(method: str) -> None:
    """As localize checks them: the paper's method took k = -5 N/m or NaN unchecked, and
    a k that is not a number raised a bare ValueError."""
    for name, value, match in (("stiffness", -5.0, r"^stiffness: expected a number from 10 to "),
                               ("stiffness", float("nan"), r"^stiffness: expected .* found nan"),
                               ("rest_length", "x", r"^rest_length: expected a number, found 'x'")):
        with pytest.raises(ConfigError, match=match):
            StreamingLocalizer(LINE_CONFIG, method, **{name: value})  # type: ignore[arg-type]
    assert StreamingLocalizer(LINE_CONFIG, method, stiffness=700).stem.stiffness == 700.0


def test_a_force_along_the_motion_is_refused_as_the_batch_refuses_it() -> None:
    """The straight pull recorded with the opposite sign: the batch window is
    force_along_motion, and the stream ends with the same status, giving no running
    estimate (and so no stop) on the way."""
    pick = _straight_pull()
    flipped = dataclasses.replace(pick, force_s=-pick.force_s, torque_s=-pick.torque_s)
    with pytest.raises(pedloc.WindowError) as info:
        pedloc.localize(flipped, LINE_CONFIG)
    assert info.value.status == "force_along_motion"
    loc = StreamingLocalizer(LINE_CONFIG, stop_radius_cm=100.0)
    events = push_pick(loc, flipped)
    assert (events[-1].kind, events[-1].status) == ("error", "force_along_motion")
    assert not [e for e in events if e.kind in ("estimate", "stop")]
    assert loc.final is None


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"estimate_hz": "20"}, r"estimate_hz = '20': expected a number"),
    ({"estimate_hz": None}, r"estimate_hz = None: expected a number"),
    ({"estimate_hz": True}, r"estimate_hz = True: expected a number"),
    ({"stop_radius_cm": "2"}, r"stop_radius_cm = '2': expected a number"),
    ({"stop_min_force_n": np.array([1.0])}, r"stop_min_force_n = array\(\[1\.\]\): expected a number"),
    ({"detect_hz": None}, r"detect_hz = None: expected a number"),
])
def test_a_setting_that_is_not_a_number_is_named(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        StreamingLocalizer(LINE_CONFIG, **kwargs)


@pytest.mark.parametrize("config", [None, "examples/proxy_picks/dataset.toml"])
def test_a_config_that_is_not_a_config_is_named(config: Any) -> None:
    with pytest.raises(pedloc.UsageError, match=r"config: expected a pedloc Config"):
        StreamingLocalizer(config)


def test_the_paper_methods_options_are_refused_when_the_localiser_is_built() -> None:
    with pytest.raises(ConfigError, match=r"method 'paper': unknown option 'foo'"):
        StreamingLocalizer(LINE_CONFIG, "paper", foo=1)
    with pytest.raises(ConfigError, match=r"paper: max_restarts = -1: expected an integer"):
        StreamingLocalizer(LINE_CONFIG, "paper", max_restarts=-1)


def test_finishing_a_stream_that_pushed_nothing_says_why_once() -> None:
    loc = StreamingLocalizer(LINE_CONFIG)
    (event,) = loc.finish()
    assert (event.kind, event.status) == ("error", "unreadable")
    assert (loc.state, loc.status, loc.message) == ("done", "unreadable", "no samples")
    assert loc.finish() == ()


def test_mixing_pushes_names_the_push_methods() -> None:
    loc = StreamingLocalizer(LINE_CONFIG)
    loc.push(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(DataError, match=r"push_wrench/push_pose after pose pushes \(push\)"):
        loc.push_wrench(0.1, (0, 0, 0), (0, 0, 0))
    loc = StreamingLocalizer(LINE_CONFIG)
    loc.push_pose(0.0, (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(DataError, match=r"push after aligned pushes \(push_wrench/push_pose\)"):
        loc.push(0.1, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))


def test_an_estimate_that_is_not_ok_is_neither_run_on_nor_final(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A fit whose r_O lies 10 m off (diverged) or is NaN (non_finite): the stream gives
    no running estimate or stop on it, and ends with an error event naming the status,
    as the batch gives that status, not a threshold event a robot would move to."""
    from pedloc.solvers.base import check_estimate
    from pedloc.stream.fit import WindowFit

    fit = WindowFit.__call__
    pick = _straight_pull()
    for shift, status in ((10.0, "diverged"), (float("nan"), "non_finite")):
        def off(self: WindowFit, *args: Any, shift: float = shift) -> pedloc.Estimate:
            est = fit(self, *args)
            return check_estimate(dataclasses.replace(est, position_w=est.position_w + shift))

        monkeypatch.setattr(WindowFit, "__call__", off)
        loc = StreamingLocalizer(LINE_CONFIG, estimate_hz=50.0, stop_radius_cm=1e6)
        events = push_pick(loc, pick)
        assert [e.kind for e in events] == ["still", "pull_start", "error"]
        assert (events[-1].status, events[-1].estimate) == (status, None)
        assert (loc.status, loc.final, loc.estimates) == (status, None, [])
        assert loc.message == events[-1].message


def test_the_window_settings_are_checked_as_the_batch_checks_them() -> None:
    """A hand-built Config skips read_config's checks: window_for refused a fruit 5 m
    from the sensor or a threshold of 0 N, and the localiser took them."""
    far = dataclasses.replace(LINE_CONFIG, model=ModelConfig(632.0, 0.08, (0.0, 0.0, 5.0)))
    zero = dataclasses.replace(LINE_CONFIG, signal=dataclasses.replace(LINE_CONFIG.signal,
                                                                       tension_threshold=0.0))
    for config, match in ((far, r"fruit_in_sensor: expected a point within 0.5 m"),
                          (zero, r"tension_threshold: expected a number from 0.1 to 200 N")):
        with pytest.raises(ConfigError, match=match):
            pedloc.window_for(_straight_pull(), config)
        with pytest.raises(ConfigError, match=match):
            StreamingLocalizer(config)


def test_a_stamp_that_is_not_a_number_is_named_on_the_aligned_pushes() -> None:
    """push_wrench took a NaN stamp (it waited for a pose forever, neither paired nor
    counted as dropped) and raised float()'s TypeError for None; a NaN pose stamp was
    called a position that is not finite."""
    for push, match in (
            (lambda loc: loc.push_wrench(float("nan"), (0, 0, 0), (0, 0, 0)),
             r"^sample at t = nan s: stamp is not finite$"),
            (lambda loc: loc.push_wrench(None, (0, 0, 0), (0, 0, 0)),
             r"^sample: stamp: expected a number, found None$"),
            (lambda loc: loc.push_pose(float("nan"), (0, 0, 0), (0, 0, 0, 1)),
             r"^pose at t = nan s: stamp is not finite$")):
        with pytest.raises(DataError, match=match):
            push(StreamingLocalizer(LINE_CONFIG))


@pytest.mark.parametrize("sign", [0, 2, True])
def test_a_force_sign_that_is_not_one_or_minus_one_is_refused(sign: Any) -> None:
    """Each push is multiplied by it: a hand-built SignalConfig(force_sign=0) zeroed every
    wrench and ended the pick as threshold_not_reached."""
    config = dataclasses.replace(LINE_CONFIG, signal=dataclasses.replace(LINE_CONFIG.signal,
                                                                         force_sign=sign))
    with pytest.raises(ConfigError, match=r"\[signal\] force_sign: expected 1 or -1, found "):
        StreamingLocalizer(config)
