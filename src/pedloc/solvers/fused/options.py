"""The settings of ``--method fused`` (keyword-only options of ``fit``/``fit_batch``),
checked once at the front door."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ...constants import STANDARD_GRAVITY_M_S2
from ...errors import ConfigError
from .layout import BLOCKS

__all__ = ["DEFAULT_OPTIONS", "FusedOptions"]


@dataclass(frozen=True)
class FusedOptions:
    """Settings of the fused method (all keyword-only options of ``fit``/``fit_batch``).

    Attributes
    ----------
    blocks : tuple of str
        Data blocks used (:data:`BLOCKS`); the priors are always on.
    fruit_offset_sigma_m : float
        Prior σ per axis of the stem's fruit end about the nominal fruit centre, m: the
        grasp's scatter (a few mm) and the stem's exit from its cavity off the centre
        line, R sin(beta) = 5–20 mm on apples (PHYSICS.md §2; 12 mm is R sin(beta) at a
        typical 20° exit from a 35–40 mm fruit). It moves the stem's end only: the rest
        length is measured from the nominal centre (:mod:`.rest`).
    rest_length_sigma_m : float
        Prior σ of l about its nominal value, m: fruit radius and stem length spread it by
        1–2 cm from fruit to fruit (PHYSICS.md §2).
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
    end_moment_sigma_nm : float
        σ of the moment at the stem's ends (dry friction, bending; PHYSICS.md §3), N m: a
        model error of the torque lines, and, over ``stem_length_m``, of the force's
        direction (the shear it puts across the stem).
    end_bending_sigma_nm_rad, end_friction_sigma_nm : float
        Prior σ of the stem's bending stiffness at its tree end (its moment turns with the
        stem, N m/rad) and of a constant dry-friction moment there (N m, per axis): the
        torque block's moment nuisances (PHYSICS.md §3: 0.016–0.7 N m/rad, ~0.05 N m).
    stem_length_m : float
        Typical length of the stem itself (its fruit end to r_O), m: the lever over which
        an end moment becomes a shear across the stem.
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
    disagreement_share : float
        How much of the parts' excess disagreement (the outer product of the difference
        between the torque lines part and the direction and magnitude part, times the share
        of its Mahalanobis square beyond its chi-square(3) mean; :mod:`.uncertainty`) the
        widened covariance behind ``radius95_cm`` and ``quality`` takes.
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
    fruit_offset_sigma_m: float = 0.012
    rest_length_sigma_m: float = 0.01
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
    end_moment_sigma_nm: float = 0.0
    end_bending_sigma_nm_rad: float = 0.0
    end_friction_sigma_nm: float = 0.02
    stem_length_m: float = 0.025
    gravity_w: tuple[float, float, float] = (0.0, 0.0, -STANDARD_GRAVITY_M_S2)
    max_iterations: int = 2
    scale_iterations: int = 2
    model_steps: int = 1
    eiv_curvature: float = 0.5
    tolerance_m: float = 1e-5
    tolerance_sigma: float = 0.5
    max_step_m: float = 0.05
    disagreement_share: float = 1.0
    bad_error_m: float = 0.05
    quality_samples_scale: float = 20.0
    max_bins: int = 96

    def __post_init__(self) -> None:
        # Sequences as tuples: the options are hashed (the constant maps are cached by value)
        # and a caller's list (JSON, a script) must give the same fit as the tuple. One
        # block name on its own is that block, not its letters.
        blocks = (self.blocks,) if isinstance(self.blocks, str) else self.blocks
        try:
            object.__setattr__(self, "blocks", tuple(blocks))
        except TypeError:
            raise ConfigError(f"fused: blocks {self.blocks!r}: expected a non-empty subset "
                              f"of {', '.join(BLOCKS)}") from None
        try:
            gravity = tuple(float(g) for g in self.gravity_w)
        except (TypeError, ValueError):
            gravity = ()
        if len(gravity) != 3 or not all(map(math.isfinite, gravity)) or not any(gravity):
            raise ConfigError(f"fused: gravity_w = {self.gravity_w!r}: expected 3 finite "
                              "numbers, not all 0")
        object.__setattr__(self, "gravity_w", gravity)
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


#: The options when none are given.
DEFAULT_OPTIONS = FusedOptions()
