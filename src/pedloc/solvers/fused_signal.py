r"""What ``--method fused`` reads off a window before it fits: the raw samples laid end to
end, their noise levels and the hand's acceleration, the block means the fit runs on,
and those packed into arrays.

Everything here is a smooth (at worst Lipschitz) function of the samples, so that
recordings of the same pick that differ by rounding, or whose pose stream was sampled
slower and interpolated, give the same weights.

Layout
------
The raw samples of every window of a batch are laid end to end, component-major
(:class:`Flat`: ``(3, N)`` per quantity, ``N`` the samples of all picks): the noise
levels, the acceleration and the paper's MSE are per-sample passes over that, with
per-pick sums by ``np.add.reduceat``, no padding and no loop over picks or samples.

Block means
-----------
The fit itself does not need every sample of a long window: the physics is smooth on the
scale of a few samples and the noise is white, so a window of ``n`` samples is reduced to
``min(n, max_bins)`` means of consecutive samples (bins of ``n / max_bins`` samples,
rounded to whole samples; boundaries depend on ``n`` alone). A bin's mean carries the
noise variance of one sample over its count, its weight is the inverse of its mean's
variance (inertia included), and every residual of the fit is either linear in the data
(the torque lines; exact for means) or smooth over a bin (direction, magnitude: second
order in a bin's motion, micrometres). The fit's cost then no longer grows with the
sensor's rate, and the picks of a batch, most of them ``max_bins`` long, share one
packed solve. Packs are component-major, ``(m, 3, n)`` (pick, axis, bin), so that
numpy's inner loops run over the bins.

Noise levels
------------
:math:`\sigma_F`, :math:`\sigma_\tau` (from the raw samples): white noise of variance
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
controller's clock, while the stamps carry the transport's jitter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from ..frames import skew
from ..model import StemModel
from ..window import Window

__all__ = ["Bins", "Flat", "Packed", "acceleration", "bin_means", "cross", "cross_rolled",
           "dot", "eigvalsh", "flatten", "matvec", "pack", "robust_sigma", "solve", "vecdot"]

Array = NDArray[np.float64]
Index = NDArray[np.intp]


def vecdot(a: Array, b: Array) -> Array:
    """Dot products along the last axis (``np.vecdot`` where numpy has it)."""
    return np.asarray(np.einsum("...i,...i->...", a, b))


def matvec(a: Array, v: Array) -> Array:
    """Matrix-vector products over the last two axes of `a` (``np.matvec`` where numpy
    has it)."""
    return np.asarray((a @ v[..., None])[..., 0])


def solve(a: Array, b: Array) -> Array:
    """Stacked linear solves, ``np.linalg.solve`` for (..., k, k) and (..., k, r)."""
    return np.asarray(np.linalg.solve(a, b))


def eigvalsh(a: Array) -> Array:
    """Stacked symmetric eigenvalues, ascending, ``np.linalg.eigvalsh``."""
    return np.asarray(np.linalg.eigvalsh(a))


try:   # numpy.linalg's gufuncs themselves: the wrappers' checks cost more than a 14x14 solve
    from numpy.linalg import _umath_linalg

    def _solve_gufunc(a: Array, b: Array) -> Array:
        return np.asarray(_umath_linalg.solve(a, b, signature="dd->d"))

    def _eigvalsh_gufunc(a: Array) -> Array:
        return np.asarray(_umath_linalg.eigvalsh_lo(a, signature="d->d"))

    _a = np.array([[[2.0, 1.0], [1.0, 3.0]]])
    if (np.allclose(_solve_gufunc(_a, np.eye(2)[None]), np.linalg.inv(_a))
            and np.allclose(_eigvalsh_gufunc(_a), np.linalg.eigvalsh(_a))):
        solve = _solve_gufunc
        eigvalsh = _eigvalsh_gufunc
    del _a
except (ImportError, AttributeError, TypeError):   # pragma: no cover - other numpy builds
    pass

if hasattr(np, "vecdot"):
    vecdot = np.vecdot  # type: ignore[assignment]
if hasattr(np, "matvec"):
    matvec = np.matvec  # type: ignore[assignment]


@dataclass
class Flat:
    """The raw samples of m windows laid end to end, as the windows hold them.

    Nothing is centred here: every pass over the raw samples is either invariant to a
    constant (noise, acceleration) or takes the pick's point in {W} (the paper's MSE), and
    centring on r_a0 is linear, so :func:`pack` applies it to the bin means.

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
        r_a0 in {W} (where :func:`pack` centres), m.
    rot0 : ndarray, shape (m, 3, 3)
        The sensor's orientation at each window's first sample.
    k0, l0 : ndarray, shape (m,)
        Nominal stiffness (N/m) and rest length (m).
    """

    samples: Array
    stamp: Array
    starts: Index
    counts: Index
    origin: Array
    rot0: Array
    k0: Array
    l0: Array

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
    s1 = flat.sums(np.abs(d2)).reshape(g, 3, -1).sum(axis=1) * (per * _L1_TO_SIGMA)
    clip = np.square(_CLIP * s1)                                   # (g, m)
    sq = np.square(d2, out=d2).reshape(g, 3, n)
    np.minimum(sq, (clip if flat.counts.size == 1 else np.repeat(clip, flat.counts, axis=1)
                    )[:, None], out=sq)
    ms = flat.sums(d2).reshape(g, 3, -1).sum(axis=1) * per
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
        h1 = min(max(round(span_s / dt1), 1, int(noise_span(flat, np.array([dt1]))[0])),
                 (n - 1) // 2)
        tr1 = flat.pos[:, -1] - flat.pos[:, 0]
        tr1 /= max(math.sqrt(float(tr1 @ tr1)), 1e-12)
        return _acceleration_one(flat.pos, h1, tr1, dt1), np.array([dt1])
    last = flat.ends - 1
    dt = (flat.stamp[last] - flat.stamp[s]) / np.maximum(cnt - 1, 1)
    dt = np.where(dt > 0, dt, 1.0)
    h = np.minimum(np.maximum(np.maximum(np.rint(span_s / dt).astype(np.intp), 1),
                              noise_span(flat, dt)), (cnt - 1) // 2)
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
    return out, dt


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
    x = flat.pos
    n = x.shape[1]
    d3 = np.zeros(x.shape)                 # column c: from samples c .. c + 3
    if n >= 4:
        d3[:, :-3] = x[:, 3:] - x[:, :-3] + 3.0 * (x[:, 1:-2] - x[:, 2:-1])
    if flat.counts.size > 1:               # those that straddle two windows
        bad = (flat.ends[:-1, None] - np.arange(1, 4)).ravel()
        d3[:, bad[bad >= 0]] = 0.0
    np.abs(d3, out=d3)
    mean_abs = flat.sums(d3).sum(axis=0) / (3.0 * np.maximum(flat.counts - 3, 1))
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


#: Samples from which bin sums are one sparse matrix product rather than a reduceat.
_SPARSE_FROM = 8192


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
class Bins:
    """Each window's samples in at most ``max_bins`` runs of consecutive samples.

    Attributes
    ----------
    starts : ndarray of int, shape (B,)
        Each bin's first sample in the :class:`Flat` (B: the bins of all windows).
    counts : ndarray, shape (B,)
        Samples per bin (float).
    offsets, n_bins : ndarray of int, shape (m,)
        Each window's first bin and its number of bins.
    identity : bool
        Every bin is one sample (no window longer than ``max_bins``).
    """

    starts: Index
    counts: Array
    offsets: Index
    n_bins: Index
    identity: bool

    def means(self, a: Array) -> Array:
        """Per-bin means of `a` (k, N) along its last axis, (k, B)."""
        return a if self.identity else np.asarray(self.sums(a) / self.counts)

    def sums(self, a: Array) -> Array:
        """Per-bin sums of `a` (k, N) along its last axis, (k, B)."""
        if self.identity:
            return a
        if a.shape[-1] < _SPARSE_FROM:    # a few windows: building the matrix costs more
            return np.asarray(np.add.reduceat(a, self.starts, axis=-1))
        # a sparse matrix-vector product per row: contiguous rows, no transposed copy
        out = np.empty((a.shape[0], self.starts.size))
        summing = self._summing
        for k, row in enumerate(a):
            out[k] = summing @ row
        return out

    @cached_property
    def _summing(self) -> sparse.csr_matrix:
        """(B, N) the sparse 0/1 matrix that sums each bin's samples."""
        n = int(self.counts.sum())
        return sparse.csr_matrix((np.ones(n), np.arange(n), np.append(self.starts, n)),
                                 shape=(self.starts.size, n))

    @cached_property
    def pick(self) -> Index:
        """(B,) the window each bin belongs to."""
        return np.repeat(np.arange(self.n_bins.size), self.n_bins)


