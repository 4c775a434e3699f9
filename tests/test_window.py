"""The pull window and the hand's motion before it (pedloc.motion) on synthetic signals."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pedloc.config import SignalConfig
from pedloc.errors import DataError
from pedloc.frames import wrench_sensor_from_world
from pedloc.motion import find_pull_start, pose_noise, still_reference
from pedloc.pick import make_pick
from pedloc.window import (
    WindowError,
    extract_window,
    pull_start_and_tare,
    saturated_samples,
    window_end,
)

RATE = 500.0


def _pick(*, still_s=0.5, total_s=2.0, speed=0.02, accel=None, pos_noise=0.0, force_noise=0.0,
          gain=250.0, seed=0, bias=(0.5, -1.0, -7.0), pose_end_s=None):
    """Hand still, then moving along −z_W; force grows with the displacement (N/m = gain)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, total_s, 1.0 / RATE)
    tau = np.clip(t - still_s, 0.0, None)
    s = speed * tau if accel is None else np.where(
        tau < speed / accel, 0.5 * accel * tau**2, speed * tau - 0.5 * speed**2 / accel)
    pos = np.column_stack([np.full_like(t, 0.5), np.zeros_like(t), 0.4 - s])
    pos += rng.normal(scale=pos_noise, size=pos.shape)
    force = np.column_stack([np.zeros_like(t), np.zeros_like(t), gain * s]) + bias
    force += rng.normal(scale=force_noise, size=force.shape)
    torque = np.tile([0.01, 0.02, 0.0], (t.size, 1))
    rot = np.tile(np.eye(3), (t.size, 1, 1))
    return make_pick(t, force, torque, rot, pos, source="synthetic.csv", pose_end_s=pose_end_s)


def _window(pick, **kw):
    return extract_window(pick, fruit_in_sensor=[0.0, 0.0, 0.12], signal=SignalConfig(), **kw)


def test_start_found_exactly_on_a_clean_signal():
    pick = _pick(still_s=0.5)
    w = _window(pick)
    # The first sample with the hand away from rest is at t = 0.502 s.
    assert w.start_s == pytest.approx(0.502)
    # Threshold: 250 N/m × s ≥ 5 N  ⇒  s ≥ 0.02 m ⇒ 1 s of pull at 2 cm/s.
    np.testing.assert_array_less(np.linalg.norm(w.force_w[:-1], axis=1), 5.0)
    assert np.linalg.norm(w.force_w[-1]) >= 5.0
    assert w.end_s == pytest.approx(1.5, abs=2.5e-3)
    # Tare removed the bias; torque tared too.
    np.testing.assert_allclose(w.tare_force_s, [0.5, -1.0, -7.0])
    assert w.n_still == 100  # the last 0.2 s at 500 Hz


def test_start_robust_to_noise_and_a_long_still_hand():
    pick = _pick(still_s=3.0, total_s=5.0, pos_noise=2e-5, force_noise=0.1, seed=4)
    w = _window(pick)
    assert abs(w.start_s - 3.0) < 0.05
    assert w.n_samples > 100


def test_start_traced_back_through_an_acceleration_ramp():
    pick = _pick(still_s=0.6, accel=0.2)
    found = find_pull_start(pick.stamp_s, pick.sensor2world_pos)
    assert found is not None, "the hand moves"
    start, _ = found
    # 10 µm of travel at 0.2 m/s² takes 10 ms: the onset is found within that.
    assert 0.6 <= pick.stamp_s[start] <= 0.6 + 0.012


def test_threshold_never_reached():
    pick = _pick(gain=20.0)  # 20 N/m × 2 cm ≈ 0.4 N at most
    match = r"synthetic\.csv: tared \|F\| peaks at .* never reaching 5 N"
    with pytest.raises(WindowError, match=match) as info:
        _window(pick)
    assert info.value.status == "threshold_not_reached"


def test_no_still_segment_when_moving_from_the_start():
    pick = _pick(still_s=0.0)
    with pytest.raises(WindowError, match="still sample") as info:
        _window(pick)
    assert info.value.status == "no_still_segment"


def test_window_too_short():
    pick = _pick(gain=50_000.0)
    with pytest.raises(WindowError, match="need 10") as info:
        _window(pick)
    assert info.value.status == "window_too_short"


def test_pull_start_given_overrides_detection():
    pick = _pick(still_s=0.5)
    w = _window(pick, pull_start_s=0.3)
    assert w.start_s == pytest.approx(0.3)
    assert w.pull_start_given
    with pytest.raises(WindowError) as info:
        _window(pick, pull_start_s=0.0)
    assert info.value.status == "no_still_segment"


