"""Pick CSVs and trials.csv: reading, and every bad input with its one-line error."""

from __future__ import annotations

import numpy as np
import pytest

from pedloc.config import Config, RobotConfig, read_config
from pedloc.errors import ConfigError, DataError
from pedloc.io import csv_pick, read_dataset, read_pick, read_trials
from pedloc.kinematics import sensor_pose_from_joints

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
    probe = ds.trials[0].probe_w
    assert probe is not None
    assert probe.shape == (3,)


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
    assert "row 3: column outcome: unknown label 'escaped'" in (trials[1].problem or "")
    assert "row 4: column probe_y: expected a number" in (trials[2].problem or "")


# --- the block-wise reader: file lines, odd but valid files, the line-by-line fallback ---

def _lines(path):
    return path.read_text().splitlines()


def _write_lines(path, lines, ending="\n"):
    path.write_bytes((ending.join(lines) + ending).encode())
    return path


def _assert_same_pick(a, b):
    np.testing.assert_array_equal(a.stamp_s, b.stamp_s)
    np.testing.assert_array_equal(a.force_s, b.force_s)
    np.testing.assert_array_equal(a.torque_s, b.torque_s)
    np.testing.assert_array_equal(a.sensor2world_pos, b.sensor2world_pos)
    np.testing.assert_array_equal(a.sensor2world_rot, b.sensor2world_rot)


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks of a few rows, so that every check also runs across a block boundary."""
    monkeypatch.setattr(csv_pick, "_ARROW_BLOCK_BYTES", 2048)
    monkeypatch.setattr(csv_pick, "_CSV_BLOCK_ROWS", 7)
    monkeypatch.setattr(csv_pick, "_SCAN_BYTES", 1000)


def test_duplicate_column_is_an_error(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    lines = [lines[0] + ",fx"] + [ln + ",0" for ln in lines[1:]]
    with pytest.raises(DataError, match=r"pick\.csv: duplicate column fx \(columns 2 and 15 "
                       r"of the header\)") as info:
        read_pick(_write_lines(path, lines), config)
    assert info.value.status == "unreadable"


def test_unknown_columns_are_allowed_and_not_parsed(tmp_path, config):
    path = _good_csv(tmp_path)
    reference = read_pick(path, config)
    lines = _lines(path)
    lines = ["note," + lines[0] + ",gripper"] + [f"text {i},{ln},open" for i, ln in enumerate(lines[1:])]
    _assert_same_pick(read_pick(_write_lines(path, lines), config), reference)


def test_row_numbers_are_file_lines_with_blank_lines(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    # two blank lines before the header, one after it, one of blank fields before line 11
    cells = lines[6].split(",")
    cells[3] = "nan"
    lines = ["", "", lines[0], "", *lines[1:6], " , ,", ",".join(cells), *lines[7:]]
    assert lines[10].split(",")[3] == "nan"
    with pytest.raises(DataError, match=r"pick\.csv: row 11: column fz: not finite \(nan\)$"):
        read_pick(_write_lines(path, lines), config)


def test_blank_lines_shift_time_and_quaternion_rows_too(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    swapped = [lines[0], "", "", *lines[1:4], lines[5], lines[4], *lines[6:]]  # lines 7, 8
    with pytest.raises(DataError, match=r"row 8: t = 0\.006 s does not increase \(previous 0\.008 s\)"):
        read_pick(_write_lines(path, swapped), config)
    cells = lines[10].split(",")
    zero_quat = ",".join([*cells[:-4], "0", "0", "0", "0"])
    bad = [lines[0], *lines[1:5], "", *lines[5:10], zero_quat, *lines[11:]]
    with pytest.raises(DataError, match=r"row 12: columns qx,qy,qz,qw: quaternion is zero"):
        read_pick(_write_lines(path, bad), config)


def test_repeated_time_stamp_is_an_error(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    repeated = [*lines[:4], lines[3], *lines[4:]]
    with pytest.raises(DataError, match=r"row 5: t = 0\.004 s does not increase \(previous 0\.004 s\)"):
        read_pick(_write_lines(path, repeated), config)


def test_blank_and_odd_lines_read_like_the_clean_file(tmp_path, config):
    clean = _good_csv(tmp_path)
    reference = read_pick(clean, config)
    lines = _lines(clean)
    odd = tmp_path / "odd.csv"
    variants = {
        "blank lines": (["", lines[0], "", *lines[1:3], "", "", *lines[3:], ""], "\n"),
        "lines of blanks": ([lines[0], "   ", *lines[1:3], ",,,", *lines[3:]], "\n"),
        "CRLF": (lines, "\r\n"),
        "lone CR": (lines, "\r"),
        "spaces in the header": ([", ".join(lines[0].split(",")), *lines[1:]], "\n"),
        "quoted cells": ([lines[0], *[",".join(f'"{c}"' for c in ln.split(",")) for ln in lines[1:]]],
                         "\n"),
    }
    for name, (text, ending) in variants.items():
        pick = read_pick(_write_lines(odd, text, ending), config)
        assert pick.n_samples == reference.n_samples, name
        _assert_same_pick(pick, reference)
    odd.write_bytes(b"\xef\xbb\xbf" + clean.read_bytes())
    _assert_same_pick(read_pick(odd, config), reference)


def test_truncated_last_line_names_its_line(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    n = len(lines)
    cut = [*lines[:-1], lines[-1][: len(lines[-1]) // 2]]  # no newline after it
    path.write_text("\n".join(cut))
    fields = cut[-1].count(",") + 1
    with pytest.raises(DataError, match=rf"pick\.csv: row {n}: {fields} fields, expected 14 "
                       r"\(truncated or malformed line\)$"):
        read_pick(path, config)
    cut_after_comma = [*lines[:-1], lines[-1][: lines[-1].rindex(",") + 1]]
    path.write_text("\n".join(cut_after_comma))
    with pytest.raises(DataError, match=rf"row {n}: column qw: expected a number, found ''"):
        read_pick(path, config)


def test_a_short_line_outranks_an_earlier_bad_value(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    bad = [*lines[:3], lines[3].replace(lines[3].split(",")[1], "x", 1), *lines[4:-1], "1,2"]
    with pytest.raises(DataError, match=rf"row {len(lines)}: 2 fields, expected 14"):
        read_pick(_write_lines(path, bad), config)


def test_huge_values_are_read_and_overflow_is_not_finite(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    cells = lines[20].split(",")
    cells[1] = "1e308"
    huge = [*lines[:20], ",".join(cells), *lines[21:]]
    pick = read_pick(_write_lines(path, huge), config)
    assert pick.force_s[19, 0] == 1e308
    cells[1] = "-1e309"
    with pytest.raises(DataError, match=r"row 21: column fx: not finite \(-1e309\)"):
        read_pick(_write_lines(path, [*lines[:20], ",".join(cells), *lines[21:]]), config)


def test_bad_bytes_anywhere_are_refused(tmp_path, config):
    path = _good_csv(tmp_path)
    text = path.read_bytes()
    lines = text.split(b"\n")
    at = len(b"\n".join(lines[:30])) + 1
    path.write_bytes(text[:at] + b"\xff" + text[at:])
    with pytest.raises(DataError, match=rf"pick\.csv: byte {at}: not UTF-8 text"):
        read_pick(path, config)
    path.write_bytes(text[:at] + b"\xff" + text[at:-10] + b"\x00" + text[-10:])
    with pytest.raises(DataError, match=r"pick\.csv: binary data"):
        read_pick(path, config)


def test_whitespace_only_file_is_empty(tmp_path, config):
    path = tmp_path / "pick.csv"
    path.write_text("\n  \n\n")
    with pytest.raises(DataError, match=r"pick\.csv: empty file"):
        read_pick(path, config)


def test_joint_form_needs_the_arm_however_its_header_is_written(tmp_path):
    # a quoted header (as spreadsheets write it) is still the joint form: without [robot]
    # it is refused naming the pick, not read with an empty model name
    path = tmp_path / "joints.csv"
    names = csv_pick.JOINT_COLUMNS
    row = ",".join(["0.0"] * 7 + ["0.1", "-1.2", "1.5", "-1.8", "-1.6", "0.3"])
    path.write_text(",".join(f'"{n}"' for n in names) + "\n" + row + "\n")
    with pytest.raises(ConfigError, match=r"^dataset\.toml: \[robot\]: missing; \S*joints\.csv "
                                          r"\(a joint-form pick\) needs the arm's model"):
        read_pick(path, Config())
    with pytest.raises(ConfigError, match=r"^dataset\.toml: \[robot\] model: unknown robot model "
                                          r"'ur7': .*\(\S*joints\.csv is a joint-form pick\)$"):
        read_pick(path, Config(robot=RobotConfig(model="ur7")))


@pytest.mark.parametrize("rows", [40, 70000])  # one block, and two (of pyarrow and of the csv module)
def test_joint_angles_in_degrees_are_refused(tmp_path, config, rows):
    t = np.arange(rows) / 500.0
    q = np.tile([0.4, -2.2, -1.8, -0.75, -1.5, 1.9], (rows, 1))
    q[rows - 5:, :5] = np.degrees(q[rows - 5:, :5])  # a logger switching to the pendant's units
    data = np.column_stack([t, np.zeros((rows, 6)), q])
    path = tmp_path / "joints.csv"
    np.savetxt(path, data, delimiter=",", header="t,fx,fy,fz,tx,ty,tz,q1,q2,q3,q4,q5,q6",
               comments="", fmt="%.9g")
    with pytest.raises(DataError, match=rf"joints\.csv: row {rows - 3}: column q1: expected an angle "
                                        r"within ±2π rad \(joint angles are radians\), found 22\.9183$"):
        read_pick(path, config)


def test_joint_form_reads_through_forward_kinematics(tmp_path, config):
    n = 50
    t = np.arange(n) / 500.0
    q = np.array([0.1, -1.2, 1.5, -1.8, -1.6, 0.3]) + np.outer(t, [0.2, 0.1, -0.1, 0.05, 0.0, 0.3])
    wrench = np.column_stack([np.full((n, 3), [1.0, -2.0, -9.0]), np.full((n, 3), 0.01)])
    data = np.column_stack([t, wrench, q])
    path = tmp_path / "joints.csv"
    np.savetxt(path, data, delimiter=",", header="t,fx,fy,fz,tx,ty,tz,q1,q2,q3,q4,q5,q6",
               comments="", fmt="%.17g")
    pick = read_pick(path, config)
    rot, pos = sensor_pose_from_joints(config.robot.model, q, config.robot.flange_to_sensor)
    np.testing.assert_allclose(pick.sensor2world_rot, rot, atol=1e-14)
    np.testing.assert_allclose(pick.sensor2world_pos, pos, atol=1e-14)
    assert [s.name for s in pick.streams] == ["wrench", "joints"]
    lines = _lines(path)
    cells = lines[30].split(",")
    cells[9] = "elbow"
    with pytest.raises(DataError, match=r"row 32: column q3: expected a number, found 'elbow'"):
        read_pick(_write_lines(path, [*lines[:5], "", *lines[5:30], ",".join(cells), *lines[31:]]),
                  config)


@pytest.mark.usefixtures("small_blocks")
def test_checks_hold_across_blocks(tmp_path, config):
    path = _good_csv(tmp_path)
    lines = _lines(path)
    assert len(lines) > 300  # many blocks of 2 kB
    reference = read_pick(path, config)
    # the fast and the line-by-line reader give the same pick, block boundaries and all
    slow = _write_lines(tmp_path / "slow.csv", [lines[0], "  ", *lines[1:]])
    _assert_same_pick(read_pick(slow, config), reference)
    swapped = [*lines[:250], lines[251], lines[250], *lines[252:]]
    with pytest.raises(DataError, match=r"row 252: t = .* s does not increase"):
        read_pick(_write_lines(path, swapped), config)
    cells = lines[280].split(",")
    cells[-1] = "3.0"
    nan_cells = lines[290].split(",")
    nan_cells[5] = "nan"
    bad = [*lines[:280], ",".join(cells), *lines[281:290], ",".join(nan_cells), *lines[291:]]
    # as when the whole file is checked at once: a value that is not finite outranks an
    # earlier bad quaternion
    with pytest.raises(DataError, match=r"row 291: column ty: not finite \(nan\)"):
        read_pick(_write_lines(path, bad), config)
    bad[290] = lines[290]
    with pytest.raises(DataError, match=r"row 281: columns qx,qy,qz,qw: quaternion norm"):
        read_pick(_write_lines(path, bad), config)


@pytest.mark.usefixtures("small_blocks")
def test_bad_byte_across_scan_blocks(tmp_path, config):
    path = _good_csv(tmp_path)
    text = path.read_bytes()
    # a valid two-byte character cut by the 1000-byte scan block is fine in a column pedloc
    # does not read; a lone continuation byte is not
    lines = text.split(b"\n")
    prefix = lines[0] + b",note\n" + lines[1] + b","
    row = prefix[len(lines[0]) + 6:] + b"a" * (999 - len(prefix)) + "é".encode()
    body = b"\n".join([lines[0] + b",note", row, *[ln + b",x" for ln in lines[2:-1]]]) + b"\n"
    path.write_bytes(body)
    assert body[999:1001] == "é".encode()
    assert read_pick(path, config).n_samples == len(lines) - 2
    path.write_bytes(body[:1000] + body[1001:])
    with pytest.raises(DataError, match=r"byte 999: not UTF-8 text"):
        read_pick(path, config)


@pytest.mark.usefixtures("small_blocks")
def test_a_clean_file_is_read_by_pyarrow_alone(tmp_path, config, monkeypatch):
    path = _good_csv(tmp_path)
    reference = read_pick(path, config)

    def refuse(*args, **kwargs):
        raise AssertionError("the line-by-line reader was used")

    monkeypatch.setattr(csv_pick, "_csv_blocks", refuse)
    lines = _lines(path)
    _assert_same_pick(read_pick(_write_lines(path, ["", lines[0], "", *lines[1:]], "\r\n"), config),
                      reference)


def test_a_link_inside_the_dataset_is_followed_but_dotdot_may_not_leave_it(tiny_dataset, tmp_path):
    # picks/ kept on a data disk, linked into the dataset: its picks are inside the dataset
    store = tmp_path / "disk"
    (tiny_dataset / "picks").rename(store)
    (tiny_dataset / "picks").symlink_to(store)
    ds = read_dataset(tiny_dataset)
    assert ds.pick_path(ds.trials[1]) == tiny_dataset / "picks" / "p1.csv"
    # a ".." after the link climbs out of the disk folder, not back into the dataset
    (tmp_path / "p1.csv").write_text("t\n")
    text = (tiny_dataset / "trials.csv").read_text().replace("picks/p1.csv", "picks/../p1.csv")
    (tiny_dataset / "trials.csv").write_text(text)
    ds = read_dataset(tiny_dataset)
    with pytest.raises(DataError, match=r"row 3: file: 'picks/\.\./p1\.csv' points outside") as info:
        ds.pick_path(ds.trials[1])
    assert info.value.status == "outside_dataset"


@pytest.mark.parametrize(
    ("file", "match", "status"),
    [("picks\\p1.csv", None, None),
     ("picks\\..\\..\\outside.csv", "points outside the dataset folder", "outside_dataset"),
     ("C:\\data\\p1.csv", "is an absolute path", "outside_dataset")],
)
def test_a_path_written_on_windows_names_its_folders(tiny_dataset, file, match, status):
    (tiny_dataset.parent / "outside.csv").write_text("t\n")
    text = (tiny_dataset / "trials.csv").read_text().replace("picks/p1.csv", file)
    (tiny_dataset / "trials.csv").write_text(text)
    ds = read_dataset(tiny_dataset)
    if match is None:
        assert ds.pick_path(ds.trials[1]) == tiny_dataset / "picks" / "p1.csv"
        return
    with pytest.raises(DataError, match=rf"trials\.csv: row 3: file: .*{match}") as info:
        ds.pick_path(ds.trials[1])
    assert info.value.status == status


def test_utf16_files_are_named_as_such(tmp_path, config):
    # Windows PowerShell's Out-File writes UTF-16 with a byte-order mark
    pick = _good_csv(tmp_path)
    pick.write_bytes(pick.read_text().encode("utf-16"))
    with pytest.raises(DataError, match=r"pick\.csv: UTF-16 text, expected a UTF-8 CSV file \(save it "
                                        r"as UTF-8\)$"):
        read_pick(pick, config)
    trials = tmp_path / "trials.csv"
    trials.write_bytes("trial,file,outcome,probe_x,probe_y,probe_z\n".encode("utf-16"))
    with pytest.raises(DataError, match=r"trials\.csv: UTF-16 text, expected a UTF-8 CSV file"):
        read_trials(trials)
    pick.write_bytes(b"t,fx\n\x00\x01")
    with pytest.raises(DataError, match=r"pick\.csv: binary data, expected a CSV text file$"):
        read_pick(pick, config)


def test_a_last_line_without_its_line_end_is_kept_with_a_note(tmp_path, config):
    """A file cut while written ends mid-line; cut within its last field the row still
    parses (qw 0.4994787 read as 0.49), so the pick says so rather than nothing."""
    path = _good_csv(tmp_path)
    whole = read_pick(path, config)
    assert csv_pick.UNENDED_NOTE not in whole.notes
    text = path.read_text()
    assert text.endswith("\n")
    path.write_text(text[:-3])  # the line end and the last two digits
    cut = read_pick(path, config)
    assert csv_pick.UNENDED_NOTE in cut.notes
    assert cut.stamp_s.shape == whole.stamp_s.shape
    path.write_text(text.replace("\n", "\r\n"))  # Windows line ends end lines too
    assert csv_pick.UNENDED_NOTE not in read_pick(path, config).notes
