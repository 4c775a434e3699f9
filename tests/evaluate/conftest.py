"""Datasets for the evaluation tests, built in tmp_path from noiseless picks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ..conftest import DATASET_TOML, noiseless_pick, write_noiseless_dataset, write_pose_csv

#: The poses and stem directions of the good picks (each tensions the stem from the start).
GOOD = [((0.0, 0.0, 0.0), (0.1, 0.3, 1.0)),
        ((0.2, -0.3, 0.1), (0.0, 0.2, 1.0)),
        ((0.1, 0.4, -0.5), (-0.3, 0.1, 1.0))]


def _probe(r_o) -> str:
    return ",".join(f"{v:.9f}" for v in r_o)


@pytest.fixture
def good_dataset(tmp_path: Path) -> Path:
    """Two successes and one failure, all noiseless and scored."""
    return write_noiseless_dataset(tmp_path / "good", [
        (f"g{i}", rpy, stem, "failed" if i == 2 else "success")
        for i, (rpy, stem) in enumerate(GOOD)])


#: trial → the status each pick of :func:`broken_dataset` must get.
BROKEN_STATUS = {
    "good": "ok",
    "missing": "unreadable",
    "outside": "outside_dataset",
    "garbage": "unreadable",
    "no_fz": "missing_stream",
    "weak": "threshold_not_reached",
    "moving": "no_still_segment",
    "unprobed": "ok",
    "good_failed": "ok",
}


@pytest.fixture
def broken_dataset(tmp_path: Path) -> Path:
    """Good picks among broken ones: a missing file, one outside the folder, random
    bytes, a CSV without ``fz``, a pull that never reaches 5 N, a hand that is never still,
    and a pick with no probe."""
    root = tmp_path / "broken"
    picks = root / "picks"
    picks.mkdir(parents=True)
    (root / "dataset.toml").write_text(DATASET_TOML)
    good = noiseless_pick(rpy=GOOD[0][0], stem_dir=GOOD[0][1])
    write_pose_csv(picks / "good.csv", good)
    write_pose_csv(tmp_path / "outside.csv", good)
    (picks / "garbage.csv").write_bytes(np.random.default_rng(0).bytes(4096))
    text = (picks / "good.csv").read_text().splitlines()
    no_fz = [",".join(c for j, c in enumerate(line.split(",")) if j != 3) for line in text]
    (picks / "no_fz.csv").write_text("\n".join(no_fz) + "\n")
    write_pose_csv(picks / "weak.csv", noiseless_pick(rpy=GOOD[0][0], stem_dir=GOOD[0][1], speed=0.002))
    write_pose_csv(picks / "moving.csv",
                   noiseless_pick(rpy=GOOD[0][0], stem_dir=GOOD[0][1], still_s=0.0))
    other = noiseless_pick(rpy=GOOD[1][0], stem_dir=GOOD[1][1])
    write_pose_csv(picks / "unprobed.csv", other)
    write_pose_csv(picks / "good_failed.csv", other)
    rows = [
        "trial,file,outcome,probe_x,probe_y,probe_z",
        f"good,picks/good.csv,success,{_probe(good['r_o'])}",
        f"missing,picks/missing.csv,success,{_probe(good['r_o'])}",
        f"outside,../outside.csv,success,{_probe(good['r_o'])}",
        f"garbage,picks/garbage.csv,failed,{_probe(good['r_o'])}",
        f"no_fz,picks/no_fz.csv,success,{_probe(good['r_o'])}",
        f"weak,picks/weak.csv,failed,{_probe(good['r_o'])}",
        f"moving,picks/moving.csv,success,{_probe(good['r_o'])}",
        "unprobed,picks/unprobed.csv,success,,,",
        f"good_failed,picks/good_failed.csv,failed,{_probe(other['r_o'])}",
    ]
    (root / "trials.csv").write_text("\n".join(rows) + "\n")
    return root