def test_hand_that_never_moves():
    pick = _pick(speed=0.0)
    with pytest.raises(WindowError, match="never moves") as info:
        _window(pick)
    assert info.value.status == "threshold_not_reached"


def test_pose_stream_ending_before_the_window_is_an_error():
    pick = _pick(total_s=1.2, pose_end_s=1.198)
    with pytest.raises(DataError, match="pose stream ends") as info:
        _window(pick)
    assert info.value.status == "missing_stream"


def test_window_in_world_and_s0():
    pick = _pick()
    w = _window(pick)
    np.testing.assert_allclose(w.fruit_w[0], w.sensor2world_pos[0] + [0, 0, 0.12])
    np.testing.assert_allclose(w.world_to_s0(w.fruit0_w), [0.0, 0.0, 0.12], atol=1e-12)


@pytest.mark.parametrize("sigma", [0.0, 1e-5, 5e-5])
@pytest.mark.parametrize("accel", [None, 1.0])
def test_start_found_through_white_pose_noise(sigma, accel):
    """A still hand with white pose noise of σ per axis, then a pull at 3 cm/s (at once, or
    after a 1 m/s² ramp): the start is found within a few samples of the truth (250), and
    the tare keeps its full 0.2 s of still hand."""
    starts = []
    for seed in range(5):
        pick = _pick(still_s=0.5, speed=0.03, accel=accel, pos_noise=sigma, seed=seed)
        w = _window(pick)
        starts.append(w.start_index)
        assert w.n_still >= 95
    # the first moving sample is 251; a ramp's first ~10 µm are not told from the noise
    late = 2 if accel is None else 4 + round(sigma / 1e-5)
    assert all(251 - 2 <= s <= 251 + late for s in starts), starts


def test_pose_noise_level_is_measured_from_first_differences():
    rng = np.random.default_rng(1)
    drift = np.linspace(0.0, 1e-3, 2000)[:, None] * np.array([1.0, 0.0, 0.0])
    assert pose_noise(drift + 3e-5 * rng.standard_normal((2000, 3))) == pytest.approx(
        3e-5, rel=0.1)
    assert pose_noise(drift) == pytest.approx(0.0, abs=1e-12)
    assert pose_noise(drift[:3] + 1.0) == 0.0     # too few samples to tell


@pytest.mark.parametrize("pos_noise", [0.0, 5e-5])
def test_the_start_and_tare_need_nothing_after_the_first_clear_motion(pos_noise):
    """What a stream asks as soon as the hand has moved is what the whole recording says,
    even where the stamps after it come at another rate."""
    pick = _pick(still_s=0.6, accel=0.2, pos_noise=pos_noise, force_noise=0.05, seed=2)
    t = pick.stamp_s.copy()
    _, ref = still_reference(t, pick.sensor2world_pos)
    moved = np.linalg.norm(pick.sensor2world_pos - ref, axis=1)
    first = int(np.flatnonzero(moved > SignalConfig().motion_threshold)[0])
    t[first + 1:] = t[first] + np.cumsum(np.full(t.size - first - 1, 1.0 / 125.0))  # slower
    whole = pull_start_and_tare(t, pick.force_s, pick.torque_s, pick.sensor2world_pos,
                                SignalConfig())
    for k in (first + 1, first + 2, first + 40):
        part = pull_start_and_tare(t[:k], pick.force_s[:k], pick.torque_s[:k],
                                   pick.sensor2world_pos[:k], SignalConfig())
        assert (part.start, part.tare_from) == (whole.start, whole.tare_from)
        np.testing.assert_array_equal(part.tare_force_s, whole.tare_force_s)
    with pytest.raises(WindowError, match="stream: the hand never moves 1 mm") as info:
        pull_start_and_tare(t[:first], pick.force_s[:first], pick.torque_s[:first],
                            pick.sensor2world_pos[:first], SignalConfig(), where="stream")
    assert info.value.status == "threshold_not_reached"


