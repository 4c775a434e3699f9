r"""What ``--method fused`` reads off the raw samples before it fits: the samples laid end
to end, their noise levels and the hand's acceleration, and from those each sample's
force variance (the bins, :mod:`.bins`, average them).

Everything here is a smooth (at worst Lipschitz) function of the samples, so that
recordings of the same pick that differ by rounding, or whose pose stream was sampled
slower and interpolated, give the same weights.

Layout
------
The raw samples of every window of a batch are laid end to end, component-major
(:class:`Flat`: ``(3, N)`` per quantity, ``N`` the samples of all picks): the noise
levels, the acceleration and the paper's MSE are per-sample passes over that, with
per-pick sums by ``np.add.reduceat``, no padding and no loop over picks or samples.

Noise levels
------------
:math:`\sigma_F` and :math:`\sigma_\tau` are measured in the window itself (every raw
sample), from the second differences of the force and of the torque about the sensor:
white noise of variance
:math:`\sigma^2` gives second differences of variance :math:`6\sigma^2`; a smooth pull has
nearly none. Their median (MAD) is robust but moves by a whole order statistic when a
sample is added, so the estimate is the mean square of the second differences clipped at
three MAD-σ (Huber-type, corrected for the clipping), which moves smoothly with each
sample.

The hand's acceleration
-----------------------
A central second difference over a few milliseconds amplifies what a pose stream holds
at that scale: stamp jitter, rounding, and the kinks of a pose stream recorded slower
than the wrench and interpolated linearly (its acceleration is zero between pose keys and
a spike at each). The pull is straight, so the positions are projected on the travel
direction, and the acceleration along it is the second difference, ``H`` samples apart,
of *triangle* means (a box of ``H`` samples convolved with itself; ``H dt`` ≈
``accel_span_s``, longer than a slow pose stream's period):

.. math::
    a_i = \frac{\bar s_{i+H} - 2\bar s_i + \bar s_{i-H}}{(H\,dt)^2},

linear in the positions, so as smooth as they are; the triangle suppresses periodic
ripple far better than a box. The hand is still before the pull's start, so the
positions are extended back by the first one; near the window's end the stencil would
leave it and the last samples take the nearest value from inside. Time enters through the
window's mean sample interval ``dt`` alone: the poses of a recording are sampled on the
controller's clock, while the stamps carry the transport's jitter. A window that misses
samples (a step of 1.75 periods or more: a lost message, a saturated sample left out;
the stamps' jitter stays well below that) runs the stencil on its sampling grid, its
positions filled in linearly at the missing places, so that a gap is no jolt of the
hand. Accelerations below
``accel_resolution_m_s2`` are faded out smoothly (the pose stream's noise).

Per-sample force variance
-------------------------
While the hand accelerates (the speed ramp), its inertia adds :math:`-m\,a_i` to the
force, and

.. math::
    \sigma_{F,i}^2 = \sigma_F^2 + n_c\,(m_\text{hand}\,a_i)^2

down-weights those samples in every block (:math:`n_c` samples per
``inertia_correlation_s``: the inertial error does not average down). The floors
``force_noise_floor_n`` and ``torque_noise_floor_nm`` keep a noiseless recording's
weights finite; the errors-in-variables terms take the unfloored :math:`\sigma_F^2`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray

from ..._typing import Array
from ...model import StemModel
from ...window import Window
from .arrays import cross
from .options import FusedOptions

__all__ = ["Flat", "Running", "SampleNoise", "acceleration", "flatten", "robust_sigma",
           "sample_noise"]

Index = NDArray[np.intp]


@dataclass(frozen=True)
class Running:
    r"""What the passes over one window's raw samples below sum, summed as the samples came
    by a caller that writes them one at a time (the streaming localiser), so that the fit
    does not pass over them again: the same quantities, up to the order of the additions.

    Attributes
    ----------
    d2 : ndarray, shape (6, N - 2)
        Second differences of the force and of the torque about the sensor
        (:math:`\tau - p \times F`, that is :math:`R\,\tau_S`), column c centred on
        sample c + 1 (:func:`robust_sigma`).
    abs_d2 : ndarray, shape (6,)
        Σ |d2| per row.
    abs_d3 : ndarray, shape (3,)
        Σ over the window of the positions' absolute third differences, per axis
        (:func:`noise_span`).
    force_sq : float
        Σ |F|² (:func:`.spring.paper_terms`).
    """

    d2: Array
    abs_d2: Array
    abs_d3: Array
    force_sq: float


@dataclass
class Flat:
    """The raw samples of m windows laid end to end, as the windows hold them.

    Nothing is centred here: every pass over the raw samples is either invariant to a
    constant (noise, acceleration) or takes the pick's point in {W} (the paper's MSE), and
    centring on r_a0 is linear, so :func:`.bins.pack` applies it to the bin means.

    Attributes
    ----------
    samples : ndarray, shape (4, 3, N)
        Force, torque, fruit and pos below, one buffer (N: the samples of all windows).
    force : ndarray, shape (3, N)
        Tared force in {W}, N.
    torque : ndarray, shape (3, N)
        Tared torque about {W}'s origin, in {W}, N m.
    fruit : ndarray, shape (3, N)
        Fruit centre r_a,i in {W}, m.
    pos : ndarray, shape (3, N)
        Sensor origin in {W}, m.
    stamp : ndarray, shape (N,)
        Time, s.
    starts, counts : ndarray of int, shape (m,)
        Each window's first sample and its number of samples.
    origin : ndarray, shape (m, 3)
        r_a0 in {W} (where :func:`.bins.pack` centres), m.
    rot0 : ndarray, shape (m, 3, 3)
        The sensor's orientation at each window's first sample.
    k0, l0 : ndarray, shape (m,)
        Nominal stiffness (N/m) and rest length (m).
    running : Running, optional
        One window's sums, kept as its samples came (None: formed here).
    """

    samples: Array
    stamp: Array
    starts: Index
    counts: Index
    origin: Array
    rot0: Array
    k0: Array
    l0: Array
    running: Running | None = None

    @property
    def force(self) -> Array:
        return self.samples[0]  # type: ignore[no-any-return]

    @property
    def torque(self) -> Array:
        return self.samples[1]  # type: ignore[no-any-return]

    @property
    def fruit(self) -> Array:
        return self.samples[2]  # type: ignore[no-any-return]

    @property
    def pos(self) -> Array:
        return self.samples[3]  # type: ignore[no-any-return]

    @property
    def ends(self) -> Index:
        """One past each window's last sample."""
        return np.asarray(self.starts + self.counts)

    @cached_property
    def pick(self) -> Index:
        """(N,) the window each sample belongs to."""
        return np.repeat(np.arange(self.counts.size), self.counts)

    def sums(self, a: Array) -> Array:
        """Per-window sums of `a` (..., N) along its last axis, (..., m)."""
        if self.counts.size == 1:
            return np.asarray(a.sum(axis=-1, keepdims=True))
        return np.asarray(np.add.reduceat(a, self.starts, axis=-1))

    def maxima(self, a: Array) -> Array:
        """Per-window maxima of `a` (..., N) along its last axis, (..., m)."""
        if self.counts.size == 1:
            return np.asarray(a.max(axis=-1, keepdims=True))
        return np.asarray(np.maximum.reduceat(a, self.starts, axis=-1))


