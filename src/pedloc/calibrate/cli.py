"""``pedloc calibrate DATASET --out calibrated.toml``: the command's arguments and body."""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from collections import Counter
from pathlib import Path

from ..cli_args import add_topic_args, config_with_topics, positive_float
from ..config import read_config
from ..io import read_dataset
from .fit import CalibrationOptions
from .run import calibrate_dataset, probed_picks, starting_config
from .write import (
    calibrated_toml,
    check_calibrated_target,
    implausible_moves,
    moved_table,
    write_calibrated,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``pedloc calibrate``'s arguments to `parser`."""
    parser.add_argument("dataset", metavar="DATASET",
                        help="a dataset folder whose trials.csv gives probed picks")
    parser.add_argument("--out", required=True, metavar="TOML",
                        help="the calibrated configuration to write (a complete dataset.toml)")
    parser.add_argument("--config", metavar="DATASET_TOML",
                        help="start from this configuration instead of the dataset's own")
    parser.add_argument("--probe-sigma-mm", type=positive_float, default=2.0, metavar="MM",
                        help="the probe's noise per axis, mm (default: 2)")
    add_topic_args(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``pedloc calibrate``; returns the exit code."""
    dataset = read_dataset(args.dataset, strict=False)
    config = dataset.config if args.config is None else read_config(args.config)
    if config.calibration.prior is not None:
        print(f"{config.path or 'the config'} is calibrated: starting from the values its "
              "calibration started from ([calibration.prior]), so this replaces that "
              "calibration (to use more probed picks, calibrate on all of them together)")
    config = starting_config(config)
    # the topics as fit and evaluate take them; the file written keeps them
    dataset = dataclasses.replace(dataset, config=config_with_topics(config, args))
    out = Path(args.out)
    protect = tuple(p for p in (dataset.root / "dataset.toml", dataset.config.path)
                    if p is not None)
    check_calibrated_target(out, protect=protect)
    options = CalibrationOptions(probe_sigma_m=args.probe_sigma_mm / 1000.0)
    probed = probed_picks(dataset)
    for name, why in probed.skipped:  # before the fit, which refuses too few picks
        print(f"skipped {name}: {why}")
    cal, _ = calibrate_dataset(dataset, options=options, probed=probed)
    write_calibrated(calibrated_toml(dataset.config, cal, source=str(dataset.root)), out,
                     protect=protect)
    print(f"calibrated on {len(cal.picks)} probed pick(s) in {cal.elapsed_s:.2f} s "
          f"({cal.iterations} Gauss-Newton steps, {cal.batch_fits} batch fits)")
    print(moved_table(dataset.config, cal))
    far = implausible_moves(dataset.config, cal, options)
    if far:
        outcomes = Counter(t.outcome for t in probed.trials)
        counts = ", ".join(f"{n} {o}" for o, n in sorted(outcomes.items()))
        warnings.warn(f"calibrate: {'; '.join(far)}: far beyond what the priors allow for, "
                      f"on {len(cal.picks)} probed pick(s) ({counts}); too few picks, or "
                      "picks that disagree with the model, can do this: check before using "
                      f"{out}, or calibrate on more probed picks", stacklevel=1)
    low = cal.down_weighted()
    if low:
        print("down-weighted by the robust loss (weight, 0 = left out; the probe's distance "
              "from where the pick's data put r_O):")
        for name, w, off in low:
            print(f"  {name}: {w:.2f}, {off * 100:.2f} cm")
    else:
        print("no pick was down-weighted by the robust loss")
    print(f"wrote {out}")
    return 0
