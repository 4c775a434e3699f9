"""Peak memory of pedloc's stages (a script, not a test).

For the default simulated dataset (70 held + 35 failed grasps, seed 0), prints the peak
Python heap (``tracemalloc``: numpy's buffers included) of: simulating it, reading and
windowing every pick, and fitting all windows in one batch with each method — total and
per pick.

Run::

    python bench/bench_memory.py [--success N] [--failed M]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
import tracemalloc
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from pedloc.api import trial_inputs, window_for
from pedloc.io import read_dataset
from pedloc.simulate import simulate_dataset
from pedloc.solvers import METHODS


def peak_mib(fn: Callable[[], Any]) -> tuple[Any, float]:
    """Run `fn` and return its result and the peak traced heap during it, MiB."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return out, peak / 2**20


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--success", type=int, default=70)
    parser.add_argument("--failed", type=int, default=35)
    args = parser.parse_args(argv)
    print("$ python bench/bench_memory.py " + shlex.join(sys.argv[1:] if argv is None else argv))
    n = args.success + args.failed
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        _, mib = peak_mib(lambda: simulate_dataset(root, n_success=args.success,
                                                   n_failed=args.failed, seed=0, progress=False))
        rows.append(("simulate + write", mib))
        ds = read_dataset(root)

        def read_all() -> tuple[list[Any], list[Any]]:
            windows, stems = [], []
            for trial in ds.trials:
                pick, stem = trial_inputs(ds, trial)
                windows.append(window_for(pick, ds.config, pull_start_s=trial.pull_start_s))
                stems.append(stem)
            return windows, stems

        # one pick read and windowed before tracing: the readers import pyarrow (and the
        # window its modules) on first use, tens of MiB of module objects that are not the
        # picks' memory
        warm_pick, _ = trial_inputs(ds, ds.trials[0])
        window_for(warm_pick, ds.config, pull_start_s=ds.trials[0].pull_start_s)
        del warm_pick
        (windows, stems), mib = peak_mib(read_all)
        rows.append(("read + window", mib))
        for name, method in METHODS.items():
            _, mib = peak_mib(partial(method.fit_batch, windows, stems))
            rows.append((f"fit_batch, {name}", mib))
    print(f"{n} picks, {sum(w.n_samples for w in windows)} window samples")
    print(f"{'stage':<22} {'peak MiB':>9} {'KiB/pick':>9}")
    for stage, mib in rows:
        print(f"{stage:<22} {mib:9.1f} {mib * 1024 / n:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
