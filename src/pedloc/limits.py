"""The plausible ranges of pedloc's physical parameters, defined once.

Every front door (``dataset.toml``, ``trials.csv``, the command line, the Python API)
checks a physical parameter against these ranges, so that a value in the wrong unit
(``rest_length = 75``, millimetres for metres) or a typo (``1e300``) is refused with one
line instead of producing a confident nonsense estimate.

=====================  ====================  ==========================================
parameter              range                 why
=====================  ====================  ==========================================
stiffness              10 – 1e5 N/m          soft herbaceous stems to woody spurs
rest_length            5 mm – 0.5 m          a stem from a few millimetres to half a metre
fruit_in_sensor        within 0.5 m of {S}   the fruit is held in the hand on the sensor
flange_to_sensor       within 0.5 m of       a sensor mounted on the flange: an
                       tool0, angles within  offset of 37.5 (mm) or an angle of 90
                       2 pi                  (degrees) is a unit slip
tension_threshold      0.1 – 200 N           above sensor noise, below a stem's breaking load
force_range_n          1 – 1e5 N             a wrist F/T sensor's rated force range
torque_range_nm        0.01 – 1e4 N m        its rated torque range
rest_length_sigma_m    0 – 0.1 m             l's spread over an orchard: [calibration]
stiffness_rel_sigma    0 – 2                 k's relative spread: [calibration]
fruit_offset_sigma_m   0 – 0.1 m             the stem end's spread about the fruit
                                             centre, per axis: [calibration]
wrench_correction      each entry within     a sensor calibration off by more than
                       0.5 of the identity   50 % is a broken sensor, not cross-talk
=====================  ====================  ==========================================

An estimate is ``diverged`` when it lies farther than ``rest_length`` + :data:`REACH_M`
from r_a0: the stem would have to stretch by more than any arm moves the hand during the
first small tensioning pull.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import ConfigError, PedlocError

__all__ = [
    "FLANGE_TO_SENSOR_MAX_M",
    "FORCE_RANGE_N",
    "FRUIT_IN_SENSOR_MAX_M",
    "LIMITS",
    "REACH_M",
    "REST_LENGTH_M",
    "STIFFNESS_N_PER_M",
    "TENSION_THRESHOLD_N",
    "TORQUE_RANGE_NM",
    "WRENCH_CORRECTION_MAX_DEVIATION",
    "check_in_range",
    "check_vector_norm",
]

STIFFNESS_N_PER_M = (10.0, 1e5)
REST_LENGTH_M = (0.005, 0.5)
TENSION_THRESHOLD_N = (0.1, 200.0)
FORCE_RANGE_N = (1.0, 1e5)
TORQUE_RANGE_NM = (0.01, 1e4)
REST_LENGTH_SIGMA_M = (0.0, 0.1)
STIFFNESS_REL_SIGMA = (0.0, 2.0)
FRUIT_OFFSET_SIGMA_M = (0.0, 0.1)
#: An entry of ``[calibration] wrench_correction`` lies at most this far from the identity's.
WRENCH_CORRECTION_MAX_DEVIATION = 0.5
#: The fruit centre lies at most this far from {S}'s origin, m.
FRUIT_IN_SENSOR_MAX_M = 0.5
#: {S}'s origin lies at most this far from ``tool0``'s, m.
FLANGE_TO_SENSOR_MAX_M = 0.5
#: How far beyond the rest length from r_a0 an estimate may lie before it is ``diverged``, m.
REACH_M = 1.0

#: name -> (low, high, unit) for the scalar parameters.
LIMITS: dict[str, tuple[float, float, str]] = {
    "stiffness": (*STIFFNESS_N_PER_M, "N/m"),
    "rest_length": (*REST_LENGTH_M, "m"),
    "tension_threshold": (*TENSION_THRESHOLD_N, "N"),
    "force_range_n": (*FORCE_RANGE_N, "N"),
    "torque_range_nm": (*TORQUE_RANGE_NM, "N m"),
    "rest_length_sigma_m": (*REST_LENGTH_SIGMA_M, "m"),
    "stiffness_rel_sigma": (*STIFFNESS_REL_SIGMA, ""),
    "fruit_offset_sigma_m": (*FRUIT_OFFSET_SIGMA_M, "m"),
}


def _as_number(where: str, value: Any, error: type[PedlocError]) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise error(f"{where}: expected a number, found {value!r}")
    return float(value)


def check_in_range(where: str, name: str, value: Any, *,
                   error: type[PedlocError] = ConfigError) -> float:
    """`value` as a float, if it is a finite number within the range of parameter `name`.

    Parameters
    ----------
    where : str
        What to name in the message (``"dataset.toml: [model] stiffness"``, ``"--stiffness"``).
    name : str
        A key of :data:`LIMITS`.
    error : PedlocError subclass
        What to raise (``ConfigError`` for settings, ``DataError`` for a data file's cell).

    Raises
    ------
    PedlocError
        One line: the place, the range expected and the value found.
    """
    low, high, unit = LIMITS[name]
    x = _as_number(where, value, error)
    if not (math.isfinite(x) and low <= x <= high):
        raise error(f"{where}: expected a number from {low:g} to {high:g} {unit}, "
                    f"found {value!r}")
    return x


def check_vector_norm(where: str, values: tuple[float, ...], max_norm: float, unit: str,
                      *, error: type[PedlocError] = ConfigError) -> tuple[float, ...]:
    """`values` if each is finite and their Euclidean norm is at most `max_norm`."""
    if not all(math.isfinite(v) for v in values):
        raise error(f"{where}: expected finite numbers, found {list(values)!r}")
    norm = math.sqrt(sum(v * v for v in values))
    if norm > max_norm:
        raise error(f"{where}: expected a point within {max_norm:g} {unit} of the sensor, "
                    f"found {list(values)!r} ({norm:.3g} {unit} away)")
    return values
