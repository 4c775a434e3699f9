"""Bad input, every front door: each case gets one line of pedloc's own or a named status.

Never a traceback, a hang, or ``ok`` on garbage. API cases pin the message with
``pytest.raises(match=...)``; CLI cases run ``pedloc.cli.main`` and check that stderr is
one line and the exit code.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import pedloc
from pedloc.cli import main
from pedloc.config import Config, ModelConfig, SignalConfig, read_config
from pedloc.errors import ConfigError, DataError, FitError, PedlocError, UsageError
from pedloc.frames import quat_to_matrix
from pedloc.io import read_dataset, read_trials
from pedloc.model import StemModel
from pedloc.pick import make_pick
from pedloc.solvers import METHODS, CheckedMethod, check_estimate
from pedloc.window import WindowError

from ..conftest import DATASET_TOML, EXAMPLES, noiseless_pick, write_noiseless_dataset, write_pose_csv

CONFIG = Config(model=ModelConfig(stiffness=632.0, rest_length=0.08, fruit_in_sensor=(0.0, 0.0, 0.12)))
STEM = StemModel(stiffness=632.0, rest_length=0.08)
ALL_METHODS = sorted(METHODS)


def _arrays(**spike):
    """The noiseless pick's arrays, with ``field=(index, component, value)`` spikes."""
    p = noiseless_pick()
    arrays = {k: np.array(p[k], dtype=float) for k in ("t", "force_s", "torque_s", "pos", "quat")}
    for field, (i, j, value) in spike.items():
        arrays[field][i, j] = value
    return arrays


def _pick(**spike):
    a = _arrays(**spike)
    return make_pick(a["t"], a["force_s"], a["torque_s"], quat_to_matrix(a["quat"]), a["pos"],
                     source="spiked.csv")


@pytest.fixture(scope="module")
def clean():
    """The clean pick's window and each method's estimate on it."""
    window = pedloc.window_for(_pick(), CONFIG)
    return window, {m: pedloc.localize(_pick(), CONFIG, method=m) for m in ALL_METHODS}


def _one_line(capsys, argv, code_expected):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert err.count("\n") == 0, err
    assert code == code_expected, err
    return err


# --- the API: wrong types, None, ranges -------------------------------------------------

@pytest.mark.parametrize(("pick", "config", "kw", "error", "match"), [
    (None, CONFIG, {}, UsageError, r"pick: expected a pedloc Pick or the path"),
    (42, CONFIG, {}, UsageError, r"pick: expected a pedloc Pick or the path.*found a int"),
    ("", CONFIG, {}, UsageError, r"pick: expected"),
    ("PICK", None, {}, UsageError, r"config: expected a pedloc Config.*found None"),
    ("PICK", "dataset.toml", {}, UsageError, r"config: expected a pedloc Config.*found a str"),
    ("PICK", CONFIG, {"method": "nope"}, ConfigError, r"unknown method 'nope', expected one of"),
    ("PICK", CONFIG, {"method": None}, UsageError, r"method: expected a method name"),
    ("PICK", CONFIG, {"stiffness": -1}, ConfigError, r"stiffness: expected a number from 10"),
    ("PICK", CONFIG, {"stiffness": float("nan")}, ConfigError, r"stiffness: expected a number"),
    ("PICK", CONFIG, {"stiffness": float("inf")}, ConfigError, r"stiffness: expected a number"),
    ("PICK", CONFIG, {"stiffness": 1e300}, ConfigError, r"stiffness: .*found 1e\+300"),
    ("PICK", CONFIG, {"stiffness": "632"}, ConfigError, r"stiffness: expected a number, found '632'"),
    ("PICK", CONFIG, {"rest_length": -0.08}, ConfigError, r"rest_length: expected a number from 0.005"),
    ("PICK", CONFIG, {"rest_length": 1e-300}, ConfigError, r"rest_length: .*found 1e-300"),
    ("PICK", CONFIG, {"rest_length": 75}, ConfigError, r"rest_length: .*to 0.5 m, found 75"),
    ("PICK", CONFIG, {"pull_start_s": "0.4"}, UsageError, r"pull_start_s: expected a number"),
    ("PICK", replace(CONFIG, model=ModelConfig(stiffness=-5.0, rest_length=0.08)), {}, ConfigError,
     r"\[model\] stiffness: expected a number from 10"),
    ("PICK", replace(CONFIG, model=ModelConfig(632.0, 0.08, (0.0, 0.0, 5.0))), {}, ConfigError,
     r"\[model\] fruit_in_sensor: expected a point within 0.5 m of the sensor"),
    ("PICK", replace(CONFIG, model=ModelConfig(632.0, 0.08, (0.0, float("nan"), 0.1))), {},
     ConfigError, r"\[model\] fruit_in_sensor: expected finite numbers"),
    ("PICK", replace(CONFIG, signal=SignalConfig(tension_threshold=1e4)), {}, ConfigError,
     r"\[signal\] tension_threshold: expected a number from 0.1 to 200 N"),
])
def test_localize_misuse_one_line(pick, config, kw, error, match):
    if pick == "PICK":
        pick = _pick()
    with pytest.raises(error, match=match) as info:
        pedloc.localize(pick, config, **kw)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, PedlocError)


