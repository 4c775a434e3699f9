"""Benchmark the localisation methods against each other (a script, not a test).

For every dataset — the simulator's ideal one, its documented default (the reference
dataset: 70 held + 35 failed grasps, seed 0), the ideal one with each violation of the
paper's model dialled up alone (to its default value; friction along the stem, off by
default, to 0.3–1 N; each real-tree effect, off by default, to ``--preset orchard``'s
value), both presets (70 + 35 picks each), and the example picks in ``examples/proxy_picks`` that can
be read — it fits every method and prints:

* fit time per pick: median and p99 of single-pick fits, and per pick in one batch (the
  median of five passes for a vectorised batch; the paper's is a loop of single fits);
  picks per second in a batch, and how many times faster than ``--method paper``'s time
  per pick that batch is (``xpaper``). The garbage collector runs before each timed
  section, so that a collection of what the script made earlier (the datasets, the other
  method's estimates) is not charged to a fit: it once showed as a 5 ms p99;
* median localisation error (cm) and orientation error (degrees) per outcome, and the
  largest localisation error;
* the share of picks whose true r_O lies inside ``radius95_cm`` of the estimate, per
  outcome (``cov``; 0.95 is honest), and whose true stem direction (probe − r_a0) lies
  inside the ``direction_radius95_deg`` cone about the estimated one (``dir``);
* how well ``quality`` separates good estimates from bad ones, as ROC AUCs (Mann–Whitney
  form, written with numpy) over all picks: bad is an error over 5 cm (what ``quality``
  rates) and over 2 cm (nan where one class is empty);

the reference and orchard rows are repeated with the windows cut at 2 and 3 N (``@2 N``)
instead of the datasets' 5 N, for the honesty of ``radius95_cm`` earlier in the pull (what
a streaming stop reads); then checks the targets of the fused method against the paper's,
all from this one run.

Run::

    python bench/bench_methods.py [MUJOCO_ORCHARD] [--out DIR] [--methods paper,fused] [--small N]

``MUJOCO_ORCHARD`` is the folder of the validation set simulated with another physics
engine (e.g. ``PATH/TO/mujoco_orchard``): its row is skipped with a note when the
path is not given or absent. It is only ever measured, never tuned on.
"""

from __future__ import annotations

import argparse
import gc
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from pedloc.api import trial_inputs, window_for
from pedloc.io import read_dataset
from pedloc.simulate import SimParams, simulate_dataset
from pedloc.simulate.params import PRESETS, preset_params
from pedloc.solvers import METHODS

from _paths import PROXY_PICKS

#: Each violation of the paper's model, as the fields that switch it on: to their defaults,
#: or, for one that the reference dataset leaves off, to the values given.
VIOLATIONS: dict[str, tuple[str, ...] | dict[str, object]] = {
    "speed ramp (inertia)": ("ramp_time_s",),
    "slackening pulls": ("min_pull_stem_cosine",),
    "k, l off nominal": ("stiffness_log_sigma", "rest_length_sigma_m"),
    "compliant branch": ("branch_stiffness_n_m",),
    "stem at surface": ("stem_at_surface",),
    "fruit off its place": ("fruit_offset_sigma_m",),
    "compliant grasp": ("grasp_stiffness_success_n_m", "grasp_stiffness_failed_n_m",
                        "grasp_rot_stiffness_success_nm_rad",
                        "grasp_rot_stiffness_failed_nm_rad"),
    "slipping grasp": ("slip_threshold_success_n", "slip_threshold_failed_n"),
    "stem friction": {"stem_friction_n": (0.3, 1.0)},
    "sensor noise": ("force_noise_n", "torque_noise_nm"),
    "bias and drift": ("force_bias_sigma_n", "torque_bias_sigma_nm", "force_drift_sigma_n_s",
                       "torque_drift_sigma_nm_s"),
    "stamp jitter, probe noise": ("stamp_jitter_sigma_s", "probe_noise_sigma_m"),
    # real-tree effects (off in the reference dataset), alone at --preset orchard's values
    "stem exit off centre line": {"stem_at_surface": True, "cavity_angle_deg": (15.0, 47.0)},
    "stem length 15-40 mm": {"stem_at_surface": True, "stem_length_m": (0.015, 0.04)},
    "end moments": {name: PRESETS["orchard"][name] for name in (
        "node_bending_nm_rad", "cavity_bending_nm_rad", "node_friction_nm",
        "cavity_friction_nm")},
    "anisotropic branch": {name: PRESETS["orchard"][name] for name in (
        "branch_stiffness_across_n_m", "branch_stiffness_along_n_m")},
    "sensor cross-talk": {"sensor_crosstalk": PRESETS["orchard"]["sensor_crosstalk"]},
    "systematic grasp offset": {"grasp_offset_m": PRESETS["orchard"]["grasp_offset_m"]},
    "stick-slip (failed grasp)": {
        "grasp_stiffness_failed_n_m": SimParams().grasp_stiffness_failed_n_m,
        "grasp_rot_stiffness_failed_nm_rad": SimParams().grasp_rot_stiffness_failed_nm_rad,
        "slip_threshold_failed_n": SimParams().slip_threshold_failed_n,
        "stick_slip_slide_m": PRESETS["orchard"]["stick_slip_slide_m"],
        "stick_slip_step_n": PRESETS["orchard"]["stick_slip_step_n"]},
}

