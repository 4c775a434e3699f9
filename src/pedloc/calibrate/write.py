"""The calibrated configuration: a complete ``dataset.toml``, written atomically.

The file keeps every field of the configuration it was calibrated from (its sections
and keys as read), replaces ``[model]``'s ``stiffness``, ``rest_length`` and
``fruit_in_sensor`` by the calibrated values, and adds ``[calibration]``; every
calibrated value carries its standard error and its former value in a comment. Its
first line marks it as pedloc's, and an existing file without that line is never
replaced.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import json
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..api import calibrated_options
from ..config import CalibrationPrior, Config, RosConfig
from ..errors import ConfigError, describe_os_error
from ..solvers.fused.options import FusedOptions
from .fit import Calibration, CalibrationOptions

__all__ = ["MARKER", "calibrated_toml", "implausible_moves", "moved_table", "write_calibrated"]

#: The first line of every file ``pedloc calibrate`` writes.
MARKER = "# written by pedloc calibrate"


def _key(k: str) -> str:
    """A TOML key: bare when it can be, else quoted."""
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _string(k)


def _string(v: str) -> str:
    # JSON's escapes are TOML's; TOML also wants DEL escaped, and no surrogate pairs
    return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v: Any) -> str:
    """`v`, any value :mod:`tomllib` reads, as TOML (a table inline)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, dt.date | dt.time):  # datetime is a date
        return v.isoformat()
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} to TOML")  # pragma: no cover


def _num(x: float, digits: int = 6) -> float:
    return float(f"{x:.{digits}g}")