@pytest.mark.parametrize(("kw", "match"), [
    ({"stiffness": 0}, r"^stiffness: expected a number from 10 to 100000 N/m, found 0$"),
    ({"rest_length": float("-inf")}, r"^rest_length: expected a number from 0.005"),
    ({"stiffness": True}, r"^stiffness: expected a number, found True$"),
])
def test_stem_for_checks_overrides(kw, match):
    with pytest.raises(ConfigError, match=match):
        pedloc.stem_for(CONFIG, **kw)


# --- every registered method, the same misuse, the same error -------------------------

def _misuse_cases(window):
    pick = _pick()
    return [
        (lambda m: m.fit(pick, STEM), UsageError,
         r"window: expected a pedloc Window, found a Pick: window it first"),
        (lambda m: m.fit(None, STEM), UsageError, r"window: expected a pedloc Window, found None"),
        (lambda m: m.fit(np.zeros((5, 3)), STEM), UsageError, r"found a ndarray"),
        (lambda m: m.fit(window, None), UsageError, r"stem: expected a pedloc StemModel, found None"),
        (lambda m: m.fit(window, (632.0, 0.08)), UsageError, r"stem: expected a pedloc StemModel"),
        (lambda m: m.fit(window, StemModel(-1.0, 0.08)), ConfigError,
         r"stem.stiffness: expected a number from 10"),
        (lambda m: m.fit(window, StemModel(float("nan"), 0.08)), ConfigError,
         r"stem.stiffness: expected a number"),
        (lambda m: m.fit(window, StemModel(632.0, -0.08)), ConfigError,
         r"stem.rest_length: expected a number from 0.005"),
        (lambda m: m.fit(window, STEM, no_such_option=1), ConfigError,
         r"unknown option 'no_such_option', expected one of"),
        (lambda m: m.fit_batch([window, window], [STEM]), UsageError,
         r"expected one stem per window, found 2 window\(s\) and 1 stem\(s\)"),
        (lambda m: m.fit_batch(window, [STEM]), UsageError,
         r"windows: expected a sequence \(list or tuple\) of Window, found a Window"),
        (lambda m: m.fit_batch([window], None), UsageError, r"stems: expected a sequence"),
        (lambda m: m.fit_batch([window, pick], [STEM, STEM]), UsageError,
         r"windows\[1\]: expected a pedloc Window, found a Pick"),
        (lambda m: m.fit_batch([window], [StemModel(632.0, 75.0)]), ConfigError,
         r"stems\[0\].rest_length: .*found 75.0"),
    ]


N_MISUSE = 14


@pytest.mark.parametrize("method", ALL_METHODS)
@pytest.mark.parametrize("case", range(N_MISUSE))
def test_every_method_refuses_misuse_alike(clean, method, case):
    window, _ = clean
    call, error, match = _misuse_cases(window)[case]
    with pytest.raises(error, match=match) as info:
        call(METHODS[method])
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("method", ALL_METHODS)
def test_localize_many_refuses_mismatched_lengths(clean, method):
    window, _ = clean
    with pytest.raises(UsageError, match="one stem per window"):
        pedloc.localize_many([window] * 3, [STEM] * 2, method=method)