def test_window_of_a_turned_sensor_recording_the_reaction_by_hand():
    """{S} turned 180° about z_W (R = diag(-1, -1, 1)) at p = (0.5 + s, 0, 0.4) m, the hand
    moving along +x_W (s = 0.02 m/s × (t − 0.5 s)); the recording holds the reaction
    (force_sign = -1): recorded F = (0.5, -1, -7) − (250 s, 0, 0) N, recorded
    τ = (0.01, 0.02, 0) − (0, 10 s, 0) N m. By hand, at t = 1.0 s (s = 0.01 m):
    F_S = −recorded, tared = (2.5, 0, 0) N, so F_W = R F_S = (−2.5, 0, 0) N (the stem
    holding the hand back); τ_S tared = (0, 0.1, 0) N m, R τ_S = (0, −0.1, 0) and
    p × F_W = (0.51, 0, 0.4) × (−2.5, 0, 0) = (0, −1.0, 0), so τ_W = (0, −1.1, 0) N m;
    the fruit at (0.03, 0.01, 0.12) m in {S} lies at p + R r_a = (0.48, −0.01, 0.52) m,
    and in {S0} (p0 = (0.50004, 0, 0.4), the first sample at t = 0.502 s) at
    R^T (−0.02004, −0.01, 0.12) = (0.02004, 0.01, 0.12) m."""
    t = np.arange(0.0, 2.0, 1.0 / RATE)
    s = 0.02 * np.clip(t - 0.5, 0.0, None)
    rot = np.tile(np.diag([-1.0, -1.0, 1.0]), (t.size, 1, 1))
    pos = np.column_stack([0.5 + s, np.zeros_like(t), np.full_like(t, 0.4)])
    zero = np.zeros_like(t)
    force_rec = np.array([0.5, -1.0, -7.0]) - np.column_stack([250.0 * s, zero, zero])
    torque_rec = np.array([0.01, 0.02, 0.0]) - np.column_stack([zero, 10.0 * s, zero])
    pick = make_pick(t, force_rec, torque_rec, rot, pos, source="turned.csv", force_sign=-1)
    w = extract_window(pick, fruit_in_sensor=[0.03, 0.01, 0.12], signal=SignalConfig())
    np.testing.assert_allclose(w.tare_force_s, [-0.5, 1.0, 7.0], atol=1e-12)
    np.testing.assert_allclose(w.tare_torque_s, [-0.01, -0.02, 0.0], atol=1e-12)
    assert w.start_s == pytest.approx(0.502)
    j = int(np.flatnonzero(np.isclose(w.stamp_s, 1.0))[0])
    np.testing.assert_allclose(w.force_w[j], [-2.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(w.torque_w[j], [0.0, -1.1, 0.0], atol=1e-9)
    np.testing.assert_allclose(w.fruit_w[j], [0.48, -0.01, 0.52], atol=1e-12)
    np.testing.assert_allclose(w.world_to_s0(w.fruit_w[j]), [0.02004, 0.01, 0.12], atol=1e-12)
    np.testing.assert_allclose(w.world_to_s0(w.fruit0_w), [0.03, 0.01, 0.12], atol=1e-12)
    # round trip: back to {S} and untared, the recording times force_sign
    f_s, tau_s = wrench_sensor_from_world(w.sensor2world_rot, w.sensor2world_pos, w.force_w,
                                          w.torque_w)
    sl = slice(w.start_index, w.end_index + 1)
    np.testing.assert_allclose(-(f_s + w.tare_force_s), force_rec[sl], atol=1e-12)
    np.testing.assert_allclose(-(tau_s + w.tare_torque_s), torque_rec[sl], atol=1e-12)


def test_a_run_of_spikes_neither_ends_the_window_nor_enters_it():
    """Twenty samples of 10 kN from t = 1.2 s (the sensor glitching, no rated range): each
    is far beyond 100 times the window's median, so the window still ends where the clean
    tared |F| first reaches 5 N (250 N/m × 2 cm/s × 1 s: t = 1.5 s), the twenty left out.
    (The spike test once gave up after eight passes and ended the window on a spike.)"""
    pick = _pick()
    force = pick.force_s.copy()
    force[600:620] = (0.0, 0.0, 1e4)
    w = _window(replace(pick, force_s=force))
    assert w.end_s == pytest.approx(1.5, abs=2.5e-3)
    assert np.linalg.norm(w.force_w[-1]) >= 5.0
    assert w.saturated_index == tuple(range(600, 620))
    assert np.linalg.norm(w.force_w, axis=1).max() < 5.1


def _window_end_pass_by_pass(force, torque, signal):
    """The rule as it reads: cut at the first clean sample reaching the threshold, test the
    cut's clean samples for spikes, leave them out, cut again; one spike test a pass."""
    mag = np.linalg.norm(force, axis=1)
    saturated = np.zeros(mag.size, dtype=bool)
    while True:
        reached = np.flatnonzero((mag >= signal.tension_threshold) & ~saturated)
        if not reached.size:
            return None, saturated
        end = int(reached[0])
        clean = np.flatnonzero(~saturated[: end + 1])
        spikes = saturated_samples(force[clean], torque[clean], force[clean], torque[clean],
                                   signal)
        if not spikes.any():
            return end, saturated
        saturated[clean[spikes]] = True


@pytest.mark.parametrize("seed", range(6))
def test_window_end_is_the_rule_pass_by_pass_and_resumes_as_from_scratch(seed):
    """Runs of spikes in force or torque, some below the limits, some samples dipping:
    the window's end and its spikes are the pass-by-pass rule's, and a call resumed from
    an earlier call's spikes over a prefix (a stream's) gives the same."""
    rng = np.random.default_rng(seed)
    n = 400
    force = np.zeros((n, 3))
    force[:, 2] = np.linspace(0.0, 6.0, n) + 0.05 * rng.standard_normal(n)
    torque = 0.01 * rng.standard_normal((n, 3))
    for _ in range(4):
        at, length = int(rng.integers(20, n - 30)), int(rng.integers(1, 25))
        force[at: at + length, 2] = rng.choice([200.0, 300.0, 2e3, 1e5], size=length,
                                               p=[0.02, 0.3, 0.3, 0.38])
        if rng.random() < 0.5:
            torque[at: at + length, 0] = rng.choice([0.0, 200.0], size=length)
    signal = SignalConfig()
    expected = _window_end_pass_by_pass(force, torque, signal)
    end, saturated = window_end(force, torque, force, torque, signal)
    assert end == expected[0]
    stop = n if end is None else end + 1
    np.testing.assert_array_equal(saturated[:stop], expected[1][:stop])
    # resumed: the prefixes on which no end is found yet, each from the one before
    known = np.zeros(0, dtype=bool)
    for upto in range(1, n + 1):
        got, marks = window_end(force[:upto], torque[:upto], force[:upto], torque[:upto],
                                signal, known=known)
        if got is not None:
            break
        known = marks
    assert got == end
    if end is not None:
        np.testing.assert_array_equal(marks[: end + 1], saturated[: end + 1])


def test_a_passive_pull_stores_the_energy_worked_out_by_hand():
    """250 N/m against a hand moving along -z_W: F = +250 s z_W on the hand, so over the
    window to 5 N (s = 0.02 m) the force does W = -1/2 * 250 * 0.02^2 = -0.05 J of work on
    the fruit (it stores 0.05 J): passive, the window stands."""
    w = _window(_pick())
    mean_f = 0.5 * (w.force_w[1:] + w.force_w[:-1])
    work = float(np.einsum("ij,ij->", mean_f, np.diff(w.fruit_w, axis=0)))
    assert work == pytest.approx(-0.05, rel=0.02)


def test_a_force_that_points_with_the_motion_is_refused():
    """The same pick recorded with the opposite sign (force_sign wrong): W = +0.05 J, the
    force straight along the motion (index +1.00), which no stem pulled from rest can do."""
    pick = _pick()
    flipped = replace(pick, force_s=-pick.force_s, torque_s=-pick.torque_s)
    with pytest.raises(WindowError, match=r"synthetic\.csv: the tared force points with the "
                       r"fruit's motion .* 0\.05 J .*\+1\.00 of \|F\| along the motion.*"
                       r"force_sign") as info:
        _window(flipped)
    assert info.value.status == "force_along_motion"


def test_a_pull_across_the_force_is_not_refused():
    """A force at 80 degrees to the motion (mostly across it, a little with it: index
    +0.17) is within the margin: a pull nearly across the stem is not refused on noise."""
    pick = _pick()
    s = np.linalg.norm(pick.sensor2world_pos - pick.sensor2world_pos[0], axis=1)
    angle = np.radians(80.0)
    force = np.column_stack([250.0 * s * np.sin(angle), np.zeros_like(s),
                             -250.0 * s * np.cos(angle)]) + (0.5, -1.0, -7.0)
    w = _window(replace(pick, force_s=force))
    assert w.n_samples > 100


@pytest.mark.parametrize("pull_start_s", [-5.0, 0.0])
def test_a_pull_start_before_the_recording_says_so(pull_start_s):
    """`pull_start = -5` used to read "0 still sample(s) before the pull at t = 0 s", as if
    the recording had said so; the message now names the value given."""
    with pytest.raises(WindowError, match=rf"^synthetic\.csv: pull_start = {pull_start_s:g} s "
                                          r"is at or before the recording's first sample "
                                          r"\(0 s\): nothing still before it") as info:
        _window(_pick(), pull_start_s=pull_start_s)
    assert info.value.status == "no_still_segment"