#: Tension thresholds (N) at which the reference and orchard picks are cut again, for the
#: honesty of radius95 earlier in the pull (the datasets' own threshold is 5 N).
EARLY_THRESHOLDS_N = (2.0, 3.0)

#: Passes of a vectorised batch whose median time is reported.
BATCH_REPEATS = 5

IDEAL, DEFAULT, PROXY = "ideal", "default (reference)", "proxy_picks (examples)"
ORCHARD, MUJOCO = "preset orchard", "mujoco_orchard"
OUTCOMES = ("success", "failed")


def auc(score: np.ndarray, good: np.ndarray) -> float:
    """ROC AUC of `score` for telling good from bad (Mann–Whitney U / (n_good n_bad))."""
    score, good = np.asarray(score, float), np.asarray(good, bool)
    if good.all() or not good.any():
        return float("nan")
    a, b = score[good][:, None], score[~good][None, :]
    return float(((a > b).sum() + 0.5 * (a == b).sum()) / (a.size * b.size))


def load(root: Path, threshold_n: float | None = None
         ) -> tuple[list, list, np.ndarray, np.ndarray, int]:
    """Windows, stems, probes and outcomes of a dataset's readable, scored picks (each
    window cut where |F| reaches `threshold_n`, the dataset's own tension threshold when
    None)."""
    ds = read_dataset(root)
    config = ds.config
    if threshold_n is not None:
        config = replace(config, signal=replace(config.signal, tension_threshold=threshold_n))
    windows, stems, probes, outcomes, skipped = [], [], [], [], 0
    for trial in ds.trials:
        try:
            pick, stem = trial_inputs(ds, trial)
            window = window_for(pick, config, pull_start_s=trial.pull_start_s)
        except Exception:  # unreadable here (e.g. a recording form not supported yet)
            skipped += 1
            continue
        if trial.probe_w is None:
            continue
        windows.append(window)
        stems.append(stem)
        probes.append(trial.probe_w)
        outcomes.append(trial.outcome)
    return windows, stems, np.array(probes), np.array(outcomes), skipped


def errors(estimates: list, windows: list, probes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([e.position_w for e in estimates])
    a0 = np.array([w.fruit0_w for w in windows])
    loc = np.linalg.norm(x - probes, axis=1) * 100.0
    r1, r2 = probes - a0, x - a0
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(r1, r2), axis=1),
                                np.einsum("ij,ij->i", r1, r2)))
    return loc, ang


@dataclass
class Row:
    """One method on one dataset."""

    dataset: str
    method: str
    n: int
    single_med_s: float
    single_p99_s: float
    batch_s: float            # per pick
    loc_cm: dict[str, float]  # median per outcome
    ang_deg: dict[str, float]
    max_loc_cm: float
    over5: int
    n_over2: int
    auc5: float
    auc2: float
    skipped: int
    inside95: dict[str, float]  # share of picks within radius95_cm, per outcome
    cone95: dict[str, float]    # share of picks whose stem direction is inside its 95 % cone


