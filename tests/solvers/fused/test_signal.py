"""What the fused method reads off a window: the flat layout, noise levels, the hand's
acceleration, the bins and their packing."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from pedloc.solvers.fused.arrays import cross, cross_rolled, dot
from pedloc.solvers.fused.bins import Packed, bin_means, pack
from pedloc.solvers.fused.signal import Flat, flatten, robust_sigma
from pedloc.solvers.fused.signal import acceleration as _acceleration
from pedloc.window import Window

from ..synthetic import STEM, make_window


def _flat(pos: Sequence[np.ndarray], t: Sequence[np.ndarray]) -> Flat:
    """A Flat of windows given only by their positions (3, n) and stamps (n,)."""
    counts = np.array([p.shape[1] for p in pos], dtype=np.intp)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.intp)
    samples = np.zeros((4, 3, int(counts.sum())))
    samples[3] = np.concatenate(pos, axis=1)
    m = counts.size
    return Flat(samples=samples, stamp=np.concatenate(t),
                starts=starts, counts=counts, origin=np.zeros((m, 3)),
                rot0=np.repeat(np.eye(3)[None], m, axis=0), k0=np.ones(m), l0=np.ones(m))


def acceleration(pos: Sequence[np.ndarray], t: Sequence[np.ndarray], span: float = 0.02
                 ) -> list[np.ndarray]:
    """Each window's acceleration, from one flat pass over all of them."""
    flat = _flat(pos, t)
    acc, _ = _acceleration(flat, span)
    return np.split(acc, flat.starts[1:])


def _sigma(x: Sequence[np.ndarray]) -> np.ndarray:
    """robust_sigma of windows given as (3 g, n) arrays, laid end to end."""
    flat = _flat([np.zeros((3, a.shape[1])) for a in x], [np.zeros(a.shape[1]) for a in x])
    return robust_sigma(np.concatenate(x, axis=1), flat)