@pytest.mark.parametrize("method", ALL_METHODS)
def test_a_window_with_non_finite_data_is_non_finite(clean, method):
    window, _ = clean
    force = window.force_w.copy()
    force[3, 1] = np.inf
    with pytest.raises(FitError, match="force_w holds non-finite values") as info:
        METHODS[method].fit(replace(window, force_w=force), STEM)
    assert info.value.status == "non_finite"


# --- garbage results get a named status, single and batch ------------------------------

@pytest.mark.parametrize("method", ALL_METHODS)
@pytest.mark.parametrize(("position", "mse", "status"), [
    ((np.nan, 0.0, 0.0), 1.0, "non_finite"),
    (None, np.inf, "non_finite"),
    ((254.0, 414.0, -621.0), 1.0, "diverged"),
])
@pytest.mark.parametrize("batch", [False, True])
def test_garbage_from_any_method_is_not_ok(monkeypatch, clean, method, position, mse, status,
                                           batch):
    window, good = clean
    checked = METHODS[method]
    assert isinstance(checked, CheckedMethod)
    inner = checked.method

    def garbage(est):
        pos = est.position_w if position is None else np.array(position)
        return replace(est, position_w=pos, final_mse=mse)

    real_fit, real_batch = type(inner).fit, type(inner).fit_batch
    monkeypatch.setattr(type(inner), "fit", lambda self, w, s, **o: garbage(real_fit(self, w, s, **o)))
    monkeypatch.setattr(type(inner), "fit_batch",
                        lambda self, ws, ss, **o: [garbage(e) for e in real_batch(self, ws, ss, **o)])
    if batch:
        (est,) = pedloc.localize_many([window], [STEM], method=method)
    else:
        est = METHODS[method].fit(window, STEM)
    assert est.status == status
    assert not est.success
    assert est.message


def test_check_estimate_keeps_a_good_one(clean):
    _, good = clean
    for est in good.values():
        assert check_estimate(est) is est
        assert est.status == "ok"


# --- saturation: a lone spike moves neither method's estimate ------------------------

SPIKES = {
    "force 1e6 mid-window": {"force_s": (400, 0, 1e6)},
    "force 1e308 mid-window": {"force_s": (400, 2, 1e308)},
    "force -1e308 early in the window": {"force_s": (205, 1, -1e308)},
    "torque 1e6 mid-window": {"torque_s": (450, 1, 1e6)},
    "force 1e6 in the still hand's tare": {"force_s": (150, 0, 1e6)},
    "torque 1e308 in the tare": {"torque_s": (170, 2, 1e308)},
}


@pytest.mark.parametrize("method", ALL_METHODS)
@pytest.mark.parametrize("spike", sorted(SPIKES))
def test_a_lone_spike_does_not_move_the_estimate(clean, method, spike):
    _, good = clean
    est = pedloc.localize(_pick(**SPIKES[spike]), CONFIG, method=method)
    assert est.status in ("ok", "saturated")
    if est.status == "ok":
        assert np.linalg.norm(est.position_w - good[method].position_w) < 1e-4


@pytest.mark.parametrize("method", ALL_METHODS)
def test_a_spike_beyond_the_rated_range_is_left_out(clean, method):
    _, good = clean
    config = replace(CONFIG, signal=SignalConfig(force_range_n=500.0, torque_range_nm=50.0))
    est = pedloc.localize(_pick(force_s=(400, 0, 600.0)), config, method=method)
    assert est.window.saturated_index == (400,)
    assert np.linalg.norm(est.position_w - good[method].position_w) < 1e-4


def test_a_window_mostly_beyond_the_rated_range_is_saturated():
    config = replace(CONFIG, signal=SignalConfig(force_range_n=2.0))
    with pytest.raises(WindowError, match=r"samples (\(t = .*\) )?are saturated") as info:
        pedloc.window_for(_pick(), config)
    assert info.value.status == "saturated"


@pytest.mark.parametrize("method", ALL_METHODS)
@pytest.mark.parametrize("at", [150, 400])
def test_a_position_of_1e300_is_never_ok(method, at):
    try:
        est = pedloc.localize(_pick(pos=(at, 0, 1e300)), CONFIG, method=method)
    except PedlocError as exc:
        status, message = exc.status, str(exc)
    else:
        status, message = est.status, est.message
    assert status in ("non_finite", "diverged", "threshold_not_reached", "no_still_segment",
                      "window_too_short"), status
    assert "\n" not in message