def bin_means(flat: Flat, max_bins: int) -> Bins:
    """Bins of ``b = ceil(n / max_bins)`` consecutive samples, counted back from each
    window's last sample (the first bin holds the rest: the pull's start, where the force
    is smallest); their boundaries a function of the window's length alone. Equal counts
    keep the bins' weights even (uneven ones beat against a pose stream's period).
    ``max_bins <= 0`` keeps every sample."""
    cnt = flat.counts
    if cnt.size == 1:
        return _bins_one(int(cnt[0]), max_bins)
    size = np.ones_like(cnt) if max_bins <= 0 else -(-cnt // max_bins)
    nb = -(-cnt // size)
    offsets = np.zeros(nb.size, dtype=np.intp)
    np.cumsum(nb[:-1], out=offsets[1:])
    if np.array_equal(nb, cnt):
        return Bins(starts=np.arange(int(cnt.sum())), counts=np.ones(int(cnt.sum())),
                    offsets=offsets, n_bins=nb, identity=True)
    pick = np.repeat(np.arange(nb.size), nb)
    k = np.arange(int(nb.sum())) - offsets[pick]            # bin index within its window
    b_p, n_p, nb_p = size[pick], cnt[pick], nb[pick]
    lo = flat.starts[pick] + np.maximum(n_p - (nb_p - k) * b_p, 0)
    hi = flat.starts[pick] + n_p - (nb_p - k - 1) * b_p
    return Bins(starts=lo, counts=(hi - lo).astype(float), offsets=offsets, n_bins=nb,
                identity=False)


def _bins_one(n: int, max_bins: int) -> Bins:
    """:func:`bin_means` of one window of `n` samples."""
    size = 1 if max_bins <= 0 else -(-n // max_bins)
    nb = -(-n // size)
    if nb == n:
        return Bins(starts=np.arange(n), counts=np.ones(n), offsets=np.zeros(1, dtype=np.intp),
                    n_bins=np.array([n]), identity=True)
    hi = np.arange(n - (nb - 1) * size, n + 1, size)
    lo = hi - size
    lo[0] = 0
    return Bins(starts=lo, counts=(hi - lo).astype(float), offsets=np.zeros(1, dtype=np.intp),
                n_bins=np.array([nb]), identity=False)


@dataclass
class Packed:
    """m windows' bins as arrays, component-major, centred on each pick's r_a0.

    A batch of windows with different numbers of bins is padded to the longest by
    repeating each one's last bin; ``mask`` then marks the real bins (``None``: no padding,
    as for a single pick). Every weight the fit forms is multiplied by it.

    Attributes
    ----------
    rolled : ndarray, shape (m, 4, 5, n)
        Force, torque, fruit and pos (bin means) with their rows x, y, z, x, y: a cross
        product is then two products of shifted rows (:func:`cross_rolled`); the four
        arrays below are views of its first three rows.
    force, torque, fruit, pos : ndarray, shape (m, 3, n)
        As in :class:`Flat`, per bin, but centred: positions relative to ``origin`` (r_a0)
        and torques about it.
    var_f : ndarray, shape (m, n)
        Variance per axis of each bin's mean force: white noise and the hand's inertia, N².
    var_t : ndarray, shape (m, n)
        Variance per axis of each bin's mean torque, (N m)².
    white_f : ndarray, shape (m, n)
        The white-noise part of ``var_f`` (unfloored: the errors-in-variables terms), N².
    mask : ndarray, shape (m, n), or None
        1 for real bins, 0 for padding.
    n_bins, n_samples : ndarray of int, shape (m,)
        Real bins, and the raw samples behind them.
    sigma : ndarray, shape (m, 2)
        σ_F, σ_τ of one raw sample (floored).
    origin, rot0, k0, l0
        As in :class:`Flat`.
    pos0 : ndarray, shape (m, 3)
        The sensor's origin at the first raw sample − origin, m.
    """

    rolled: Array
    force: Array
    torque: Array
    fruit: Array
    pos: Array
    var_f: Array
    var_t: Array
    white_f: Array
    mask: Array | None
    n_bins: Index
    n_samples: Index
    sigma: Array
    origin: Array
    rot0: Array
    pos0: Array
    k0: Array
    l0: Array

    @property
    def shape(self) -> tuple[int, int]:
        """(m, n): picks and (padded) bins."""
        return self.force.shape[0], self.force.shape[2]


def pack(flat: Flat, bins: Bins, means: Array, variances: Array, sigma: Array,
         picks: Sequence[int] | Index) -> Packed:
    """Some windows' bins as (m, 3, n) arrays (edge-padded to the longest), centred on
    each pick's r_a0 (positions relative to it, torques about it: the sums the solver
    forms stay well conditioned; linear, so exact for means).

    Parameters
    ----------
    means : ndarray, shape (4, 3, B)
        Force, torque, fruit and pos per bin, as in :class:`Flat`.
    variances : ndarray, shape (3, B)
        ``var_f``, ``var_t`` and ``white_f`` per bin.
    sigma : ndarray, shape (m_all, 2)
        Floored σ_F, σ_τ per window.
    picks : sequence of int
        The windows to pack.
    """
    sel = np.asarray(picks, dtype=np.intp)
    nb = bins.n_bins[sel]
    m, n = sel.size, int(nb.max())
    rolled = np.empty((m, 4, 5, n))
    if m == 1 and means.shape[-1] == n:
        rolled[0, :, :3] = means
        per = variances[:, None]
    else:
        idx = bins.offsets[sel][:, None] + np.minimum(np.arange(n), (nb - 1)[:, None])
        rolled[:, :, :3] = means[:, :, idx].transpose(2, 0, 1, 3)
        per = variances[:, idx]
    origin = flat.origin[sel]
    o = origin[:, :, None]
    rolled[:, 2:, :3] -= o[:, None]
    rolled[:, 1, :3] -= skew(origin) @ rolled[:, 0, :3]   # torque about r_a0: tau - r_a0 x F
    rolled[:, :, 3:] = rolled[:, :, :2]
    full = m == 1 or bool((nb == n).all())
    mask = None if full else (np.arange(n)[None, :] < nb[:, None]).astype(float)
    return Packed(rolled=rolled, force=rolled[:, 0, :3], torque=rolled[:, 1, :3],
                  fruit=rolled[:, 2, :3], pos=rolled[:, 3, :3], var_f=per[0], var_t=per[1],
                  white_f=per[2], mask=mask, n_bins=nb, n_samples=flat.counts[sel],
                  sigma=sigma[sel], origin=origin, rot0=flat.rot0[sel],
                  pos0=flat.pos[:, flat.starts[sel]].T - origin, k0=flat.k0[sel], l0=flat.l0[sel])


def dot(a: Array, b: Array) -> Array:
    """Per-sample dot products of (m, 3, n) arrays, (m, n)."""
    if a.size < 4096:       # small: a product and a sum cost less than einsum's set-up
        return np.asarray((a * b).sum(axis=1))
    return np.asarray(np.einsum("mkn,mkn->mn", a, b))


def cross(a: Array, b: Array, out: Array | None = None) -> Array:
    """Per-sample cross products of (m, 3, n) arrays (either may broadcast), (m, 3, n)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a1, b2, out=out[:, 0])
    out[:, 0] -= a2 * b1
    np.multiply(a2, b0, out=out[:, 1])
    out[:, 1] -= a0 * b2
    np.multiply(a0, b1, out=out[:, 2])
    out[:, 2] -= a1 * b0
    return out


def cross_rolled(a: Array, b: Array, out: Array | None = None) -> Array:
    """Per-sample cross products of (m, 5, n) rolled arrays (rows x, y, z, x, y; see
    :class:`Packed`), (m, 3, n)."""
    out = np.multiply(a[:, 1:4], b[:, 2:5], out=out)
    out -= a[:, 2:5] * b[:, 1:4]
    return out
