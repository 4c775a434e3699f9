r"""``--method fused``: every piece of physics a recording holds, each weighed by how well
this pick determines it.

The paper fits one model, the spring :math:`F = k(\lVert d\rVert - l)\,d/\lVert d\rVert`,
to the force alone, and leans on all of its assumptions at once (a rigid grasp at the
nominal place, a fixed attachment point, the nominal k and l). A recording holds more:
the force's *direction*, its *magnitude* and the *torque*, and each leans on different
assumptions. This method writes each as a block of residuals, lets nuisance parameters
carry what is uncertain, estimates every block's noise scale from the pick itself, and
solves one weighted nonlinear least-squares problem with two vectorised Gauss–Newton
steps from a closed-form start. Every step is a smooth function of the data (no
accepted-or-rejected steps, no per-sample switches, no medians), so recordings of the
same pick that differ by rounding or by how their poses were sampled give the same
answer.

Unknowns
--------
:math:`x = (r_O, \delta, l, c, \rho, s, o, t)`, 14 numbers: the attachment point in {W};
the offset :math:`\delta` (in {S}) of the fruit from its nominal place in the hand (a few
mm); the rest length :math:`l` (attachment to fruit centre, SPEC.md); the *effective
compliance* :math:`c` of everything in series between the tree and the hand (stem
:math:`1/k`, branch, grasp); :math:`\rho`, how far the stem's fruit end lies from the
centre, along the stem at rest (0 at the centre, the radius when the stem attaches at the
surface: the stem's end is :math:`e_i = r_{a,i} + R_0\delta + \rho\,\hat b`, :math:`\hat b`
the unit rest direction from the fruit centre to :math:`r_O`, its own rest length
:math:`l-\rho`); and three freedoms of the torque lines' meeting point
:math:`r_T = r_O + s\,\hat z_\uparrow + t\,\bar u + \phi_i\,o`: :math:`s` upward (a giving
grasp lets the fruit, and its tared weight, move with the load: the weight's moment
:math:`m_f g \times w` with :math:`w \parallel F` lifts the meeting point), :math:`t`
along the lines' mean direction :math:`\bar u` (nearly parallel lines fix that poorly,
and it is what noise on their directions disturbs most), and :math:`o`, an offset drift
over the pull (:math:`\phi_i = |F_i|/\max|F|`; branch, slip, sensor drift). The hand is
taken not to rotate during the straight pull (the offsets use :math:`R_0`; r_a,i itself
comes from every sample's pose). Only :math:`r_O` is reported; the rest are marginalised
(their posterior uncertainty widens :math:`r_O`'s covariance).

Residual blocks (sample i, :math:`F_i` the tared force, :math:`u_i = F_i/|F_i|`,
:math:`d_i = r_O - e_i`)
------------------------------------------------------------------------------------------
*torque* (T): after taring, the stem's wrench on the hand is a pure force whose line of
action runs through :math:`r_O` (and through the stem's end on the fruit, wherever that
is), so :math:`\tau_{W,i} = r_O \times F_{W,i}`, i.e. the residual
:math:`\tau_i + F_i \times r_T`, linear in the unknowns, rank 2 per sample (the lines'
intersection). It does not depend on where the fruit sits in the hand, on k, l or on a
giving grasp; it needs the branch to hold still (an isotropic branch spring moves
:math:`r_O` along the line of action, so the lines still pass through its rest position)
and no other wrench (the hand's inertia during the speed ramp). Its noise is torque noise
:math:`\sigma_\tau` plus the force noise on the lever :math:`r_T - p_i` from the sensor;
along the lever only torque noise would remain, but torque drift and the fruit's
shifting weight are of that size, so the weight is isotropic,
:math:`1/(\sigma_\tau^2 + \sigma_{F,i}^2|r_T - p_i|^2)`.

*direction* (D): the stem is a two-force member: it pulls the fruit along itself, so
:math:`r_O` lies on the line through the stem's fruit end along :math:`u_i`: residual
:math:`(I - u_iu_i^T)\,d_i`. Its per-axis noise is the direction's,
:math:`\sigma_{F,i}/|F_i|`, times the stem's length :math:`|d_i|`: early, small forces
weigh little. It leans on the fruit's place in the hand, not on k.

*magnitude* (M), the spring law along the stem: :math:`h_i(|d_i| - (l-\rho)) - c\,|F_i|`,
the stem's elongation against the force, noise :math:`c\,\sigma_{F,i}`. The stem is
tension-only, smoothly: :math:`h_i(e) = e\,(\gamma_i + (1-\gamma_i)\,S(e/\epsilon))` with
:math:`S` the logistic, :math:`\epsilon = \sigma_F/k` (a slack stem carries nothing,
within noise) and :math:`\gamma_i = S(2(|F_i|/\sigma_{F,i} - 3))` (a force well above noise
means a taut stem, whatever the current guess says). Together, D and M are the paper's
spring residual split into its components across and along the stem (their force noise
is independent to first order), and their closed form is the per-sample point
:math:`r_{O,i} \approx r_{a,i} + (l + |F_i|/k)\,u_i`. With :math:`c` free, a soft grasp
or branch in series (a displacement–force slope well below k) changes :math:`c`, not
:math:`r_O`; what a giving grasp corrupts beyond that (slip) shows as residual
structure and down-weights M.

*rest length* (R): at the pull's start, before any slip, the stem is at rest:
:math:`|r_O - r_{a,0} - R_0\delta| - l`, with a model-error scale of its own
(``rest_sigma_m``).

*priors*: :math:`\delta \sim N(0, \sigma_\delta^2 I)` (``fruit_offset_sigma_m``: a few
mm), :math:`l \sim N(l_0, \sigma_l^2)` (``rest_length_sigma_m``: l known to ~5 mm),
:math:`c` one-sided: σ = 15 % of :math:`1/k` on the stiff side (k known to ~15 %,
``stiffness_rel_sigma``) but weak on the soft side (grasp and branch only add
compliance; ``compliance_sigma_ratio``); :math:`\rho \sim N(0, 3\,\text{cm})`;
:math:`s` one-sided (1 mm below 0, ``gravity_shift_sigma_m`` above);
:math:`o \sim N(0, (3\,\text{mm})^2 I)`; :math:`t \sim N(0, (3\,\text{cm})^2)`. A
one-sided prior switches sides smoothly, its weight a logistic blend over a quarter of
the stiff side's σ, evaluated at the current x and held for the step.

Errors in variables
-------------------
T and D multiply the unknowns by the measured, noisy force, and the plain least squares
of noisy lines is biased: the noise's own contribution to :math:`E[\chi^2]` grows with
the lever, so it pulls the lines' meeting point along them (towards the sensor, by
centimetres), and likewise the direction block's towards the fruit. Those contributions
are known: :math:`\sum_i 2\,w_i\sigma_F^2\,|r_T - p_i|^2` for T and
:math:`\sum_i \kappa_i(|d_i|^2 + (u_i\cdot d_i)^2)`,
:math:`\kappa_i = w_i\sigma_F^2/|F_i|^2`, for D (:math:`\sigma_F` measured, not floored,
so a noiseless recording gets none). Their gradients are subtracted from the blocks'
gradients; their normal matrices take ``eiv_curvature`` (½) of the correction, since the
fully corrected curvature can turn indefinite along nearly parallel lines, and the
covariance is a sandwich anyway (below).

Per-sample noise (``fused_signal``)
-----------------------------------
:math:`\sigma_F` and :math:`\sigma_\tau` are measured in the window itself (every raw
sample), from the
second differences of the force and of the torque about the sensor (a smooth pull has
nearly none): their mean square, clipped at three times their mean-absolute scale (robust
to a few spikes, and smooth in every sample, as a median is not), floored. While the
hand accelerates (the speed ramp), its inertia adds :math:`-m\,a_i` to the force: the
acceleration along the (straight) travel is the second difference of triangle means of
the positions over ``accel_span_s`` (longer than a slow pose stream's period, whose
interpolation kinks a short difference turns into spikes), with accelerations below
``accel_resolution_m_s2`` faded out smoothly, and
:math:`\sigma_{F,i}^2 = \sigma_F^2 + n_c\,(m_\text{hand}\,a_i)^2` down-weights those
samples in every block (:math:`n_c` samples per ``inertia_correlation_s``: the inertial
error does not average down).

Bins
----
The blocks below are fitted to means of ``b = ceil(n / max_bins)`` consecutive samples
(``max_bins`` = 96; ``fused_signal``): a bin's force, torque and positions are its
samples' means, its weight the inverse variance of its mean force
(:math:`c^2/\sum_i\sigma_{F,i}^2` for :math:`c` samples; inertia included), its torque
and white force noise :math:`\sigma^2/c`. The torque block is linear in the data, so
exact on means; the others are smooth over a bin (second order in its motion). The
variance components count raw samples: a bin's chi-square is its samples' less their
scatter about its mean, which is white noise at the measured level, so its expectation
is added back. Bins hold equally many samples (uneven counts beat against a slow pose
stream's period). The fit's cost no longer grows with the sensor's rate, and a batch's
picks, all between ``max_bins / 2`` and ``max_bins`` bins long, share a few packed
solves. The paper's MSE (``final_mse``) and the spring part's tension are evaluated
over every raw sample.

Sufficient statistics
---------------------
(Per bin; "sample" here means a bin.) The per-sample weights (T's lever, D's stem
length) are evaluated once, at the closed-form start, and held. T is then a quadratic in
:math:`y = (r_T, o)` and D a quadratic in the stem end
:math:`z = r_O - R_0\delta - \rho\hat b`: their chi-squares and gradients come from
small matrices summed over the samples once (one product of a
weights-by-samples matrix with a samples-by-features one). M is evaluated over the
samples once per linearisation: its whitened Jacobian rows and residuals :math:`V` give
:math:`VV^T` (its normal equations and chi-square) and the lag-1 products, so its linear
model is at hand wherever the next step lands. Arrays are component-major,
``(picks, axis, bins)``; a batch is padded per group of similar numbers of bins.

Block scales (variance components)
----------------------------------
Each data block b gets a scale :math:`s_b^2` estimated from its own residuals at the
current point, Förstner's variance-component estimate
:math:`\chi^2_b / (n_b - \mathrm{tr}(H^{-1}H_b))` (:math:`H^{-1}` from the previous step;
none at the first), shrunk toward a pessimistic prior (``scale_prior_dof``
pseudo-samples at ``scale_prior``², so a tiny window cannot claim a perfect fit), never
below 1 (the noise floor). M is judged at its own best :math:`(l-\rho, c)` with the rest
of x held (nominal k and l are priors: a misfit they alone cause is no evidence of a noisy
block), and its scale is multiplied by :math:`(1+\rho_M)/(1-\rho_M)`, the lag-1
autocorrelation of those residuals: structured residuals (slip bending the
displacement–force curve) count as fewer independent samples. T's and D's structured
errors are the nuisances' job (o, t, s; δ, ρ). The scales are re-estimated at each of the
first ``scale_iterations`` steps, so a block that disagrees with the others in a
structured way hands its weight over to them.

Solution
--------
Start: the closed-form weighted mean of the per-sample points (D and M with the nominal
k and l; a point's along-u weight is shrunk by its direction's uncertainty, since a point
is off by :math:`L\theta^2/2` where its direction is off by :math:`\theta`). Then
``max_iterations`` (2) plain Gauss–Newton steps on all blocks and priors, every pick the
same number, each step's length in :math:`r_O` capped smoothly at ``max_step_m``; the
last ``model_steps`` (1) take M from the previous linearisation's linear model rather
than a new pass over the samples (its nonlinearity is small by then). Vectorised across
picks (grouped by number of bins so that padding wastes at most half; no Python loop
over samples or picks in the numeric core). ``converged`` says whether the last step was
short against the estimate's uncertainty (``tolerance_sigma`` of its largest standard
deviation): where it is not, the cap cut the fit short and the estimate may still be a
step of that size from the objective's optimum.

Uncertainty and quality
-----------------------
``covariance_w`` is the :math:`r_O` block of the sandwich
:math:`H^{-1}(H + C + C^T)H^{-1}` at the last step: :math:`H` the weighted normal matrix
with the estimated scales (the nuisances are marginalised, so it holds the fruit-place,
l and k uncertainty) and :math:`C` the cross-covariance of the T and D scores, which
share the force's noise (:math:`\sum_i \lambda_i[P_i; \phi_iP_i]`,
:math:`\lambda_i = \sigma_F^2 (w_{D,i}|d_i|/|F_i|)\,w_{T,i}\,(F_i\cdot(r_T - p_i))`;
counted as independent, the two would claim about half the variance they have).
That is what noise, the priors and the nuisances leave, right when the model holds (its
trace against the spread over noise draws is checked in the tests). Where the model
does not hold, the two independent parts (torque lines vs direction/magnitude)
disagree beyond it, so ``radius95_cm`` and ``quality`` use a widened covariance
(``details["covariance_widened_w"]``): the fit's scaled by :math:`\max(1, D^2/3)`
(smoothly) plus :math:`\tfrac14\Delta\Delta^T`, :math:`\Delta` the difference between the
parts and :math:`D^2` its Mahalanobis length under their covariances (:math:`\chi^2_3`,
mean 3, when both hold). ``radius95_cm`` is :math:`\sqrt{\chi^2_3(0.95)\,\lambda_\max}`
of it — a Monte-Carlo-free *upper bound* on the radius of the 95 % sphere, since
:math:`|e|^2 \le \lambda_\max\,\chi^2_3` — and ``quality`` is :math:`P(|e| < 5\,\text{cm})`
from the same bound and the :math:`\chi^2_3` CDF in closed form, so the two never
contradict each other (a radius of 2 cm with a low quality). ``quality`` is multiplied
by :math:`1 - e^{-n/20}` (a window of a few samples cannot show the residual structure
that would flag a broken assumption).

Parts (``details``)
-------------------
``direction`` (the closed-form per-sample mean), ``torque`` and
``direction_magnitude`` (one linearised step from the last linearisation with only the
torque lines, resp. direction and magnitude, plus the rest length and the priors),
``spring`` (the paper's model: D and M at the start, where the fruit sits at its nominal
place with the nominal k and l, refined by one Gauss–Newton step in :math:`r_O` — a hard
cap on work — and moved along the mean force until the stem is taut at every sample; see
``fused_spring``), and the fused nuisances, block scales and noise levels.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from ..errors import ConfigError
from ..frames import skew
from ..model import StemModel
from ..window import Window
from .base import Estimate
from .fused_signal import (
    Bins,
    Flat,
    Packed,
    acceleration,
    bin_means,
    cross,
    cross_rolled,
    dot,
    eigvalsh,
    flatten,
    matvec,
    pack,
    robust_sigma,
    solve,
    vecdot,
)
from .fused_spring import paper_mse, paper_terms

__all__ = ["BLOCKS", "CHI2_3_95", "FusedMethod", "FusedOptions", "chi2_3_cdf"]

Array = NDArray[np.float64]

#: The data blocks the fused problem can use.
BLOCKS: tuple[str, ...] = ("torque", "direction", "magnitude", "rest")

#: The chi-square(3) 95 % quantile.
CHI2_3_95 = 7.814727903251178

_TINY = 1e-12


@dataclass(frozen=True)
class FusedOptions:
    """Settings of the fused method (all keyword-only options of ``fit``/``fit_batch``).

    Attributes
    ----------
    blocks : tuple of str
        Data blocks used (:data:`BLOCKS`); the priors are always on.
    fruit_offset_sigma_m : float
        Prior σ per axis of the stem's fruit end about the nominal fruit centre, m.
    rest_length_sigma_m : float
        Prior σ of l about its nominal value, m.
    stiffness_rel_sigma : float
        Relative σ of the stem's stiffness (bounds how much *stiffer* than nominal the
        series can be).
    compliance_sigma_ratio : float
        Weak prior σ, in units of 1/k, on how much *softer* than the stem the series is.
    rest_sigma_m : float
        Model-error σ of the rest-length condition at the pull's start, m.
    hand_mass_kg : float
        Mass below the sensor whose inertia the speed ramp adds (down-weights samples).
    accel_span_s : float
        Box length of the smoothing whose second difference is the hand's acceleration,
        s (longer than a slow pose stream's period).
    accel_resolution_m_s2 : float
        Accelerations up to about this are taken as the pose stream's noise (a smooth
        dead zone), m/s².
    inertia_correlation_s : float
        How long the inertial error stays the same (about the ramp's duration), s: it
        counts once per correlated sample, as it does not average down.
    stem_end_offset_m, stem_end_offset_sigma_m : float
        Prior on the distance of the stem's fruit end from the fruit centre, along the
        stem at rest (0 at the centre, the radius at the surface), m.
    gravity_shift_sigma_m : float
        Weak prior σ of the torque lines' upward shift (a giving grasp lets the fruit's
        weight move with the load: the lines then meet above r_O), m.
    line_drift_sigma_m : float
        Prior σ of the torque lines' offset drift over the pull (branch, slip, sensor
        drift), m.
    line_shift_sigma_m : float
        Prior σ of a shift of the lines' meeting point along their mean direction, m:
        nearly parallel lines fix it poorly, and it is what noise on their directions
        disturbs most.
    gravity_w : tuple of 3 floats
        Gravity in {W}, m/s² (its direction only).
    force_noise_floor_n, torque_noise_floor_nm : float
        Lowest noise levels assumed (a noiseless recording still gets finite weights).
    scale_prior : float
        Pessimistic block scale (σ ratio) that the estimated scales are shrunk toward.
    scale_prior_dof : float
        Pseudo-samples of that prior.
    max_iterations : int
        Gauss–Newton steps (all taken, by every pick).
    scale_iterations : int
        Steps before which the block scales are re-estimated (then held).
    model_steps : int
        Last steps that take the magnitude block from the previous linearisation's
        quadratic model instead of a pass over the samples (its nonlinearity is small
        by then).
    eiv_curvature : float
        Fraction of the errors-in-variables correction that enters the torque and
        direction blocks' normal matrices (their gradients take all of it): 1 is the
        corrected curvature, which noise can make indefinite along the lines; 0 the
        uncorrected one.
    tolerance_m, tolerance_sigma : float
        Reported as converged when the last step in r_O (m) is below ``tolerance_m`` or
        below ``tolerance_sigma`` times the fit's largest standard deviation of r_O: a
        step that small moves the estimate by much less than its uncertainty.
    max_step_m : float
        Cap on the step length in r_O, m.
    bad_error_m : float
        The localisation error that ``quality`` rates against (bad above it), m.
    quality_samples_scale : float
        ``quality`` is multiplied by ``1 - exp(-n / this)``: a window of a few samples
        cannot show the residual structure that would flag a broken assumption.
    max_bins : int
        The fit runs on at most this many means of consecutive samples per window (noise
        levels, acceleration and the paper's MSE use every sample); 0 fits every sample.
    """

    blocks: tuple[str, ...] = BLOCKS
    fruit_offset_sigma_m: float = 0.003
    rest_length_sigma_m: float = 0.005
    stiffness_rel_sigma: float = 0.15
    compliance_sigma_ratio: float = 10.0
    rest_sigma_m: float = 0.002
    hand_mass_kg: float = 1.2
    accel_span_s: float = 0.02
    accel_resolution_m_s2: float = 0.05
    inertia_correlation_s: float = 0.05
    force_noise_floor_n: float = 0.005
    torque_noise_floor_nm: float = 0.0002
    scale_prior: float = 4.0
    scale_prior_dof: float = 4.0
    stem_end_offset_m: float = 0.0
    stem_end_offset_sigma_m: float = 0.03
    gravity_shift_sigma_m: float = 0.03
    line_drift_sigma_m: float = 0.003
    line_shift_sigma_m: float = 0.03
    gravity_w: tuple[float, float, float] = (0.0, 0.0, -9.80665)
    max_iterations: int = 2
    scale_iterations: int = 2
    model_steps: int = 1
    eiv_curvature: float = 0.5
    tolerance_m: float = 1e-5
    tolerance_sigma: float = 0.5
    max_step_m: float = 0.05
    bad_error_m: float = 0.05
    quality_samples_scale: float = 20.0
    max_bins: int = 96

    def __post_init__(self) -> None:
        unknown = [b for b in self.blocks if b not in BLOCKS]
        if unknown or not self.blocks:
            raise ConfigError(f"fused: blocks {self.blocks!r}: expected a non-empty subset of "
                              f"{', '.join(BLOCKS)}")
        for f in fields(self):
            if f.name in ("blocks", "gravity_w"):
                continue
            v = getattr(self, f.name)
            if f.type == "int":    # counts: a float would break the bin and step arithmetic
                if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
                    raise ConfigError(f"fused: {f.name} = {v!r}: expected a non-negative "
                                      "integer")
            elif (isinstance(v, bool) or not isinstance(v, int | float)
                  or not math.isfinite(v) or v < 0):
                raise ConfigError(f"fused: {f.name} = {v!r}: expected a non-negative number")
        if self.max_iterations < 1:
            raise ConfigError(f"fused: max_iterations = {self.max_iterations!r}: expected >= 1")


def chi2_3_cdf(x: Array) -> Array:
    r"""CDF of the chi-square distribution with 3 degrees of freedom (closed form).

    :math:`P(\chi^2_3 \le x) = \mathrm{erf}(\sqrt{x/2}) - \sqrt{2x/\pi}\,e^{-x/2}`.
    """
    x = np.maximum(np.asarray(x, dtype=float), 0.0)
    return np.asarray(erf(np.sqrt(x / 2.0)) - np.sqrt(2.0 * x / np.pi) * np.exp(-x / 2.0))


_DEFAULT_OPTIONS = FusedOptions()

# --------------------------------------------------------------------------------------
# Layout and constants
# --------------------------------------------------------------------------------------

#: Parameter layout: r_O, delta, l, c, rho, s, o, t.
_RO, _DELTA, _L, _C, _RHO, _S, _O, _T = (slice(0, 3), slice(3, 6), 6, 7, 8, 9, slice(10, 13),
                                         13)
_NX = 14
_EYE3 = np.eye(3)
_EYE2 = np.eye(2)
#: Residuals per sample of the torque, direction and magnitude blocks.
_DIMS = np.array([3.0, 2.0, 1.0])
#: Residual degrees of freedom the profiled nuisances take (magnitude block: l - rho, c).
_PROFILED = np.array([0.0, 0.0, 2.0])
_EYE_X = np.eye(_NX)


def _diag(a: Array) -> Array:
    """A writable view of the diagonals of contiguous stacked (k, k) matrices, (m, k)."""
    assert a.flags.c_contiguous      # else reshape would copy and writes be lost
    k = a.shape[-1]
    return a.reshape(-1, k * k)[:, :: k + 1]

#: The one-sided priors' parameters (c, s).
_SIDES = slice(7, 10, 2)
#: Full 3x3 from the 6 upper entries (xx, xy, xz, yy, yz, zz), and each entry's place.
_SYM6 = [0, 1, 2, 1, 3, 4, 2, 4, 5]
_SYM6_MAP = np.eye(6)[:, _SYM6]
_DIAG6 = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
#: the symmetric 6x6 [[k0, k1], [k1, k2]] (flat) from the 6 upper entries of k0, k1, k2
_BLOCKS_MAP = np.zeros((18, 36))
for _i, _j in np.ndindex(2, 2):
    for _a, _b in np.ndindex(3, 3):
        _BLOCKS_MAP[6 * (_i + _j) + _SYM6[3 * _a + _b], 6 * (3 * _i + _a) + 3 * _j + _b] = 1.0
del _i, _j, _a, _b
#: y = tmap x: the constant entries (r_O and o; s and t along up and ubar are per pick)
_TMAP = np.zeros((6, 14))
_TMAP[:3, 0:3] = np.eye(3)
_TMAP[3:, 10:13] = np.eye(3)
#: The magnitude block's linear-model coordinates where it was evaluated: (0, 1).
_W6 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
#: The constant entries of the map from x to (z, -(l - rho), -c, rest residual).
_E6 = np.zeros((6, _NX))
_E6[3, _L], _E6[3, _RHO], _E6[4, _C], _E6[5, _L] = -1.0, 1.0, -1.0, -1.0
#: skew(v) = (v @ _SKEW9).reshape(3, 3)
_SKEW9 = skew(np.eye(3)).reshape(3, 9)
#: Width of the smooth tension-only hinge, in units of the elongation noise c0 σ_F.
_HINGE_WIDTH = 1.0
#: The smooth "taut" gate: |F| / σ_F,i at which a sample counts as half taut, and its slope.
_TAUT_AT, _TAUT_SLOPE = 3.0, 2.0
#: Width of the one-sided priors' switch, in units of their stiff-side σ.
_SIDE_WIDTH = 0.25
#: Width of the smooth max(D^2 / 3 - 1, 0) that inflates the covariance behind quality.
_INFLATE_WIDTH = 0.25
#: Regularisation of the parts' normal matrices (relative to their diagonal).
_PART_RIDGE = 1e-9


def _sigmoid(x: Array) -> Array:
    return np.asarray(0.5 + 0.5 * np.tanh(0.5 * x))


@dataclass
class _Context:
    """What stays fixed over the Gauss–Newton steps (per pick; weights held at the start).

    The torque block is linear in y = tmap x and the direction block in z (the stem's
    fruit end), so their chi-squares and (errors-in-variables corrected) gradients are
    quadratic or linear forms whose matrices are summed over the samples once, here.
    """

    p: Packed
    nf: Array          # (m, n) |F|
    taut: Array        # (m, n) smooth 0..1: |F| well above noise (the stem cannot be slack)
    slack: Array       # (m, n) 1 - taut
    sqrt_wm0: Array    # (m, n) sqrt(mask / sf2): the magnitude block's weight times c
    nf_w0: Array       # (m, n) sqrt_wm0 |F|
    inv_hinge: Array   # (m, 1) 1 / width of the tension-only hinge, 1/m
    tmap: Array        # (m, 6, 14) y = tmap x = (r_O + s up + t ubar, o)
    q_t: Array         # (m, 7, 7) torque chi2 = (1, y) q_t (1, y)
    g_t: Array         # (m, 6, 7) its half-gradient in y (corrected): g_t @ (1, y)
    h_t: Array         # (m, 14, 14) its normal matrix in x
    q_d: Array         # (m, 4, 4) direction chi2 = (z, 1) q_d (z, 1)
    g_d: Array         # (m, 3, 4) its half-gradient in z (corrected): g_d @ (z, 1)
    s_d: Array         # (m, 3, 3) its normal matrix in z
    q_u: Array         # (m, 2, 10, 10) q_t and q_d as forms in u = (1, y, z)
    g_u: Array         # (m, 9, 10) g_t over g_d as one map of u
    c_td: Array        # (m, 6, 3) cross-covariance of the torque (y) and direction (z) scores
    c0: Array          # (m,) nominal compliance 1/k
    prior_w: Array     # (m, 14) prior weights (the one-sided ones filled per step)
    prior_mean: Array  # (m, 14)
    side: Array        # (m, 3, 2) one-sided priors (c, s): mid weight, half span, 1/(2 width)
    use: Array         # (4,) block switches
    all_used: bool     # every block on
    counts: Array      # (m, 3) residuals per data block (raw samples)
    within: Array      # (m, 3) of those, the scatter inside the bins (white, at its level)
    n_samples: Array   # (m,) raw samples
    x0: Array          # (m, 14) the closed-form start (centred coordinates)
    sig_f: Array       # (m,) force noise (floored)
    sig_t: Array       # (m,) torque noise (floored)


def _sym3(s6: Array) -> Array:
    """Symmetric 3x3 matrices from their 6 upper entries (xx, xy, xz, yy, yz, zz)."""
    return np.asarray((s6 @ _SYM6_MAP).reshape(*s6.shape[:-1], 3, 3))


def _sym_blocks6(s6: Array) -> Array:
    """(m, 3, 6) upper entries of blocks k_0, k_1, k_2 as the symmetric (m, 6, 6)
    [[k0, k1], [k1, k2]]."""
    return np.asarray((s6.reshape(s6.shape[0], 18) @ _BLOCKS_MAP).reshape(s6.shape[0], 6, 6))


def _outer6(a: Array, out: Array) -> None:
    """The 6 upper entries of a_i a_i^T per sample, a (m, 3, n), into out (m, 6, n)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    np.multiply(a0, a0, out=out[:, 0])
    np.multiply(a0, a1, out=out[:, 1])
    np.multiply(a0, a2, out=out[:, 2])
    np.multiply(a1, a1, out=out[:, 3])
    np.multiply(a1, a2, out=out[:, 4])
    np.multiply(a2, a2, out=out[:, 5])


_TEMPLATES: dict[int, tuple[FusedOptions, tuple[Any, ...]]] = {}


def _templates(opts: FusedOptions) -> tuple[Array, Array, Array, Array, Array,
                                            tuple[NDArray[np.intp], Array]]:
    """Per-option constants: prior weights and means (the pick-independent entries), the
    block switches, the unit vector up and the maps from the weighted sums to the blocks'
    matrices (cached per options object)."""
    hit = _TEMPLATES.get(id(opts))
    if hit is not None and hit[0] is opts:
        return hit[1]  # type: ignore[no-any-return]
    if len(_TEMPLATES) > 64:
        _TEMPLATES.clear()
    w = np.zeros(_NX)
    w[_DELTA] = max(opts.fruit_offset_sigma_m, 1e-6) ** -2
    w[_L] = max(opts.rest_length_sigma_m, 1e-6) ** -2
    w[_RHO] = max(opts.stem_end_offset_sigma_m, 1e-6) ** -2
    w[_O] = max(opts.line_drift_sigma_m, 1e-6) ** -2
    w[_T] = max(opts.line_shift_sigma_m, 1e-6) ** -2
    mean = np.zeros(_NX)
    mean[_RHO] = opts.stem_end_offset_m
    # the one-sided priors (columns c, per unit nominal compliance c0, and s): stiff or
    # below weight lo, soft or above weight hi, width of the switch
    sig_stiff = max(opts.stiffness_rel_sigma, 1e-6)
    lo = np.array([sig_stiff**-2, 1e-3**-2])
    hi = np.array([max(opts.compliance_sigma_ratio, 1e-6) ** -2,
                   max(opts.gravity_shift_sigma_m, 1e-6) ** -2])
    width = _SIDE_WIDTH * np.array([sig_stiff, 1e-3])
    # weight = lo + (hi - lo) sigmoid(r / width) = mid + half tanh(r / (2 width))
    side = np.stack((0.5 * (lo + hi), 0.5 * (hi - lo), 0.5 / width))
    use = np.array([name in opts.blocks for name in BLOCKS], dtype=float)
    up = -np.asarray(opts.gravity_w, dtype=float)
    up = up / max(float(np.linalg.norm(up)), _TINY)
    m0 = _stats_map(opts.eiv_curvature)
    # only the sums the blocks use: their rows of the map
    rows = np.flatnonzero(np.any(m0 != 0, axis=1))
    maps = (rows, m0[rows])
    for a in (w, mean, side, use, up, *maps):
        a.setflags(write=False)
    out = (w, mean, side, use, up, maps)
    _TEMPLATES[id(opts)] = (opts, out)
    return out


#: The blocks' matrices, in the order _stats_maps lays them out, and their shapes; the
#: last two are the torque and direction forms again, over u = (1, y, z) together.
_STATS_SHAPES = ((7, 7), (6, 7), (6, 6), (6, 3), (4, 4), (3, 4), (3, 3), (2, 10, 10), (9, 10))
_STATS_SIZES = tuple(math.prod(shape) for shape in _STATS_SHAPES)
_STATS_SLICES = tuple(zip(np.cumsum((0, *_STATS_SIZES))[:-1].tolist(),
                          np.cumsum(_STATS_SIZES).tolist(), strict=True))
_STATS_LAYOUT = tuple(zip(_STATS_SLICES, _STATS_SHAPES, strict=True))
#: Rows of per-sample weights the sums are formed with.
_WEIGHT_ROWS = 15


def _stats_map(beta: float) -> Array:
    """The constant map from the weighted sums S[row, feature] (15 x 24, flattened) to the
    blocks' matrices: ``stats = S @ M``.

    Weight rows: 0-2 wp phi^k, 3 wp |tau|^2, 4 w_d, 5 w_d / |F|^2, 6 kappa, 7 kappa / |F|^2,
    8 lam, 9 lam / |F|^2, 10 lam phi, 11 lam phi / |F|^2, 12-14 wp phi^k sigma_i^2 (the
    white force noise of bin i: the torque block's errors-in-variables terms). Feature rows: 0 one, 1-6 F F^T,
    7-9 F, 10-12 a, 13-15 (F.a) F, 16 |a|^2, 17 (F.a)^2, 18-20 p, 21-23 tau x F.
    Laid out: q_t (torque chi2 form in (1, y)), g_t (its corrected half-gradient), a6h (its
    normal matrix: uncorrected minus beta times the correction), c_td (torque-direction
    score cross-covariance), q_d (direction chi2 form in (z, 1)), g_d (its corrected
    half-gradient), s_d (its normal matrix); then q_t and q_d as two forms in
    u = (1, y, z) (the direction's affine 1 is u's first entry), and g_t over g_d as one
    (9, 10) map of u.
    """
    size = _STATS_SLICES[-1][1]
    m0 = np.zeros((_WEIGHT_ROWS * 24, size))

    def at(r: int, c: int) -> int:
        return 24 * r + c

    def ff(i: int, j: int) -> int:                 # F F^T entry (i, j)
        return 1 + _SYM6[3 * i + j]

    def put(mat: int, i: int, j: int, r: int, c: int, coef: float) -> None:
        start = _STATS_SLICES[mat][0]
        m0[at(r, c), start + i * _STATS_SHAPES[mat][1] + j] += coef

    qt, gt, a6h, ctd, qd, gd, sd = range(7)
    blk = ((0, 1), (1, 2))                         # phi power of the torque block (a, b)
    for a, b in np.ndindex(2, 2):
        k = blk[a][b]
        for i, j in np.ndindex(3, 3):
            row, col = 3 * a + i, 3 * b + j
            # a6: sum wp phi^k (|F|^2 I - F F^T); q6: 2 sigma^2 sum wp phi^k I
            terms = [(ff(i, j), -1.0)] + ([(ff(d, d), 1.0) for d in range(3)] if i == j else [])
            for c, coef in terms:
                put(qt, 1 + row, 1 + col, k, c, coef)
                put(gt, row, 1 + col, k, c, coef)
                put(a6h, row, col, k, c, coef)
            if i == j:                             # errors in variables: rows 12 + k
                put(gt, row, 1 + col, 12 + k, 0, -2.0)
                put(a6h, row, col, 12 + k, 0, -2.0 * beta)
    put(qt, 0, 0, 3, 0, 1.0)
    for a, i in np.ndindex(2, 3):                  # b6 = sum wp phi^a tau x F; qb6 = 2 s^2 p
        put(qt, 0, 1 + 3 * a + i, a, 21 + i, 1.0)
        put(qt, 1 + 3 * a + i, 0, a, 21 + i, 1.0)
        put(gt, 3 * a + i, 0, a, 21 + i, 1.0)
        put(gt, 3 * a + i, 0, 12 + a, 18 + i, 2.0)
    for a, i, j in np.ndindex(2, 3, 3):            # c_td: sum lam phi^a (I - u u^T)
        if i == j:
            put(ctd, 3 * a + i, j, 8 + 2 * a, 0, 1.0)
        put(ctd, 3 * a + i, j, 9 + 2 * a, ff(i, j), -1.0)
    for i, j in np.ndindex(3, 3):
        # s_d0 = sum w_d (I - u u^T); aq = sum kappa (I + u u^T)
        for mat, col in ((qd, j), (gd, j), (sd, j)):
            if i == j:
                put(mat, i, col, 4, 0, 1.0)
            put(mat, i, col, 5, ff(i, j), -1.0)
        if i == j:
            put(gd, i, j, 6, 0, -1.0)
            put(sd, i, j, 6, 0, -beta)
        put(gd, i, j, 7, ff(i, j), -1.0)
        put(sd, i, j, 7, ff(i, j), -beta)
    for i in range(3):
        # t_d0 = sum w_d (a - (u.a) u); bq = sum kappa (a + (u.a) u)
        for c, coef in ((at(4, 10 + i), 1.0), (at(5, 13 + i), -1.0)):
            r, col = divmod(c, 24)
            put(qd, i, 3, r, col, -coef)
            put(qd, 3, i, r, col, -coef)
            put(gd, i, 3, r, col, -coef)
        put(gd, i, 3, 6, 10 + i, 1.0)
        put(gd, i, 3, 7, 13 + i, 1.0)
    put(qd, 3, 3, 4, 16, 1.0)                      # sum w_d (|a|^2 - (u.a)^2)
    put(qd, 3, 3, 5, 17, -1.0)
    # the forms over u = (1, y, z): copies of the entries above
    (q0, _), (g0, _), (d0, _), (h0, _) = (_STATS_SLICES[i] for i in (qt, gt, qd, gd))
    src, dst = [], []
    dmap = (7, 8, 9, 0)                            # (z, 1) in u
    qs0, g0_td = _STATS_SLICES[7][0], _STATS_SLICES[8][0]
    for i, j in np.ndindex(7, 7):
        src.append(q0 + 7 * i + j)
        dst.append(qs0 + 10 * i + j)
    for i, j in np.ndindex(4, 4):
        src.append(d0 + 4 * i + j)
        dst.append(qs0 + 100 + 10 * dmap[i] + dmap[j])
    for i, j in np.ndindex(6, 7):
        src.append(g0 + 7 * i + j)
        dst.append(g0_td + 10 * i + j)
    for i, j in np.ndindex(3, 4):
        src.append(h0 + 4 * i + j)
        dst.append(g0_td + 10 * (6 + i) + dmap[j])
    m0[:, dst] = m0[:, src]
    return m0


def _noise(flat: Flat, opts: FusedOptions) -> tuple[Bins, Array, Array, Array]:
    """The raw samples' noise levels and the hand's acceleration, and the bins the fit
    runs on: their means (4, 3, B), variances (``var_f``, ``var_t``, ``white_f``; 3, B),
    and each window's floored σ_F, σ_τ (m, 2)."""
    f, tau, pos = flat.force, flat.torque, flat.pos
    x6 = np.empty((6, f.shape[1]))
    x6[:3] = f
    cross(pos[None], f[None], out=x6[None, 3:])
    np.subtract(tau, x6[3:], out=x6[3:])                 # torque about the sensor
    sig_raw = robust_sigma(x6, flat)
    s2f = sig_raw[:, 0] ** 2                             # white force noise (unfloored)
    sig = np.maximum(sig_raw, (opts.force_noise_floor_n, opts.torque_noise_floor_nm))
    acc, dt = acceleration(flat, opts.accel_span_s)
    a0 = opts.accel_resolution_m_s2
    if a0 > 0:   # a smooth dead zone: |a| below the pose stream's resolution counts ~0
        acc = np.sqrt(acc * acc + (0.1 * a0) ** 2) - a0
        acc = 0.5 * (acc + np.sqrt(acc * acc + (0.25 * a0) ** 2))
    # the inertial error is common to the ramp's samples (it does not average down):
    # its per-sample variance counts once per correlated sample
    n_corr = np.maximum(1.0, opts.inertia_correlation_s / dt)
    single = flat.counts.size == 1
    pick = 0 if single else flat.pick
    sf2 = acc * acc
    sf2 *= (n_corr * opts.hand_mass_kg**2)[pick]
    sf2 += (sig[:, 0] ** 2)[pick]
    bins = bin_means(flat, opts.max_bins)
    count = bins.counts
    means = bins.sums(flat.samples.reshape(12, -1)).reshape(4, 3, -1) / count
    var = np.empty((3, count.size))
    np.divide(bins.sums(sf2[None])[0], count * count, out=var[0])   # of the bin's mean
    bp = 0 if single else bins.pick
    np.divide((sig[:, 1] ** 2)[bp], count, out=var[1])
    np.divide(s2f[bp], count, out=var[2])
    return bins, means, var, sig


def _packed(windows: Sequence[Window], stems: Sequence[StemModel], opts: FusedOptions
            ) -> Packed:
    """All the windows' bins in one pack (what the fit of one group sees)."""
    flat = flatten(windows, stems)
    bins, means, var, sig = _noise(flat, opts)
    return pack(flat, bins, means, var, sig, range(len(windows)))


def _context(p: Packed, opts: FusedOptions) -> _Context:
    """Weights (held at the closed-form start), the start, and the torque and direction
    blocks' sufficient statistics with their errors-in-variables terms."""
    m, n = p.shape
    mask = p.mask
    f, tau, fruit, pos = p.force, p.torque, p.fruit, p.pos
    c0 = 1.0 / p.k0
    l0 = p.l0
    sig = p.sigma
    sf2, st2, s2 = p.var_f, p.var_t, p.white_f
    inv_sf2 = 1.0 / sf2 if mask is None else mask / sf2

    nf2 = dot(f, f)
    nf = np.sqrt(nf2)
    inv_nf = 1.0 / np.maximum(nf, _TINY)
    inv_nf2 = inv_nf * inv_nf
    taut = _sigmoid(_TAUT_SLOPE * (np.sqrt(nf2 * inv_sf2) - _TAUT_AT))
    phi = nf / np.maximum((nf if mask is None else nf * mask).max(axis=1), _TINY)[:, None]

    # ---- per-sample features (rows): one product with the weights gives every sum -------
    # (the direction u = F / |F| enters through F and weights over |F|, |F|^2)
    # 0 1, 1-6 F F^T, 7-9 F, 10-12 a, 13-15 (F.a) F, 16 |a|^2, 17 (F.a)^2, 18-20 p,
    # 21-23 tau x F
    feats = np.empty((m, 24, n))
    fa = dot(f, fruit)
    aa = dot(fruit, fruit)
    feats[:, 0] = 1.0
    _outer6(f, feats[:, 1:7])
    feats[:, 7:10] = f
    feats[:, 10:13] = fruit
    np.multiply(fa[:, None, :], f, out=feats[:, 13:16])
    feats[:, 16] = aa
    np.multiply(fa, fa, out=feats[:, 17])
    feats_t = feats.transpose(0, 2, 1)

    # ---- closed-form start: the per-sample points, weighted ---------------------------
    length0 = l0[:, None] + nf * c0[:, None]
    w_dir0 = nf2 * inv_sf2 / (length0 * length0)
    w_mag0 = inv_sf2 / (c0[:, None] ** 2 + (length0 * inv_nf2) ** 2 * sf2)
    w0 = np.empty((m, 3, n))
    np.subtract(w_mag0, w_dir0, out=w0[:, 0])
    w0[:, 0] *= inv_nf2
    w0[:, 1] = w_dir0
    np.multiply(w_mag0, length0, out=w0[:, 2])
    w0[:, 2] *= inv_nf
    s0 = w0 @ feats_t[:, :, :16]
    info0 = s0[:, 0, 1:7] + (s0[:, 1, 0] + 1e-12)[:, None] * _DIAG6
    rhs0 = s0[:, 1, 10:13] + s0[:, 2, 7:10] + s0[:, 0, 13:16]
    r_dir = solve(_sym3(info0), rhs0[..., None])[..., 0]

    # ---- torque lines and direction: weights held at the start -------------------------
    # torque: noise sigma_tau^2 + sigma_F^2 |lever|^2 per axis (isotropic: along the lever
    # only torque noise would remain, but torque drift and the fruit's shifting weight are
    # of that size)
    lev = r_dir[:, :, None] - pos
    nlev2 = dot(lev, lev)
    wp = 1.0 / (st2 + sf2 * nlev2) if mask is None else mask / (st2 + sf2 * nlev2)
    dd = r_dir[:, :, None] - fruit
    ndd2 = np.maximum(dot(dd, dd), 1e-18)
    # direction: w_d = |F|^2 / (sigma_F^2 |d|^2); with u = F / |F| it enters as w_d / |F|^2
    wd_f = inv_sf2 / ndd2
    # errors in variables, direction: its noise (sigma_F / |F| across u) adds
    # kappa_i (|d_i|^2 + (u_i.d_i)^2) to E[chi2], kappa_i = w_i sigma_F^2 / |F_i|^2
    kap = s2 * wd_f
    # the torque and direction blocks share the force's noise: their scores' cross-
    # covariance is sum_i lam_i [P_i; phi_i P_i], lam_i = s^2 (w_d L / |F|) wp (F.lever)
    lam = kap * np.sqrt(ndd2) * nf * wp * dot(f, lev)
    feats[:, 18:21] = pos
    cross_rolled(p.rolled[:, 1], p.rolled[:, 0], out=feats[:, 21:24])
    wts = np.empty((m, _WEIGHT_ROWS, n))
    wts[:, 0] = wp
    np.multiply(wp, phi, out=wts[:, 1])
    np.multiply(wts[:, 1], phi, out=wts[:, 2])
    np.multiply(wp, dot(tau, tau), out=wts[:, 3])
    np.multiply(wd_f, nf2, out=wts[:, 4])                 # w_d
    wts[:, 5] = wd_f                                      # w_d / |F|^2
    wts[:, 6] = kap
    np.multiply(kap, inv_nf2, out=wts[:, 7])
    wts[:, 8] = lam
    np.multiply(lam, inv_nf2, out=wts[:, 9])
    np.multiply(lam, phi, out=wts[:, 10])
    np.multiply(wts[:, 9], phi, out=wts[:, 11])
    np.multiply(wts[:, :3], s2[:, None], out=wts[:, 12:])
    sums = wts @ feats_t                                               # (m, 15, 24)
    # every block's matrices are linear in those sums: one product with a constant map
    w_tpl, mean_tpl, side_tpl, use, up, (rows, smap) = _templates(opts)
    stats = sums.reshape(m, -1)[:, rows] @ smap
    q_t, g_t, a6h, c_td, q_d, g_d, s_d, q_u, g_u = [
        stats[:, a:b].reshape(m, *shape) for (a, b), shape in _STATS_LAYOUT]
    ubar = matvec(f, nf * inv_sf2)
    ubar /= np.sqrt(vecdot(ubar, ubar) + _TINY)[:, None]
    tmap = np.empty((m, 6, _NX))
    tmap[:] = _TMAP
    tmap[:, :3, _S] = up
    tmap[:, :3, _T] = ubar
    h_t = tmap.transpose(0, 2, 1) @ a6h @ tmap

    # ---- priors and the start -------------------------------------------------------------
    prior_mean = np.empty((m, _NX))
    prior_mean[:] = mean_tpl
    prior_mean[:, _L] = l0
    prior_mean[:, _C] = c0
    side = np.empty((m, 3, 2))
    side[:] = side_tpl                                   # c's entries per unit c0
    side[:, :2, 0] *= (1.0 / (c0 * c0))[:, None]
    side[:, 2, 0] /= c0
    x0 = prior_mean.copy()
    x0[:, _RO] = r_dir
    sqrt_wm0 = np.sqrt(inv_sf2)
    n_bins, n_samples = p.n_bins.astype(float), p.n_samples.astype(float)
    return _Context(
        p=p, nf=nf, taut=taut, slack=1.0 - taut, sqrt_wm0=sqrt_wm0, nf_w0=sqrt_wm0 * nf,
        inv_hinge=1.0 / (_HINGE_WIDTH * c0 * sig[:, 0])[:, None], tmap=tmap, q_t=q_t,
        g_t=g_t, h_t=h_t, q_d=q_d, g_d=g_d, s_d=s_d, q_u=q_u, g_u=g_u, c_td=c_td, c0=c0,
        prior_w=np.repeat(w_tpl[None], m, axis=0), prior_mean=prior_mean, side=side, use=use,
        all_used=set(BLOCKS) <= set(opts.blocks),
        counts=n_samples[:, None] * _DIMS, within=(n_samples - n_bins)[:, None] * _DIMS,
        n_samples=n_samples, x0=x0,
        sig_f=sig[:, 0], sig_t=sig[:, 1])


@dataclass
class _Lin:
    """The data blocks linearised at one point.

    The direction, magnitude and rest blocks map to x through ``e6`` (m, 6, 14): rows
    ∂z/∂x (z: the stem's fruit end, extrapolated to sample 0), -∂(l - rho)/∂x, -∂c/∂x
    and the rest residual's gradient; the torque block through the context's ``tmap``.

    The magnitude block is held as its linear model at the point ``v`` = (z, -(l - rho),
    -c) where it was evaluated over the samples: whitened residuals
    :math:`r(w) = V^T w`, :math:`w = (v - v_0, 1)`, whose chi-square and lag-1 sum are the
    quadratic forms ``w.g6.w`` and ``w.lg6.w`` (``g6`` = V V^T, ``lg6`` the symmetric
    lag-1 products).
    """

    e6: Array          # (m, 6, 14)
    g6: Array          # (m, 6, 6) magnitude block: V V^T
    lg6: Array         # (m, 6, 6) its lag-1 products
    w6: Array          # (m, 6) (v - v0, 1) at this point
    v0: Array          # (m, 5) where it was evaluated over the samples
    gam_m: Array       # (m, 5) its J^T W r at this point
    gam_d: Array       # (m, 3) direction block's J^T W r in z (corrected)
    gam_t: Array       # (m, 6) torque block's J^T W r in y (corrected)
    res_r: Array       # (m,)
    chi2: Array        # (m, 4)

    @property
    def gram(self) -> Array:
        """(m, 5, 5) the magnitude block's J^T W J in v."""
        return self.g6[:, :5, :5]


def _linearise(ctx: _Context, x: Array, *, weights_x: Array | None = None,
               model: _Lin | None = None) -> _Lin:
    """Every data block's normal equations at `x`.

    The torque and direction blocks' weights are held at the closed-form start (in
    `ctx`); the magnitude block's compliance scale is evaluated at `weights_x` (by
    default `x`). With `model`, the magnitude block is not re-evaluated over the samples
    but taken from that earlier linearisation's linear model.
    """
    p = ctx.p
    m, n = p.shape
    ell, comp, rho = x[:, _L], x[:, _C], x[:, _RHO]
    rot0 = p.rot0
    # the stem's fruit end: nominal centre + offset + rho along the rest direction
    v0 = x[:, _RO] - matvec(rot0, x[:, _DELTA])          # r_a0 is the origin
    len0 = np.sqrt(vecdot(v0, v0) + 1e-18)
    b = v0 / len0[:, None]
    c = rho / len0
    e6 = np.empty((m, 6, _NX))
    e6[:] = _E6
    jz = e6[:, :3, _RO]                                  # c b b^T + (1 - c) I
    np.multiply((c[:, None] * b)[:, :, None], b[:, None, :], out=jz)
    jz += (1.0 - c)[:, None, None] * _EYE3
    e6[:, :3, _RHO] = -b
    # rest length at the pull's start, to the fruit centre (unit weight; scaled outside)
    e6[:, 5, _RO] = b
    # every row's delta columns: minus its r_O columns times the sensor's rotation
    np.negative(e6[:, :, _RO] @ rot0, out=e6[:, :, _DELTA])
    res_r = len0 - ell
    # (y, z, v) = (tmap x; z; -(l - rho), -c), with ones for the affine forms
    yz = np.empty((m, 13))
    yz[:, 0] = 1.0
    yz[:, 1:7] = matvec(ctx.tmap, x)
    yz[:, 7:10] = v0 - rho[:, None] * b
    yz[:, 10] = rho - ell
    yz[:, 11] = -comp
    yz[:, 12] = 1.0
    u = yz[:, None, :10]                                 # (1, y, z)
    chi2 = np.empty((m, 4))
    chi2[:, :2] = vecdot(matvec(ctx.q_u, u), u)          # torque, direction
    chi2[:, 3] = res_r * res_r
    gam_u = matvec(ctx.g_u, u[:, 0])

    if model is None:
        # magnitude: the (smooth) tension-only spring law along the stem, rest length l - rho
        z = yz[:, 7:10]
        d = z[:, :, None] - p.fruit
        nd = np.sqrt(dot(d, d) + 1e-18)
        ext = nd + yz[:, 10, None]
        qe = ext * ctx.inv_hinge
        s_e = _sigmoid(qe)
        gate = ctx.taut + ctx.slack * s_e
        dh = gate + ctx.slack * qe * s_e * (1.0 - s_e)             # d(ext * gate) / d ext
        cw = comp if weights_x is None else weights_x[:, _C]
        inv_c = (1.0 / np.maximum(cw, 0.5 * ctx.c0))[:, None]
        sw = ctx.sqrt_wm0 * inv_c                                   # sqrt of the weight
        v = np.empty((m, 6, n))                                     # whitened J rows, r
        np.multiply(sw, dh, out=v[:, 3])
        np.multiply((v[:, 3] / nd)[:, None, :], d, out=v[:, :3])
        np.multiply(ctx.nf_w0, inv_c, out=v[:, 4])
        np.multiply(sw, ext * gate - comp[:, None] * ctx.nf, out=v[:, 5])
        g6 = v @ v.transpose(0, 2, 1)                               # (m, 6, 6)
        lg6 = v[:, :, 1:] @ v[:, :, :-1].transpose(0, 2, 1)
        lg6 = 0.5 * (lg6 + lg6.transpose(0, 2, 1))
        vz0 = yz[:, 7:12].copy()
        w6 = _W6[None].repeat(m, axis=0)
    else:
        g6, lg6, vz0 = model.g6, model.lg6, model.v0
        w6 = yz[:, 7:13].copy()
        w6[:, :5] -= vz0
    g6w = matvec(g6, w6)
    chi2[:, 2] = vecdot(g6w, w6)
    return _Lin(e6=e6, g6=g6, lg6=lg6, w6=w6, v0=vz0, gam_m=g6w[:, :5],
                gam_d=gam_u[:, 6:], gam_t=gam_u[:, :6], res_r=res_r,
                chi2=chi2)


def _blocks(ctx: _Context, lin: _Lin) -> tuple[Array, Array]:
    """Each block's normal matrix and J^T W r in x, (m, 4, 14, 14) and (m, 4, 14)."""
    e6t = lin.e6.transpose(0, 2, 1)
    geo, geo_t, e5, e5t = lin.e6[:, :3], e6t[..., :3], lin.e6[:, :5], e6t[..., :5]
    jr = lin.e6[:, 5]
    h = np.stack((ctx.h_t, geo_t @ ctx.s_d @ geo, e5t @ lin.gram @ e5,
                  jr[:, :, None] * jr[:, None, :]), axis=1)
    g = np.stack(((lin.gam_t[:, None, :] @ ctx.tmap)[:, 0], matvec(geo_t, lin.gam_d),
                  matvec(e5t, lin.gam_m), jr * lin.res_r[:, None]), axis=1)
    return h, g


def _normal(ctx: _Context, lin: _Lin, wb: Array, wp: Array, gp: Array
            ) -> tuple[Array, Array, tuple[Array, Array, Array, Array]]:
    """Normal equations of the data blocks weighted by `wb` (m, 4) plus the priors, and
    their pieces for the parts: the torque block's H and g, then the direction,
    magnitude and rest blocks' together."""
    m = wb.shape[0]
    k6 = np.zeros((m, 6, 6))
    k6[:, :5, :5] = lin.gram * wb[:, 2, None, None]
    k6[:, :3, :3] += ctx.s_d * wb[:, 1, None, None]
    k6[:, 5, 5] = wb[:, 3]
    gam6 = np.empty((m, 6))
    gam6[:, :5] = lin.gam_m * wb[:, 2, None]
    gam6[:, :3] += lin.gam_d * wb[:, 1, None]
    gam6[:, 5] = lin.res_r * wb[:, 3]
    e6t = lin.e6.transpose(0, 2, 1)
    h_dmr = e6t @ k6 @ lin.e6
    g_dmr = matvec(e6t, gam6)
    h_t = ctx.h_t * wb[:, 0, None, None]
    g_t = ((lin.gam_t * wb[:, 0, None])[:, None, :] @ ctx.tmap)[:, 0]
    hh = h_dmr + h_t
    _diag(hh)[:] += wp
    return hh, g_dmr + g_t + gp, (h_t, g_t, h_dmr, g_dmr)


def _priors(ctx: _Context, x: Array) -> tuple[Array, Array]:
    """The priors' weights (diagonal) and J^T W r at `x`.

    The one-sided priors (c: stiff vs soft side of 1/k; s: below vs above 0) switch sides
    smoothly (a logistic over a quarter of the stiff side's σ), with the weight evaluated
    at `x` and held for the step.
    """
    w = ctx.prior_w.copy()
    r = x - ctx.prior_mean
    sd = ctx.side
    ws = w[:, _SIDES]                                    # a view
    np.multiply(np.tanh(r[:, _SIDES] * sd[:, 2]), sd[:, 1], out=ws)
    ws += sd[:, 0]
    return w, w * r


def _rescale(ctx: _Context, opts: FusedOptions, hinv: Array | None, lin: _Lin,
             scales: Array) -> Array:
    """Variance components of the data blocks (priors fixed), given H^-1 (the
    parameters' share tr(H^-1 H_b) of each block's residuals; none without it)."""
    red = ctx.counts
    if hinv is not None:
        m = hinv.shape[0]
        e5 = lin.e6[:, :5]
        p5 = e5 @ hinv @ e5.transpose(0, 2, 1)
        tr = np.empty((m, 3))
        tr[:, 0] = vecdot(hinv.reshape(m, -1), ctx.h_t.reshape(m, -1))
        tr[:, 1] = vecdot(p5[:, :3, :3].reshape(m, -1), ctx.s_d.reshape(m, -1))
        tr[:, 2] = vecdot(p5.reshape(m, -1), lin.gram.reshape(m, -1))
        tr *= ctx.use[:3] / scales[:, :3]
        red = np.maximum(red - tr, 1.0)
    # the magnitude block at its own best (l - rho, c), the rest of x held: nominal k and l
    # are priors, and a residual they alone cause is no evidence of a noisy block
    # (the 2x2 normal equations of those two, with a relative ridge of _TINY)
    g6 = lin.g6
    g22 = g6[:, 3:5, 3:5] + (_TINY * (g6[:, 3, 3] + g6[:, 4, 4] + _TINY))[:, None, None] * _EYE2
    w = lin.w6.copy()
    w[:, 3:5] -= solve(g22, lin.gam_m[:, 3:5, None])[..., 0]
    chi2 = lin.chi2[:, :3].copy()
    chi2[:, 2] = vecdot(matvec(g6, w), w)
    # as the raw samples' would be: the scatter of the samples about their bin's mean is
    # white noise at the level measured from those samples
    chi2 += ctx.within
    # structured (autocorrelated) residuals count as fewer samples: kappa = (1+r)/(1-r)
    r1 = np.minimum(np.maximum(vecdot(matvec(lin.lg6, w), w)
                               / np.maximum(chi2[:, 2], _TINY), 0.0), 0.95)
    kappa = np.empty((r1.shape[0], 3))
    kappa[:, :2] = 1.0
    kappa[:, 2] = (1.0 + r1) / (1.0 - r1)
    nu0, s0 = opts.scale_prior_dof, opts.scale_prior**2
    out = scales.copy()
    nk = nu0 * kappa
    chi2 += s0 * nk
    chi2 /= red - _PROFILED + nk
    np.multiply(np.maximum(chi2, 1.0), kappa, out=out[:, :3])
    return out


@dataclass
class _Result:
    x: Array            # (m, 14), r_O in {W}
    x_s0: Array         # (m, 3), r_O in {S0}
    cov: Array          # (m, 3, 3)
    converged: NDArray[np.bool_]   # (m,)
    scales: Array       # (m, 4) block scale² (incl. autocorrelation)
    rho: Array          # (m,) the magnitude block's lag-1 autocorrelation
    chi2: Array         # (m, 4)
    parts: dict[str, Array]
    sigma_f: Array
    sigma_t: Array
    spring_iterations: Array
    spring_args: tuple[Array, ...]   # what _spring_start needs, per pick (see _Details)
    quality: Array
    radius95_m: Array
    disagreement: Array
    cov_widened: Array  # (m, 3, 3) cov widened by the parts' disagreement (radius95, quality)
    step_m: Array       # (m,) length of the last Gauss–Newton step in r_O (before its cap), m


def _solve(p: Packed, opts: FusedOptions) -> _Result:
    m, _ = p.shape
    ctx = _context(p, opts)
    x = ctx.x0
    scales = np.empty((m, 4))
    scales[:, :3] = 1.0
    scales[:, 3] = max(opts.rest_sigma_m, 1e-6) ** 2
    use = ctx.use[None, :]
    hinv: Array | None = None      # H^-1 of the last step (its r_O columns at the end)
    length = np.zeros(m)
    lin: _Lin | None = None
    first: tuple[_Lin, Array] | None = None
    last = opts.max_iterations - 1
    for it in range(opts.max_iterations):
        x_lin = x
        # the magnitude block is evaluated over the samples at the first steps; the last
        # ones take the previous linearisation's quadratic model
        hold = lin is not None and it >= opts.max_iterations - opts.model_steps
        lin = _linearise(ctx, x, model=lin if hold else None)
        wp, gp = _priors(ctx, x)
        if it < opts.scale_iterations:
            # variance components; the parameters' share of each block's residuals comes
            # from the previous step's H^-1 (none at the start)
            scales = _rescale(ctx, opts, hinv, lin, scales)
        # right-hand sides: the gradient, and the identity for H^-1 (the last step needs
        # only its r_O columns, for the covariance)
        rhs = np.empty((m, _NX, 4 if it == last else _NX + 1))
        rhs[:, :, 1:] = _EYE_X[:, :3] if it == last else _EYE_X
        hh, rhs[:, :, 0], pieces = _normal(ctx, lin, use / scales, wp, gp)
        if first is None:
            first = (lin, scales)
        sol = solve(hh, rhs)
        hinv = sol[:, :, 1:]
        step = -sol[:, :, 0]
        length = np.sqrt(vecdot(step[:, _RO], step[:, _RO]))
        step *= np.minimum(1.0, opts.max_step_m / np.maximum(length, _TINY))[:, None]
        x = x + step
    assert hinv is not None
    assert lin is not None
    assert first is not None
    # the torque and direction blocks share the force's noise: the sandwich
    # H^-1 (H + C + C^T) H^-1 with their scores' cross-covariance C
    cx = (ctx.tmap.transpose(0, 2, 1) @ ctx.c_td @ lin.e6[:, :3]) * (
        ctx.use[0] * ctx.use[1] / np.sqrt(scales[:, 0] * scales[:, 1]))[:, None, None]
    h_ro = hinv[:, :, :3]                   # H^-1's r_O columns
    covf = h_ro[:, _RO] + h_ro.transpose(0, 2, 1) @ (cx + cx.transpose(0, 2, 1)) @ h_ro
    cov = 0.5 * (covf + covf.transpose(0, 2, 1))

    # ---- parts: one linearised step from the last linearisation with only their blocks --
    # (torque + rest + priors; direction + magnitude + rest + priors)
    if not ctx.all_used:         # some blocks are off in the fused problem, not in the parts
        pieces = _normal(ctx, lin, 1.0 / scales, wp, gp)[2]
    h_t, g_t, h_dmr, g_dmr = pieces
    jr = lin.e6[:, 5]
    jw = jr / scales[:, 3, None]
    hp = np.empty((2 * m, _NX, _NX))
    np.add(h_t, jw[:, :, None] * jr[:, None, :], out=hp[:m])
    hp[m:] = h_dmr
    dp = _diag(hp)
    dp[:m] += wp
    dp[m:] += wp
    dp *= 1.0 + _PART_RIDGE
    prhs = np.empty((2 * m, _NX, 4))
    prhs[:m, :, 0] = g_t + jw * lin.res_r[:, None] + gp
    prhs[m:, :, 0] = g_dmr + gp
    prhs[:, :, 1:] = _EYE_X[:, :3]
    sol = solve(hp, prhs)
    r_parts = x_lin[:, _RO] - sol[:, _RO, 0].reshape(2, m, 3)
    r_tq, r_dm = r_parts[0], r_parts[1]
    cov_tq, cov_dm = sol[:m, _RO, 1:], sol[m:, _RO, 1:]

    # ---- the spring part (details only: worked out on first access, _spring_start) ------
    lin0, sc0 = first
    spring_args = (lin0.e6[:, :3, _RO], lin0.gram[:, :3, :3], ctx.s_d, 1.0 / sc0,
                   lin0.gam_m[:, :3], lin0.gam_d, ctx.x0[:, _RO] + p.origin)

    # ---- uncertainty and quality -------------------------------------------------------
    diff = r_tq - r_dm
    both = cov_tq + cov_dm
    maha = vecdot(diff, solve(both + both.transpose(0, 2, 1), 2.0 * diff[..., None])[..., 0])
    # parts that disagree beyond their covariances (D^2 over its chi2_3 mean of 3) say the
    # covariance is too small: scale it by that excess, smoothly (at least 1)
    excess = maha / 3.0 - 1.0
    inflate = 1.0 + 0.5 * (excess + np.sqrt(excess * excess + _INFLATE_WIDTH**2))
    widened = cov * inflate[:, None, None] + 0.25 * diff[:, :, None] * diff[:, None, :]
    lam_fit, lam = eigvalsh(np.concatenate((cov, widened)))[:, -1].reshape(2, m)
    radius95 = np.sqrt(CHI2_3_95 * np.maximum(lam, 0.0))
    # converged: the last step moved r_O by less than a fraction of its own uncertainty
    # (or less than tolerance_m): another would change it by less still
    converged = length < np.maximum(opts.tolerance_m,
                                    opts.tolerance_sigma * np.sqrt(np.maximum(lam_fit, 0.0)))
    # a few samples cannot show the residual structure that flags a broken assumption
    quality = chi2_3_cdf(opts.bad_error_m**2 / np.maximum(lam, _TINY)) * (
        1.0 - np.exp(-ctx.n_samples / max(opts.quality_samples_scale, _TINY)))

    origin = p.origin
    xw = x.copy()
    xw[:, _RO] += origin
    # {S0}: r_O - sensor position at sample 0 (r_a0 is the origin), in the sensor's axes
    x_s0 = matvec(p.rot0.transpose(0, 2, 1), x[:, _RO] - p.pos0)
    return _Result(
        x=xw, x_s0=x_s0, cov=cov, converged=converged, scales=scales,
        rho=vecdot(matvec(lin.lg6, lin.w6), lin.w6) / np.maximum(lin.chi2[:, 2]
                                                                 + ctx.within[:, 2], _TINY),
        chi2=lin.chi2, parts={"direction": ctx.x0[:, _RO] + origin, "torque": r_tq + origin,
                              "direction_magnitude": r_dm + origin},
        sigma_f=ctx.sig_f, sigma_t=ctx.sig_t, spring_iterations=np.full(m, 1),
        spring_args=spring_args, quality=quality, radius95_m=radius95,
        disagreement=np.sqrt(np.maximum(maha, 0.0)), cov_widened=widened, step_m=length,
    )


def _spring_start(jz: Array, gram3: Array, s_d: Array, wb: Array, gam_m3: Array,
                  gam_d: Array, start_w: Array) -> Array:
    """The spring part before tension, in {W}, (m, 3): the paper's model from the
    closed-form start (the direction and magnitude blocks there, where the fruit sits at
    its nominal place and k, l are nominal), one Gauss-Newton step in r_O."""
    k3 = gram3 * wb[:, 2, None, None] + s_d * wb[:, 1, None, None]
    g3 = gam_m3 * wb[:, 2, None] + gam_d * wb[:, 1, None]
    jzt = jz.transpose(0, 2, 1)
    return np.asarray(start_w - solve(jzt @ k3 @ jz + 1e-12 * _EYE3,
                                      matvec(jzt, g3)[..., None])[..., 0])


class _Details(Mapping[str, Any]):
    """An estimate's ``details``, built from its batch's arrays on first access (most of a
    batch's are never read). The spring part's tension and its MSE are then worked out
    over the pick's own raw samples."""

    __slots__ = ("_args", "_items")

    def __init__(self, res: _Result, j: int, window: Window, stem: StemModel) -> None:
        self._args = (res, j, window, stem)
        self._items: dict[str, Any] | None = None

    def _get(self) -> dict[str, Any]:
        if self._items is None:
            res, j, window, stem = self._args
            start = _spring_start(*(a[j:j + 1] for a in res.spring_args))
            spring, spring_mse = paper_mse(paper_terms(flatten([window], [stem])),
                                           start[:, None], taut=0)
            x = res.x[j].tolist()
            self._items = {
                "parts": {**{name: v[j] for name, v in res.parts.items()},
                          "spring": spring[0, 0]},
                "fruit_offset_s": res.x[j, 3:6],
                "stem_end_offset_m": x[8],
                "torque_gravity_shift_m": x[9],
                "torque_line_shift_m": x[13],
                "rest_length_m": x[6],
                "effective_stiffness_n_m": 1.0 / x[7] if x[7] > 0 else math.inf,
                "block_scales": dict(zip(BLOCKS, res.scales[j].tolist(), strict=True)),
                "block_lag1": {"magnitude": float(res.rho[j])},
                "block_chi2": dict(zip(BLOCKS, res.chi2[j].tolist(), strict=True)),
                "force_noise_n": float(res.sigma_f[j]),
                "torque_noise_nm": float(res.sigma_t[j]),
                "parts_disagreement": float(res.disagreement[j]),
                "spring_mse": float(spring_mse[0, 0]),
                "spring_iterations": int(res.spring_iterations[j]),
                "covariance_widened_w": res.cov_widened[j],
                "last_step_m": float(res.step_m[j]),
            }
        return self._items

    def __getitem__(self, key: str) -> Any:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __repr__(self) -> str:
        return repr(self._get())


def _length_groups(lengths: Sequence[int], *, slack: float = 2.0) -> list[list[int]]:
    """Picks grouped by length, their numbers of bins (each group padded to its longest).

    Sorted by length, a new group starts where a window is `slack` times longer than the
    group's shortest, so padding wastes at most that factor; each group is one vectorised
    solve.
    """
    order = sorted(range(len(lengths)), key=lambda i: lengths[i])
    groups: list[list[int]] = []
    for i in order:
        if groups and lengths[i] <= slack * lengths[groups[-1][0]]:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


class FusedMethod:
    """Torque lines, force direction and magnitude, the rest length and priors, fused."""

    name = "fused"
    description = ("one weighted nonlinear least squares over the torque lines, the force's "
                   "direction and magnitude and the rest length, scales from the pick itself")

    def fit(self, window: Window, stem: StemModel, **options: Any) -> Estimate:
        """Localise r_O for one window; `options` are :class:`FusedOptions` fields."""
        return self._run([window], [stem], options)[0]

    def fit_batch(self, windows: Sequence[Window], stems: Sequence[StemModel],
                  **options: Any) -> list[Estimate]:
        """Localise many windows at once (one vectorised solve; runtime = batch / picks)."""
        if len(windows) != len(stems):
            raise ConfigError(f"fused: {len(windows)} windows but {len(stems)} stem models")
        if not windows:
            return []
        return self._run(list(windows), list(stems), options)

    def _run(self, windows: Sequence[Window], stems: Sequence[StemModel],
             options: dict[str, Any]) -> list[Estimate]:
        opts = FusedOptions(**options) if options else _DEFAULT_OPTIONS
        start = time.perf_counter()
        flat = flatten(windows, stems)
        bins, means, var, sig = _noise(flat, opts)
        groups = [[0]] if len(windows) == 1 else _length_groups(bins.n_bins.tolist())
        results = [(_solve(pack(flat, bins, means, var, sig, g), opts), g) for g in groups]
        # the paper's MSE at the estimate (SPEC's final_mse), over every raw sample
        points = np.empty((len(windows), 1, 3))
        for res, g in results:
            points[g, 0] = res.x[:, _RO]
        final_mse = paper_mse(paper_terms(flat), points)[1][:, 0].tolist()
        runtime = (time.perf_counter() - start) / len(windows)
        n_steps = opts.max_iterations
        steps = (f"stopped at the cap of {n_steps} Gauss–Newton step{'s' * (n_steps != 1)}; "
                 "the last")
        out: list[Estimate | None] = [None] * len(windows)
        for res, g in results:
            conv = res.converged.tolist()
            quality, r95 = res.quality.tolist(), (100.0 * res.radius95_m).tolist()
            step_mm = (1e3 * res.step_m).tolist()
            for j, i in enumerate(g):
                converged = conv[j]
                message = "converged" if converged else (
                    f"{steps} moved r_O {step_mm[j]:.1f} mm, over {opts.tolerance_sigma:g} of "
                    "its standard deviation")
                out[i] = Estimate(
                    method=self.name, position_w=res.x[j, :3].copy(), position_s0=res.x_s0[j],
                    final_mse=final_mse[i], iterations=opts.max_iterations,
                    restarts=0, runtime_s=runtime, converged=converged, window=windows[i],
                    stem=stems[i], message=message,
                    covariance_w=res.cov[j], radius95_cm=r95[j], quality=quality[j],
                    details=_Details(res, j, windows[i], stems[i]),
                )
        return [e for e in out if e is not None]
