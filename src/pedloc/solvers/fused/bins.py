r"""The bins ``--method fused`` fits: means of consecutive raw samples, packed per group of
picks into component-major arrays.

Block means
-----------
The fit itself does not need every sample of a long window: the physics is smooth on the
scale of a few samples and the noise is white, so a window of ``n`` samples is reduced to
``min(n, max_bins)`` means of ``b = ceil(n / max_bins)`` consecutive samples
(``max_bins`` = 96; boundaries depend on ``n`` alone). A bin's force, torque and
positions are its samples' means; its weight the inverse variance of its mean force
(:math:`\sum_i\sigma_{F,i}^2/c^2` for :math:`c` samples, inertia included), its torque
and white force noise :math:`\sigma^2/c`. Every residual of the fit is either linear in
the data (the torque lines; exact for means) or smooth over a bin (direction,
magnitude: second order in a bin's motion, micrometres). Bins hold equally many samples
(uneven counts beat against a slow pose stream's period). The fit's cost then no longer
grows with the sensor's rate, and the picks of a batch, all between ``max_bins / 2`` and
``max_bins`` bins long, share a few packed solves. Packs are component-major,
``(m, 3, n)`` (pick, axis, bin), so that numpy's inner loops run over the bins; a batch
is padded per group of similar numbers of bins.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from ..._typing import Array
from ...frames import skew
from .signal import Flat, SampleNoise

__all__ = ["Bins", "Packed", "bin_means", "bin_samples", "pack"]

Index = NDArray[np.intp]

#: Samples from which bin sums are one sparse matrix product rather than a reduceat.
_SPARSE_FROM = 8192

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


def bin_samples(flat: Flat, noise: SampleNoise, max_bins: int) -> tuple[Bins, Array, Array]:
    """The windows' bins: their means (4, 3, B) of force, torque, fruit and pos, and
    variances (3, B): ``var_f``, ``var_t`` and ``white_f`` of each bin's mean."""
    bins = bin_means(flat, max_bins)
    count = bins.counts
    means = bins.sums(flat.samples.reshape(12, -1)).reshape(4, 3, -1) / count
    var = np.empty((3, count.size))
    # the mean force's variance: sum_i sigma_F,i^2 / c^2
    np.divide(bins.sums(noise.force_var[None])[0], count * count, out=var[0])
    pick = 0 if flat.counts.size == 1 else bins.pick
    # the mean torque's and the white force noise's: sigma^2 / c
    np.divide((noise.sigma[:, 1] ** 2)[pick], count, out=var[1])
    np.divide(noise.white_force_var[pick], count, out=var[2])
    return bins, means, var
