"""dataset.toml: reading, defaults, one-line errors for bad values."""

from __future__ import annotations

import pytest

from pedloc.config import read_config
from pedloc.errors import ConfigError

from .conftest import DATASET_TOML, EXAMPLES


def test_example_config_reads():
    cfg = read_config(EXAMPLES / "dataset.toml")
    assert cfg.model.stiffness == 632.0
    assert cfg.model.rest_length == 0.075
    assert cfg.model.fruit_in_sensor == (0.012, 0.0, 0.135)
    assert cfg.robot.model == "ur5e"
    assert cfg.ros.wrench_topic == "/wrench"


@pytest.mark.parametrize(
    ("replace", "match"),
    [
        (("stiffness = 632.0", "stiffness = -1.0"), r"\[model\] stiffness: expected a number from 10 to"),
        (("stiffness = 632.0", 'stiffness = "stiff"'), r"\[model\] stiffness: expected a number"),
        (("rest_length = 0.08", "rest_length = 0"), r"\[model\] rest_length: expected a number from 0.005"),
        (("fruit_in_sensor = [0.0, 0.0, 0.12]", "fruit_in_sensor = [0.0, 0.12]"),
         r"\[model\] fruit_in_sensor: expected a list of 3 numbers"),
        (("force_sign = 1", "force_sign = 2"), r"\[signal\] force_sign: expected 1 or -1"),
        (("tension_threshold = 5.0", "tension_threshold = nan"),
         r"\[signal\] tension_threshold: expected a number from 0.1 to 200 N"),
        (("rest_length = 0.08\n", ""), r"\[model\] rest_length: missing \(required\)"),
        (("[signal]", "[signal"), "not valid TOML"),
        (("[0.0, 0.0, 0.0375, 0.0, 0.0, 0.0]", "[0.0, 0.0, 37.5, 0.0, 0.0, 0.0]"),
         r"\[robot\] flange_to_sensor: expected x y z within 0.5 m of tool0 \(metres\), "
         r"found \[0.0, 0.0, 37.5\]$"),
        (("[0.0, 0.0, 0.0375, 0.0, 0.0, 0.0]", "[0.0, 0.0, 0.0375, 0.0, 0.0, 90]"),
         r"\[robot\] flange_to_sensor: expected roll pitch yaw within 2 pi \(radians\), "
         r"found \[0.0, 0.0, 90.0\]$"),
        (('model = "ur5e"', 'model = "ur5"'),
         r"\[robot\] model: expected one of ur3e, ur5e, ur10e, ur16e, found 'ur5'$"),
    ],
)
def test_bad_config_one_line(tmp_path, replace, match):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML.replace(*replace))
    with pytest.raises(ConfigError, match=match) as info:
        read_config(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_the_robot_model_is_its_name_whatever_the_case_and_spaces(tmp_path):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML.replace('model = "ur5e"', 'model = " UR10e "'))
    assert read_config(path).robot.model == "ur10e"


def test_missing_config(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        read_config(tmp_path / "dataset.toml")


def test_unknown_key_warns(tmp_path):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML + "stifness = 3\n")
    with pytest.warns(UserWarning, match=r"\[robot\] stifness: unknown key"):
        read_config(path)


def test_calibration_spread_of_the_stem_end_is_a_fused_prior():
    """``[calibration] fruit_offset_sigma_m`` sets the fused method's prior on the stem
    end's offset, and is range-checked like the other spreads."""
    from pedloc.config import config_from_mapping

    model = {"stiffness": 632.0, "rest_length": 0.08, "fruit_in_sensor": [0.0, 0.0, 0.12]}
    cfg = config_from_mapping({"model": model, "calibration": {"fruit_offset_sigma_m": 0.027}})
    assert cfg.calibration.fused_options() == {"fruit_offset_sigma_m": 0.027}
    with pytest.raises(ConfigError, match=r"d.toml: \[calibration\] fruit_offset_sigma_m: "
                                          r"expected a number from 0 to 0.1 m"):
        config_from_mapping({"model": model, "calibration": {"fruit_offset_sigma_m": 0.5}},
                            source="d.toml")


