"""The dataset configuration, ``dataset.toml`` (SPEC.md), validated once at the front door."""

from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .errors import ConfigError, check_path, describe_os_error
from .limits import (
    FLANGE_TO_SENSOR_MAX_M,
    FRUIT_IN_SENSOR_MAX_M,
    WRENCH_CORRECTION_MAX_DEVIATION,
    check_in_range,
    check_vector_norm,
)

__all__ = [
    "CalibrationConfig",
    "CalibrationPrior",
    "Config",
    "ModelConfig",
    "RobotConfig",
    "RosConfig",
    "SignalConfig",
    "read_config",
]


@dataclass(frozen=True)
class ModelConfig:
    """The stem model's nominal parameters.

    Attributes
    ----------
    stiffness : float
        k, N/m.
    rest_length : float
        l, m: tree-side attachment point to fruit centre at rest.
    fruit_in_sensor : tuple of 3 floats
        The fruit centre r_a in {S}, m.
    """

    stiffness: float = 632.0
    rest_length: float = 0.08
    fruit_in_sensor: tuple[float, float, float] = (0.0, 0.0, 0.12)


@dataclass(frozen=True)
class SignalConfig:
    """How the recorded wrench is read and windowed.

    Attributes
    ----------
    tension_threshold : float
        N: the window ends at the first sample whose tared |F| reaches this.
    force_sign : int
        +1 if the recording holds what the environment exerts on the hand, -1 if its reaction.
    motion_threshold : float
        m: the hand has started to move once it is this far from where it stood still.
    tare_duration : float
        s: the still hand's last stretch before the pull over which force and torque are tared.
    min_window_samples : int
        A window with fewer samples is ``window_too_short``.
    min_still_samples : int
        Fewer still samples before the pull than this is ``no_still_segment``.
    force_range_n, torque_range_nm : float or None
        The sensor's rated range, N and N m: a sample with a force (torque) component
        beyond it is saturated (see :func:`pedloc.window.saturated_samples`). ``None``:
        unknown, and a sample far above the window's median tension counts as saturated.
    """

    tension_threshold: float = 5.0
    force_sign: int = 1
    motion_threshold: float = 0.001
    tare_duration: float = 0.2
    min_window_samples: int = 10
    min_still_samples: int = 5
    force_range_n: float | None = None
    torque_range_nm: float | None = None


@dataclass(frozen=True)
class RobotConfig:
    """The arm, for picks that record joint angles.

    There is no default arm: without a ``[robot]`` section ``model`` is empty, and a pick
    that needs the arm is refused (:meth:`Config.require_robot`).

    Attributes
    ----------
    model : str
        ``ur3e``, ``ur5e``, ``ur10e`` or ``ur16e``; empty when ``dataset.toml`` has no
        ``[robot]`` section.
    flange_to_sensor : tuple of 6 floats
        {S} in ``tool0``: x, y, z (m), roll, pitch, yaw (rad), ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    """

    model: str = ""
    flange_to_sensor: tuple[float, float, float, float, float, float] = (0.0,) * 6


@dataclass(frozen=True)
class RosConfig:
    """Topic and frame names in bags (defaults follow the ROS 2 ``ur_robot_driver``).

    Attributes
    ----------
    wrench_topic : str
        ``geometry_msgs/msg/WrenchStamped`` in {S}.
    pose_topic : str
        ``TransformStamped`` or ``PoseStamped``: {S} in {W}.
    joint_states_topic : str
        ``sensor_msgs/msg/JointState``.
    tf_topic : str
        ``tf2_msgs/msg/TFMessage``.
    tf_parent, tf_child : str
        The transform read from ``tf_topic``: ``tf_child`` in ``tf_parent``.
    joint_prefix : str
        The arm's joints in ``joint_states_topic`` are ``joint_prefix`` + the UR joint names
        (``"left_"`` for one arm of two); empty: the exact names, or the one prefix all six
        share.
    """

    wrench_topic: str = "/force_torque_sensor_broadcaster/wrench"
    pose_topic: str = "/tool_pose"
    joint_states_topic: str = "/joint_states"
    tf_topic: str = "/tf"
    tf_parent: str = "base"
    tf_child: str = "tool0_controller"
    joint_prefix: str = ""