def _ramp(n: int = 400, dt: float = 0.002, ramp_s: float = 0.12, speed: float = 0.1
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A straight pull from rest with a raised-cosine speed ramp: positions (3, n)."""
    t = np.arange(n) * dt
    x = np.pi * np.minimum(t, ramp_s) / ramp_s
    s = np.where(t < ramp_s, speed * (t / 2 - ramp_s / (2 * np.pi) * np.sin(x)),
                 speed * (t - ramp_s / 2))
    a = np.where(t < ramp_s, speed * np.pi / (2 * ramp_s) * np.sin(x), 0.0)
    direction = np.array([0.6, -0.64, 0.48])
    return t, s[None, :] * direction[:, None] + np.array([[0.3], [0.1], [0.5]]), a


def test_acceleration_follows_a_smooth_ramp() -> None:
    t, pos, a_true = _ramp()
    acc, dt = _acceleration(_flat([pos], [t]), 0.02)
    assert dt[0] == pytest.approx(0.002)
    inside = slice(20, 330)
    # a triangle-weighted mean over ~80 ms: close to the truth, which it smooths
    assert np.max(np.abs(acc[inside] - a_true[inside])) < 0.15 * a_true.max()
    assert np.max(np.abs(acc[250:330])) < 1e-9       # cruise


def test_acceleration_is_the_triangle_means_second_difference() -> None:
    """Hand-computed: H = 2 samples, positions along x extended back by the first one."""
    t = np.arange(9) * 0.01
    s = np.array([0.0, 0.0, 1.0, 3.0, 6.0, 10.0, 15.0, 21.0, 28.0]) * 1e-3
    pos = np.stack((s, 0 * s, 0 * s))
    acc = acceleration([pos], [t], span=0.02)[0]
    ext = np.concatenate(([0.0] * 3, s))             # 2 H - 1 samples before the start
    tri = np.convolve(ext, [1, 2, 1])[1:-1] / 4.0    # triangle means, centred
    i = np.arange(3, 3 + 5)                          # samples 0..4 (= n - 2 H); then held
    want = (tri[i + 2] - 2 * tri[i] + tri[i - 2]) / (2 * 0.01) ** 2
    np.testing.assert_allclose(acc[:5], want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(acc[5:], want[-1], rtol=1e-9)
    # a constant second difference of 1 mm from the second sample on: 10 m/s^2 where the
    # stencil (samples i - 3 .. i + 3) sees only that
    assert acc[4] == pytest.approx(1e-3 / 0.01**2, rel=1e-9)


def test_acceleration_ignores_a_slow_interpolated_pose_stream() -> None:
    """Poses at a quarter of the rate, interpolated linearly: their kinks are no spikes."""
    t, pos, _ = _ramp()
    keys = np.arange(0, t.size, 4)
    slow = np.stack([np.interp(t, t[keys], pos[k, keys]) for k in range(3)])
    fast, interp = acceleration([pos], [t])[0], acceleration([slow], [t])[0]
    assert np.max(np.abs(interp - fast)) < 0.05 * np.max(np.abs(fast))


def test_acceleration_end_to_end_matches_one_by_one() -> None:
    t, pos, _ = _ramp()
    sizes = (400, 250, 1, 2, 3, 4, 9, 41)       # short windows shorten the stencil
    both = acceleration([pos[:, :n] for n in sizes], [t[:n] for n in sizes])
    for n, got in zip(sizes, both, strict=True):
        np.testing.assert_allclose(got, acceleration([pos[:, :n]], [t[:n]])[0], atol=1e-9)
    assert np.all(both[2] == 0.0)
    assert np.all(both[3] == 0.0)


def test_robust_sigma_measures_white_noise_and_shrugs_off_spikes() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(6, 3000)) * np.array([0.07] * 3 + [0.003] * 3)[:, None]
    sig = _sigma([x])[0]
    np.testing.assert_allclose(sig, [0.07, 0.003], rtol=0.05)
    spiky = x.copy()
    spiky[0, ::100] += 5.0                           # 1 % of samples, 70 sigma
    assert _sigma([spiky])[0, 0] < 1.25 * 0.07


def test_robust_sigma_moves_smoothly_with_each_sample() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 301)) * 0.05
    a, b = _sigma([x[:, 1:]])[0, 0], _sigma([x])[0, 0]
    assert abs(a - b) < 0.02 * a            # one sample more: a fraction of a percent


def test_robust_sigma_end_to_end_equals_one_by_one() -> None:
    rng = np.random.default_rng(2)
    parts = [rng.normal(size=(6, n)) * (1 + j) for j, n in enumerate((500, 350, 2, 40))]
    both = _sigma(parts)
    for j, x in enumerate(parts):
        np.testing.assert_allclose(both[j], _sigma([x])[0], rtol=1e-12)
    assert np.all(both[2] == 0.0)                      # under three samples: none


def test_bins_are_runs_of_consecutive_samples() -> None:
    sizes = (1000, 130, 128, 40)
    flat = _flat([np.zeros((3, n)) for n in sizes], [np.zeros(n) for n in sizes])
    bins = bin_means(flat, 128)
    # b = ceil(n / 128) samples per bin, counted back from the last; the first holds the rest
    np.testing.assert_array_equal(bins.n_bins, [125, 65, 128, 40])
    for j, (n, b) in enumerate(zip(sizes, (8, 2, 1, 1), strict=True)):
        sl = slice(bins.offsets[j], bins.offsets[j] + bins.n_bins[j])
        counts = bins.counts[sl]
        assert counts.sum() == n
        np.testing.assert_array_equal(counts[1:], b)
        assert 1 <= counts[0] <= b
        np.testing.assert_array_equal(bins.starts[sl], flat.starts[j] + np.concatenate(
            ([0], np.cumsum(counts)[:-1])))
        # one window alone is binned as it is among others
        one = bin_means(_flat([np.zeros((3, n))], [np.zeros(n)]), 128)
        np.testing.assert_array_equal(one.starts, bins.starts[sl] - flat.starts[j])
        np.testing.assert_array_equal(one.counts, counts)
        assert one.identity == (b == 1)
    # means are exact for data linear in the sample index
    line = np.arange(flat.stamp.size, dtype=float)
    mid = bins.starts + (bins.counts - 1) / 2
    np.testing.assert_allclose(bins.means(line[None])[0], mid)
    assert bin_means(flat, 0).identity
    assert bin_means(flat, 2000).identity


def test_pack_batch_matches_single() -> None:
    rng = np.random.default_rng(3)
    windows = [make_window(angle_deg=a, n=n, force_noise_n=0.05, torque_noise_nm=0.003, rng=rng)
               for a, n in ((0.0, 90), (40.0, 130))]

    def packed(ws: list[Window]) -> Packed:
        flat = flatten(ws, [STEM] * len(ws))
        bins = bin_means(flat, 0)
        means = np.stack((flat.force, flat.torque, flat.fruit, flat.pos))
        var = np.arange(3 * flat.stamp.size, dtype=float).reshape(3, -1)
        return pack(flat, bins, means, var, np.ones((len(ws), 2)), range(len(ws)))

    both = packed(windows)
    assert both.mask is not None
    assert both.mask[0].sum() == 90
    for j, w in enumerate(windows):
        one = packed([w])
        n = w.n_samples
        for name in ("force", "torque", "fruit", "pos"):
            np.testing.assert_allclose(getattr(both, name)[j, :, :n], getattr(one, name)[0],
                                       atol=1e-12)
        np.testing.assert_allclose(both.pos0[j], one.pos0[0])
        # the torque is about r_a0, where positions are centred
        np.testing.assert_allclose(one.torque[0] + cross(np.broadcast_to(
            w.fruit_w[0][None, :, None], one.force.shape), one.force)[0], w.torque_w.T,
            atol=1e-12)
        np.testing.assert_allclose(one.fruit[0, :, 0], 0.0, atol=1e-15)
        np.testing.assert_allclose(one.pos0[0], w.sensor2world_pos[0] - w.fruit_w[0])
        # the rolled rows: x, y, z, x, y of each array, the arrays views of them
        for p in (one, both):
            rolled = p.rolled
            np.testing.assert_array_equal(rolled[:, :, 3:], rolled[:, :, :2])
            assert np.shares_memory(p.force, rolled)
            np.testing.assert_array_equal(rolled[:, 1, :3], p.torque)
    # padding repeats the last bin
    np.testing.assert_array_equal(both.var_f[0, 90:], both.var_f[0, 89])


def test_dot_and_cross_are_per_sample() -> None:
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 3, 7)), rng.normal(size=(2, 3, 7))
    np.testing.assert_allclose(dot(a, b), np.einsum("mkn,mkn->mn", a, b))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b, axis=1))


def test_cross_rolled_matches_cross() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 3, 7)), rng.normal(size=(2, 3, 7))

    def roll(v: np.ndarray) -> np.ndarray:
        return np.concatenate((v, v[:, :2]), axis=1)

    np.testing.assert_allclose(cross_rolled(roll(a), roll(b)), np.cross(a, b, axis=1))
    out = np.empty((2, 3, 7))
    assert cross_rolled(roll(a), roll(b), out=out) is out


@pytest.mark.parametrize("sigma", [1e-5, 5e-5])
def test_acceleration_does_not_amplify_white_pose_noise(sigma: float) -> None:
    """White pose noise lengthens the stencil until it adds at most about 0.01 m/s²; the
    ramp itself is still followed, and a noiseless ramp keeps the stencil it had."""
    t, pos, a_true = _ramp(n=600, ramp_s=0.12, speed=0.1)
    rng = np.random.default_rng(3)
    noisy = pos + sigma * rng.standard_normal(pos.shape)
    clean_acc = acceleration([pos], [t])[0]
    acc = acceleration([noisy], [t])[0]
    cruise = slice(350, 500)                    # the stencil sees only cruise there
    assert np.std(acc[cruise]) < 0.02
    # the default stencil (10 samples) would have amplified it several times over
    direction = np.array([0.6, -0.64, 0.48])
    along = direction @ noisy
    h, dt = 10, 0.002
    tri = np.convolve(np.convolve(along, np.ones(h) / h, "valid"), np.ones(h) / h, "valid")
    default = (tri[2 * h:] - 2 * tri[h:-h] + tri[:-2 * h]) / (h * dt) ** 2
    assert np.std(default[cruise.start:cruise.stop - 4 * h]) > sigma / 1e-5 * np.std(acc[cruise])
    # the ramp (peak 1.3 m/s²) is still there, smoothed
    assert np.max(acc) == pytest.approx(a_true.max(), rel=0.5)
    # in one batch with a noiseless window, each keeps its own stencil
    both = acceleration([pos, noisy], [t, t])
    np.testing.assert_allclose(both[0], clean_acc, atol=1e-9)
    np.testing.assert_allclose(both[1], acc, atol=1e-9)


def test_acceleration_reads_a_missing_sample_as_the_gap_it_is() -> None:
    """A sample missing from the pull (a lost message, a saturated sample left out) is a
    gap of two periods in the stamps, not a jump of the hand: the acceleration at the
    other samples is the full recording's, alone and in a batch (it read a 0.2 m/s² jolt
    there, which took the weight of some twenty samples about the gap)."""
    t, pos, _ = _ramp()
    keep = np.delete(np.arange(t.size), 250)          # in the cruise: the pull's speed
    full = acceleration([pos], [t])[0]
    np.testing.assert_allclose(acceleration([pos[:, keep]], [t[keep]])[0], full[keep],
                               atol=1e-9)
    both = acceleration([pos, pos[:, keep], pos[:, :300]], [t, t[keep], t[:300]])
    np.testing.assert_allclose(both[1], full[keep], atol=1e-9)
    np.testing.assert_allclose(both[0], full, atol=1e-9)
    _, dt = _acceleration(_flat([pos[:, keep]], [t[keep]]), 0.02)
    assert dt[0] == pytest.approx(0.002)


def test_acceleration_takes_jittered_stamps_for_no_gap() -> None:
    """Stamps late or early by up to 0.35 of a period (steps of 0.3 to 1.7 periods) miss no
    sample: the acceleration is the evenly stamped recording's."""
    t, pos, _ = _ramp()
    jittered = t.copy()
    jittered[1:-1] += np.random.default_rng(3).uniform(-0.35, 0.35, t.size - 2) * 0.002
    assert np.diff(jittered).max() > 1.6 * 0.002
    np.testing.assert_array_equal(acceleration([pos], [jittered])[0],
                                  acceleration([pos], [t])[0])
    np.testing.assert_array_equal(acceleration([pos, pos], [jittered, t])[0],
                                  acceleration([pos, pos], [t, t])[0])