@pytest.mark.parametrize(("field", "name"), [("force_s", "force"), ("torque_s", "torque"),
                                             ("pos", "position")])
def test_non_finite_samples_name_row_and_field(field, name):
    a = _arrays(**{field: (42, 1, np.nan)})
    with pytest.raises(DataError, match=rf"^spiked.csv: row 44: {name} is not finite$"):
        make_pick(a["t"], a["force_s"], a["torque_s"], quat_to_matrix(a["quat"]), a["pos"],
                  source="spiked.csv", row_offset=2)


# --- dataset.toml -----------------------------------------------------------------------

@pytest.mark.parametrize(("old", "new", "match"), [
    ("rest_length = 0.08", "rest_length = 75", r"\[model\] rest_length: expected a number from "
                                               r"0.005 to 0.5 m, found 75"),
    ("rest_length = 0.08", "rest_length = 1e-300", r"\[model\] rest_length: .*found 1e-300"),
    ("stiffness = 632.0", "stiffness = 1e300", r"\[model\] stiffness: .*found 1e\+300"),
    ("stiffness = 632.0", "stiffness = inf", r"\[model\] stiffness: expected a number from 10"),
    ("fruit_in_sensor = [0.0, 0.0, 0.12]", "fruit_in_sensor = [0.0, 0.0, 120.0]",
     r"\[model\] fruit_in_sensor: expected a point within 0.5 m of the sensor"),
    ("tension_threshold = 5.0", "tension_threshold = 0.01",
     r"\[signal\] tension_threshold: expected a number from 0.1 to 200 N"),
    ("tension_threshold = 5.0", "tension_threshold = 500",
     r"\[signal\] tension_threshold: .*found 500"),
    ("force_sign = 1", "force_sign = 1\nforce_range_n = -5",
     r"\[signal\] force_range_n: expected a number from 1 to 100000 N"),
    ("force_sign = 1", "force_sign = 1\ntorque_range_nm = \"big\"",
     r"\[signal\] torque_range_nm: expected a number, found 'big'"),
    ("force_sign = 1", "force_sign = 1\nforce_range_n = nan", r"\[signal\] force_range_n: expected"),
    ('model = "ur5e"\n', "", r"\[robot\] model: missing \(required once \[robot\] is given\)"),
    ('model = "ur5e"', 'model = ""', r"\[robot\] model: expected a robot model name"),
    ("flange_to_sensor = [0.0, 0.0, 0.0375, 0.0, 0.0, 0.0]\n", "",
     r"\[robot\] flange_to_sensor: missing"),
    ("[model]", "[model", r"not valid TOML"),
])
def test_bad_dataset_toml_one_line(tmp_path, old, new, match):
    path = tmp_path / "dataset.toml"
    assert old in DATASET_TOML
    path.write_text(DATASET_TOML.replace(old, new))
    with pytest.raises(ConfigError, match=match) as info:
        read_config(path)
    assert "\n" not in str(info.value)


def test_dataset_toml_permission_denied_in_words(monkeypatch, tmp_path):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML)

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(ConfigError, match=r"dataset.toml: permission denied") as info:
        read_config(path)
    assert "Errno" not in str(info.value)


def test_dataset_toml_a_directory(tmp_path):
    (tmp_path / "dataset.toml").mkdir()
    with pytest.raises(ConfigError, match=r"is a directory, expected dataset\.toml"):
        read_config(tmp_path / "dataset.toml")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_dataset_toml_a_fifo_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "dataset.toml")
    with pytest.raises(ConfigError, match="not a regular file"):
        read_config(tmp_path / "dataset.toml")


def test_dataset_toml_a_symlink_loop(tmp_path):
    (tmp_path / "dataset.toml").symlink_to(tmp_path / "dataset.toml")
    with pytest.raises(ConfigError, match=r"dataset.toml: cannot be read \(a loop of symbolic "
                                          r"links\)|dataset.toml: not a regular file"):
        read_config(tmp_path / "dataset.toml")


