"""Benchmark the streaming localiser (a script, not a test).

For the reference dataset (``pedloc simulate`` defaults, seed 0: 70 held + 35 failed
grasps, simulated here twice, as pose CSV and as joint CSV), the ``orchard`` preset
(``pedloc simulate --preset orchard``, seed 0: every real-tree effect of PHYSICS.md) and
any dataset given as a path (e.g. ``PATH/TO/mujoco_orchard``; skipped with a note
when absent), every pick
is pushed sample by sample through :class:`pedloc.StreamingLocalizer` (fused method, 20 Hz
running estimates) and this one run prints:

* per-sample cost (CPU time of the pushing thread, each push timed at its least over
  three passes of the pick, as the machine is shared): the median and p99 of single
  pushes, and the amortised cost (all the
  pushes' time up to the final estimate, running estimates included, over the samples
  pushed), each the median over picks, for pose pushes and joint pushes;
* the final latency (the push of the sample that crosses the threshold, fit included;
  for pose pushes, and for joint pushes on the reference picks) against one batch fit of
  the same window (``method.fit`` on it, timed in the same run, the least of three),
  and the largest distance between the streamed final and the batch estimate;
* per ``--stop-radius-cm`` R in 1, 2, 3 (and 4, 6, where the method's radius gets below R
  before 5 N): how many picks stopped early, the median stop time (from the pull's start
  to the stopping sample; the time to the threshold for picks that did not stop) against
  the median time to 5 N, the held median error against the fused and the paper method's
  at 5 N on the same picks, the coverage of r_O by the radius at the stop (the stop
  rule's, :mod:`pedloc.stream.stop`), and, for comparison, by the radius of the first
  running estimate below R (the naive rule, whose data-chosen stop is optimistic);

* the still phase: the pushes before the pull's start is found (the looks for it at
  50 Hz among them), on the first reference pick as recorded and with 20 s more of
  still hand before it: the cost of a look must not grow with the still phase;
* the next pick's setup: building a new localiser against ``reset()`` on one that has
  localised a pick (a node that keeps one localiser for its picks);

then checks the targets. Errors are against the simulator's true r_O (``truth.csv``)
where there is one, else against the probe.

Run::

    python bench/bench_stream.py [DATASET ...] [--small N]
"""

from __future__ import annotations

import argparse
import csv
import gc
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import pedloc
from pedloc.simulate import simulate_dataset
from pedloc.simulate.params import preset_params
from pedloc.stream import StreamEvent, StreamingLocalizer, push_pick

RADII_CM = (1.0, 2.0, 3.0, 4.0, 6.0)
#: Timed passes per pick (each push and fit timed at its least).
REPEATS = 3
#: The CPU time of this thread: time lost to other processes on a shared machine (a fit
#: preempted mid-way takes tens of milliseconds of wall-clock time) is not counted.
CLOCK = time.thread_time


@dataclass
class PickRun:
    """One pick pushed through the localiser."""

    name: str
    outcome: str
    push_s: np.ndarray            # each push's time up to the final, s
    final_latency_s: float
    fit_s: float                  # one batch fit of the same window
    batch_gap_m: float            # |streamed final - batch estimate|
    pull_start_s: float
    threshold_s: float
    error_cm: float               # of the final at 5 N
    paper_error_cm: float


def truth_points(root: Path, dataset: pedloc.Dataset) -> dict[str, np.ndarray]:
    """r_O per trial: the simulator's truth where written, else the probe."""
    out = {t.name: t.probe_w for t in dataset.trials if t.probe_w is not None}
    path = root / "truth.csv"
    if path.exists():
        with path.open() as fh:
            for row in csv.DictReader(fh):
                for cols in (("r_o_w_x", "r_o_w_y", "r_o_w_z"), ("exact_x", "exact_y", "exact_z")):
                    if all(row.get(c) for c in cols):
                        out[row["trial"]] = np.array([float(row[c]) for c in cols])
    return out


def _rows(pick: pedloc.Pick, sign: int) -> list[tuple]:
    from pedloc.frames import matrix_to_quat

    quat = matrix_to_quat(pick.sensor2world_rot)
    return list(zip(pick.stamp_s.tolist(), (pick.force_s * sign).tolist(),
                    (pick.torque_s * sign).tolist(), pick.sensor2world_pos.tolist(),
                    quat.tolist(), strict=True))