@dataclass(frozen=True)
class CalibrationPrior:
    """What a calibration started from (``[calibration.prior]``): the configuration's own
    values before ``pedloc calibrate`` replaced them, which were its priors' centres.

    Calibrating again from a calibrated file starts from these, not from the values the
    first calibration wrote, so the same picks are not counted twice (the calibration is
    replaced, not stacked on itself). ``None``: the key was not set (the method's own
    default spread, or the identity).

    Attributes
    ----------
    stiffness, rest_length, fruit_in_sensor
        ``[model]``'s values before the calibration.
    wrench_correction, rest_length_sigma_m, stiffness_rel_sigma, fruit_offset_sigma_m
        ``[calibration]``'s before it (as in :class:`CalibrationConfig`).
    """

    stiffness: float
    rest_length: float
    fruit_in_sensor: tuple[float, float, float]
    wrench_correction: tuple[float, ...] | None = None
    rest_length_sigma_m: float | None = None
    stiffness_rel_sigma: float | None = None
    fruit_offset_sigma_m: float | None = None

    @classmethod
    def of(cls, config: Config) -> CalibrationPrior:
        """`config`'s own values, the ones a calibration from it starts from (the inverse
        of :meth:`Config.uncalibrated`)."""
        c = config.calibration
        return cls(stiffness=config.model.stiffness, rest_length=config.model.rest_length,
                   fruit_in_sensor=config.model.fruit_in_sensor,
                   wrench_correction=c.wrench_correction,
                   rest_length_sigma_m=c.rest_length_sigma_m,
                   stiffness_rel_sigma=c.stiffness_rel_sigma,
                   fruit_offset_sigma_m=c.fruit_offset_sigma_m)


@dataclass(frozen=True)
class CalibrationConfig:
    """What ``pedloc calibrate`` learnt of one robot, gripper, sensor and orchard (SPEC.md's
    ``[calibration]``; absent = identity and the methods' own nominal spreads).

    The calibrated ``fruit_in_sensor``, ``stiffness`` and ``rest_length`` are written into
    ``[model]`` itself (their standard errors in comments), so only what ``[model]`` has
    no room for lives here.

    Attributes
    ----------
    wrench_correction : tuple of 36 floats or None
        The 6x6 C, row-major, in ``W = C @ W_recorded`` with ``W = (F N, τ N m)`` in {S}:
        applied to the wrench as recorded, before ``force_sign`` and the tare. ``None``:
        the identity.
    rest_length_sigma_m : float or None
        The spread of l from pick to pick about ``[model] rest_length``, m: the fused
        method's prior σ of l (``FusedOptions.rest_length_sigma_m``). The paper's method
        takes l as given and ignores it.
    stiffness_rel_sigma : float or None
        The relative spread of k from pick to pick about ``[model] stiffness``: the fused
        method's ``FusedOptions.stiffness_rel_sigma``.
    fruit_offset_sigma_m : float or None
        The spread, per axis and m, of the stem's fruit end about ``[model]
        fruit_in_sensor`` from pick to pick: the grasp's scatter and where the stem leaves
        the fruit (a few mm on a lab proxy, centimetres on fruit hanging from short stems):
        the fused method's ``FusedOptions.fruit_offset_sigma_m``.
    prior : CalibrationPrior or None
        The values the calibration started from (``[calibration.prior]``); ``None`` in a
        file written by hand, or by an earlier pedloc that did not record it.
    """

    wrench_correction: tuple[float, ...] | None = None
    rest_length_sigma_m: float | None = None
    stiffness_rel_sigma: float | None = None
    fruit_offset_sigma_m: float | None = None
    prior: CalibrationPrior | None = None

    @property
    def is_set(self) -> bool:
        """Whether anything is calibrated (any key of ``[calibration]`` given)."""
        return any(getattr(self, f.name) is not None for f in fields(self))

    @property
    def correction_matrix(self) -> Any:
        """C as a (6, 6) array (the identity when not set)."""
        import numpy as np

        if self.wrench_correction is None:
            return np.eye(6)
        return np.asarray(self.wrench_correction, dtype=float).reshape(6, 6)

    def fused_options(self) -> dict[str, float]:
        """The fused method's options this calibration sets (the spreads it found)."""
        out: dict[str, float] = {}
        if self.rest_length_sigma_m is not None:
            out["rest_length_sigma_m"] = self.rest_length_sigma_m
        if self.stiffness_rel_sigma is not None:
            out["stiffness_rel_sigma"] = self.stiffness_rel_sigma
        if self.fruit_offset_sigma_m is not None:
            out["fruit_offset_sigma_m"] = self.fruit_offset_sigma_m
        return out


