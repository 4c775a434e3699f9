"""What :func:`pedloc.calibrate.calibrate_windows` is given and what it finds: its
options (the priors' widths from PHYSICS.md, the probe's noise, the robust loss) and the
calibration (every dataset-wide value with its standard error, the spreads, which picks
the loss down-weighted), which applies itself to a configuration."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._typing import Array
from ..config import CalibrationPrior, Config

__all__ = ["Calibration", "CalibrationOptions"]


@dataclass(frozen=True)
class CalibrationOptions:
    """Settings of :func:`calibrate_windows`.

    Attributes
    ----------
    probe_sigma_m : float
        The probe's noise per axis, m.
    correction_sigma : float
        Prior σ of each entry of the force-to-torque block about no correction, N m per N
        (= m: the shift of the torque lines it makes). PHYSICS.md §4: cross-talk of order
        1 % from force into torque is 0.05 N m at 5 N, a 1 cm shift.
    fruit_sigma_m : float
        Prior σ of the correction of ``fruit_in_sensor`` per axis about none, m.
        PHYSICS.md §4: a hand measurement, millimetres off; 5 mm covers a few.
    rest_length_sigma_m : float
        Prior σ of the nominal l about the config's ``rest_length``, m. PHYSICS.md §2: the
        fruit's radius (33–44 mm) and a stem of 15–40 mm put an orchard's typical l within
        about ±1 cm of a sensible nominal.
    stiffness_log_sigma : float
        Prior σ of ln k0 about the config's ``stiffness``. PHYSICS.md §1: the real trees'
        chain has IQR 243–423 N/m, 0.41 in logs (and the paper's proxy spring, 632 N/m,
        is 0.62 from their median).
    spread_prior_picks : float
        The weight of the config's own spreads of l and k (the fused method's priors) in
        picks: each spread is the pooled one, (ν0 s0² + m s²) / (ν0 + m). 4 picks: a
        spread known to about a third (1/√(2ν0)), as PHYSICS.md's ranges are.
    loss_scale : float
        The probe's distance from the fitted r_O, in units of the picks' typical one,
        beyond which the soft-L1 weight falls off.
    reject_scale : float
        The probe's distance from where the pick's data alone put r_O (in that fit's
        covariance with the probe's noise, per axis), in units of its outcome's typical
        one, at which the pick's weight in θ (Tukey's biweight) reaches 0: the pick is
        left out of the calibration (:func:`pedloc.calibrate.fit.pick_weights`). 4.685:
        Tukey's constant for 95 % efficiency on normal residuals.
    max_steps : int
        Gauss–Newton steps per pass at most.
    min_picks : int
        Fewer probed picks than this are refused.
    shrink : bool
        Shrink each calibrated block (the force-to-torque block, the fruit's correction,
        l0, ln k0) towards the config by its own standard errors (:func:`shrunk`).
    refine_nominal : bool
        Refit l0 and k0 to the fused method's free fits' misses from the probes
        (:mod:`.predict`), after the joint fit with r_O tied to them.
    """

    probe_sigma_m: float = 0.002
    correction_sigma: float = 0.01
    fruit_sigma_m: float = 0.005
    rest_length_sigma_m: float = 0.01
    stiffness_log_sigma: float = 0.4
    spread_prior_picks: float = 4.0
    loss_scale: float = 2.5
    reject_scale: float = 4.685
    max_steps: int = 12
    min_picks: int = 3
    shrink: bool = True
    refine_nominal: bool = True


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate_windows` found.

    Attributes
    ----------
    fruit_in_sensor, fruit_in_sensor_se : ndarray, shape (3,)
        The corrected fruit centre in {S} and its standard errors, m.
    wrench_correction, wrench_correction_se : ndarray, shape (6, 6)
        The whole correction C (the one the windows had, times the increment found) and
        the standard errors of the increment's entries (0 outside the force-to-torque
        block, which alone is estimated: see :mod:`.residuals`).
    rest_length, rest_length_se : float
        Nominal l and its standard error, m.
    stiffness, stiffness_se : float
        Nominal k and its standard error, N/m.
    rest_length_sigma_m, rest_length_sigma_se : float
        A new pick's spread of l about `rest_length` (the picks' spread, pooled with the
        config's, and `rest_length_se` in quadrature) and its standard error, m.
    stiffness_rel_sigma, stiffness_rel_sigma_se : float
        The same of k, relative.
    fruit_offset_sigma_m, fruit_offset_sigma_se : float
        The same of the stem end's offset δ about the calibrated fruit centre, per axis,
        m: the grasp's scatter and where the stem leaves the fruit (the fused prior's
        ``fruit_offset_sigma_m``).
    picks : tuple of str
        The picks it was fitted to.
    weights : ndarray, shape (m,)
        Per pick, the robust loss's weight on it (its data and its probe's tie): 1 for a
        pick the fit took at face value, 0 for one it left out (a probe typo or a broken
        recording).
    probe_offset_m : ndarray, shape (m,)
        How far each pick's probe lies from where its data alone put r_O (the fit under
        the calibration, the probe's tie taken out), m.
    scales : ndarray, shape (m, 4)
        The block weights each pick's own fused fit found (1 / block scale, per
        :data:`pedloc.solvers.fused.BLOCKS`), held.
    iterations : int
        Gauss–Newton steps of the joint fit, all passes.
    batch_fits : int
        Batch fits of the picks the nominal l and k's refit took (:mod:`.predict`).
    elapsed_s : float
        Wall-clock time, s.
    """

    fruit_in_sensor: Array
    fruit_in_sensor_se: Array
    wrench_correction: Array
    wrench_correction_se: Array
    rest_length: float
    rest_length_se: float
    stiffness: float
    stiffness_se: float
    rest_length_sigma_m: float
    rest_length_sigma_se: float
    stiffness_rel_sigma: float
    stiffness_rel_sigma_se: float
    fruit_offset_sigma_m: float
    fruit_offset_sigma_se: float
    picks: tuple[str, ...]
    weights: Array
    probe_offset_m: Array
    scales: Array
    iterations: int
    batch_fits: int
    elapsed_s: float

    def down_weighted(self, below: float = 0.5) -> list[tuple[str, float, float]]:
        """(pick, weight, probe offset m) of the picks the loss weighed below `below`
        times the median pick's weight (every pick's model error is down-weighted a
        little; these stand out)."""
        cut = below * float(np.median(self.weights)) if self.weights.size else 0.0
        return [(p, float(w), float(o)) for p, w, o in
                zip(self.picks, self.weights, self.probe_offset_m, strict=True) if w < cut]

    def apply(self, config: Config) -> Config:
        """`config` with this calibration in ``[model]`` and ``[calibration]``, and
        `config`'s own values, the ones it started from, as ``[calibration.prior]``."""
        model = replace(config.model, stiffness=float(self.stiffness),
                        rest_length=float(self.rest_length),
                        fruit_in_sensor=(float(self.fruit_in_sensor[0]),
                                         float(self.fruit_in_sensor[1]),
                                         float(self.fruit_in_sensor[2])))
        cal = replace(config.calibration,
                      wrench_correction=tuple(float(v) for v in self.wrench_correction.ravel()),
                      rest_length_sigma_m=float(self.rest_length_sigma_m),
                      stiffness_rel_sigma=float(self.stiffness_rel_sigma),
                      fruit_offset_sigma_m=float(self.fruit_offset_sigma_m),
                      prior=CalibrationPrior.of(config))
        return replace(config, model=model, calibration=cal)