def test_joint_form_pick_without_robot_section_is_refused(tmp_path):
    text = (EXAMPLES / "dataset.toml").read_text()
    head, _, tail = text.partition("[robot]")
    _, _, rest = tail.partition("[ros]")
    (tmp_path / "dataset.toml").write_text(head + "[ros]" + rest)
    config = read_config(tmp_path / "dataset.toml")
    with pytest.raises(ConfigError, match=r"dataset.toml: \[robot\]: missing; .*pick_009.csv "
                                          r"\(a joint-form pick\) needs the arm's model"):
        pedloc.read_pick(EXAMPLES / "picks" / "pick_009.csv", config)


def test_joint_states_bag_without_robot_section_is_refused(tmp_path):
    config = read_config(EXAMPLES / "dataset.toml")
    config = replace(config, robot=type(config.robot)(), path=tmp_path / "dataset.toml")
    messages = []
    for name in ("pick_001", "pick_004.bag", "pick_005", "pick_006", "pick_007"):
        try:
            pedloc.read_pick(EXAMPLES / "picks" / name, config)
        except ConfigError as exc:
            messages.append(str(exc))
    assert messages  # the examples record joint states in at least one bag
    assert all("[robot]: missing" in m for m in messages)


# --- picks: what is not a regular file or a bag folder -------------------------------

@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_pick_is_refused_without_opening(capsys, tmp_path):
    os.mkfifo(tmp_path / "pick.csv")
    err = _one_line(capsys, ["fit", str(tmp_path / "pick.csv"), "--config",
                             str(EXAMPLES / "dataset.toml")], 1)
    assert "not a regular file or a ROS 2 bag folder" in err


@pytest.mark.skipif(not Path("/dev/null").exists(), reason="no /dev/null")
def test_a_device_pick_is_refused(capsys):
    err = _one_line(capsys, ["fit", "/dev/null", "--config", str(EXAMPLES / "dataset.toml")], 1)
    assert "not a regular file" in err


def test_a_symlink_loop_pick(capsys, tmp_path):
    (tmp_path / "loop.csv").symlink_to(tmp_path / "loop.csv")
    err = _one_line(capsys, ["fit", str(tmp_path / "loop.csv"), "--config",
                             str(EXAMPLES / "dataset.toml")], 1)
    assert "a loop of symbolic links" in err
    assert "RuntimeError" not in err
    assert "Errno" not in err


def _bag_copy(tmp_path):
    bag = tmp_path / "bag"
    shutil.copytree(EXAMPLES / "picks" / "pick_001", bag)
    return bag


@pytest.mark.parametrize(("breakage", "match"), [
    ("no metadata", "a directory without metadata.yaml is not a ROS 2 bag"),
    ("garbage metadata", "cannot be read as a ROS bag"),
    ("corrupt db3", "cannot be read as a ROS bag"),
    ("empty db3", "cannot be read as a ROS bag"),
])
def test_an_unreadable_bag_folder_one_line(capsys, tmp_path, breakage, match):
    bag = _bag_copy(tmp_path)
    db3 = next(bag.glob("*.db3"))
    if breakage == "no metadata":
        (bag / "metadata.yaml").unlink()
    elif breakage == "garbage metadata":
        (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n  : : :")
    elif breakage == "corrupt db3":
        db3.write_bytes(b"SQLite format 3\x00" + os.urandom(3000))
    else:
        db3.write_bytes(b"")
    err = _one_line(capsys, ["fit", str(bag), "--config", str(EXAMPLES / "dataset.toml")], 1)
    assert match in err
    assert "Errno" not in err


def test_a_bag_folder_without_permission_in_words(capsys, monkeypatch, tmp_path):
    bag = _bag_copy(tmp_path)
    monkeypatch.setattr("pedloc.io.readers.os.access", lambda *a, **k: False)
    err = _one_line(capsys, ["fit", str(bag), "--config", str(EXAMPLES / "dataset.toml")], 1)
    assert "cannot be read (permission denied)" in err


# --- the command line -------------------------------------------------------------------

@pytest.fixture
def pick_csv(tmp_path):
    return write_pose_csv(tmp_path / "p.csv", noiseless_pick())


@pytest.fixture
def toml(tmp_path):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML)
    return path


