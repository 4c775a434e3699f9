"""The ``pedloc`` command: a function that returns an exit code, one line per problem.

Exit codes: 0 success; 1 a pick or dataset could not be localised or read; 2 bad usage
or configuration; 130 / 143 interrupted (SIGINT / SIGTERM); 141 the reader of the output
went away (``pedloc replay --json | head -1``), as for a process that SIGPIPE ends.
"""

from __future__ import annotations

import argparse
import codecs
import contextlib
import json
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .cli_args import add_method_arg, add_topic_args, config_with_topics, finite_float
from .config import Config, read_config
from .errors import ConfigError, PedlocError
from .io import Trial, read_trials
from .io.atomic import Terminated, handle_interrupts
from .limits import check_in_range
from .records import estimate_fields, window_fields
from .solvers import Estimate

__all__ = ["main"]


def _error(message: str) -> None:
    print(f"pedloc: error: {message}", file=sys.stderr)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    print(f"pedloc: warning: {message}", file=sys.stderr)


def _trial_for(pick_path: Path, config_path: Path) -> Trial | None:
    """The row of ``trials.csv`` that names this pick, if any: in the ``trials.csv``
    beside the config, else in that of the nearest folder above the pick that has one
    (its dataset, when the config is a calibrated copy written elsewhere)."""
    try:
        target = pick_path.resolve()
        config_dir = config_path.parent.resolve()
    except (RuntimeError, OSError):  # a symlink loop: the reader says so in one line
        return None
    if (config_dir / "trials.csv").is_file():
        found = _row_naming(config_dir, target)
        if found is not None:
            return found
    for folder in target.parents:
        if folder != config_dir and (folder / "trials.csv").is_file():
            return _row_naming(folder, target)
    return None


def _row_naming(root: Path, target: Path) -> Trial | None:
    """The valid row of ``root/trials.csv`` whose file is `target` (a bad one is warned of)."""
    try:  # not strict: a bad row elsewhere must not hide this pick's row
        trials = read_trials(root / "trials.csv", strict=False)
    except PedlocError:
        return None
    try:
        for trial in trials:
            if (root / trial.file).resolve() == target:
                if trial.problem is None:
                    return trial
                warnings.warn(f"{trial.problem}: the row's pull_start, stiffness and "
                              f"rest_length are not used", stacklevel=3)
    except (RuntimeError, OSError):  # a symlink loop: the reader says so in one line
        return None
    return None
    return None


def estimate_record(est: Estimate) -> dict[str, Any]:
    """An estimate as a JSON-ready dict (keys include SPEC.md's estimates.csv fields, from
    :func:`pedloc.records.estimate_fields`).

    Strict JSON: a number that is not finite is ``null``, and so are the estimate's
    coordinates and final MSE when the status is not ``ok`` (as in ``estimates.csv``).
    """
    w = est.window
    fields, win = estimate_fields(est), window_fields(w)
    return {
        "method": fields["method"],
        "status": fields["status"],
        "x": fields["x"], "y": fields["y"], "z": fields["z"],
        "position_s0": [fields["x_s0"], fields["y_s0"], fields["z_s0"]],
        "final_mse": fields["final_mse"],
        "runtime_s": fields["runtime_s"],
        "n_samples": win["n_samples"],
        **{k: fields[k] for k in ("iterations", "restarts", "converged", "radius95_cm",
                                  "quality", "message")},
        "stem_direction_w": [fields["dir_x"], fields["dir_y"], fields["dir_z"]],
        "stem_direction_s0": [fields["dir_x_s0"], fields["dir_y_s0"], fields["dir_z_s0"]],
        "direction_radius95_deg": fields["dir_radius95_deg"],
        "window": {
            "start_s": w.start_s, "end_s": w.end_s, "n_samples": w.n_samples,
            "duration_s": w.duration_s, "start_index": w.start_index,
            "end_index": w.end_index, "pull_start_given": w.pull_start_given,
            "r_a0": [win["a0_x"], win["a0_y"], win["a0_z"]],
            "saturated_samples": len(w.saturated_index),
        },
    }


