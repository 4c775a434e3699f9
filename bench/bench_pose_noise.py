"""Benchmark how white pose noise moves the estimates (a script, not a test).

Encoders and motion capture never give the pose exactly. For each dataset this adds white
noise to every recorded pose — σ per axis on the position, a rotation of σ per axis on the
orientation — and compares each method's estimate with the one from the noiseless
recording of the same pick. It prints, per dataset, noise level and method:

* picks lost: localised on the noiseless recording, but not on the noisy one (no window,
  or no finite estimate);
* the median and 90th percentile of the shift |r_O(noisy) − r_O(noiseless)|, mm, over the
  picks localised on both.

The reference dataset (``pedloc simulate`` defaults, seed 0: 70 + 35 picks) is simulated
twice, with ``--pose-noise-m`` / ``--orientation-noise-rad`` off and on (the noise comes
from a stream of its own, so everything else about the picks is the same). A folder of
pick CSVs given as ``--validation DIR`` (e.g. ``mujoco_orchard``) gets the same noise added
as it is read; without it, or when the folder is absent, its rows are skipped with a note.
The target: at σ = 50 µm and 1e-4 rad, no pick lost and the ``fused`` shift at most 2 mm
median, 5 mm at the 90th percentile.

Run::

    python bench/bench_pose_noise.py [--validation DIR] [--methods fused,paper]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from pedloc.api import trial_inputs, window_for
from pedloc.errors import PedlocError
from pedloc.frames import skew
from pedloc.io import read_dataset
from pedloc.pick import Pick
from pedloc.simulate import SimParams, simulate_dataset
from pedloc.solvers import METHODS

#: (position σ, m; orientation σ, rad), each row of the table.
LEVELS: tuple[tuple[float, float], ...] = ((1e-6, 0.0), (1e-5, 0.0), (5e-5, 1e-4))

#: The target at the last level, for the fused method: median and p90 shift, mm.
TARGET_MEDIAN_MM, TARGET_P90_MM = 2.0, 5.0


def noisy(pick: Pick, sigma_m: float, sigma_rad: float, rng: np.random.Generator) -> Pick:
    """`pick` with white noise added to its recorded poses (as ``pedloc simulate`` does)."""
    n = pick.stamp_s.shape[0]
    pos = pick.sensor2world_pos + sigma_m * rng.standard_normal((n, 3))
    vec = sigma_rad * rng.standard_normal((n, 3))
    angle = np.linalg.norm(vec, axis=1)[:, None, None]
    k = skew(vec / np.maximum(angle[:, :, 0], 1e-300))
    turn = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return replace(pick, sensor2world_pos=pos, sensor2world_rot=turn @ pick.sensor2world_rot)


def fit_all(root: Path, methods: list[str], level: tuple[float, float] | None = None,
            seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """Estimates (trial -> r_O, NaN when lost) per method, noise added on reading if asked."""
    ds = read_dataset(root)
    rng = np.random.default_rng(seed)
    names, windows, stems = [], [], []
    lost = []
    for trial in ds.trials:
        pick, stem = trial_inputs(ds, trial)
        if level is not None:
            pick = noisy(pick, level[0], level[1], rng)
        try:
            windows.append(window_for(pick, ds.config, pull_start_s=trial.pull_start_s))
        except PedlocError:
            lost.append(trial.name)
            continue
        names.append(trial.name)
        stems.append(stem)
    out: dict[str, dict[str, np.ndarray]] = {}
    for method in methods:
        est = METHODS[method].fit_batch(windows, stems)
        got = {name: np.asarray(e.position_w, dtype=float) for name, e in zip(names, est,
                                                                            strict=True)}
        got.update({name: np.full(3, np.nan) for name in lost})
        out[method] = got
    return out


def compare(clean: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> tuple[int, int,
                                                                                 float, float]:
    """(picks lost, picks compared, median shift mm, p90 shift mm)."""
    ok = [t for t, x in clean.items() if np.isfinite(x).all()]
    shifts = np.array([np.linalg.norm(other[t] - clean[t]) * 1e3 for t in ok])
    lost = int((~np.isfinite(shifts)).sum())
    kept = shifts[np.isfinite(shifts)]
    if not kept.size:
        return lost, len(ok), float("nan"), float("nan")
    return lost, len(ok), float(np.median(kept)), float(np.percentile(kept, 90))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--validation", type=Path, default=None, metavar="DIR",
                        help="a dataset of pick CSVs to add the same noise to (report only)")
    parser.add_argument("--methods", default="fused,paper")
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    rows = []
    misses = []
    with tempfile.TemporaryDirectory(prefix="pedloc-bench-pose-noise-") as tmp:
        ref = Path(tmp) / "clean"
        simulate_dataset(ref, progress=False)
        clean = fit_all(ref, methods)
        for i, (s_m, s_rad) in enumerate(LEVELS):
            root = Path(tmp) / f"noisy{i}"
            simulate_dataset(root, progress=False,
                             params=SimParams(pose_noise_m=s_m, orientation_noise_rad=s_rad))
            got = fit_all(root, methods)
            rows += [("reference", s_m, s_rad, m, *compare(clean[m], got[m])) for m in methods]
    note = ""
    if args.validation is not None and (args.validation / "trials.csv").is_file():
        clean = fit_all(args.validation, methods)
        for i, level in enumerate(LEVELS):
            got = fit_all(args.validation, methods, level, seed=i + 1)
            rows += [(args.validation.name, *level, m, *compare(clean[m], got[m]))
                     for m in methods]
    elif args.validation is not None:
        note = f"(validation rows skipped: {args.validation} holds no trials.csv)"
    else:
        note = "(validation rows skipped: no --validation DIR given)"
    print(f"{'dataset':18s} {'pos σ µm':>8s} {'rot σ rad':>9s} {'method':6s} "
          f"{'lost':>9s} {'median mm':>9s} {'p90 mm':>8s}")
    for name, s_m, s_rad, method, lost, n, med, p90 in rows:
        print(f"{name:18s} {s_m * 1e6:8.3g} {s_rad:9.2g} {method:6s} {lost:4d}/{n:<4d} "
              f"{med:9.3f} {p90:8.3f}")
        if method == "fused" and (s_m, s_rad) == LEVELS[-1] and (
                lost or not (med <= TARGET_MEDIAN_MM and p90 <= TARGET_P90_MM)):
            misses.append(name)
    if note:
        print(note)
    last = LEVELS[-1]
    print(f"target at {last[0] * 1e6:g} µm, {last[1]:g} rad (fused): no pick lost, median "
          f"<= {TARGET_MEDIAN_MM:g} mm, p90 <= {TARGET_P90_MM:g} mm: "
          + ("MISS on " + ", ".join(misses) if misses else "met"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