def flatten(windows: Sequence[Window], stems: Sequence[StemModel]) -> Flat:
    """The windows' samples end to end, component-major."""
    m = len(windows)
    counts = np.fromiter((w.n_samples for w in windows), dtype=np.intp, count=m)
    if m == 0 or counts.min() < 1:
        raise ValueError("flatten: every window needs at least one sample")
    starts = np.zeros(m, dtype=np.intp)
    if m > 1:
        np.cumsum(counts[:-1], out=starts[1:])
    n = int(counts.sum())
    cols = np.empty((4, 3, n))
    stamp = np.empty(n)
    names = ("force_w", "torque_w", "fruit_w", "sensor2world_pos")
    if m == 1:
        for k, name in enumerate(names):
            cols[k] = getattr(windows[0], name).T
        stamp[:] = windows[0].stamp_s
    else:
        for k, name in enumerate(names):
            np.concatenate([getattr(w, name).T for w in windows], axis=1, out=cols[k])
        np.concatenate([w.stamp_s for w in windows], out=stamp)
    return Flat(samples=cols, stamp=stamp, starts=starts, counts=counts,
                origin=np.array([w.fruit_w[0] for w in windows]),
                rot0=np.array([w.sensor2world_rot[0] for w in windows]),
                k0=np.array([float(s.stiffness) for s in stems]),
                l0=np.array([float(s.rest_length) for s in stems]))


