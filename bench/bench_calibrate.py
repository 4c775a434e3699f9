"""Benchmark ``pedloc calibrate`` and ``evaluate --cv`` (a script, not a test).

For each dataset it prints Table I's medians (localization error, cm; orientation error,
degrees) per outcome for the default method uncalibrated and 5-fold cross-validated
(each pick localised under a calibration of the other folds' probed picks only), the
learning curve's held median at 10 and 20 labelled picks, and the calibration's time on
all probed picks as a multiple of one batch fit of the same picks. On simulated datasets
it also prints what the calibration recovered against what was drawn: the systematic
grasp offset (``fruit_in_sensor``'s error) and the part of the sensor's cross-talk the
calibration estimates (the force-to-torque block of M^-1, the torque columns folded in
through tau = a x F and the force-to-force block through -[a]x: see
``pedloc.calibrate.residuals``).

Datasets: the reference dataset (``pedloc simulate`` defaults, seed 0: 70 + 35 picks),
the ``orchard`` preset (seed 0, 70 + 35: its 3 mm grasp offset and 1 % cross-talk are
known), and a folder given as ``--validation DIR`` (e.g. ``mujoco_orchard``; validation
only, nothing is chosen by it; skipped with a note when absent).

Targets: on the validation set held <= 1.0 cm / 7 deg, failed <= 1.8 cm / 9 deg
cross-validated; the held median at 20 labelled picks at least halfway from the
uncalibrated value to the all-picks calibration's; on the reference dataset the
cross-validated held median at most 0.05 cm worse than uncalibrated; calibrating 105
picks at most 100 batch fits.

Run::

    python bench/bench_calibrate.py [--validation DIR] [--folds 5] [--cache DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from pedloc.api import localize_many, stem_for
from pedloc.calibrate import calibrate_dataset, probed_picks
from pedloc.evaluate import evaluate_dataset, summarize
from pedloc.evaluate.cv import evaluate_cv
from pedloc.io import read_dataset
from pedloc.simulate import simulate_dataset
from pedloc.simulate.params import preset_params


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _identifiable(c: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The force-to-torque block a correction C shows to torque lines through `point`
    with the force-to-force block held at the identity (see pedloc.calibrate.residuals)."""
    eff = c[:, :3] + (c[:, 3:] - np.vstack((np.zeros((3, 3)), np.eye(3)))) @ _skew(point)
    return np.asarray(eff[3:] - _skew(point) @ (eff[:3] - np.eye(3)))


def _medians(summary: dict[str, Any]) -> dict[str, float]:
    out = {}
    for o in ("success", "failed"):
        out[f"{o}_cm"] = summary[o]["loc_err_cm"]["median"]
        out[f"{o}_deg"] = summary[o]["orient_err_deg"]["median"]
    return out


def bench(name: str, root: Path, folds: int) -> dict[str, Any]:
    ds = read_dataset(root, strict=False)
    raw = evaluate_dataset(ds, progress=False)
    probed = probed_picks(ds)
    # one batch fit of the probed picks (the unit the calibration's cost is counted in);
    # both timed as the best of a few runs (the machine is shared)
    stems = [stem_for(ds.config)] * len(probed.windows)
    batch_s = np.inf
    for _ in range(5):
        started = time.perf_counter()
        localize_many(list(probed.windows), stems)
        batch_s = min(batch_s, time.perf_counter() - started)
    cal, _ = calibrate_dataset(ds, probed=probed)
    calibrate_s = cal.elapsed_s
    for _ in range(2):
        calibrate_s = min(calibrate_s, calibrate_dataset(ds, probed=probed)[0].elapsed_s)
    all_cfg = cal.apply(ds.config)
    cal_all = evaluate_dataset(dataclasses.replace(ds, config=all_cfg), progress=False)
    cv = evaluate_cv(ds, folds)
    row: dict[str, Any] = {"name": name, "n": len(probed.trials), "raw": _medians(summarize(raw)),
                           "cv": _medians(summarize(cv)),
                           "in_sample": _medians(summarize(cal_all)),
                           "calibrate_s": calibrate_s, "batch_s": batch_s,
                           "down_weighted": cal.down_weighted()}
    assert cv.cv is not None
    points = cv.cv["learning_curve"]["points"]
    for p in points:
        if not p["all_but_fold"]:
            row[f"lc{int(p['labelled_picks'])}"] = p["success_median_loc_err_cm_mean"]
            row[f"lcf{int(p['labelled_picks'])}"] = p["failed_median_loc_err_cm_mean"]
    row["lc_all"] = points[-1]["success_median_loc_err_cm_mean"]
    row["lc_raw"] = cv.cv["learning_curve"]["uncalibrated"][
        "success_median_loc_err_cm_fold_mean"]
    row["lcf_raw"] = cv.cv["learning_curve"]["uncalibrated"][
        "failed_median_loc_err_cm_fold_mean"]
    row["lcf_all"] = points[-1]["failed_median_loc_err_cm_mean"]
    sim = root / "simulation.toml"
    if sim.exists():
        with open(sim, "rb") as fh:
            drawn = tomllib.load(fh).get("drawn")
        if drawn is not None:
            nominal = np.asarray(ds.config.model.fruit_in_sensor)
            offset = np.asarray(drawn["grasp_offset_s"])
            row["fruit_found_mm"] = (cal.fruit_in_sensor - nominal) * 1e3
            row["fruit_se_mm"] = cal.fruit_in_sensor_se * 1e3
            row["fruit_drawn_mm"] = offset * 1e3
            want = _identifiable(np.linalg.inv(np.asarray(drawn["sensor_matrix"])),
                                 nominal + offset)
            got = cal.wrench_correction[3:, :3]
            se = cal.wrench_correction_se[3:, :3]
            row["f2t_z"] = np.abs((got - want) / se)
            row["f2t_rms_true_cm"] = float(np.sqrt(np.mean(want ** 2)) * 100)
            row["f2t_rms_err_cm"] = float(np.sqrt(np.mean((got - want) ** 2)) * 100)
    return row


