"""``pedloc simulate``: write a simulated proxy-orchard dataset.

``pedloc simulate --out DIR [--success N] [--failed M] [--seed S] [--ideal] [--preset NAME]
[options]``,
one option per :class:`~pedloc.simulate.params.SimParams` field (``--field-name``; two
values ``LO HI`` for a range; ``inf`` for a rigid element). :func:`add_arguments` fills a
parser, :func:`run` executes it and returns the exit code.
"""

from __future__ import annotations

import argparse
import math
import sys
import typing
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..limits import FRUIT_IN_SENSOR_MAX_M, check_in_range, check_vector_norm
from .formats import FORMATS
from .params import DEFAULTS, PRESETS, SimParams, option_name, preset_params

__all__ = ["MAX_PICK_SAMPLES", "RIGID_WHEN_INF", "add_arguments", "check_bounded",
           "check_readable_config", "longest_pick_s",
           "params_from_args", "run"]

#: The most samples one simulated pick may hold (options asking for more are refused).
MAX_PICK_SAMPLES = 1_000_000

#: The options in which ``inf`` stands for a rigid element (those ``--ideal`` makes rigid);
#: every other option takes finite numbers.
RIGID_WHEN_INF = frozenset({
    "branch_stiffness_n_m", "grasp_stiffness_success_n_m", "grasp_stiffness_failed_n_m",
    "grasp_rot_stiffness_success_nm_rad", "grasp_rot_stiffness_failed_nm_rad",
    "slip_threshold_success_n", "slip_threshold_failed_n"})