#: Clip of the second differences, in units of their σ; E[min(Z², c²)] for Z ~ N(0, 1)
#: (= P(χ²₃ ≤ c²) + c² P(χ²₁ > c²)); and σ / E|Z σ| = sqrt(π / 2).
_CLIP = 3.0
_CLIP_MEAN = 0.9950072780344534
_L1_TO_SIGMA = 1.2533141373155003


def robust_sigma(x: Array, flat: Flat) -> Array:
    """Per-window σ of white noise on each 3-vector of `x` (3 g, N), shape (m, g).

    The mean square of the second differences (6 σ² for white noise), each clipped at
    three times their mean-absolute scale: robust to a few spikes, and it moves smoothly
    with every sample (a median would jump by a whole order statistic). A window of fewer
    than three samples gets 0.
    """
    k, n = x.shape
    g = k // 3
    d2 = np.zeros((k, n))          # column c: centred on sample c + 1 (the last two: 0)
    if n >= 3:
        body = d2[:, :-2]
        np.subtract(x[:, 2:], x[:, 1:-1], out=body)
        body -= x[:, 1:-1]
        body += x[:, :-2]
    if flat.counts.size > 1:   # those centred on a window's first or last sample straddle
        # two windows (the last window's last two columns are never written)
        bad = np.concatenate((flat.starts[1:] - 1, flat.ends[:-1] - 2))
        d2[:, bad[bad >= 0]] = 0.0
    per = 1.0 / (3.0 * np.maximum(flat.counts - 2, 1))
    # per-window sums of each row first, then over the vector's three components
    s1 = flat.sums(np.abs(d2)).reshape(g, 3, -1).sum(axis=1)
    return _clipped_sigma(np.square(d2, out=d2), s1, flat, per)


def _clipped_sigma(sq: Array, abs_sums: Array, flat: Flat, per: Array) -> Array:
    """:func:`robust_sigma` from the squares of the second differences `sq` (3 g, n),
    overwritten, and their absolute values' per-window sums `abs_sums` (g, m); `per` is
    1 / (3 (N - 2)) per window."""
    k, n = sq.shape
    g = k // 3
    s1 = abs_sums * (per * _L1_TO_SIGMA)
    clip = np.square(_CLIP * s1)                                   # (g, m)
    sq3 = sq.reshape(g, 3, n)
    np.minimum(sq3, (clip if flat.counts.size == 1 else np.repeat(clip, flat.counts, axis=1)
                     )[:, None], out=sq3)
    ms = flat.sums(sq).reshape(g, 3, -1).sum(axis=1) * per
    return np.asarray(np.sqrt(ms / (6.0 * _CLIP_MEAN)).T)


