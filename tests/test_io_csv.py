"""Pick CSVs and trials.csv: reading, and every bad input with its one-line error."""

from __future__ import annotations

import numpy as np
import pytest

from pedloc.config import read_config
from pedloc.errors import DataError
from pedloc.io import read_dataset, read_pick, read_trials

from .conftest import EXAMPLES, noiseless_pick, write_pose_csv


@pytest.fixture
def config(tiny_dataset):
    return read_config(tiny_dataset / "dataset.toml")


def _good_csv(tmp_path):
    return write_pose_csv(tmp_path / "pick.csv", noiseless_pick())


def test_pose_csv_reads_back(tmp_path, config):
    raw = noiseless_pick()
    pick = read_pick(write_pose_csv(tmp_path / "pick.csv", raw), config)
    np.testing.assert_allclose(pick.stamp_s, raw["t"])
    np.testing.assert_allclose(pick.force_s, raw["force_s"], rtol=1e-11)
    np.testing.assert_allclose(pick.sensor2world_rot[0], raw["rot"], atol=1e-11)
    assert [s.name for s in pick.streams] == ["wrench", "pose"]


def test_force_sign_flips_force_and_torque(tmp_path, tiny_dataset):
    toml = (tiny_dataset / "dataset.toml").read_text().replace("force_sign = 1", "force_sign = -1")
    (tmp_path / "neg.toml").write_text(toml)
    raw = noiseless_pick()
    path = write_pose_csv(tmp_path / "pick.csv", raw)
    pick = read_pick(path, read_config(tmp_path / "neg.toml"))
    np.testing.assert_allclose(pick.force_s, -raw["force_s"], rtol=1e-11)
    np.testing.assert_allclose(pick.torque_s, -raw["torque_s"], rtol=1e-11)


def _edit(path, fn):
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")
    return path


@pytest.mark.parametrize(
    ("edit", "match", "status"),
    [
        (lambda ls: [ls[0].replace(",qw", ",w")] + ls[1:], r"missing column qw", "missing_stream"),
        (lambda ls: [ls[0]] + [ls[1].replace(ls[1].split(",")[2], "nan", 1)] + ls[2:],
         r"row 2: column fy: not finite \(nan\)", "unreadable"),
        (lambda ls: ls[:5] + [ls[5].replace(ls[5].split(",")[1], "", 1)] + ls[6:],
         r"row 6: column fx: expected a number, found ''", "unreadable"),
        (lambda ls: ls[:3] + [ls[4], ls[3]] + ls[5:],
         r"row 5: t = 0.004 s does not increase \(previous 0.006 s\)", "unreadable"),
        (lambda ls: ls[:2] + [",".join(ls[2].split(",")[:-4] + ["0", "0", "0", "0"])] + ls[3:],
         r"row 3: columns qx,qy,qz,qw: quaternion is zero", "unreadable"),
        (lambda ls: ls[:2] + [",".join(ls[2].split(",")[:-1] + ["3.0"])] + ls[3:],
         r"row 3: columns qx,qy,qz,qw: quaternion norm .* is off 1", "unreadable"),
        (lambda ls: ls[:-1] + [ls[-1][: len(ls[-1]) // 2]], r"row \d+: \d+ fields, expected 14 "
         r"\(truncated", "unreadable"),
        (lambda ls: [ls[0]], r"no data rows after the header", "unreadable"),
        (lambda ls: [], r"empty file", "unreadable"),
    ],
    ids=["missing-column", "nan", "empty-cell", "time-not-increasing", "zero-quaternion",
         "bad-quaternion-norm", "truncated", "header-only", "empty"],
)
def test_bad_pick_csv(tmp_path, config, edit, match, status):
    path = _edit(_good_csv(tmp_path), edit)
    with pytest.raises(DataError, match=match) as info:
        read_pick(path, config)
    message = str(info.value)
    assert message.startswith(str(path))
    assert "\n" not in message
    assert info.value.status == status


def test_random_bytes(tmp_path, config):
    path = tmp_path / "noise.csv"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    with pytest.raises(DataError, match=r"noise\.csv: (binary data|byte \d+: not UTF-8)"):
        read_pick(path, config)


def test_missing_file(tmp_path, config):
    with pytest.raises(DataError, match=r"nope\.csv: no such file"):
        read_pick(tmp_path / "nope.csv", config)


def test_unknown_form(tmp_path, config):
    path = tmp_path / "pick.txt"
    path.write_text("hello")
    with pytest.raises(DataError, match="unknown recording form"):
        read_pick(path, config)


def test_trials_csv_reads(tiny_dataset):
    ds = read_dataset(tiny_dataset)
    assert [t.name for t in ds.trials] == ["p0", "p1"]
    assert ds.trials[0].outcome == "success"
    assert ds.trials[0].probe_w.shape == (3,)


def test_example_trials():
    ds = read_dataset(EXAMPLES)
    assert len(ds.trials) == 9
    assert sum(t.outcome == "failed" for t in ds.trials) == 3


def _trials(tmp_path, text):
    path = tmp_path / "trials.csv"
    path.write_text(text)
    return path


HEADER = "trial,file,outcome,probe_x,probe_y,probe_z"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (HEADER + "\np0,picks/p0.csv,escaped,0,0,0\n",
         r"row 2: column outcome: unknown label 'escaped', expected success or failed"),
        ("trial,file,probe_x,probe_y,probe_z\np0,a.csv,0,0,0\n", r"missing column outcome"),
        (HEADER + "\np0,picks/p0.csv,success,0,zero,0\n",
         r"row 2: column probe_y: expected a number, found 'zero'"),
        (HEADER + "\np0,picks/p0.csv,success,0,,0\n", r"row 2: column probe_y: empty"),
        (HEADER + "\np0,a.csv,success,0,0,0\np0,b.csv,failed,0,0,0\n",
         r"row 3: column trial: 'p0' repeats row 2"),
        (HEADER + ",stiffness\np0,a.csv,success,0,0,0,-3\n",
         r"row 2: column stiffness: expected a number from 10 to 100000 N/m"),
        ("", "empty file"),
    ],
    ids=["unknown-outcome", "missing-column", "bad-probe", "partial-probe", "duplicate",
         "bad-stiffness", "empty"],
)
def test_bad_trials(tmp_path, text, match):
    path = _trials(tmp_path, text)
    with pytest.raises(DataError, match=match) as info:
        read_trials(path)
    assert str(info.value).startswith(str(path))