def _f(v: float | None) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.2f}"


def _print(rows: list[dict[str, Any]], folds: int) -> None:
    print(f"\nTable I medians, fused: uncalibrated -> {folds}-fold cross-validated "
          "(in-sample calibration on all picks in brackets)")
    print(f"{'dataset':16s} {'held cm':>22s} {'held deg':>20s} {'failed cm':>22s} "
          f"{'failed deg':>20s}")
    for r in rows:
        cells = []
        for key in ("success_cm", "success_deg", "failed_cm", "failed_deg"):
            cells.append(f"{_f(r['raw'][key])} -> {_f(r['cv'][key])} "
                         f"[{_f(r['in_sample'][key])}]")
        print(f"{r['name']:16s} {cells[0]:>22s} {cells[1]:>20s} {cells[2]:>22s} {cells[3]:>20s}")
    print("\nLearning curve (held median cm, each fold's median, mean over folds: "
          "uncalibrated, 10 and 20 labelled picks, all but the fold) and cost")
    print(f"{'dataset':16s} {'uncal':>6s} {'10':>6s} {'20':>6s} {'all':>6s} {'halfway':>8s} "
          f"{'@20 ok':>6s} {'cal s':>6s} {'batch s':>8s} {'x batch':>8s}")
    for r in rows:
        # at least halfway from the uncalibrated median to the all-picks one
        half = (r["lc_raw"] + r["lc_all"]) / 2
        ok = "yes" if r.get("lc20", np.nan) <= half else "no"
        print(f"{r['name']:16s} {r['lc_raw']:6.2f} {r.get('lc10', np.nan):6.2f} "
              f"{r.get('lc20', np.nan):6.3f} {r['lc_all']:6.2f} {half:8.3f} {ok:>6s} "
              f"{r['calibrate_s']:6.2f} {r['batch_s']:8.3f} "
              f"{r['calibrate_s'] / r['batch_s']:8.1f}")
    print("\nLearning curve, failed (the same, failed median cm)")
    print(f"{'dataset':16s} {'uncal':>6s} {'10':>6s} {'20':>6s} {'all':>6s}")
    for r in rows:
        print(f"{r['name']:16s} {r['lcf_raw']:6.2f} {r.get('lcf10', np.nan):6.2f} "
              f"{r.get('lcf20', np.nan):6.2f} {r['lcf_all']:6.2f}")
    for r in rows:
        if "fruit_found_mm" in r:
            print(f"\n{r['name']}: fruit_in_sensor error found "
                  f"{np.round(r['fruit_found_mm'], 2)} mm (se {np.round(r['fruit_se_mm'], 2)}),"
                  f" drawn {np.round(r['fruit_drawn_mm'], 2)} mm")
            print(f"{r['name']}: force-to-torque block: rms {r['f2t_rms_true_cm']:.2f} cm "
                  f"(N m per N), error {r['f2t_rms_err_cm']:.2f} cm, max |z| "
                  f"{r['f2t_z'].max():.1f}")
        if r["down_weighted"]:
            print(f"{r['name']}: down-weighted {len(r['down_weighted'])}: "
                  + ", ".join(f"{n} ({w:.2f})" for n, w, _ in r["down_weighted"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--validation", type=Path, default=None, metavar="DIR")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--skip-simulated", action="store_true")
    parser.add_argument("--cache", type=Path, default=None, metavar="DIR",
                        help="keep the simulated datasets here and reuse them")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.cache or Path(tmp)
        if not args.skip_simulated:
            for name, params in (("reference", None), ("orchard", preset_params("orchard"))):
                root = work / name
                if not (root / "trials.csv").exists():
                    simulate_dataset(root, seed=0, params=params, progress=False)
                rows.append(bench(name, root, args.folds))
        if args.validation is None or not (args.validation / "trials.csv").exists():
            print(f"note: validation set {args.validation} absent: its row is skipped",
                  file=sys.stderr)
        else:
            rows.append(bench(args.validation.name, args.validation, args.folds))
    _print(rows, args.folds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