def acceleration(flat: Flat, span_s: float) -> tuple[Array, Array]:
    """The hand's acceleration along its travel, (N,), m/s², and each window's mean sample
    interval, (m,), s.

    ``span_s`` is the box length H dt, s (rounded to whole samples; shortened for short
    windows, and 0 for windows of fewer than three samples).
    """
    s, cnt = flat.starts, flat.counts
    if cnt.size == 1:          # one window: the same arithmetic on plain floats
        n = int(cnt[0])
        dt1 = (float(flat.stamp[-1]) - float(flat.stamp[0])) / max(n - 1, 1)
        dt1 = dt1 if dt1 > 0 else 1.0
        span1 = int(noise_span(flat, np.array([dt1]))[0])
        acc1, dt1 = _window_acceleration(flat.pos, flat.stamp, span_s, span1,
                                         _sample_grid(flat.stamp, dt1))
        return acc1, np.array([dt1])
    last = flat.ends - 1
    dt = (flat.stamp[last] - flat.stamp[s]) / np.maximum(cnt - 1, 1)
    dt = np.where(dt > 0, dt, 1.0)
    spans = noise_span(flat, dt)
    h = np.minimum(np.maximum(np.maximum(np.rint(span_s / dt).astype(np.intp), 1),
                              spans), (cnt - 1) // 2)
    travel = flat.pos[:, last] - flat.pos[:, s]                       # (3, m)
    travel /= np.maximum(np.sqrt((travel * travel).sum(axis=0)), 1e-12)
    tr = np.repeat(travel, cnt, axis=1)
    pos = flat.pos
    # along the travel, 0 at each window's first sample
    along = tr[0] * pos[0] + tr[1] * pos[1] + tr[2] * pos[2]
    along -= np.repeat(along[s], cnt)
    out = np.zeros(along.size)
    for hh in np.unique(h[h > 0]).tolist():   # one pass per distinct stencil (one rate: one)
        sel = h == hh
        samples: slice | Index = slice(None) if sel.all() else np.flatnonzero(sel[flat.pick])
        n_sel = cnt[sel]
        first = np.zeros(n_sel.size, dtype=np.intp)
        np.cumsum(n_sel[:-1], out=first[1:])
        gap = 2 * hh - 1
        # the selected windows end to end, each extended back by its first position (0)
        # over the stencil's half-width and offset by its mean over that stretch: the
        # acceleration ignores a constant, and the running sums below then stay the size
        # of one window's rather than growing with every window before it
        vals = along[samples]
        region = n_sel + gap
        ext = np.repeat(-np.add.reduceat(vals, first) / region, region)
        local = np.arange(vals.size) - np.repeat(first, n_sel)
        dest = np.arange(vals.size) + gap * np.repeat(np.arange(1, n_sel.size + 1), n_sel)
        ext[dest] += vals
        cz = np.zeros(ext.size + 1)
        np.cumsum(ext, out=cz[1:])
        box = cz[hh:] - cz[:-hh]                  # box[y]: sum of ext[y : y + H]
        dz = np.zeros(box.size + 1)
        np.cumsum(box, out=dz[1:])
        tri = dz[hh:] - dz[:-hh]                  # H^2 x the triangle mean at y + H - 1
        # near the end the stencil would leave the window: the nearest value from inside
        x = dest + np.minimum(local, np.repeat(n_sel - 2 * hh, n_sel)) - local
        acc = tri[x + 1] - 2.0 * tri[x + 1 - hh] + tri[x + 1 - 2 * hh]
        acc /= hh**4 * np.repeat(dt[sel] ** 2, n_sel)
        out[samples] = acc
    # windows that miss samples (rare): each on its own sampling grid
    steps = np.diff(flat.stamp)
    # a cheap test against the mean interval first; _sample_grid decides on the median
    missing = steps >= _PRE_STEP * np.repeat(dt, cnt)[1:]
    missing[last[:-1]] = False                 # the steps from one window to the next
    for k in np.unique(flat.pick[1:][missing]).tolist():
        rows = slice(int(s[k]), int(s[k] + cnt[k]))
        grid = _sample_grid(flat.stamp[rows], float(dt[k]))
        if grid is not None:
            out[rows], dt[k] = _window_acceleration(flat.pos[:, rows], flat.stamp[rows],
                                                    span_s, int(spans[k]), grid)
    return out, dt


#: A step between stamps of at least this many periods has samples missing (a lost
#: message, a saturated sample left out of the window); a shorter one is the stamps'
#: jitter (a stamp late by half a period and the next one on time is a step of 1.5).
_MISSING_STEP = 1.75
#: Two consecutive steps spanning fewer periods than this miss no sample between them,
#: however long the first or the second (a stamp late or early by up to 0.5 of a period
#: and its neighbours on time span 2; with a sample missing, 3).
_LATE_PAIR = 2.5
#: Below this many mean intervals no step can be one of ``_MISSING_STEP`` periods (the mean
#: exceeds the median period only by what is missing).
_PRE_STEP = 1.25
#: A window whose grid would have this many places per sample or more misses more than it
#: holds: a stamp stepped on by seconds or days (a clock set forward), not lost messages;
#: it keeps the mean interval, as the grid (filled in, in memory) would be that long.
_MAX_GRID = 2.0


def _sample_grid(stamp: Array, dt: float) -> Index | None:
    """Each sample's place on the grid the window was sampled on, (n,), or None when no
    sample is missing (no step of ``_MISSING_STEP`` periods).

    A step of ``_MISSING_STEP`` median periods or more is the nearest whole number of them,
    unless it and a step beside it span fewer than ``_LATE_PAIR`` (a stamp late or early);
    every other step is one, so the stamps' jitter does not move a sample off its place.
    """
    if stamp.size < 3:
        return None
    steps = np.diff(stamp)
    if not float(steps.max()) >= _PRE_STEP * dt:
        return None
    period = float(np.median(steps))
    if not period > 0:
        return None
    ratio = steps / period
    gaps = ratio >= _MISSING_STEP
    # a long step beside a short one is one stamp late (or early), no sample missing: the
    # two span two periods, not the three a missing sample leaves
    pair = ratio[:-1] + ratio[1:]
    gaps[:-1] &= ~(pair < _LATE_PAIR)
    gaps[1:] &= ~(pair < _LATE_PAIR)
    if not gaps.any():
        return None
    places = np.where(gaps, np.rint(ratio), 1.0)
    if not float(places.sum()) < _MAX_GRID * stamp.size:
        return None   # not samples lost but the stamps' clock stepped on: the mean interval
    grid = np.zeros(stamp.size, dtype=np.intp)
    np.cumsum(places.astype(np.intp), out=grid[1:])
    return grid


def _window_acceleration(pos: Array, stamp: Array, span_s: float, noise_h: int,
                         grid: Index | None) -> tuple[Array, float]:
    """:func:`acceleration` of one window (3, n), and its interval, s. With the sampling
    grid `grid` (n,) of a window that misses samples (:func:`_sample_grid`), its positions
    are filled in linearly at the missing places, the stencil run there and read back at
    its samples; with None, the samples are the grid."""
    m = pos.shape[1] if grid is None else int(grid[-1]) + 1
    dt = (float(stamp[-1]) - float(stamp[0])) / max(m - 1, 1)
    dt = dt if dt > 0 else 1.0
    filled = pos if grid is None else np.stack(
        [np.interp(np.arange(m), grid, pos[k]) for k in range(3)])
    h = min(max(round(span_s / dt), 1, noise_h), (m - 1) // 2)
    travel = pos[:, -1] - pos[:, 0]
    travel = travel / max(math.sqrt(float(travel @ travel)), 1e-12)
    acc = _acceleration_one(filled, h, travel, dt)
    return (acc if grid is None else acc[grid]), dt


#: White pose noise may add at most this to the acceleration (one σ), m/s²: a fifth of
#: the default ``accel_resolution_m_s2``, whose dead zone then absorbs it.
_ACC_NOISE_M_S2 = 0.01
#: The longest stencil half-width the pose noise may ask for, samples.
_H_MAX = 256


def noise_span(flat: Flat, dt: Array) -> Index:
    """Per window, the least half-width H (samples) of :func:`acceleration`'s stencil at
    which white pose noise adds at most ``_ACC_NOISE_M_S2`` to the acceleration, (m,).

    The noise σ per axis comes from the mean absolute third difference of the positions
    (white noise of σ gives third differences of variance 20 σ², and E|Z| = σ √(2/π));
    a pull's own motion, smooth to its acceleration, leaves nearly none in them, as it
    would in second differences. The stencil, linear in the positions, turns σ into an
    acceleration of σ ‖kernel_H‖ / (H dt)², which falls as H^-2.5. A noiseless recording
    asks for nothing (H = 1), so ``accel_span_s`` alone sets the stencil there.
    """
    if flat.running is not None:           # summed as the samples came
        abs_sums = flat.running.abs_d3.sum(keepdims=True)
    else:
        x = flat.pos
        n = x.shape[1]
        d3 = np.zeros(x.shape)             # column c: from samples c .. c + 3
        if n >= 4:
            d3[:, :-3] = x[:, 3:] - x[:, :-3] + 3.0 * (x[:, 1:-2] - x[:, 2:-1])
        if flat.counts.size > 1:           # those that straddle two windows
            bad = (flat.ends[:-1, None] - np.arange(1, 4)).ravel()
            d3[:, bad[bad >= 0]] = 0.0
        np.abs(d3, out=d3)
        abs_sums = flat.sums(d3).sum(axis=0)
    mean_abs = abs_sums / (3.0 * np.maximum(flat.counts - 3, 1))
    sigma = mean_abs * (_L1_TO_SIGMA / math.sqrt(20.0))
    need = sigma / (np.square(dt) * _ACC_NOISE_M_S2)
    return np.minimum(np.searchsorted(_noise_gain(), need), _H_MAX - 1) + 1


@lru_cache(maxsize=1)
def _noise_gain() -> Array:
    """H² / ‖kernel_H‖ for H = 1 .. _H_MAX (increasing): the acceleration per unit of σ /
    dt² that white noise gives is its inverse."""
    kernel = _accel_kernel.__wrapped__          # not through its cache
    out = np.array([h * h / np.linalg.norm(kernel(h)) for h in range(1, _H_MAX + 1)])
    out.setflags(write=False)
    return out


def _acceleration_one(pos: Array, h: int, travel: Array, dt: float) -> Array:
    """:func:`acceleration` of one window (3, n): one convolution with the stencil."""
    n = pos.shape[1]
    out = np.zeros(n)
    if h <= 0:
        return out
    ext = np.zeros(2 * h - 1 + n)              # extended back by the first position (0)
    np.matmul(travel, pos, out=ext[2 * h - 1:])
    ext[2 * h - 1:] -= ext[2 * h - 1]
    acc = np.convolve(ext, _accel_kernel(h), mode="valid")       # a symmetric kernel
    out[: n + 1 - 2 * h] = acc
    out[n + 1 - 2 * h:] = acc[-1]        # the stencil would leave the window: held
    out /= (h * dt) ** 2
    return out


@lru_cache(maxsize=16)
def _accel_kernel(h: int) -> Array:
    """Weights of the second difference (step h) of triangle (box * box, length 2h - 1)
    means, length 4h - 1, centred, per unit (h dt)²."""
    box = np.ones(h) / h
    tri = np.convolve(box, box)
    step = np.zeros(2 * h + 1)
    step[[0, h, 2 * h]] = (1.0, -2.0, 1.0)
    kernel = np.convolve(tri, step)
    kernel.setflags(write=False)
    return kernel


@dataclass
class SampleNoise:
    """The noise of m windows' raw samples.

    Attributes
    ----------
    force_var : ndarray, shape (N,)
        σ_F,i² of each raw sample's force per axis: white noise and the hand's inertia, N².
    white_force_var : ndarray, shape (m,)
        σ_F² of each window's white force noise, unfloored (errors in variables), N².
    sigma : ndarray, shape (m, 2)
        σ_F (N) and σ_τ (N m) per window, floored.
    """

    force_var: Array
    white_force_var: Array
    sigma: Array


def sample_noise(flat: Flat, opts: FusedOptions) -> SampleNoise:
    """The windows' noise levels and each raw sample's force variance (inertia included)."""
    run = flat.running
    if run is not None:        # their second differences, summed as the samples came
        sigma_raw = _clipped_sigma(np.square(run.d2), run.abs_d2.reshape(2, 3).sum(axis=1)[:, None],
                                   flat, 1.0 / (3.0 * np.maximum(flat.counts - 2, 1)))
    else:
        force, torque, pos = flat.force, flat.torque, flat.pos
        # the force and the torque about the sensor, tau - p x F (the second differences
        # of a torque about {W}'s origin would carry the moving lever's)
        wrench = np.empty((6, force.shape[1]))
        wrench[:3] = force
        cross(pos[None], force[None], out=wrench[None, 3:])
        np.subtract(torque, wrench[3:], out=wrench[3:])
        sigma_raw = robust_sigma(wrench, flat)
    white_force_var = sigma_raw[:, 0] ** 2
    sigma = np.maximum(sigma_raw, (opts.force_noise_floor_n, opts.torque_noise_floor_nm))
    acc, dt = acceleration(flat, opts.accel_span_s)
    resolution = opts.accel_resolution_m_s2
    if resolution > 0:   # a smooth dead zone: |a| below the pose stream's resolution ~ 0
        acc = np.sqrt(acc * acc + (0.1 * resolution) ** 2) - resolution
        acc = 0.5 * (acc + np.sqrt(acc * acc + (0.25 * resolution) ** 2))
    # the inertial error is common to the ramp's samples (it does not average down):
    # its per-sample variance counts once per correlated sample
    n_correlated = np.maximum(1.0, opts.inertia_correlation_s / dt)
    pick = 0 if flat.counts.size == 1 else flat.pick
    # sigma_F,i^2 = sigma_F^2 + n_c (m_hand a_i)^2
    force_var = acc * acc
    force_var *= (n_correlated * opts.hand_mass_kg**2)[pick]
    force_var += (sigma[:, 0] ** 2)[pick]
    return SampleNoise(force_var=force_var, white_force_var=white_force_var, sigma=sigma)