@pytest.mark.parametrize(("flags", "match"), [
    (["--stiffness", "1e300"], r"--stiffness: expected a number from 10 to 100000 N/m"),
    (["--stiffness", "nan"], r"--stiffness: expected a number"),
    (["--stiffness", "-1"], r"--stiffness: expected a number from 10"),
    (["--rest-length", "1e-300"], r"--rest-length: expected a number from 0.005 to 0.5 m"),
    (["--rest-length", "75"], r"--rest-length: .*found 75.0"),
    (["--rest-length", "-0.08"], r"--rest-length: expected"),
])
def test_fit_out_of_range_flags_exit_2(capsys, pick_csv, toml, flags, match):
    err = _one_line(capsys, ["fit", str(pick_csv), "--config", str(toml), *flags], 2)
    assert re.search(match, err), err


@pytest.mark.parametrize(("old", "new", "match"), [
    ("rest_length = 0.08", "rest_length = 75", "[model] rest_length"),
    ("[model]", "[model", "not valid TOML"),
])
def test_fit_bad_dataset_toml_exit_2(capsys, pick_csv, toml, old, new, match):
    toml.write_text(DATASET_TOML.replace(old, new))
    err = _one_line(capsys, ["fit", str(pick_csv), "--config", str(toml)], 2)
    assert match in err


def test_fit_dataset_toml_a_directory_exit_2(capsys, pick_csv, tmp_path):
    (tmp_path / "cfgdir").mkdir()
    err = _one_line(capsys, ["fit", str(pick_csv), "--config", str(tmp_path / "cfgdir")], 2)
    assert "is a directory" in err