def _print_estimate(est: Estimate, pick: str) -> None:
    w = est.window
    p, s0, a0 = est.position_w, est.position_s0, w.fruit0_w
    rows = [
        ("pick", pick),
        ("method", est.method),
        ("status", est.status),
        ("r_O in {W}", f"x {p[0]:+.4f}  y {p[1]:+.4f}  z {p[2]:+.4f}  m"),
        ("r_O in {S0}", f"x {s0[0]:+.4f}  y {s0[1]:+.4f}  z {s0[2]:+.4f}  m"),
        ("r_a0 in {W}", f"x {a0[0]:+.4f}  y {a0[1]:+.4f}  z {a0[2]:+.4f}  m"),
        ("stem from fruit", f"{np.linalg.norm(p - a0) * 100:.2f} cm"),
        ("final MSE", f"{est.final_mse:.4g} N²"),
        *([("saturated", f"{len(w.saturated_index)} sample(s) left out of the window")]
          if w.saturated_index else []),
        ("window", f"t = {w.start_s:.4f} – {w.end_s:.4f} s, {w.n_samples} samples, "
                   f"{w.duration_s:.3f} s" + (" (pull_start given)" if w.pull_start_given else "")),
        ("iterations", f"{est.iterations} ({est.restarts} restart{'s' if est.restarts != 1 else ''})"),
        ("converged", "yes" if est.converged else f"no ({est.message})"),
        ("runtime", f"{est.runtime_s * 1000:.3f} ms"),
    ]
    if est.radius95_cm is not None:
        rows.append(("95 % radius", f"{est.radius95_cm:.2f} cm"))
    if est.quality is not None:
        rows.append(("quality", f"{est.quality:.2f} (0 poor – 1 good)"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


def _with_provenance(record: dict[str, Any], method: str, config: Config,
                     stiffness: float | None, rest_length: float | None) -> dict[str, Any]:
    """`record` with ``"provenance"``: the config hashed is the one the fit used, with
    the command line's (or ``trials.csv``'s) stiffness and rest length in its model."""
    from dataclasses import replace

    from .provenance import provenance

    given: dict[str, Any] = {k: v for k, v in (("stiffness", stiffness),
                                               ("rest_length", rest_length)) if v is not None}
    model = replace(config.model, **given)
    return {**record, "provenance": provenance(method=method, options={},
                                               config=replace(config, model=model))}


def _failure_record(exc: PedlocError) -> dict[str, Any]:
    """What ``fit --json`` prints for a pick that has no estimate: the status and why."""
    return {"status": exc.status, "message": str(exc), "x": None, "y": None, "z": None,
            "final_mse": None, "runtime_s": None, "n_samples": None, "iterations": None,
            "converged": None}


def cmd_fit(args: argparse.Namespace) -> int:
    from .api import localize, trial_overrides

    try:
        config = config_with_topics(read_config(args.config), args)
        for flag, name in (("--stiffness", "stiffness"), ("--rest-length", "rest_length")):
            if getattr(args, name) is not None:
                check_in_range(flag, name, getattr(args, name))
    except ConfigError as exc:  # --json still prints its one object (no config to hash)
        if args.json:
            print(json.dumps({**_failure_record(exc), "provenance": None}, allow_nan=False))
        raise
    pick_path = Path(args.pick)
    # the command line over the pick's row of trials.csv (if any) over dataset.toml
    overrides = trial_overrides(_trial_for(pick_path, Path(args.config)))
    for name, value in (("pull_start_s", args.pull_start), ("stiffness", args.stiffness),
                        ("rest_length", args.rest_length)):
        if value is not None:
            overrides[name] = value
    stiffness, rest_length = overrides.get("stiffness"), overrides.get("rest_length")
    try:
        est = localize(pick_path, config, method=args.method, **overrides)
    except PedlocError as exc:
        if args.json:
            print(json.dumps(_with_provenance(_failure_record(exc), args.method, config,
                                              stiffness, rest_length), allow_nan=False))
        _error(str(exc))
        return 2 if isinstance(exc, ConfigError) else 1
    if args.json:
        print(json.dumps(_with_provenance(estimate_record(est), args.method, config,
                                          stiffness, rest_length), allow_nan=False))
    elif est.status == "ok":
        _print_estimate(est, str(pick_path))
    if est.status != "ok":
        _error(f"{pick_path}: {est.status}: {est.message}")
        return 1
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from .inspect import describe_pick, figure_path, format_report, plot_pick

    out = None if args.no_figure else figure_path(args.figure, args.pick)
    config = config_with_topics(read_config(args.config), args)
    report = describe_pick(args.pick, config, pull_start_s=args.pull_start)
    print(format_report(report))
    if out is not None:
        print(f"figure    {plot_pick(report, out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pedloc`` command."""
    parser = argparse.ArgumentParser(
        prog="pedloc",
        description="Find a fruit's stem attachment point from the wrist F/T sensor's "
                    "first tensioning pull.")
    parser.add_argument("--version", action="version", version=f"pedloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    fit = sub.add_parser("fit", help="localise one pick",
                         description="Localise the attachment point of one pick.")
    fit.add_argument("pick", metavar="PICK", help="a pick: CSV, ROS 2 bag folder or ROS 1 .bag")
    fit.add_argument("--config", required=True, metavar="DATASET_TOML",
                     help="the dataset.toml that describes the pick")
    add_method_arg(fit)
    fit.add_argument("--json", action="store_true", help="print one JSON object")
    fit.add_argument("--pull-start", type=finite_float, metavar="S",
                     help="when the pull began (s, the pick's time base)")
    fit.add_argument("--stiffness", type=float, metavar="N_PER_M", help="override k")
    fit.add_argument("--rest-length", type=float, metavar="M", help="override l")
    add_topic_args(fit)
    fit.set_defaults(func=cmd_fit)

    ins = sub.add_parser("inspect", help="describe what a pick holds",
                         description="Describe a pick: streams, rates, the pull window, "
                                     "peak force, and a figure of force and hand motion.")
    ins.add_argument("pick", metavar="PICK", help="a pick: CSV, ROS 2 bag folder or ROS 1 .bag")
    ins.add_argument("--config", required=True, metavar="DATASET_TOML",
                     help="the dataset.toml that describes the pick")
    ins.add_argument("--pull-start", type=finite_float, metavar="S",
                     help="when the pull began (s, the pick's time base)")
    ins.add_argument("--figure", metavar="PNG",
                     help="where to write the figure: a file (.png, .pdf, .svg, ...) or a "
                          "folder (default: PICK name + .inspect.png)")
    ins.add_argument("--no-figure", action="store_true", help="write no figure")
    add_topic_args(ins)
    ins.set_defaults(func=cmd_inspect)

    _add_optional_commands(sub)
    return parser


def _add_optional_commands(sub: Any) -> None:
    """Commands that live in their own modules, each with its ``add_arguments`` and ``run``."""
    from . import demo, replay
    from .calibrate import cli as calibrate_cli
    from .evaluate import cli as evaluate_cli
    from .simulate import cli as simulate_cli

    commands = (
        ("simulate", simulate_cli, "write a simulated proxy-orchard dataset",
         "Simulate picks on a proxy orchard and write a dataset in SPEC.md's format."),
        ("evaluate", evaluate_cli, "evaluate a dataset the way the paper does",
         "Localise every pick of a dataset, score it against the probe and write "
         "estimates.csv, summary.json (Table I, t-tests) and the figures into DIR."),
        ("demo", demo, "simulate the proxy orchard, evaluate, compare with the paper",
         "Simulate 70 successful and 35 failed picks, evaluate them with the paper's method "
         "(and the default method when it is another) and print Table I beside the paper's "
         "numbers."),
        ("calibrate", calibrate_cli, "learn a robot's systematic errors from probed picks",
         "Fit fruit_in_sensor, the sensor's wrench correction and the nominal rest length and "
         "stiffness with their spreads to a dataset's probed picks, and write a complete "
         "calibrated dataset.toml."),
        ("replay", replay, "feed a recording through the streaming localiser",
         "Push a pick's samples through the streaming localiser as a robot would and print "
         "the timeline: the still hand, the pull's start, running estimates, the stop or the "
         "threshold, the final estimate."),
    )
    for name, module, help_text, description in commands:
        parser = sub.add_parser(name, help=help_text, description=description)
        module.add_arguments(parser)
        parser.set_defaults(func=module.run)


#: What a terminal that cannot show them (``PYTHONIOENCODING=ascii``) gets instead.
_ASCII = {"²": "^2", "–": "-", "—": "-", "−": "-", "×": "x", "≥": ">=", "≤": "<=", "±": "+/-",
          "µ": "u", "°": " deg", "τ": "tau", "Σ": "sum", "‖": "|", "→": "->", "…": "..."}


def _ascii_fallback(exc: UnicodeError) -> tuple[str, int]:
    if not isinstance(exc, UnicodeEncodeError):
        raise exc
    text = exc.object[exc.start:exc.end]
    return "".join(_ASCII.get(c, "?") for c in text), exc.end


codecs.register_error("pedloc-ascii", _ascii_fallback)


def _degrade_gracefully() -> None:
    """Let stdout and stderr write what their encoding cannot (``²`` becomes ``^2``)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            with contextlib.suppress(ValueError, OSError):  # a detached or closed stream
                reconfigure(errors="pedloc-ascii")


def _stdout_to_devnull() -> None:
    """Point stdout at the null device, so that the flush at exit cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real descriptor (a test's capture)
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``pedloc`` command; returns the exit code."""
    _degrade_gracefully()
    warnings.showwarning = _show_warning
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with handle_interrupts():
            code = int(args.func(args))
            sys.stdout.flush()  # a closed pipe shows here, not in the flush at exit
            return code
    except BrokenPipeError:  # `pedloc ... | head`: the reader had enough; no traceback
        _stdout_to_devnull()
        return 141
    except ConfigError as exc:
        _error(str(exc))
        return 2
    except PedlocError as exc:
        _error(str(exc))
        return 1
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (Terminated): outputs untouched
        terminated = isinstance(exc, Terminated)
        _error(f"{'terminated (SIGTERM)' if terminated else 'interrupted'}; "
               "unfinished output was removed, earlier output kept")
        return 143 if terminated else 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