def test_optional_columns(tmp_path):
    path = _trials(tmp_path, HEADER + ",pull_start,stiffness,rest_length\n"
                   "p0,a.csv,failed,,,,0.25,700,0.07\n")
    (trial,) = read_trials(path)
    assert trial.probe_w is None
    assert (trial.pull_start_s, trial.stiffness, trial.rest_length) == (0.25, 700.0, 0.07)


@pytest.mark.parametrize(
    ("file", "match", "status"),
    [("../outside.csv", "points outside the dataset folder", "outside_dataset"),
     ("/etc/passwd", "is an absolute path", "outside_dataset"),
     ("picks/missing.csv", "'picks/missing.csv' does not exist", "unreadable")],
)
def test_pick_path_checked(tiny_dataset, file, match, status):
    (tiny_dataset.parent / "outside.csv").write_text("t\n")
    text = (tiny_dataset / "trials.csv").read_text().replace("picks/p1.csv", file)
    (tiny_dataset / "trials.csv").write_text(text)
    ds = read_dataset(tiny_dataset)
    with pytest.raises(DataError, match=rf"trials\.csv: row 3: file: .*{match}") as info:
        ds.pick_path(ds.trials[1])
    assert info.value.status == status


def test_lenient_trials_keep_bad_rows_with_their_problem(tmp_path):
    path = _trials(tmp_path, HEADER + "\np0,a.csv,success,0,0,0\np1,b.csv,escaped,0,0,0\n"
                   "p2,c.csv,failed,0,x,0\n")
    trials = read_trials(path, strict=False)
    assert [t.name for t in trials] == ["p0", "p1", "p2"]
    assert trials[0].problem is None
    assert "row 3: column outcome: unknown label 'escaped'" in trials[1].problem
    assert "row 4: column probe_y: expected a number" in trials[2].problem
