"""The streaming localiser's front door: its settings and a push's numbers, checked once.

:func:`check_settings` refuses a bad setting when the localiser is built;
:func:`wrench_numbers` turns a push's stamp, force and torque into floats, and
:func:`malformed` names the first argument of a push that is not the numbers it should be
(one line: the sample's stamp, the argument, what was expected and what was found).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from .align import Vector

__all__ = ["check_settings", "malformed", "wrench_numbers"]


def check_settings(*, estimate_hz: Any, stop_min_force_n: Any, detect_hz: Any,
                   stop_radius_cm: Any) -> None:
    """Refuse a setting of :class:`~pedloc.StreamingLocalizer` that is not a number in its
    range: `estimate_hz` and `stop_min_force_n` non-negative, `detect_hz` positive,
    `stop_radius_cm` ``None`` or positive.

    Raises
    ------
    ConfigError
        Naming the setting and the value found.
    """
    numbers = {"estimate_hz": estimate_hz, "stop_min_force_n": stop_min_force_n,
               "detect_hz": detect_hz, "stop_radius_cm": stop_radius_cm}
    for name, value in numbers.items():
        # a str, None or an array is named here, not by math.isfinite's TypeError
        if ((value is not None or name != "stop_radius_cm")
                and (isinstance(value, bool | np.bool_)
                     or not isinstance(value, int | float | np.number))):
            raise ConfigError(f"{name} = {value!r}: expected a number")
    for name, value in (("estimate_hz", estimate_hz), ("stop_min_force_n", stop_min_force_n),
                        ("detect_hz", detect_hz)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{name} = {value!r}: expected a non-negative number")
    if detect_hz <= 0:
        raise ConfigError(f"detect_hz = {detect_hz!r}: expected a positive number")
    if stop_radius_cm is not None and not (math.isfinite(stop_radius_cm) and stop_radius_cm > 0):
        raise ConfigError(f"stop_radius_cm = {stop_radius_cm!r}: expected a positive number")


def wrench_numbers(stamp_s: Any, force_s: Vector, torque_s: Vector
                   ) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """A push's stamp, force and torque as floats; a malformed one is named
    (:func:`malformed`)."""
    try:
        f0, f1, f2 = force_s
        m0, m1, m2 = torque_s
        return (float(stamp_s), (float(f0), float(f1), float(f2)),
                (float(m0), float(m1), float(m2)))
    except (TypeError, ValueError):
        raise malformed(stamp_s, stamp=(stamp_s, 0), force=(force_s, 3),
                        torque=(torque_s, 3)) from None


def malformed(stamp_s: Any, **given: tuple[Any, int]) -> DataError:
    """The error for a push whose first malformed argument is among `given`
    (name: (value, how many numbers; 0 for one number))."""
    where = f"sample at t = {stamp_s!r} s" if isinstance(stamp_s, int | float) else "sample"
    for name, (value, n) in given.items():
        try:
            ok = float(value) is not None if n == 0 else (
                len(value) == n and all(float(v) is not None for v in value))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            expected = "a number" if n == 0 else f"{n} numbers"
            return DataError(f"{where}: {name}: expected {expected}, found {value!r}")
    return DataError(f"{where}: expected numbers")
