"""Time and peak memory of reading long pick CSVs (a script, not a test).

Writes pose-form pick CSVs (SPEC.md) of 1e5, 1e6 and 1e7 rows into a temporary folder —
1 kHz, the hand still for the first half, then a slow pull whose tension crosses the
threshold three quarters of the way in and goes on to the end — and reads each with
:func:`pedloc.read_pick` in a fresh Python process. Prints the rows, the file's size, the
read's wall time, the child's peak resident memory (its ``VmHWM``: ``ru_maxrss`` less
what the parent held when it forked; the interpreter and its imports included) and that
peak over the file's size; then checks that the window is found.

Run::

    python bench/bench_csv.py [--rows 1e5 1e6 1e7] [--keep DIR]

The 1e7-row file takes about 1.2 GB of disk in the temporary folder.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE_HZ = 1000.0
STIFFNESS = 632.0  # N/m
THRESHOLD = 5.0  # N, SignalConfig's default
HEADER = ("t", "fx", "fy", "fz", "tx", "ty", "tz", "px", "py", "pz", "qx", "qy", "qz", "qw")
CHUNK = 1_000_000

CHILD = """
import json, resource, sys, time
from pathlib import Path
from pedloc.api import window_for
from pedloc.config import Config
from pedloc.io import read_pick

def peak_kib():
    # VmHWM is this process's own high-water mark; on Linux ru_maxrss also counts what the
    # parent held when it forked
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

path = Path(sys.argv[1])
config = Config()
before = peak_kib()
started = time.perf_counter()
pick = read_pick(path, config)
seconds = time.perf_counter() - started
peak = peak_kib()
window = window_for(pick, config)
print(json.dumps({"rows": pick.n_samples, "seconds": seconds, "peak_kib": peak,
                  "imports_kib": before, "window": window.n_samples,
                  "window_end_s": window.end_s}))
"""


def write_pick_csv(path: Path, rows: int, *, seed: int = 0) -> None:
    """A pose-form pick of `rows` samples: still, then a slow pull past the threshold."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    rng = np.random.default_rng(seed)
    duration = rows / RATE_HZ
    pull_start = 0.5 * duration
    # the tension reaches THRESHOLD at 0.75 * duration after 2 mm of slack
    slack = 0.002
    speed = (slack + THRESHOLD / STIFFNESS) / (0.25 * duration)
    p0 = np.array([0.551529, 0.149980, 0.196706])
    quat = np.array([0.158782, -0.022255, 0.905945, 0.391862])
    quat /= np.linalg.norm(quat)
    gravity = np.array([-3.3, 0.6, -9.6])
    pull_dir = np.array([0.0, -0.6, -0.8])
    schema = pa.schema([(name, pa.float64()) for name in HEADER])
    path.write_text(",".join(HEADER) + "\n")  # pyarrow would quote the names
    options = pacsv.WriteOptions(include_header=False, quoting_style="none")
    with path.open("ab") as sink, pacsv.CSVWriter(sink, schema, write_options=options) as writer:
        for lo in range(0, rows, CHUNK):
            n = min(CHUNK, rows - lo)
            t = (lo + np.arange(n)) / RATE_HZ
            s = speed * np.clip(t - pull_start, 0.0, None)
            stretch = np.clip(s - slack, 0.0, None)
            force = gravity + (STIFFNESS * stretch)[:, None] * -pull_dir
            force = force + rng.normal(0.0, 0.02, (n, 3))
            torque = np.cross([0.0, 0.0, 0.135], force) + rng.normal(0.0, 0.001, (n, 3))
            pos = p0 + s[:, None] * pull_dir
            cols = [np.round(t, 6)]
            cols += [np.round(force[:, i], 4) for i in range(3)]
            cols += [np.round(torque[:, i], 5) for i in range(3)]
            cols += [np.round(pos[:, i], 7) for i in range(3)]
            cols += [np.full(n, round(q, 6)) for q in quat]
            writer.write_table(pa.table(dict(zip(HEADER, cols, strict=True)), schema=schema))


def read_in_child(path: Path) -> dict[str, float]:
    """Read `path` with pedloc in a fresh interpreter; its timings and peak memory."""
    out = subprocess.run([sys.executable, "-c", CHILD, str(path)], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rows", type=float, nargs="+", default=[1e5, 1e6, 1e7])
    parser.add_argument("--keep", type=Path, help="write the CSVs here instead of a temp folder")
    args = parser.parse_args(argv)
    print("$ python bench/bench_csv.py " + shlex.join(sys.argv[1:] if argv is None else argv))
    print(f"{'rows':>10} {'file MB':>8} {'write s':>8} {'read s':>7} {'µs/row':>7} "
          f"{'peak MB':>8} {'peak/size':>9} {'window':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for rows in map(int, args.rows):
            path = folder / f"pick_{rows}.csv"
            started = time.perf_counter()
            write_pick_csv(path, rows)
            written = time.perf_counter() - started
            size_mb = path.stat().st_size / 1e6
            got = read_in_child(path)
            if args.keep is None:
                path.unlink()
            peak_mb = got["peak_kib"] * 1024 / 1e6
            print(f"{got['rows']:>10} {size_mb:8.1f} {written:8.1f} {got['seconds']:7.2f} "
                  f"{got['seconds'] / rows * 1e6:7.2f} {peak_mb:8.0f} {peak_mb / size_mb:9.2f} "
                  f"{got['window']:>7}", flush=True)
    print(f"(peak: the reading process's high-water mark, {got['imports_kib'] * 1024 / 1e6:.0f} MB of it "
          "the interpreter and imports)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