def test_robot_model_is_matched_without_case_or_spaces(tmp_path):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML.replace('model = "ur5e"', 'model = " UR5e "'))
    assert read_config(path).robot.model == "ur5e"


def test_a_byte_order_mark_is_not_part_of_the_toml(tmp_path):
    # trials.csv and pick CSVs may start with one; dataset.toml saved by the same editor too
    path = tmp_path / "dataset.toml"
    path.write_bytes(b"\xef\xbb\xbf" + DATASET_TOML.replace("\n", "\r\n").encode())
    assert read_config(path).model.stiffness == 632.0


@pytest.mark.parametrize(("value", "ok"), [('"left_"', True), ('""', True), ("5", False),
                                           ('" left_"', False)])
def test_the_joint_prefix_is_read_or_refused_in_one_line(tmp_path, value, ok):
    path = tmp_path / "dataset.toml"
    path.write_text(DATASET_TOML + f"\n[ros]\njoint_prefix = {value}\n")
    if ok:
        assert read_config(path).ros.joint_prefix == value.strip('"')
    else:
        with pytest.raises(ConfigError, match=r"\[ros\] joint_prefix: expected a joint name "
                                              r"prefix .*, found"):
            read_config(path)


_MODEL = {"stiffness": 632.0, "rest_length": 0.08, "fruit_in_sensor": [0.0, 0.0, 0.12]}


def test_a_calibrations_prior_is_read_and_gives_back_the_config_it_started_from():
    """``[calibration.prior]`` is what a calibration started from: ``uncalibrated()``
    puts [model] and [calibration] back as they were; unset keys stay unset."""
    from pedloc.config import CalibrationConfig, config_from_mapping

    c = [[1.0 if i == j else 0.0 for j in range(6)] for i in range(6)]
    c[3][1] = 0.01
    cfg = config_from_mapping({
        "model": {"stiffness": 410.0, "rest_length": 0.071, "fruit_in_sensor": [0.004, 0, 0.1]},
        "calibration": {"rest_length_sigma_m": 0.012, "wrench_correction": c,
                        "prior": {**_MODEL, "stiffness_rel_sigma": 0.3}}})
    before = cfg.uncalibrated()
    assert before.model.stiffness == 632.0
    assert before.model.rest_length == 0.08
    assert before.model.fruit_in_sensor == (0.0, 0.0, 0.12)
    assert before.calibration == CalibrationConfig(stiffness_rel_sigma=0.3)
    assert before.signal == cfg.signal
    assert before.ros == cfg.ros
    assert before.uncalibrated() == before  # nothing recorded: as it is
    plain = config_from_mapping({"model": _MODEL})
    assert not plain.calibration.is_set
    assert plain.uncalibrated() is plain


@pytest.mark.parametrize(("prior", "match"), [
    ({"stiffness": 632.0, "rest_length": 0.08}, r"\[calibration.prior\] fruit_in_sensor: "
                                                r"missing"),
    ({**_MODEL, "rest_length": -0.08}, r"\[calibration.prior\] rest_length: expected"),
    ({**_MODEL, "wrench_correction": [1.0] * 35}, r"\[calibration.prior\] wrench_correction: "
                                                  r"expected a 6x6 matrix"),
    (5, r"\[calibration.prior\] must be a table"),
])
def test_a_bad_calibration_prior_is_refused_in_one_line(prior, match):
    from pedloc.config import config_from_mapping

    with pytest.raises(ConfigError, match=match):
        config_from_mapping({"model": _MODEL, "calibration": {"prior": prior}})


def test_an_unknown_key_of_the_calibration_prior_warns():
    from pedloc.config import config_from_mapping

    with pytest.warns(UserWarning, match=r"\[calibration.prior\] stifness: unknown key"):
        config_from_mapping({"model": _MODEL, "calibration": {"prior": {**_MODEL,
                                                                        "stifness": 1}}})