def _joint_rows(path: Path) -> list[tuple]:
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return list(zip(data[:, 0].tolist(), data[:, 1:4].tolist(), data[:, 4:7].tolist(),
                    data[:, 7:13].tolist(), strict=True))


def _push_all(loc: StreamingLocalizer, rows: list[tuple], joints: bool
              ) -> tuple[np.ndarray, list[StreamEvent]]:
    push = loc.push_joints if joints else loc.push
    times: list[float] = []
    events: list[StreamEvent] = []
    clock = CLOCK
    for row in rows:
        t0 = clock()
        ev = push(*row)
        times.append(clock() - t0)
        events.extend(ev)
        if loc.state == "done":
            break
    events.extend(loc.finish())
    return np.array(times), events


def _timed(cfg: pedloc.Config, rows: list[tuple], *, joints: bool
           ) -> tuple[StreamingLocalizer, np.ndarray, list]:
    """Push a pick REPEATS times; each push's time is its least over the repeats.

    The machine is shared: a fit that loses its time slice to another process takes
    tens of milliseconds instead of one, and the least of a few repeats (as ``timeit``
    advises) measures the code rather than the neighbours.
    """
    best: np.ndarray | None = None
    loc = StreamingLocalizer(cfg)
    events: list = []
    for _ in range(REPEATS):
        gc.collect()
        loc = StreamingLocalizer(cfg)
        times, events = _push_all(loc, rows, joints=joints)
        best = times if best is None else np.minimum(best, times)
    assert best is not None
    return loc, best, events


def still_phase(root: Path, extra_s: float = 20.0) -> None:
    """Push costs before the pull's start, with and without `extra_s` more still hand."""
    ds = pedloc.read_dataset(root)
    cfg = ds.config
    pick = pedloc.read_pick(ds.pick_path(ds.trials[0]), cfg)
    rows = _rows(pick, cfg.signal.force_sign)
    dt = float(np.median(np.diff(pick.stamp_s)))
    k = round(extra_s / dt)
    still = [rows[i % 50] for i in range(k)]                 # the first 0.1 s, repeated
    longer = [(i * dt, *r[1:]) for i, r in enumerate(still)] + \
             [(r[0] + k * dt, *r[1:]) for r in rows]
    print("\n| still phase (µs per push, least of 3 passes) | pushes | median | p99 | max |")
    print("|---|---|---|---|---|")
    for name, stream in (("as recorded", rows), (f"+{extra_s:g} s of still hand", longer)):
        best: np.ndarray | None = None
        for _ in range(REPEATS):
            loc = StreamingLocalizer(cfg)
            times = []
            for row in stream:
                t0 = CLOCK()
                loc.push(*row)
                times.append(CLOCK() - t0)
                if loc.pull_start_index is not None:
                    break
            a = np.array(times[:-1])          # the pushes before the one that found it
            best = a if best is None else np.minimum(best, a)
        assert best is not None
        print(f"| {name} | {best.size} | {_us(np.median(best))} | {_us(np.percentile(best, 99))} "
              f"| {_us(best.max())} |")


def next_pick(root: Path) -> None:
    """Ready for the next pick after one: a new localiser in place of the used one (whose
    buffers and estimates are let go), against reset() of the used one, per method."""
    ds = pedloc.read_dataset(root)
    cfg = ds.config
    pick = pedloc.read_pick(ds.pick_path(ds.trials[0]), cfg)
    print("\n| next pick's setup (µs, least of 5) | new localiser | reset() |\n|---|---|---|")
    for method in ("fused", "paper"):
        new, reset = [], []
        loc = StreamingLocalizer(cfg, method)
        for _ in range(5):
            push_pick(loc, pick)
            t0 = CLOCK()
            loc = StreamingLocalizer(cfg, method)
            new.append(CLOCK() - t0)
            push_pick(loc, pick)
            t0 = CLOCK()
            loc.reset()
            reset.append(CLOCK() - t0)
        print(f"| {method} | {_us(min(new))} | {_us(min(reset))} |")


