"""Does ``--method paper`` converge on noiseless data? (a script, not a test).

Simulates noiseless picks with pedloc's own simulator (``pedloc simulate --ideal``: the
paper's model exactly, no noise) over several seeds, so across palm poses, stem
directions, speeds and both outcomes, fits each with the paper's procedure and prints,
per seed and in total: picks, the largest, median and 90th-percentile distance of the
estimate from the true r_O (mm), picks over 1 mm, iterations (median, largest), picks
that needed a re-seed, and picks SLSQP did not report as converged. Then the same for the
example pick in ``examples/paper_early_stop`` (an independent simulator's noiseless pick).

Target: 0 picks over 1 mm out of at least 500.

Run::

    python bench/bench_paper_convergence.py [--seeds 5] [--success 70] [--failed 30] [--out DIR]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

import numpy as np

from pedloc.api import trial_inputs, window_for
from pedloc.io import read_dataset
from pedloc.simulate import simulate_dataset
from pedloc.solvers import PaperMethod

from _paths import PAPER_EARLY_STOP


def fit_dataset(root: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Errors (m), iterations, restarts and SLSQP's convergence flag of every pick."""
    ds = read_dataset(root)
    method = PaperMethod()
    err, its, restarts, conv = [], [], [], []
    for trial in ds.trials:
        pick, stem = trial_inputs(ds, trial)
        est = method.fit(window_for(pick, ds.config, pull_start_s=trial.pull_start_s), stem)
        assert trial.probe_w is not None
        err.append(float(np.linalg.norm(est.position_w - trial.probe_w)))
        its.append(est.iterations)
        restarts.append(est.restarts)
        conv.append(est.converged)
    return np.array(err), np.array(its), np.array(restarts), np.array(conv)


def row(label: str, err: np.ndarray, its: np.ndarray, restarts: np.ndarray,
        conv: np.ndarray) -> str:
    mm = err * 1e3
    return (f"{label:22s} {mm.size:5d} {mm.max():9.4f} {np.median(mm):9.4f} "
            f"{np.percentile(mm, 90):9.4f} {(mm > 1.0).sum():5d} {np.median(its):7.0f} "
            f"{its.max():7d} {(restarts > 0).sum():6d} {(~conv).sum():6d}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1")
    parser.add_argument("--success", type=int, default=70, help="held grasps per seed")
    parser.add_argument("--failed", type=int, default=30, help="failed grasps per seed")
    parser.add_argument("--out", type=Path, help="where to write the simulated datasets")
    args = parser.parse_args(argv)
    print("$ " + " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv]))
    out = args.out or Path(tempfile.mkdtemp(prefix="pedloc-paper-conv-"))
    header = (f"{'dataset':22s} {'picks':>5s} {'max mm':>9s} {'med mm':>9s} {'p90 mm':>9s} "
              f"{'>1mm':>5s} {'med it':>7s} {'max it':>7s} {'reseed':>6s} {'!conv':>6s}")
    print(header)
    print("-" * len(header))
    parts = []
    for seed in range(args.seeds):
        root = out / f"ideal_seed{seed}"
        simulate_dataset(root, n_success=args.success, n_failed=args.failed, seed=seed,
                         ideal=True, progress=False, overwrite=True)
        parts.append(fit_dataset(root))
        print(row(f"ideal, seed {seed}", *parts[-1]), flush=True)
    total = [np.concatenate(p) for p in zip(*parts, strict=True)]
    print(row("ideal, all seeds", *total))
    print(row("paper_early_stop", *fit_dataset(PAPER_EARLY_STOP)))
    over = int((total[0] > 1e-3).sum())
    print(f"target: 0 of >= 500 noiseless picks over 1 mm: {over} of {total[0].size} "
          f"[{'ok' if over == 0 and total[0].size >= 500 else 'MISSED'}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
