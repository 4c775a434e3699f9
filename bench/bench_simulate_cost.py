"""Benchmark what the simulator's presets cost against the reference dataset (a script).

Simulates 70 + 35 picks in memory (no files) with the reference defaults and with each
preset, seed 0, and prints the process CPU time of each (the best of ``--repeats`` runs,
the machine being shared) and its ratio to the reference dataset's. The runs are
interleaved (reference, each preset, reference, ...), so that a busy spell of the machine
slows every dataset alike rather than one of them. The target: each preset at most 3x the
reference dataset.

Run::

    python bench/bench_simulate_cost.py [--repeats 3] [--presets orchard,paper_proxy]
"""

from __future__ import annotations

import argparse
import time

from pedloc.simulate import simulate_picks
from pedloc.simulate.params import SimParams, preset_params


def _cpu_s(params: SimParams) -> float:
    start = time.process_time()
    simulate_picks(seed=0, params=params, progress=False)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--presets", default="orchard,paper_proxy")
    args = parser.parse_args()
    datasets = {"reference": SimParams()}
    datasets.update({name: preset_params(name) for name in args.presets.split(",")})
    best = dict.fromkeys(datasets, float("inf"))
    for _ in range(args.repeats):
        for name, params in datasets.items():
            best[name] = min(best[name], _cpu_s(params))
    ref = best["reference"]
    print(f"{'dataset':<14} {'CPU s':>7} {'x reference':>12}")
    for name, t in best.items():
        print(f"{name:<14} {t:7.2f} {t / ref:12.2f}")


if __name__ == "__main__":
    main()