def bench(name: str, root: Path, methods: list[str], threshold_n: float | None = None
          ) -> list[Row]:
    windows, stems, probes, outcomes, skipped = load(root, threshold_n)
    rows = []
    for method in methods:
        solver = METHODS[method]
        # the paper's batch is a loop of single fits (one pass); a vectorised batch is timed
        # as the median of a few passes, like the single fits' median
        times = []
        # a collection of garbage left by earlier work is not this method's pause
        gc.collect()
        for _ in range(1 if method == "paper" else BATCH_REPEATS):
            t0 = time.perf_counter()
            batch = solver.fit_batch(windows, stems)
            times.append(time.perf_counter() - t0)
        batch_s = float(np.median(times)) / max(len(windows), 1)
        if method == "paper":   # its batch is a loop of single fits: reuse their times
            single = np.array([e.runtime_s for e in batch])
        else:
            laps: list[float] = []
            gc.collect()
            for w, s in zip(windows, stems, strict=True):
                t = time.perf_counter()
                solver.fit(w, s)
                laps.append(time.perf_counter() - t)
            single = np.array(laps)
        loc, ang = errors(batch, windows, probes)
        quality = np.array([np.nan if e.quality is None else e.quality for e in batch])
        rated = np.isfinite(quality).all()
        radius = np.array([np.nan if e.radius95_cm is None else e.radius95_cm for e in batch])
        cone = np.array([np.nan if e.direction_radius95_deg is None else e.direction_radius95_deg
                         for e in batch])
        rows.append(Row(
            dataset=name, method=method, n=len(windows),
            single_med_s=float(np.median(single)), single_p99_s=float(np.percentile(single, 99)),
            batch_s=batch_s,
            loc_cm={o: float(np.median(loc[outcomes == o])) for o in ("success", "failed")
                    if (outcomes == o).any()},
            ang_deg={o: float(np.median(ang[outcomes == o])) for o in ("success", "failed")
                     if (outcomes == o).any()},
            max_loc_cm=float(loc.max()), over5=int((loc > 5).sum()), n_over2=int((loc > 2).sum()),
            auc5=auc(quality, loc <= 5.0) if rated else float("nan"),
            auc2=auc(quality, loc <= 2.0) if rated else float("nan"), skipped=skipped,
            inside95={o: float(np.mean(loc[outcomes == o] <= radius[outcomes == o]))
                      if np.isfinite(radius).all() else float("nan")
                      for o in OUTCOMES if (outcomes == o).any()},
            cone95={o: float(np.mean(ang[outcomes == o] <= cone[outcomes == o]))
                    if np.isfinite(cone).all() else float("nan")
                    for o in OUTCOMES if (outcomes == o).any()}))
    return rows


def fmt(row: Row, paper: Row | None) -> str:
    cells = []
    for outcome in ("success", "failed"):
        cells.append(f"{row.loc_cm[outcome]:6.2f} {row.ang_deg[outcome]:6.1f}"
                     if outcome in row.loc_cm else f"{'-':>6} {'-':>6}")
    speedup = paper.batch_s / row.batch_s if paper is not None else float("nan")
    return (f"{row.dataset:27s} {row.method:6s} {row.n:4d} "
            f"{row.single_med_s * 1e3:8.3f} {row.single_p99_s * 1e3:8.3f} "
            f"{row.batch_s * 1e3:8.3f} {1.0 / row.batch_s:8.0f} {speedup:6.0f}   "
            f"{cells[0]}   {cells[1]}  {row.max_loc_cm:6.2f} {row.over5:3d} "
            f"{row.inside95.get('success', np.nan):5.2f} {row.inside95.get('failed', np.nan):5.2f} "
            f"{row.cone95.get('success', np.nan):5.2f} {row.cone95.get('failed', np.nan):5.2f} "
            f"{row.auc5:5.2f} {row.auc2:5.2f}"
            + (f"  ({row.skipped} unreadable)" if row.skipped else ""))