def test_acceleration_of_a_window_whose_stamps_jump_on_stays_within_memory() -> None:
    """A stamp stepped on by far more than the window's length (a clock set forward) is no
    gap of lost samples to fill in: the window keeps its mean interval (filled in, the grid
    had a place per period of the jump, 5e14 for this one, more than any memory holds)."""
    t, pos, _ = _ramp()
    jumped = t.copy()
    jumped[250:] += 1e12
    alone = acceleration([pos], [jumped])[0]
    both = acceleration([pos, pos], [t, jumped])
    assert alone.shape == (t.size,)
    assert np.isfinite(alone).all()
    np.testing.assert_allclose(both[1], alone, atol=1e-9)
    np.testing.assert_allclose(both[0], acceleration([pos], [t])[0], atol=1e-9)


@pytest.mark.parametrize("late", [0.8, -0.8])
def test_acceleration_takes_one_stamp_late_or_early_for_no_gap(late: float) -> None:
    """A stamp late by 0.8 of a period, its neighbours on time (a driver stamping on
    receipt, held up once), makes a step of 1.8 periods and one of 0.2: no sample is
    missing, and the acceleration is the evenly stamped recording's (read as a gap, the
    grid put every later sample a place off and the hand jolted there)."""
    t, pos, _ = _ramp()
    shifted = t.copy()
    shifted[250] += late * 0.002
    np.testing.assert_array_equal(acceleration([pos], [shifted])[0], acceleration([pos], [t])[0])
    np.testing.assert_array_equal(acceleration([pos, pos], [t, shifted])[1],
                                  acceleration([pos, pos], [t, t])[1])
