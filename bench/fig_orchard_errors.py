"""Figure: localisation error against the stem's exit angle and against the branch's
compliance, for every method, on the ``orchard`` preset (a script, not a test).

It reads a dataset simulated with ``pedloc simulate --preset orchard`` (its ``truth.csv``
holds each pick's ``cavity_angle_deg``, the angle at which the stem leaves the fruit off
the centre–r_O line, and ``branch_stiffness_across_n_m``); without ``--data`` it simulates
one (70 held + 35 failed grasps, seed 0) into a temporary folder. It fits every method,
prints Spearman's rank correlation of each method's error with both, and writes a PNG.

Run::

    python bench/fig_orchard_errors.py [--data DIR] [--out orchard_errors.png]
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import spearmanr

from bench_methods import errors, load
from pedloc.simulate import simulate_dataset
from pedloc.simulate.params import preset_params
from pedloc.solvers import METHODS

MARKERS = {"success": "o", "failed": "x"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, help="an orchard-preset dataset (default: simulate one)")
    parser.add_argument("--out", type=Path, default=Path("orchard_errors.png"))
    parser.add_argument("--methods", default="paper,fused")
    args = parser.parse_args(argv)
    root = args.data
    if root is None:
        root = Path(tempfile.mkdtemp(prefix="pedloc-orchard-")) / "orchard"
        simulate_dataset(root, progress=False, params=preset_params("orchard"))
    windows, stems, probes, outcomes, _ = load(root)
    truth = {row["trial"]: row for row in csv.DictReader((root / "truth.csv").open())}
    trials = [row["trial"] for row in csv.DictReader((root / "trials.csv").open())
              if row["trial"] in truth]
    if len(trials) != len(windows):
        raise SystemExit(f"{root}: {len(windows)} readable picks but {len(trials)} rows in "
                         "truth.csv; a dataset whose picks all read is needed")
    beta = np.array([float(truth[t]["cavity_angle_deg"]) for t in trials])
    compliance = np.array([1e3 / float(truth[t]["branch_stiffness_across_n_m"]) for t in trials])
    fig, axes = plt.subplots(1, 2, figsize=(11, 5), sharey=True, layout="constrained")
    rhos: dict[str, list[str]] = {"exit angle": [], "compliance": []}
    for method, colour in zip(args.methods.split(","), ("tab:orange", "tab:blue"), strict=False):
        loc, _ = errors(METHODS[method].fit_batch(windows, stems), windows, probes)
        for ax, x, name in ((axes[0], beta, "exit angle"), (axes[1], compliance, "compliance")):
            rho = spearmanr(x, loc)[0]
            print(f"{method:6s} error vs {name:10s}: Spearman rho {rho:+.2f}, "
                  f"median {np.median(loc):.2f} cm")
            rhos[name].append(f"{method} {rho:+.2f}")
            for outcome, marker in MARKERS.items():
                pick = outcomes == outcome
                ax.scatter(x[pick], loc[pick], marker=marker, color=colour, alpha=0.7, s=22,
                           label=f"{method}, {outcome}")
    axes[0].set_xlabel("stem's exit angle off the centre–r_O line (deg)")
    axes[1].set_xlabel("branch compliance across its axis, 1/k_across (mm/N)")
    axes[0].set_ylabel("localization error |r_O estimate − probe| (cm)")
    for ax, name in zip(axes, rhos, strict=True):
        ax.set_title(f"against the {name} (Spearman ρ, all picks: {', '.join(rhos[name])})",
                     fontsize=10)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9)
    fig.suptitle(f"orchard preset ({len(windows)} picks): localization error against the "
                 "stem's exit angle and the branch's compliance")
    fig.savefig(args.out, dpi=120)
    print(f"figure {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