def run_dataset(root: Path, small: int | None, joint_root: Path | None) -> dict:
    ds = pedloc.read_dataset(root)
    cfg = ds.config
    truth = truth_points(root, ds)
    trials = ds.trials[:small] if small else ds.trials
    runs: list[PickRun] = []
    joint_costs: list[tuple[float, float, float, float]] = []
    stops: dict[float, list[tuple[float, float, bool, bool, bool, bool]]] = {
        r: [] for r in RADII_CM}
    paper = pedloc.get_method("paper")
    sign = cfg.signal.force_sign
    for trial in trials:
        try:
            pick = pedloc.read_pick(ds.pick_path(trial), cfg)
            batch = pedloc.localize(pick, cfg)
        except pedloc.PedlocError:
            continue
        r_o = truth.get(trial.name)
        if r_o is None:
            continue
        rows = _rows(pick, sign)
        loc, times, events = _timed(cfg, rows, joints=False)
        if loc.final is None:
            continue
        w = loc.final.window
        fits = []
        for _ in range(REPEATS):       # one fit of the same window, the least of the repeats
            t0 = CLOCK()
            pedloc.get_method("fused").fit(w, loc.stem)
            fits.append(CLOCK() - t0)
        fit_s = float(np.min(fits))
        paper_est = paper.fit(batch.window, loc.stem)
        runs.append(PickRun(
            name=trial.name, outcome=trial.outcome, push_s=times,
            final_latency_s=float(times[-1]), fit_s=fit_s,
            batch_gap_m=float(np.linalg.norm(loc.final.position_w - batch.position_w)),
            pull_start_s=w.start_s, threshold_s=w.end_s,
            error_cm=float(np.linalg.norm(loc.final.position_w - r_o) * 100),
            paper_error_cm=float(np.linalg.norm(paper_est.position_w - r_o) * 100)))
        if joint_root is not None:
            jpath = joint_root / trial.file
            _, jt, _ = _timed(cfg, _joint_rows(jpath), joints=True)
            joint_costs.append((float(np.median(jt)), float(np.percentile(jt, 99)),
                                float(jt.sum() / jt.size), float(jt[-1])))
        for radius in RADII_CM:
            sloc = StreamingLocalizer(cfg, stop_radius_cm=radius)
            _, sev = _push_all(sloc, rows, joints=False)
            est = sloc.final
            assert est is not None
            err = float(np.linalg.norm(est.position_w - r_o) * 100)
            stop_s = est.window.end_s - est.window.start_s
            covered = est.radius95_cm is not None and err <= est.radius95_cm
            stops[radius].append((stop_s, err, covered, sloc.stopped,
                                  _first_below_covers(events, radius, r_o),
                                  trial.outcome == "success"))
    return {"runs": runs, "joints": joint_costs, "stops": stops}


def _first_below_covers(events: list, radius_cm: float, r_o: np.ndarray) -> bool:
    """Whether r_O lies within the radius of the estimate the naive rule would stop on:
    the first running estimate (at |F| >= 1 N) whose radius is below R, else the final."""
    for e in events:
        est = e.estimate
        if e.kind == "threshold" or (
                e.kind == "estimate" and e.force_n >= 1.0 and est.radius95_cm is not None
                and est.radius95_cm < radius_cm):
            return bool(np.linalg.norm(est.position_w - r_o) * 100 <= est.radius95_cm)
    return False


def _us(x: float) -> str:
    return f"{x * 1e6:8.1f}"