def targets(rows: list[Row], method: str = "fused") -> list[str]:
    """The fused method's targets against the paper's, from this run."""
    by = {(r.dataset, r.method): r for r in rows}
    out = []

    def check(label: str, ok: bool | None, detail: str) -> None:
        mark = "info" if ok is None else "ok" if ok else "MISS"
        out.append(f"  [{mark}] {label}: {detail}")

    d, dp = by.get((DEFAULT, method)), by.get((DEFAULT, "paper"))
    if d is not None and dp is not None:
        check("single-pick fit, median < 1 ms", d.single_med_s < 1e-3,
              f"{d.single_med_s * 1e3:.3f} ms")
        check("single-pick fit, p99 < 5 ms", d.single_p99_s < 5e-3,
              f"{d.single_p99_s * 1e3:.3f} ms")
        check("per pick in a batch >= 80x faster than the paper's per pick",
              dp.batch_s / d.batch_s >= 80.0,
              f"{d.batch_s * 1e3:.3f} ms vs {dp.batch_s * 1e3:.2f} ms: "
              f"{dp.batch_s / d.batch_s:.0f}x")
        check("single-pick fit >= 8x faster than the paper's", dp.single_med_s / d.single_med_s
              >= 8.0, f"{d.single_med_s * 1e3:.3f} ms vs {dp.single_med_s * 1e3:.2f} ms: "
              f"{dp.single_med_s / d.single_med_s:.0f}x")
        for outcome, limit in (("success", 0.6), ("failed", 1.7)):
            check(f"default, {outcome}: median error <= {limit} cm (no regression)",
                  d.loc_cm[outcome] <= limit,
                  f"{d.loc_cm[outcome]:.2f} cm (paper {dp.loc_cm[outcome]:.2f} cm)")
            check(f"default, {outcome}: median orientation error below the paper's",
                  d.ang_deg[outcome] < dp.ang_deg[outcome],
                  f"{d.ang_deg[outcome]:.1f} deg vs {dp.ang_deg[outcome]:.1f} deg")
        check("default: quality ROC AUC (errors <= 5 cm) >= 0.8", d.auc5 >= 0.8,
              f"{d.auc5:.2f} (<= 2 cm: {d.auc2:.2f})")
    o, op = by.get((ORCHARD, method)), by.get((ORCHARD, "paper"))
    if o is not None and op is not None:
        for outcome in OUTCOMES:
            check(f"orchard preset, {outcome}: median error <= half the paper's",
                  o.loc_cm[outcome] <= 0.5 * op.loc_cm[outcome],
                  f"{o.loc_cm[outcome]:.2f} cm vs {op.loc_cm[outcome]:.2f} cm")
    v = by.get((MUJOCO, method))
    if v is not None:
        for outcome, cm, deg in (("success", 1.5, 9.0), ("failed", 2.0, 10.0)):
            check(f"mujoco_orchard, {outcome}: <= {cm} cm / {deg:g} deg",
                  v.loc_cm[outcome] <= cm and v.ang_deg[outcome] <= deg,
                  f"{v.loc_cm[outcome]:.2f} cm / {v.ang_deg[outcome]:.1f} deg")
            check(f"mujoco_orchard, {outcome}: radius95 covers >= 90 %",
                  v.inside95[outcome] >= 0.9, f"{100 * v.inside95[outcome]:.0f} %")
        check("mujoco_orchard: quality ROC AUC at 2 cm >= 0.8", v.auc2 >= 0.8,
              f"{v.auc2:.2f} (5 cm: {v.auc5:.2f})")
    for name in (DEFAULT, ORCHARD):
        for threshold in EARLY_THRESHOLDS_N:
            e = by.get((f"{name} @{threshold:g} N", method))
            if e is not None:
                check(f"{name} cut at {threshold:g} N: radius95 covers >= 90 % per outcome",
                      min(e.inside95.values()) >= 0.9,
                      ", ".join(f"{o} {100 * c:.0f} %" for o, c in e.inside95.items()))
    i = by.get((IDEAL, method))
    if i is not None:
        check("< 1 mm on every ideal pick", i.max_loc_cm < 0.1, f"max {i.max_loc_cm * 10:.4f} mm")
    p, pp = by.get((PROXY, method)), by.get((PROXY, "paper"))
    if p is not None and pp is not None:
        for outcome in ("success", "failed"):
            if outcome in p.loc_cm:
                check(f"proxy_picks, {outcome}: median error below the paper's",
                      p.loc_cm[outcome] < pp.loc_cm[outcome],
                      f"{p.loc_cm[outcome]:.2f} cm vs {pp.loc_cm[outcome]:.2f} cm")
        check("proxy_picks: quality ROC AUC (5 cm; 2 cm)", None,
              f"{p.auc5:.2f}; {p.auc2:.2f} ({p.over5} of {p.n} picks over 5 cm, "
              f"{p.n_over2} over 2 cm; nan: one class empty)")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mujoco", nargs="?", type=Path,
                        help="the mujoco_orchard validation set's folder (measured only)")
    parser.add_argument("--out", type=Path, help="where to write the simulated datasets")
    parser.add_argument("--methods", default="paper,fused")
    parser.add_argument("--small", type=int, default=40,
                        help="held grasps per single-violation dataset (half as many failed)")
    args = parser.parse_args(argv)
    print("$ " + " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv]))
    methods = [m for m in args.methods.split(",") if m]
    out = args.out or Path(tempfile.mkdtemp(prefix="pedloc-bench-"))
    ideal = SimParams().idealised()
    default = SimParams()
    datasets: list[tuple[str, Path, float | None]] = []

    def make(name: str, folder: str, **kwargs) -> None:
        path = out / folder
        simulate_dataset(path, progress=False, overwrite=True, **kwargs)
        datasets.append((name, path, None))

    make(IDEAL, "ideal", ideal=True)
    make(DEFAULT, "default")
    names = {f.name for f in fields(SimParams)}
    for label, switch in VIOLATIONS.items():
        assert set(switch) <= names, switch
        values = switch if isinstance(switch, dict) else {f: getattr(default, f) for f in switch}
        params = replace(ideal, **values)
        make(f"+ {label}", f"violation_{len(datasets):02d}", params=params,
             n_success=args.small, n_failed=args.small // 2)
    for preset in ("orchard", "paper_proxy"):
        make(f"preset {preset}", f"preset_{preset}", params=preset_params(preset))
    # the same picks cut earlier in the pull (as a streaming stop would): is radius95 honest
    # at lower tension too?
    for name, folder in ((DEFAULT, "default"), (ORCHARD, "preset_orchard")):
        for early_n in EARLY_THRESHOLDS_N:
            datasets.append((f"{name} @{early_n:g} N", out / folder, early_n))
    datasets.append((PROXY, PROXY_PICKS, None))
    if args.mujoco is not None and (args.mujoco / "trials.csv").is_file():
        datasets.append((MUJOCO, args.mujoco, None))
    else:
        print(f"note: no {MUJOCO} row ({'no path given' if args.mujoco is None else args.mujoco} "
              "holds no trials.csv)")

    header = (f"{'dataset':27s} {'method':6s} {'n':>4s} {'1-med ms':>8s} {'1-p99 ms':>8s} "
              f"{'batch ms':>8s} {'picks/s':>8s} {'xpaper':>6s}   "
              f"{'success: cm   deg':>17s}   {'failed: cm    deg':>17s}  {'max cm':>6s} "
              f"{'>5':>3s} {'cov-s':>5s} {'cov-f':>5s} {'dir-s':>5s} {'dir-f':>5s} {'AUC5':>5s} "
              f"{'AUC2':>5s}")
    print(f"datasets in {out}")
    print(header)
    print("-" * len(header))
    rows: list[Row] = []
    for name, path, threshold in datasets:
        found = bench(name, path, methods, threshold)
        paper = next((r for r in found if r.method == "paper"), None)
        for row in found:
            print(fmt(row, paper), flush=True)
        rows.extend(found)
    print("columns: single-pick fit time (median, p99), per pick in one batch, picks/s in a "
          "batch, the paper's time per pick over that; median localisation (cm) and "
          "orientation (deg) error per outcome; the largest localisation error; picks over "
          "5 cm; share of held (cov-s) and failed (cov-f) picks within radius95_cm, and whose "
          "stem direction lies within direction_radius95_deg (dir-s, dir-f); ROC AUC "
          "of quality over all picks for error <= 5 cm and <= 2 cm (Mann-Whitney)")
    if "paper" in methods and "fused" in methods:
        print("targets (fused against paper, this run):")
        for line in targets(rows):
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