def _describe(default: Any, unit: str) -> str:
    if isinstance(default, bool):
        return "default: on" if default else "default: off"
    text = " ".join(f"{v:g}" for v in default) if isinstance(default, tuple) else f"{default:g}"
    return f"default: {text}{' ' + unit if unit else ''}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``pedloc simulate``'s options to `parser`.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``simulate`` sub-command's parser.
    """
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="the dataset folder to write (must not exist unless --overwrite)")
    parser.add_argument("--success", type=int, default=70, metavar="N",
                        help="held grasps (default: 70, as in the paper)")
    parser.add_argument("--failed", type=int, default=35, metavar="M",
                        help="failed grasps that reach the threshold (default: 35, the paper)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="random seed; the same seed writes the same files (default: 0)")
    parser.add_argument("--ideal", action="store_true",
                        help="turn every violation of the paper's model off: rigid grasp at "
                             "the nominal fruit_in_sensor, stem at the fruit centre, rigid "
                             "branch, nominal k and l, no noise, constant speed, exact probe")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="start from a preset instead of the reference dataset's "
                             "defaults: orchard (real-tree physics at PHYSICS.md's "
                             "magnitudes) or paper_proxy (the paper's rig); options given "
                             "beside it override it")
    parser.add_argument("--format", default="csv", metavar="FORM[,FORM...]",
                        help="recording forms, cycled over the picks: all, or any of "
                             + ", ".join(FORMATS) + " (default: csv, pose form)")
    parser.add_argument("--pose-every", type=int, default=1, metavar="K",
                        help="in bags, record the pose stream at every K-th wrench sample, "
                             "so readers must interpolate (default: 1)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    group = parser.add_argument_group(
        "physics and protocol (ranges LO HI are drawn uniformly per pick; inf = rigid)")
    hints = typing.get_type_hints(SimParams)
    for f in fields(SimParams):
        doc = DEFAULTS[f.name]
        help_text = f"{doc.help} ({_describe(doc.default, doc.unit)}"
        help_text += f"; {doc.source})" if doc.source else ")"
        help_text = help_text.replace("%", "%%")  # argparse formats help with %
        flag = f"--{option_name(f.name)}"
        hint = hints[f.name]
        if hint is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, default=None,
                               help=help_text)
        elif isinstance(doc.default, tuple):
            n = len(doc.default)
            metavar = ("LO", "HI") if n == 2 else ("X", "Y", "Z")
            group.add_argument(flag, type=float, nargs=n, metavar=metavar, default=None,
                               help=help_text)
        else:
            group.add_argument(flag, type=float, metavar="X", default=None, help=help_text)


def params_from_args(args: argparse.Namespace) -> SimParams:
    """The :class:`SimParams` the command line asks for (defaults where not given).

    Raises
    ------
    ConfigError
        For an out-of-range or inconsistent value (the message names the option).
    """
    overrides: dict[str, Any] = {}
    for f in fields(SimParams):
        value = getattr(args, f.name, None)
        if value is None:
            continue
        if isinstance(value, list):
            value = tuple(float(v) for v in value)
        numbers = value if isinstance(value, tuple) else (value,)
        if (f.name not in RIGID_WHEN_INF and not isinstance(value, bool)
                and not all(math.isfinite(v) for v in numbers)):
            # an inf elsewhere sent the sampler into an endless loop or a math error
            raise ConfigError(f"--{option_name(f.name)}: expected finite numbers, found "
                              f"{' '.join(f'{v:g}' for v in numbers)} (inf means rigid only "
                              f"for the branch, grasp and slip options)")
        overrides[f.name] = value
    preset = getattr(args, "preset", None)
    if preset is not None:
        return preset_params(preset, **overrides)
    return replace(SimParams(), **overrides)


def longest_pick_s(params: SimParams) -> list[tuple[str, float]]:
    """How long a pick may record at most, s, term by term (options, seconds).

    Still stretch + speed ramp (lengthened by the acceleration limit) + the whole pull
    at the cruise-speed cap + the recording past the threshold: a pick that reaches the
    threshold ends sooner, one that never does ends at the pull's end.
    """
    speed = params.max_pull_speed_m_s
    ramp = max(params.ramp_time_s[1], math.pi * speed / (2 * params.max_acceleration_m_s2))
    return [("--still-duration-s", params.still_duration_s[1]),
            ("--ramp-time-s, --max-acceleration-m-s2", ramp),
            ("--pull-distance-m, --max-pull-speed-m-s", params.pull_distance_m / speed),
            ("--post-threshold-s", params.post_threshold_s[1])]


def check_bounded(params: SimParams) -> None:
    """Refuse options whose picks could hold more than :data:`MAX_PICK_SAMPLES` samples
    (before anything is drawn or written).

    Raises
    ------
    ConfigError
        One line naming the options that make the picks too long.
    """
    terms = longest_pick_s(params)
    total_s = sum(t for _, t in terms)
    n = params.sample_rate_hz * total_s
    if not (math.isfinite(n) and n <= MAX_PICK_SAMPLES):
        culprits = [name for name, t in terms if not t <= 0.1 * total_s]
        raise ConfigError(
            f"--sample-rate-hz, {', '.join(culprits)}: a pick could record "
            f"{n:.3g} samples ({params.sample_rate_hz:g} Hz × {total_s:.3g} s); at most "
            f"{MAX_PICK_SAMPLES:.0e} are allowed")


def check_readable_config(params: SimParams) -> None:
    """Refuse nominal values that the dataset.toml written from them could not be read
    with (``[model]``, ``[signal] tension_threshold``: :mod:`pedloc.limits`' ranges).

    Raises
    ------
    ConfigError
        One line naming the option, the range and the value.
    """
    for option, key, value in (
            ("--nominal-stiffness-n-m", "stiffness", params.nominal_stiffness_n_m),
            ("--nominal-rest-length-m", "rest_length", params.nominal_rest_length_m),
            ("--tension-threshold-n", "tension_threshold", params.tension_threshold_n)):
        check_in_range(option, key, value)
    check_vector_norm("--nominal-fruit-in-sensor-m", params.nominal_fruit_in_sensor_m,
                      FRUIT_IN_SENSOR_MAX_M, "m")


def run(args: argparse.Namespace) -> int:
    """Run ``pedloc simulate``; returns the exit code (0 on success).

    Bad options raise :class:`~pedloc.errors.ConfigError` for the caller to report; a
    folder that cannot be written is reported here on one line (exit code 1).
    """
    from .formats import expand_formats
    from .generate import simulate_dataset

    params = params_from_args(args)
    check_readable_config(params)
    check_bounded(params.idealised() if args.ideal else params)
    try:
        result = simulate_dataset(
            args.out, n_success=args.success, n_failed=args.failed, seed=args.seed,
            ideal=args.ideal, params=params, progress=not args.no_progress,
            overwrite=args.overwrite, formats=expand_formats(args.format),
            pose_every=args.pose_every)
    except OSError as exc:
        print(f"pedloc: error: --out: cannot write {args.out}: {exc.strerror or exc}",
              file=sys.stderr)
        return 1
    n_s, n_f = len(result.outcome("success")), len(result.outcome("failed"))
    print(f"wrote {n_s + n_f} picks ({n_s} success, {n_f} failed{', ideal' if result.ideal else ''}"
          f", seed {result.seed}) to {args.out} in {result.elapsed_s:.1f} s")
    return 0