def _original(config: Config) -> dict[str, Any]:
    """The file `config` was read from, as written there (parsed)."""
    if config.path is None:
        return {}
    try:
        return tomllib.loads(Path(config.path).read_text(encoding="utf-8-sig"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return {}


def _former_spreads(config: Config) -> FusedOptions:
    """The fused method's spreads `config` sets (its ``[calibration]``'s, else the
    method's own defaults): what a calibration from `config` started from."""
    return FusedOptions(**calibrated_options(config, "fused", {}))


def calibrated_toml(config: Config, cal: Calibration, *, source: str) -> str:
    """The text of the calibrated ``dataset.toml``."""
    original = _original(config)
    former = _former_spreads(config)
    old_c = config.calibration.correction_matrix
    tables = {k: dict(v) for k, v in original.items() if isinstance(v, dict)}
    # [ros] names the calibration read with that the file does not give (the command
    # line's), so that the calibrated file reads the same bags
    for field in dataclasses.fields(RosConfig):
        value = getattr(config.ros, field.name)
        if value != tables.get("ros", {}).get(field.name, field.default):
            tables.setdefault("ros", {})[field.name] = value
    mm = 1000.0
    old_fruit = [float(v) for v in config.model.fruit_in_sensor]
    lines = [f"{MARKER} {__version__} from {source}: {len(cal.picks)} probed pick(s)",
             "# Calibrated values carry their standard error (se) and former value in a comment.",
             ""]
    # keys and sections pedloc does not read are kept, as other software may read them
    top = [f"{_key(k)} = {_value(v)}" for k, v in original.items() if k not in tables]
    lines += [*top, *([""] if top else []), "[model]",
             f"stiffness = {_num(cal.stiffness)}  # N/m; se {cal.stiffness_se:.3g}; was "
             f"{config.model.stiffness:g}",
             f"rest_length = {_num(cal.rest_length)}  # m; se {cal.rest_length_se * mm:.3g} mm; "
             f"was {config.model.rest_length:g}",
             f"fruit_in_sensor = {_value([_num(v) for v in cal.fruit_in_sensor])}  # m; se "
             f"[{', '.join(f'{s * mm:.2g}' for s in cal.fruit_in_sensor_se)}] mm; was "
             f"{_value(old_fruit)}"]
    for key, value in tables.get("model", {}).items():
        if key not in ("stiffness", "rest_length", "fruit_in_sensor"):
            lines.append(f"{_key(key)} = {_value(value)}")
    known = ("model", "signal", "robot", "ros", "calibration")
    for section in ("signal", "robot", "ros", *(t for t in tables if t not in known)):
        if section in tables:
            lines += ["", f"[{_key(section)}]"]
            lines += [f"{_key(k)} = {_value(v)}" for k, v in tables[section].items()]
    c = cal.wrench_correction
    se = cal.wrench_correction_se
    lines += ["", "[calibration]",
              "# W = C @ W_recorded, W = (F N, tau N m) in {S}, applied before force_sign and",
              "# the tare; only the force-to-torque block (rows Tx..Tz, columns Fx..Fz) is",
              "# estimated, the rest kept; se per row of the force columns",
              "wrench_correction = ["]
    for i in range(6):
        row = ", ".join(f"{_num(v, 8)!r}" for v in c[i])
        note = f"se [{', '.join(f'{s:.2g}' for s in se[i, :3])}]"
        if i >= 3:  # the estimated entries, the force columns of the torque rows
            note += f"; was {_value([_num(float(v), 8) for v in old_c[i, :3]])}"
        lines.append(f"    {row},  # {note}")
    lines += ["]",
              f"rest_length_sigma_m = {_num(cal.rest_length_sigma_m)}  # spread of l for a new "
              f"pick, m; se {cal.rest_length_sigma_se * mm:.2g} mm; was "
              f"{former.rest_length_sigma_m:g} (the fused prior's sigma)",
              f"stiffness_rel_sigma = {_num(cal.stiffness_rel_sigma)}  # relative spread of k "
              f"for a new pick; se {cal.stiffness_rel_sigma_se:.2g}; was "
              f"{former.stiffness_rel_sigma:g} (the fused prior's sigma)",
              f"fruit_offset_sigma_m = {_num(cal.fruit_offset_sigma_m)}  # spread of the stem "
              f"end about the fruit centre, per axis, m; se {cal.fruit_offset_sigma_se * mm:.2g} "
              f"mm; was {former.fruit_offset_sigma_m:g} (the fused prior's sigma)",
              "# (the picks' spreads pooled with the former ones, the nominal's se in quadrature)",
              "", *_prior_table(config), ""]
    return "\n".join(lines)


def _prior_table(config: Config) -> list[str]:
    """``[calibration.prior]``: what the calibration started from, `config`'s own values,
    so that calibrating again from the file written starts there too."""
    prior = CalibrationPrior.of(config)
    lines = ["[calibration.prior]",
             "# the values this calibration started from (its priors' centres): calibrating",
             "# again from this file starts from them, so it replaces this calibration",
             f"stiffness = {_value(prior.stiffness)}",
             f"rest_length = {_value(prior.rest_length)}",
             f"fruit_in_sensor = {_value(list(prior.fruit_in_sensor))}"]
    if prior.wrench_correction is not None:
        rows = [list(prior.wrench_correction[6 * i:6 * i + 6]) for i in range(6)]
        lines += ["wrench_correction = ["]
        lines += [f"    {_value(r)}," for r in rows]
        lines += ["]"]
    for key in ("rest_length_sigma_m", "stiffness_rel_sigma", "fruit_offset_sigma_m"):
        value = getattr(prior, key)
        if value is not None:
            lines.append(f"{key} = {_value(value)}")
    return lines


def moved_table(config: Config, cal: Calibration) -> str:
    """What moved and by how much: before, after, change and its standard error."""
    rows: list[tuple[str, float, float, float, str]] = []
    for i, axis in enumerate("xyz"):
        rows.append((f"fruit_in_sensor {axis}", config.model.fruit_in_sensor[i] * 1e3,
                     cal.fruit_in_sensor[i] * 1e3, cal.fruit_in_sensor_se[i] * 1e3, "mm"))
    rows.append(("rest_length", config.model.rest_length * 1e3, cal.rest_length * 1e3,
                 cal.rest_length_se * 1e3, "mm"))
    rows.append(("stiffness", config.model.stiffness, cal.stiffness, cal.stiffness_se, "N/m"))
    before = _former_spreads(config)
    rows.append(("rest_length_sigma", before.rest_length_sigma_m * 1e3,
                 cal.rest_length_sigma_m * 1e3, cal.rest_length_sigma_se * 1e3, "mm"))
    rows.append(("stiffness_rel_sigma", before.stiffness_rel_sigma * 100,
                 cal.stiffness_rel_sigma * 100, cal.stiffness_rel_sigma_se * 100, "%"))
    rows.append(("fruit_offset_sigma", before.fruit_offset_sigma_m * 1e3,
                 cal.fruit_offset_sigma_m * 1e3, cal.fruit_offset_sigma_se * 1e3, "mm"))
    c0 = config.calibration.correction_matrix
    names = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
    # the force-to-torque block, the one estimated (the rest of C is kept as it was)
    for i in range(3, 6):
        for j in range(3):
            rows.append((f"C[{names[i]},{names[j]}]", c0[i, j] * 100,
                         cal.wrench_correction[i, j] * 100, cal.wrench_correction_se[i, j] * 100,
                         "cm"))
    out = [f"{'':22s} {'before':>10s} {'after':>10s} {'moved':>10s} {'se':>8s}  unit"]
    for name, b, a, s, unit in rows:
        moved = a - b
        if abs(moved) <= 1e-9 * max(abs(a), abs(b)):  # k back from logs is ulps off
            moved = 0.0
        flag = "  *" if math.isfinite(moved) and abs(moved) > 3 * s else ""
        out.append(f"{name:22s} {_fmt(b):>10s} {_fmt(a):>10s} {_fmt(moved):>10s} "
                   f"{_fmt(s):>8s}  {unit}{flag}")
    out.append("(* moved by more than 3 se; C[T,F] in N m per N, shown as cm: the torque "
               "line's shift per unit force; the rest of C is kept)")
    return "\n".join(out)


#: A calibrated value this many of its prior's σ from the config's is beyond what the
#: prior was set from (PHYSICS.md's errors of a hand measurement, an orchard's spread):
#: it is said, not refused, since a config can be that wrong.
IMPLAUSIBLE_PRIOR_SIGMAS = 4.0


def implausible_moves(config: Config, cal: Calibration, options: CalibrationOptions
                      ) -> list[str]:
    """The calibrated values that moved more than :data:`IMPLAUSIBLE_PRIOR_SIGMAS` of their
    prior's σ from `config`'s, each as a few words (empty when none did). The reported
    standard errors are at most the prior's σ, so such a move is not what the picks'
    scatter says: on a few picks that disagree with the model (a handful of failed
    grasps) the joint fit can run along l and the fruit's centre together."""
    out = []
    fruit = (np.asarray(cal.fruit_in_sensor) - np.asarray(config.model.fruit_in_sensor))
    for axis, move in zip("xyz", fruit, strict=True):
        if abs(move) > IMPLAUSIBLE_PRIOR_SIGMAS * options.fruit_sigma_m:
            out.append(f"fruit_in_sensor {axis} moved {move * 1e3:+.3g} mm "
                       f"({abs(move) / options.fruit_sigma_m:.0f}x its prior's "
                       f"{options.fruit_sigma_m * 1e3:g} mm)")
    move = cal.rest_length - config.model.rest_length
    if abs(move) > IMPLAUSIBLE_PRIOR_SIGMAS * options.rest_length_sigma_m:
        out.append(f"rest_length moved {move * 1e3:+.3g} mm ({abs(move) / options.rest_length_sigma_m:.0f}x "
                   f"its prior's {options.rest_length_sigma_m * 1e3:g} mm)")
    log_move = math.log(cal.stiffness / config.model.stiffness)
    if abs(log_move) > IMPLAUSIBLE_PRIOR_SIGMAS * options.stiffness_log_sigma:
        out.append(f"stiffness moved by a factor {math.exp(log_move):.3g} "
                   f"({abs(log_move) / options.stiffness_log_sigma:.0f}x its prior's "
                   f"{options.stiffness_log_sigma:g} in logs)")
    block = (cal.wrench_correction - config.calibration.correction_matrix)[3:, :3]
    worst = float(np.max(np.abs(block)))
    if worst > IMPLAUSIBLE_PRIOR_SIGMAS * options.correction_sigma:
        out.append(f"the force-to-torque correction moved {worst * 100:.3g} cm "
                   f"({worst / options.correction_sigma:.0f}x its prior's "
                   f"{options.correction_sigma * 100:g} cm)")
    return out


def _fmt(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.3g}"


def check_calibrated_target(out: Path, *, protect: tuple[Path, ...] = ()) -> None:
    """Refuse a target pedloc did not write, or one of the `protect`ed files.

    Raises
    ------
    ConfigError
        Naming the file and the reason.
    """
    for p in protect:
        try:
            if out.resolve() == p.resolve():
                raise ConfigError(f"--out: {out} is the configuration being calibrated; "
                                  f"write the calibration to a new file")
        except OSError:
            continue
    if out.is_dir():
        raise ConfigError(f"--out: {out} is a directory, expected a .toml file to write")
    base = out.absolute().parent  # refused before the calibration runs, not after it
    while not os.path.lexists(base) and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ConfigError(f"--out: cannot write {out}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(f"--out: cannot write {out}: permission denied in {base}")
    if out.exists():
        try:
            with open(out, encoding="utf-8") as fh:
                first = fh.readline()
        except (OSError, UnicodeDecodeError):
            first = ""
        if not first.startswith(MARKER):
            raise ConfigError(f"--out: {out} exists and was not written by pedloc calibrate; "
                              f"refusing to replace it")


def _remove(path: Path) -> None:
    """Remove a temporary file if it is there (a path that cannot hold one is fine)."""
    with contextlib.suppress(OSError):
        path.unlink(missing_ok=True)


def write_calibrated(text: str, out: str | Path, *, protect: tuple[Path, ...] = ()) -> Path:
    """Write `text` to `out` atomically (a hidden sibling renamed into place).

    Raises
    ------
    ConfigError
        If `out` may not be replaced (:func:`check_calibrated_target`) or cannot be written.
    """
    out = Path(out)
    check_calibrated_target(out, protect=protect)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out)
    except OSError as exc:
        _remove(tmp)
        raise ConfigError(f"--out: cannot write {out} ({describe_os_error(exc)})") from None
    except BaseException:
        _remove(tmp)
        raise
    return out
