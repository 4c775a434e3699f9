"""``pedloc demo``: simulate the proxy orchard, evaluate it, compare with the paper.

Simulates the project's reference dataset (70 successful and 35 failed picks, the
paper's counts) into ``DIR/dataset``, evaluates it with the paper's method and with the
default method when that is another (each into ``DIR/<method>/``), and prints Table I
beside the paper's own numbers and, when two methods ran, the two side by side.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .evaluate import (
    Evaluation,
    evaluate_dataset,
    format_method_comparison,
    format_paper_comparison,
    summarize,
    write_evaluation,
)
from .io.atomic import atomic_folder
from .solvers import DEFAULT_METHOD

__all__ = ["DemoResult", "add_arguments", "demo_methods", "run", "run_demo"]

#: The folder ``pedloc demo`` writes into by default (relative to the working directory).
DEFAULT_OUT = "pedloc-demo"


@dataclass(frozen=True)
class DemoResult:
    """What ``pedloc demo`` made.

    Attributes
    ----------
    out_dir : Path
        The demo's folder.
    dataset_dir : Path
        The simulated dataset, ``out_dir / "dataset"``.
    evaluations : mapping
        Method name → its evaluation (written to ``out_dir / <method>``).
    summaries : mapping
        Method name → its ``summary.json`` content.
    """

    out_dir: Path
    dataset_dir: Path
    evaluations: Mapping[str, Evaluation]
    summaries: Mapping[str, Mapping[str, Any]]


def demo_methods() -> list[str]:
    """The paper's method, then the default method when it is another one."""
    return ["paper"] + ([DEFAULT_METHOD] if DEFAULT_METHOD != "paper" else [])


def run_demo(
    out_dir: str | Path = DEFAULT_OUT,
    *,
    seed: int = 0,
    n_success: int = 70,
    n_failed: int = 35,
    progress: bool | None = None,
    figures: bool = True,
    echo: Callable[[str], None] = print,
    on_problem: Callable[[Any], None] | None = None,
    preset: str | None = None,
) -> DemoResult:
    """Simulate, evaluate and compare (what ``pedloc demo`` does).

    Parameters
    ----------
    out_dir : path
        The demo's folder: ``dataset/`` and one folder per method go there. It is
        written whole, at the end; an earlier demo there (proved by its manifest) is
        replaced, anything else is refused.
    seed : int
        The simulator's seed.
    n_success, n_failed : int
        Picks whose grasp holds / fails (the paper: 70 and 35).
    progress : bool, optional
        Progress bars on stderr (by default only when stderr is a terminal).
    figures : bool
        Draw the figures.
    echo : callable
        Where the report's lines go.
    on_problem : callable, optional
        Called with each pick that could not be localised
        (see :func:`pedloc.evaluate.evaluate_dataset`).
    preset : str, optional
        Simulate with this ``pedloc simulate --preset`` (``paper_proxy``: the paper's rig,
        whose Table I the paper's method then reproduces in size); none: the reference
        dataset.

    Returns
    -------
    DemoResult

    Raises
    ------
    ConfigError
        If `out_dir` exists and is not an earlier demo's output, unchanged (see
        :func:`pedloc.io.atomic.check_output_folder`).
    """
    from .simulate import simulate_dataset
    from .simulate.params import preset_params

    params = None if preset is None else preset_params(preset)
    out = Path(out_dir)
    dataset_dir = out / "dataset"
    methods = demo_methods()
    show = sys.stderr.isatty() if progress is None else progress
    evaluations: dict[str, Evaluation] = {}
    summaries: dict[str, Mapping[str, Any]] = {}
    # The whole folder appears at once: a demo interrupted or failed halfway leaves the
    # earlier demo (or nothing), never a dataset without its evaluations.
    with atomic_folder(out) as tmp:
        echo(f"simulating {n_success} successful and {n_failed} failed picks (seed {seed}"
             f"{', preset ' + preset if preset else ''}) into {dataset_dir}")
        simulate_dataset(tmp / "dataset", n_success=n_success, n_failed=n_failed, seed=seed,
                         progress=show, params=params)
        for method in methods:
            evaluation = evaluate_dataset(tmp / "dataset", method=method, progress=progress,
                                          on_problem=on_problem)
            evaluation = replace(evaluation,
                                 dataset=replace(evaluation.dataset, root=dataset_dir))
            write_evaluation(evaluation, tmp / method, figures=figures)
            evaluations[method] = evaluation
            summaries[method] = summarize(evaluation)
            echo(f"evaluated with {method}: {len(evaluation.results)} picks in "
                 f"{evaluation.elapsed_s:.1f} s → {out / method}")
    echo("")
    echo(format_paper_comparison(summaries["paper"]))
    if len(methods) > 1:
        echo("")
        echo(format_method_comparison(summaries))
    if figures:
        echo("")
        for method in methods:
            names = ", ".join(sorted(p.name for p in (out / method).glob("*.png")))
            echo(f"figures ({method}): {out / method}/ — {names}")
    return DemoResult(out_dir=out, dataset_dir=dataset_dir, evaluations=evaluations,
                      summaries=summaries)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``pedloc demo``'s arguments to `parser`."""
    parser.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                        help=f"the demo's folder (default: ./{DEFAULT_OUT}); earlier demo "
                             f"output there is replaced")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="the simulator's seed (default: 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--preset", choices=("orchard", "paper_proxy"), default=None,
                        help="simulate with a pedloc simulate preset (paper_proxy: the "
                             "paper's rig, its Table I in size; default: the reference "
                             "dataset)")


def run(args: argparse.Namespace) -> int:
    """Run ``pedloc demo``; returns the exit code."""
    from .evaluate.cli import print_problem

    run_demo(args.out, seed=args.seed, progress=False if args.no_progress else None,
             on_problem=print_problem, preset=args.preset)
    return 0
