"""``pedloc evaluate DATASET --out DIR [--method NAME]``: the command's arguments and body."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from ..cli_args import (
    add_method_arg,
    add_topic_args,
    check_stop_radius,
    config_with_topics,
    positive_float,
)
from ..config import read_config
from ..errors import ConfigError, DataError
from ..io import read_dataset
from .report import format_table, summarize
from .run import PickResult, check_output_dir, evaluate_dataset, write_evaluation

__all__ = ["add_arguments", "print_problem", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``pedloc evaluate``'s arguments to `parser`."""
    parser.add_argument("dataset", metavar="DATASET",
                        help="a dataset folder (dataset.toml, trials.csv, picks/)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="the output folder (estimates.csv, summary.json, figures); "
                             "written only once the evaluation has finished, replacing an "
                             "earlier evaluation there")
    add_method_arg(parser)
    parser.add_argument("--config", metavar="DATASET_TOML",
                        help="read this configuration (e.g. one `pedloc calibrate` wrote) in "
                             "place of the dataset's own dataset.toml")
    parser.add_argument("--cv", type=int, metavar="K",
                        help="cross-validate a calibration: each pick localised under "
                             "`pedloc calibrate` fitted to the probed picks of the other K-1 "
                             "folds (stratified by outcome); adds the learning curve")
    parser.add_argument("--no-figures", action="store_true", help="write no figures")
    parser.add_argument("--stream", action="store_true",
                        help="push every pick sample by sample through the streaming "
                             "localiser (estimates.csv gains its stop time and costs)")
    parser.add_argument("--stop-radius-cm", type=positive_float, metavar="R",
                        help="with --stream: stop once the sphere about the last running "
                             "estimate that holds the last two estimates' 95 %% spheres has a "
                             "radius below R (cm)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (there is none when stderr is not a terminal)")
    add_topic_args(parser)


def print_problem(result: PickResult) -> None:
    """One line on stderr for a pick that could not be localised (progress-bar safe)."""
    from tqdm import tqdm

    tqdm.write(f"pedloc: warning: {result.trial.name}: {result.status}: {result.message}",
               file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Run ``pedloc evaluate``; returns the exit code (0 once the dataset was read)."""

    dataset = read_dataset(args.dataset, strict=False)
    if not dataset.trials:  # else an empty Table I, and figures of nothing, exit 0
        raise DataError(f"{dataset.root / 'trials.csv'}: no trials (a header and no rows)")
    config = dataset.config if args.config is None else read_config(args.config)
    dataset = dataclasses.replace(dataset, config=config_with_topics(config, args))
    out = check_output_dir(Path(args.out), protect=(dataset.root,))
    if args.stream and args.cv is not None:
        raise ConfigError("--cv: cannot be combined with --stream")
    check_stop_radius(args)
    if args.stream:
        from .stream import evaluate_stream, stream_figure

        evaluation = evaluate_stream(dataset, method=args.method,
                                     stop_radius_cm=args.stop_radius_cm, on_problem=print_problem)
    elif args.stop_radius_cm is not None:
        raise ConfigError("--stop-radius-cm: needs --stream")
    elif args.cv is not None:
        from .cv import evaluate_cv

        evaluation = evaluate_cv(dataset, args.cv, method=args.method, on_problem=print_problem)
    else:
        evaluation = evaluate_dataset(dataset, method=args.method,
                                      progress=False if args.no_progress else None,
                                      on_problem=print_problem)
    streamed = any(r.estimate is not None and "stream" in r.estimate.details
                   for r in evaluation.results)
    if streamed:                         # the streaming figures follow SPEC.md's columns
        from .stream import STREAM_COLUMNS, stream_row

        def stop_figure(folder: Path) -> dict[str, str]:  # drawn into the output being written
            stream_figure(dataset, folder / "stream_stop.png", method=args.method)
            return {"stream_stop.png": "median localization error and stop time against the "
                                       "stop radius R, and median error against the tension "
                                       "threshold"}

        write_evaluation(evaluation, out, figures=not args.no_figures,
                         extra_columns=STREAM_COLUMNS, extra_cells=stream_row,
                         extra_figures=stop_figure)
    else:
        write_evaluation(evaluation, out, figures=not args.no_figures)
    print(format_table(summarize(evaluation)))
    print(f"\nwrote {out}/: estimates.csv, summary.json"
          + ("" if args.no_figures else ", figures (*.png)"))
    return 0