def report(name: str, res: dict) -> list[tuple[str, bool, str]]:
    runs: list[PickRun] = res["runs"]
    if not runs:
        print(f"{name}: no localisable picks")
        return []
    med = [float(np.median(r.push_s)) for r in runs]
    p99 = [float(np.percentile(r.push_s, 99)) for r in runs]
    amort = [float(r.push_s.sum() / r.push_s.size) for r in runs]
    fit = float(np.median([r.fit_s for r in runs]))
    latency = float(np.median([r.final_latency_s for r in runs]))
    gap_mm = max(r.batch_gap_m for r in runs) * 1000
    print(f"\n## {name}: {len(runs)} picks\n")
    print("| per sample (µs, median over picks) | push median | push p99 | amortised |")
    print("|---|---|---|---|")
    print(f"| pose pushes | {_us(np.median(med))} | {_us(np.median(p99))} | {_us(np.median(amort))} |")
    joint_amort = None
    if res["joints"]:
        j = np.array(res["joints"])
        joint_amort = float(np.median(j[:, 2]))
        print(f"| joint pushes | {_us(np.median(j[:, 0]))} | {_us(np.median(j[:, 1]))} | "
              f"{_us(joint_amort)} |")
    print(f"\none fit of the final window {fit * 1e3:.3f} ms (median); final latency "
          f"{latency * 1e3:.3f} ms (median); streamed final vs batch: at most {gap_mm:.2e} mm\n")
    joint_latency = None
    if res["joints"]:
        joint_latency = float(np.median(np.array(res["joints"])[:, 3]))
        print(f"joint pushes: final latency {joint_latency * 1e3:.3f} ms (median)\n")
    t5 = np.array([r.threshold_s - r.pull_start_s for r in runs])
    held5 = np.array([r.outcome == "success" for r in runs])
    fused5 = np.array([r.error_cm for r in runs])
    paper5 = np.array([r.paper_error_cm for r in runs])
    paper_held = float(np.median(paper5[held5]))
    print("| stop | stopped early | median stop time (s) | x time to 5 N | median error, held "
          "(cm) | median error, all (cm) | coverage at stop | coverage, first radius below R |")
    print("|---|---|---|---|---|---|---|---|")
    for label, errs in (("fused", fused5), ("paper", paper5)):
        print(f"| {label} at 5 N | - | {np.median(t5):.3f} | 1.00 | "
              f"{np.median(errs[held5]):.2f} | {np.median(errs):.2f} | - | - |")
    checks = [
        ("amortised pose push <= 1/20 fit", float(np.median(amort)) <= fit / 20,
         f"{np.median(amort) * 1e6:.1f} µs vs {fit / 20 * 1e6:.1f} µs"),
        ("final latency <= one fit", latency <= fit, f"{latency * 1e3:.3f} vs {fit * 1e3:.3f} ms"),
        ("final within 0.1 mm of batch", gap_mm <= 0.1, f"{gap_mm:.2e} mm"),
    ]
    if joint_amort is not None:
        checks.append(("joint pushes <= 2x pose pushes", joint_amort <= 2 * float(np.median(amort)),
                       f"{joint_amort * 1e6:.1f} vs {np.median(amort) * 1e6:.1f} µs amortised"))
    if joint_latency is not None:
        checks.append(("joint final latency <= one fit", joint_latency <= fit,
                       f"{joint_latency * 1e3:.3f} vs {fit * 1e3:.3f} ms"))
    for radius, rows in res["stops"].items():
        a = np.array(rows, dtype=float)
        ratio = float(np.median(a[:, 0]) / np.median(t5))
        cov = float(a[:, 2].mean())
        err = float(np.median(a[a[:, 5] > 0, 1]))
        print(f"| R = {radius:g} cm | {a[:, 3].mean():.0%} | {np.median(a[:, 0]):.3f} | {ratio:.2f} "
              f"| {err:.2f} | {np.median(a[:, 1]):.2f} | {cov:.1%} | {a[:, 4].mean():.1%} |")
        if radius == 2.0:
            checks += [
                ("R=2: stop time <= 0.55x time to 5 N", ratio <= 0.55, f"{ratio:.2f}x"),
                ("R=2: held error <= paper's at 5 N", err <= paper_held,
                 f"{err:.2f} vs {paper_held:.2f} cm"),
                ("R=2: coverage at stop >= 90 %", cov >= 0.9, f"{cov:.1%}"),
            ]
    return checks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="*", type=Path, help="further datasets (paths)")
    parser.add_argument("--small", type=int, help="only the first N picks of each dataset")
    args = parser.parse_args(argv)
    all_checks: list[tuple[str, str, bool, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        ref = Path(tmp) / "reference"
        ref_j = Path(tmp) / "reference_joints"
        simulate_dataset(ref, seed=0, progress=False)
        simulate_dataset(ref_j, seed=0, progress=False, formats=("joint-csv",))
        orchard = Path(tmp) / "orchard"
        simulate_dataset(orchard, seed=0, progress=False, params=preset_params("orchard"))
        sets: list[tuple[str, Path, Path | None]] = [("reference (simulate, seed 0)", ref, ref_j),
                                                     ("orchard preset (seed 0)", orchard, None)]
        for path in args.datasets:
            if not (path / "dataset.toml").exists():
                print(f"note: {path}: not found, skipped")
                continue
            sets.append((str(path), path, None))
        still_phase(ref)
        next_pick(ref)
        for name, root, joints in sets:
            res = run_dataset(root, args.small, joints)
            all_checks += [(name, *c) for c in report(name, res)]
    print("\n| dataset | target | met | measured |\n|---|---|---|---|")
    for name, what, ok, measured in all_checks:
        print(f"| {name} | {what} | {'yes' if ok else 'NO'} | {measured} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