def _strict_json(text):
    def refuse(constant):
        raise AssertionError(f"not strict JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


def test_fit_json_of_a_spiked_pick_is_ok_and_strict(capsys, tmp_path, toml):
    a = _arrays(force_s=(400, 0, 1e308))
    data = np.column_stack([a["t"], a["force_s"], a["torque_s"], a["pos"], a["quat"]])
    path = tmp_path / "spiked.csv"
    np.savetxt(path, data, delimiter=",", header="t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw",
               comments="", fmt="%.12g")
    assert main(["fit", str(path), "--config", str(toml), "--json"]) == 0
    rec = _strict_json(capsys.readouterr().out)
    assert rec["status"] == "ok"
    assert rec["window"]["saturated_samples"] == 1


@pytest.mark.parametrize("method", ALL_METHODS)
def test_fit_json_of_garbage_is_strict_not_ok_and_exits_1(capsys, tmp_path, toml, method):
    a = _arrays(pos=(400, 0, 1e300))
    data = np.column_stack([a["t"], a["force_s"], a["torque_s"], a["pos"], a["quat"]])
    path = tmp_path / "garbage.csv"
    np.savetxt(path, data, delimiter=",", header="t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw",
               comments="", fmt="%.17g")
    code = main(["fit", str(path), "--config", str(toml), "--json", "--method", method])
    captured = capsys.readouterr()
    rec = _strict_json(captured.out)
    assert code == 1
    assert rec["status"] != "ok"
    assert rec["x"] is None
    assert captured.err.strip().count("\n") == 0


def test_fit_text_of_garbage_exits_1_with_one_line(capsys, tmp_path, toml):
    a = _arrays(pos=(400, 0, 1e300))
    data = np.column_stack([a["t"], a["force_s"], a["torque_s"], a["pos"], a["quat"]])
    path = tmp_path / "garbage.csv"
    np.savetxt(path, data, delimiter=",", header="t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw",
               comments="", fmt="%.17g")
    err = _one_line(capsys, ["fit", str(path), "--config", str(toml), "--method", "paper"], 1)
    assert "non_finite" in err or "diverged" in err


def test_fit_joint_pick_without_robot_exit_2(capsys, tmp_path):
    text = (EXAMPLES / "dataset.toml").read_text()
    head, _, tail = text.partition("[robot]")
    _, _, rest = tail.partition("[ros]")
    (tmp_path / "dataset.toml").write_text(head + "[ros]" + rest)
    err = _one_line(capsys, ["fit", str(EXAMPLES / "picks" / "pick_009.csv"), "--config",
                             str(tmp_path / "dataset.toml")], 2)
    assert "[robot]: missing" in err


def test_ascii_terminal_degrades_gracefully(pick_csv, toml):
    env = {**os.environ, "PYTHONIOENCODING": "ascii",
           "PYTHONPATH": str(Path(pedloc.__file__).parents[1])}
    run = subprocess.run([sys.executable, "-m", "pedloc.cli", "fit", str(pick_csv), "--config",
                          str(toml)], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    assert "N^2" in run.stdout


# --- trials.csv ---------------------------------------------------------------------------

HEADER = "trial,file,outcome,probe_x,probe_y,probe_z,stiffness,rest_length"


@pytest.mark.parametrize(("text", "match"), [
    (HEADER + "\n\n\np0,picks/p0.csv,escaped,0,0,0,,\n", r"row 4: column outcome: unknown label"),
    (HEADER + "\np0,picks/p0.csv,success,0,0,0,1e300,\n", r"row 2: column stiffness: expected a "
                                                          r"number from 10 to 100000 N/m"),
    (HEADER + "\n\np0,picks/p0.csv,success,0,0,0,,75\n", r"row 3: column rest_length: .*found 75.0"),
    (HEADER + "\np0,picks/p0.csv,success,0,0,0,,nan\n", r"row 2: column rest_length: expected"),
    (HEADER + "\np0,picks/p0.csv,success,0,0,0,-1,\n", r"row 2: column stiffness: expected"),
    (HEADER + ",trial\np0,picks/p0.csv,success,0,0,0,,,x\n",
     r"row 1: column 'trial' appears twice in the header"),
    ("\n\n" + HEADER + "\n\np0,picks/p0.csv,success,0,,0,,\n", r"row 5: column probe_y: empty"),
])
def test_trials_csv_rows_are_file_lines(tmp_path, text, match):
    (tmp_path / "trials.csv").write_text(text)
    with pytest.raises(DataError, match=match):
        read_trials(tmp_path / "trials.csv")


def test_trials_csv_a_fifo(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    os.mkfifo(tmp_path / "trials.csv")
    with pytest.raises(DataError, match="not a regular file"):
        read_trials(tmp_path / "trials.csv")


# --- evaluate: non-ok rows are not localised and stay out of the tables ---------------

@pytest.fixture
def spoiled_dataset(tmp_path):
    root = write_noiseless_dataset(tmp_path / "ds", [
        ("p0", (0.3, -1.2, 0.4), (0.2, 0.0, 1.0), "success"),
        ("p1", (0.2, -0.3, 1.0), (0.1, 0.3, 1.0), "success"),
        ("p2", (0.3, -1.2, 0.4), (0.2, 0.0, 1.0), "success")])
    path = root / "picks" / "p1.csv"
    lines = path.read_text().splitlines()
    cells = lines[260].split(",")
    cells[7] = "1e300"  # px
    lines[260] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    (root / "picks" / "loop.csv").symlink_to(root / "picks" / "loop.csv")
    with (root / "trials.csv").open("a") as fh:
        fh.write("p3,picks/loop.csv,failed,,,\n")
    return root


@pytest.mark.parametrize("method", ALL_METHODS)
def test_evaluate_keeps_garbage_out_of_the_tables(spoiled_dataset, tmp_path, method, capsys):
    out = tmp_path / "out"
    assert main(["evaluate", str(spoiled_dataset), "--out", str(out), "--method", method,
                 "--no-figures", "--no-progress"]) == 0
    rows = (out / "estimates.csv").read_text().splitlines()
    header = rows[0].split(",")
    by_trial = {r.split(",")[0]: dict(zip(header, r.split(","), strict=False)) for r in rows[1:]}
    assert by_trial["p1"]["status"] in ("non_finite", "diverged")
    assert by_trial["p1"]["x"] == ""
    assert by_trial["p1"]["final_mse"] == ""
    assert by_trial["p3"]["status"] == "unreadable"
    assert "RuntimeError" not in rows[-1]
    assert "loop of symbolic links" in rows[-1]
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["success"]["localised"] == 2
    assert summary["status_counts"]["ok"] == 2


def test_read_dataset_non_regular_trials(tmp_path):
    root = tmp_path / "ds"
    root.mkdir()
    (root / "dataset.toml").write_text(DATASET_TOML)
    (root / "trials.csv").mkdir()
    with pytest.raises(DataError, match=r"not a regular file, expected trials\.csv"):
        read_dataset(root)
