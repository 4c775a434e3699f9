"""The checks every set of simulator parameters passes on construction.

One line per problem, naming the ``pedloc simulate`` option (:func:`option_name`), what was
expected and what was found (:class:`~pedloc.errors.ConfigError`).
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from ..errors import ConfigError

__all__ = ["check_params", "option_name"]


def option_name(field_name: str) -> str:
    """The command-line option (without ``--``) for a :class:`SimParams` field."""
    return field_name.replace("_", "-")


#: The largest magnitude an option may take, by the unit its name ends in (the first
#: match wins; finite values only: ``inf`` is a rigid element where it is allowed). Far
#: beyond any pick of a fruit on a tree, so that what is refused is a typo or a unit slip,
#: not physics: a fruit of 1e300 kg overflowed the integration into NaN samples.
_CEILINGS: tuple[tuple[str, float, str], ...] = (
    ("_hz", 1e5, "Hz"), ("_m_s2", 100.0, "m/s²"), ("_m_s", 10.0, "m/s"),
    ("_nm_s", 10.0, "N m/s"), ("_n_s", 100.0, "N/s"), ("_nm_rad", 1e5, "N m/rad"),
    ("_n_m", 1e8, "N/m"), ("_nm", 1e3, "N m"), ("_n", 1e5, "N"), ("_kg", 100.0, "kg"),
    ("_deg", 360.0, "degrees"), ("_rad", 2 * math.pi, "rad"), ("_s", 3600.0, "s"),
    ("_m", 10.0, "m"), ("_log_sigma", 5.0, "(in logs)"), ("sensor_crosstalk", 0.5, ""),
)


def _ceiling(name: str) -> tuple[float, str] | None:
    for suffix, ceiling, unit in _CEILINGS:
        if name.endswith(suffix):
            return ceiling, unit
    return None


def check_params(params: Any) -> None:
    """Refuse a :class:`~pedloc.simulate.params.SimParams` with a value out of its domain.

    Raises
    ------
    ConfigError
        For a range with ``low > high``, a negative spread, a non-positive rate or
        stiffness, or a value out of its domain (the message names the option).
    """
    for f in fields(params):
        value = getattr(params, f.name)
        if isinstance(value, bool):
            continue
        if isinstance(value, tuple):
            if any(not isinstance(v, int | float) or math.isnan(v) for v in value):
                raise ConfigError(f"--{option_name(f.name)}: expected numbers, "
                                  f"found {value!r}")
            if f.name != "nominal_fruit_in_sensor_m":
                lo, hi = value
                if lo > hi:
                    raise ConfigError(f"--{option_name(f.name)}: low {lo:g} is above "
                                      f"high {hi:g}")
            continue
        if not isinstance(value, int | float) or math.isnan(value):
            raise ConfigError(f"--{option_name(f.name)}: expected a number, found {value!r}")
    for f in fields(params):
        value, bound = getattr(params, f.name), _ceiling(f.name)
        values = value if isinstance(value, tuple) else (value,)
        if bound is not None and not isinstance(value, bool) and any(
                math.isfinite(v) and abs(v) > bound[0] for v in values):
            raise ConfigError(f"--{option_name(f.name)}: expected values within "
                              f"{bound[0]:g} {bound[1]}".rstrip() + f", found {value!r}")
    positive = ("sample_rate_hz", "time_to_threshold_median_s", "max_acceleration_m_s2",
                "max_pull_speed_m_s", "pull_distance_m", "tension_threshold_n",
                "nominal_stiffness_n_m", "nominal_rest_length_m",
                "stem_friction_stiffness_n_m", "pivot_stick_stiffness_nm_rad")
    for name in positive:
        v = getattr(params, name)
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"--{option_name(name)}: expected a positive number, found {v!r}")
    nonneg_ranges = ("still_duration_s", "ramp_time_s", "post_threshold_s", "fruit_mass_kg",
                     "gripper_mass_kg", "force_noise_n", "torque_noise_nm",
                     "stem_friction_n", "cavity_angle_deg", "stem_length_m",
                     "stem_stiffness_n_m",
                     "node_bending_nm_rad", "node_friction_nm", "cavity_bending_nm_rad",
                     "cavity_friction_nm", "branch_stiffness_across_n_m",
                     "branch_stiffness_along_n_m", "stick_slip_slide_m",
                     "stick_slip_step_n", "failed_seat_offset_m")
    for name in nonneg_ranges:
        lo, _ = getattr(params, name)
        if lo < 0:
            raise ConfigError(f"--{option_name(name)}: expected non-negative values, "
                              f"found low {lo:g}")
    positive_ranges = ("branch_stiffness_n_m", "fruit_radius_m",
                       "grasp_stiffness_success_n_m", "grasp_stiffness_failed_n_m",
                       "grasp_rot_stiffness_success_nm_rad",
                       "grasp_rot_stiffness_failed_nm_rad", "slip_threshold_success_n",
                       "slip_threshold_failed_n")
    for name in positive_ranges:
        lo, _ = getattr(params, name)
        if not lo > 0:
            raise ConfigError(f"--{option_name(name)}: expected positive values, "
                              f"found low {lo:g}")
    lo, _ = params.slip_hardening_n_m
    if lo < 0:
        raise ConfigError(f"--slip-hardening-n-m: expected non-negative values, "
                          f"found low {lo:g}")
    sigmas = ("time_to_threshold_log_sigma", "stiffness_log_sigma", "rest_length_sigma_m",
              "stem_angle_jitter_deg", "fruit_offset_sigma_m", "gripper_com_xy_sigma_m",
              "force_bias_sigma_n", "torque_bias_sigma_nm", "force_drift_sigma_n_s",
              "torque_drift_sigma_nm_s", "stamp_jitter_sigma_s", "probe_noise_sigma_m",
              "pose_noise_m", "orientation_noise_rad", "grasp_offset_m",
              "sensor_crosstalk")
    for name in sigmas:
        v = getattr(params, name)
        if not (v >= 0 and math.isfinite(v)):
            raise ConfigError(f"--{option_name(name)}: expected a non-negative number, "
                              f"found {v!r}")
    if not -1.0 <= params.min_pull_stem_cosine < 1.0:
        raise ConfigError(f"--min-pull-stem-cosine: expected a value in [-1, 1), found "
                          f"{params.min_pull_stem_cosine!r}")
    if params.stamp_jitter_sigma_s * 4 >= 0.5 / params.sample_rate_hz:
        raise ConfigError(f"--stamp-jitter-sigma-s: {params.stamp_jitter_sigma_s:g} s is too "
                          f"large for {params.sample_rate_hz:g} Hz (stamps must increase)")
    lo_t, hi_t = params.time_to_threshold_range_s
    if not lo_t > 0:
        raise ConfigError(f"--time-to-threshold-range-s: expected positive values, "
                          f"found low {lo_t:g}")
    if not hi_t > params.ramp_time_s[1] / 2:
        raise ConfigError("--time-to-threshold-range-s: the high end must exceed half the "
                          "longest ramp time")
    for name, limit in (("cavity_angle_deg", 90.0), ("branch_elevation_deg", 90.0)):
        lo, hi = getattr(params, name)
        if lo < -limit or hi > limit:
            raise ConfigError(f"--{option_name(name)}: expected values in [-{limit:g}, "
                              f"{limit:g}], found {(lo, hi)!r}")
    for name in ("stem_length_m", "stem_stiffness_n_m", "branch_stiffness_across_n_m",
                 "branch_stiffness_along_n_m", "stick_slip_slide_m", "stick_slip_step_n"):
        lo, hi = getattr(params, name)
        if lo == 0 < hi:
            raise ConfigError(f"--{option_name(name)}: 0 means off; a range must be "
                              f"positive at both ends, found {(lo, hi)!r}")
    if (params.branch_stiffness_across_n_m[0] > 0) != (params.branch_stiffness_along_n_m[0] > 0):
        raise ConfigError("--branch-stiffness-across-n-m, --branch-stiffness-along-n-m: "
                          "give both (an anisotropic branch) or neither")
    if (params.stick_slip_slide_m[0] > 0) != (params.stick_slip_step_n[0] > 0):
        raise ConfigError("--stick-slip-slide-m, --stick-slip-step-n: give both or neither")
    if 0 < params.stem_length_m[0] < 0.005:
        raise ConfigError(f"--stem-length-m: expected at least 0.005 m, found "
                          f"{params.stem_length_m[0]:g}")
    if params.cavity_angle_deg[1] > 0 and not params.stem_at_surface:
        raise ConfigError("--cavity-angle-deg: needs the stem at the fruit's surface "
                          "(--stem-at-surface)")
    el_lo, el_hi = params.palm_elevation_deg
    if el_lo < -90 or el_hi > 90:
        raise ConfigError(f"--palm-elevation-deg: expected values in [-90, 90], found "
                          f"{params.palm_elevation_deg!r}")
    if params.nominal_rest_length_m <= params.fruit_radius_m[1] and params.stem_at_surface:
        raise ConfigError("--nominal-rest-length-m: must exceed the fruit radius when the "
                          "stem attaches at the surface")