@dataclass(frozen=True)
class Config:
    """A whole ``dataset.toml``.

    Attributes
    ----------
    model, signal, robot, ros, calibration
        The sections.
    path : Path or None
        The file it was read from (for messages and relative paths).
    """

    model: ModelConfig = field(default_factory=ModelConfig)
    signal: SignalConfig = field(default_factory=SignalConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    ros: RosConfig = field(default_factory=RosConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    path: Path | None = None

    def require_robot(self, needed_by: str) -> RobotConfig:
        """The ``[robot]`` section, for a pick that needs the arm (`needed_by` says which).

        Raises
        ------
        ConfigError
            If ``dataset.toml`` has no ``[robot]`` section (pedloc assumes no arm).
        """
        if not self.robot.model:
            where = self.path if self.path is not None else "dataset.toml"
            raise ConfigError(
                f"{where}: [robot]: missing; {needed_by} needs the arm's model and "
                f"flange_to_sensor")
        return self.robot

    def uncalibrated(self) -> Config:
        """The configuration a calibration started from: ``[model]``'s nominal values and
        ``[calibration]`` as they were before it (``[calibration.prior]``; the inverse of
        :meth:`CalibrationPrior.of`). A config
        without a recorded prior (never calibrated, or calibrated by hand) is returned as
        it is."""
        prior = self.calibration.prior
        if prior is None:
            return self
        model = replace(self.model, stiffness=prior.stiffness, rest_length=prior.rest_length,
                        fruit_in_sensor=prior.fruit_in_sensor)
        cal = CalibrationConfig(wrench_correction=prior.wrench_correction,
                                rest_length_sigma_m=prior.rest_length_sigma_m,
                                stiffness_rel_sigma=prior.stiffness_rel_sigma,
                                fruit_offset_sigma_m=prior.fruit_offset_sigma_m)
        return replace(self, model=model, calibration=cal)

    def with_ros(self, **topics: str | None) -> Config:
        """A copy with some ROS names replaced (``None`` values are ignored)."""
        given = {k: v for k, v in topics.items() if v is not None}
        return replace(self, ros=replace(self.ros, **given)) if given else self


_SECTIONS: dict[str, type[Any]] = {
    "model": ModelConfig,
    "signal": SignalConfig,
    "robot": RobotConfig,
    "ros": RosConfig,
    "calibration": CalibrationConfig,
}

_REQUIRED = {("model", "stiffness"), ("model", "rest_length"), ("model", "fruit_in_sensor")}
#: Keys required once their section is given at all.
_REQUIRED_IN_SECTION = {("robot", "model"), ("robot", "flange_to_sensor")}


def _number(where: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number, found {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: expected a finite number, found {value!r}")
    if positive and x <= 0:
        raise ConfigError(f"{where}: expected a positive number, found {value!r}")
    if nonneg and x < 0:
        raise ConfigError(f"{where}: expected a non-negative number, found {value!r}")
    return x


def _vector(where: str, value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(f"{where}: expected a list of {n} numbers, found {value!r}")
    return tuple(_number(f"{where}[{i}]", v) for i, v in enumerate(value))


def _wrench_correction(where: str, value: Any) -> tuple[float, ...]:
    """36 numbers (flat, or 6 rows of 6), row-major, within a plausible distance of I."""
    if isinstance(value, list) and len(value) == 6 and all(isinstance(r, list) for r in value):
        rows = [_vector(f"{where}[{i}]", r, 6) for i, r in enumerate(value)]
        flat = tuple(v for r in rows for v in r)
    elif isinstance(value, list) and len(value) == 36:
        flat = _vector(where, value, 36)
    else:
        raise ConfigError(f"{where}: expected a 6x6 matrix (36 numbers, row-major, or 6 rows "
                          f"of 6), found {value!r}")
    worst = max(abs(v - (1.0 if i % 7 == 0 else 0.0)) for i, v in enumerate(flat))
    if worst > WRENCH_CORRECTION_MAX_DEVIATION:
        raise ConfigError(f"{where}: expected a correction within "
                          f"{WRENCH_CORRECTION_MAX_DEVIATION:g} of the identity per entry, "
                          f"found an entry {worst:.3g} off")
    return flat


def _validate(src: str, section: str, key: str, value: Any, *, table: str | None = None) -> Any:
    """`value` of `key` in `section`, checked (`table`: the table it was found in, for the
    message, when not `section` itself)."""
    where = f"{src}: [{table or section}] {key}"
    match (section, key):
        case ("model", "stiffness") | ("model", "rest_length") | ("signal", "tension_threshold") \
                | ("signal", "force_range_n") | ("signal", "torque_range_nm"):
            return check_in_range(where, key, value)
        case ("model", "fruit_in_sensor"):
            return check_vector_norm(where, _vector(where, value, 3), FRUIT_IN_SENSOR_MAX_M, "m")
        case ("signal", "motion_threshold"):
            return _number(where, value, positive=True)
        case ("signal", "tare_duration"):
            return _number(where, value, positive=True)
        case ("signal", "force_sign"):
            if isinstance(value, bool) or value not in (1, -1):
                raise ConfigError(f"{where}: expected 1 or -1, found {value!r}")
            return int(value)
        case ("signal", "min_window_samples") | ("signal", "min_still_samples"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{where}: expected a positive integer, found {value!r}")
            return value
        case ("robot", "model"):
            from .kinematics import UR_MODELS  # here: the kinematics need numpy and scipy

            if not isinstance(value, str) or not value.strip():
                raise ConfigError(f"{where}: expected a robot model name, found {value!r}")
            if value.strip().lower() not in UR_MODELS:
                raise ConfigError(f"{where}: expected one of {', '.join(UR_MODELS)}, "
                                  f"found {value!r}")
            return value.strip().lower()
        case ("robot", "flange_to_sensor"):
            offset = _vector(where, value, 6)
            if math.hypot(*offset[:3]) > FLANGE_TO_SENSOR_MAX_M:
                raise ConfigError(f"{where}: expected x y z within {FLANGE_TO_SENSOR_MAX_M:g} m "
                                  f"of tool0 (metres), found {list(offset[:3])!r}")
            if any(abs(a) > 2 * math.pi for a in offset[3:]):
                raise ConfigError(f"{where}: expected roll pitch yaw within 2 pi (radians), "
                                  f"found {list(offset[3:])!r}")
            return offset
        case ("calibration", "prior"):
            return _prior(src, value)
        case ("calibration", "wrench_correction"):
            return _wrench_correction(where, value)
        case (("calibration", "rest_length_sigma_m") | ("calibration", "stiffness_rel_sigma")
              | ("calibration", "fruit_offset_sigma_m")):
            return check_in_range(where, key, value)
        case ("ros", "joint_prefix"):
            if not isinstance(value, str) or value != value.strip():
                raise ConfigError(f"{where}: expected a joint name prefix (a string without "
                                  f"spaces at its ends), found {value!r}")
            return value
        case ("ros", _):
            if not isinstance(value, str) or not value:
                raise ConfigError(f"{where}: expected a non-empty string, found {value!r}")
            return value
    raise AssertionError(f"unhandled key {section}.{key}")  # pragma: no cover


def _prior(src: str, table: Any) -> CalibrationPrior:
    """``[calibration.prior]``: [model]'s three values, [calibration]'s optional ones."""
    name = "calibration.prior"
    if not isinstance(table, dict):
        raise ConfigError(f"{src}: [{name}] must be a table, found {table!r}")
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key in ("stiffness", "rest_length", "fruit_in_sensor"):
            values[key] = _validate(src, "model", key, value, table=name)
        elif key in ("wrench_correction", "rest_length_sigma_m", "stiffness_rel_sigma",
                     "fruit_offset_sigma_m"):
            values[key] = _validate(src, "calibration", key, value, table=name)
        else:
            warnings.warn(f"{src}: [{name}] {key}: unknown key, ignored", stacklevel=4)
    for key in ("fruit_in_sensor", "rest_length", "stiffness"):
        if key not in values:
            raise ConfigError(f"{src}: [{name}] {key}: missing (required once [{name}] is "
                              f"given)")
    return CalibrationPrior(**values)


def config_from_mapping(data: dict[str, Any], *, source: str = "dataset.toml") -> Config:
    """Build and validate a :class:`Config` from parsed TOML.

    Unknown sections and keys are reported as warnings (other software may add its own);
    missing required keys, wrong types and out-of-range values raise :class:`ConfigError`.
    """
    sections: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{name}] must be a table, found {table!r}")
        known = {f.name for f in fields(cls)}
        values = {}
        for key, value in table.items():
            if key not in known:
                warnings.warn(f"{source}: [{name}] {key}: unknown key, ignored", stacklevel=2)
                continue
            values[key] = _validate(source, name, key, value)
        sections[name] = cls(**values)
    for section, key in sorted(_REQUIRED):
        if key not in data.get(section, {}):
            raise ConfigError(f"{source}: [{section}] {key}: missing (required)")
    for section, key in sorted(_REQUIRED_IN_SECTION):
        if section in data and key not in data[section]:
            raise ConfigError(f"{source}: [{section}] {key}: missing (required once "
                              f"[{section}] is given)")
    for name in data:
        if name not in _SECTIONS:
            warnings.warn(f"{source}: [{name}]: unknown section, ignored", stacklevel=2)
    return Config(**sections)


def read_config(path: str | Path) -> Config:
    """Read and validate ``dataset.toml``.

    Raises
    ------
    ConfigError
        With a one-line message naming the file, the key and the problem.
    UsageError
        If `path` is not a path (None, bytes, an empty string).
    """
    path = Path(check_path(path, "path", "dataset.toml"))
    try:
        if path.is_dir():
            raise ConfigError(f"{path}: is a directory, expected dataset.toml")
        if path.exists() and not path.is_file():  # a FIFO or a device would block or never end
            raise ConfigError(f"{path}: not a regular file, expected dataset.toml")
        text = path.read_bytes().decode("utf-8-sig")  # a BOM, as some Windows editors write
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected dataset.toml") from None
    except PermissionError:
        raise ConfigError(f"{path}: permission denied (cannot read dataset.toml)") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:  # a symlink loop, an I/O error
        raise ConfigError(f"{path}: cannot be read ({describe_os_error(exc)})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    cfg = config_from_mapping(data, source=str(path))
    return replace(cfg, path=path)
