"""Compare two source trees' fused (or paper) estimates and fit times (a script, not a test).

``dump`` runs ``localize_many`` over each dataset with the tree on ``PYTHONPATH`` and
saves positions, covariances, quality and radius95 to one ``.npz``; ``diff`` prints the
largest difference between two such files; ``time`` fits the bench datasets with each
tree in its own subprocess, back to back (batch per pick and single-pick median).

Run::

    pedloc simulate --out /tmp/ref && pedloc simulate --out /tmp/ideal --ideal
    PYTHONPATH=OLD/src python bench/compare_commits.py dump OUT_OLD.npz DATASET...
    PYTHONPATH=NEW/src python bench/compare_commits.py dump OUT_NEW.npz DATASET...
    python bench/compare_commits.py diff OUT_OLD.npz OUT_NEW.npz
    python bench/compare_commits.py time OLD/src NEW/src DATASET... [--rounds 3]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FIELDS = ("position_w", "position_s0", "covariance_w", "quality", "radius95_cm")


def load(root: str) -> tuple[list, list]:
    """Windows and stems of a dataset's readable picks."""
    from pedloc.api import trial_inputs, window_for
    from pedloc.io import read_dataset

    ds = read_dataset(Path(root))
    windows, stems = [], []
    for trial in ds.trials:
        try:
            pick, stem = trial_inputs(ds, trial)
            windows.append(window_for(pick, ds.config, pull_start_s=trial.pull_start_s))
        except Exception:  # a recording this tree cannot read: skipped by both trees
            continue
        stems.append(stem)
    return windows, stems


def dump(out: str, roots: list[str], method: str) -> None:
    import pedloc

    arrays: dict[str, np.ndarray] = {}
    for k, root in enumerate(roots):
        windows, stems = load(root)
        ests = pedloc.localize_many(windows, stems, method=method)
        singles = [pedloc.solvers.get_method(method).fit(w, s) for w, s in zip(windows, stems, strict=True)]
        for tag, group in (("batch", ests), ("single", singles)):
            for name in FIELDS:
                arrays[f"{k}/{tag}/{name}"] = np.array(
                    [np.nan if getattr(e, name) is None else getattr(e, name) for e in group],
                    dtype=float)
    # (numpy's stub reads any key of a dict as maybe its allow_pickle flag)
    np.savez(out, **arrays)  # type: ignore[arg-type]
    print(f"{out}: {len(roots)} datasets from {pedloc.__file__}")


def diff(a: str, b: str) -> None:
    old, new = np.load(a), np.load(b)
    assert sorted(old.files) == sorted(new.files), "different datasets"
    print(f"{'dataset/path/field':40s} {'max |diff|':>12s}")
    for key in sorted(old.files):
        d = np.nanmax(np.abs(old[key] - new[key])) if old[key].size else 0.0
        print(f"{key:40s} {d:12.3e}")


def _time_child(roots: list[str], method: str, repeats: int) -> dict[str, float]:
    """Per pick in a batch (the fastest of `repeats` passes) and the median over the picks
    of each one's fastest single fit: on a shared machine the fastest run is the one the
    scheduler left alone."""
    from pedloc.solvers import get_method

    solver = get_method(method)
    out = {}
    for root in roots:
        windows, stems = load(root)
        solver.fit_batch(windows, stems)          # warm the caches
        gc.collect()
        gc.disable()
        batch = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            solver.fit_batch(windows, stems)
            batch.append((time.perf_counter() - t0) / len(windows))
        single = []
        for w, s in zip(windows, stems, strict=True):
            times = []
            for _ in range(max(repeats // 2, 3)):
                t0 = time.perf_counter()
                solver.fit(w, s)
                times.append(time.perf_counter() - t0)
            single.append(min(times))
        gc.enable()
        out[f"{Path(root).name} batch ms/pick"] = 1e3 * min(batch)
        out[f"{Path(root).name} single ms"] = 1e3 * float(np.median(single))
    return out


def timing(trees: list[str], roots: list[str], method: str, rounds: int, repeats: int) -> None:
    results: dict[str, list[dict[str, float]]] = {t: [] for t in trees}
    for _ in range(rounds):
        for tree in trees:   # back to back, alternating, each tree in its own process
            env = {**os.environ, "PYTHONPATH": tree}
            proc = subprocess.run(
                [sys.executable, __file__, "_child", method, str(repeats), *roots],
                env=env, check=True, capture_output=True, text=True)
            results[tree].append(json.loads(proc.stdout.strip().splitlines()[-1]))
    keys = list(results[trees[0]][0])
    print(f"{'median of ' + str(rounds) + ' rounds':32s}" + "".join(f"{t[-28:]:>30s}"
                                                                       for t in trees) + "   ratio")
    for key in keys:
        meds = [float(np.median([r[key] for r in results[t]])) for t in trees]
        print(f"{key:32s}" + "".join(f"{v:30.4f}" for v in meds) + f"   {meds[-1] / meds[0]:.3f}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_child":
        print(json.dumps(_time_child(argv[3:], argv[1], int(argv[2]))))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_dump = sub.add_parser("dump")
    p_dump.add_argument("out")
    p_dump.add_argument("roots", nargs="+")
    p_dump.add_argument("--method", default="fused")
    p_diff = sub.add_parser("diff")
    p_diff.add_argument("a")
    p_diff.add_argument("b")
    p_time = sub.add_parser("time")
    p_time.add_argument("trees", nargs=2)
    p_time.add_argument("roots", nargs="+")
    p_time.add_argument("--method", default="fused")
    p_time.add_argument("--rounds", type=int, default=3)
    p_time.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    if args.cmd == "dump":
        dump(args.out, args.roots, args.method)
    elif args.cmd == "diff":
        diff(args.a, args.b)
    else:
        timing(args.trees, args.roots, args.method, args.rounds, args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
