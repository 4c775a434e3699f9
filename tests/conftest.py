"""Shared fixtures: tiny datasets built in tmp_path, the example recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pedloc.frames import matrix_to_quat, rpy_to_matrix

#: The example recordings kept in the repository (``examples/`` at its root, also used by
#: the README's examples); every test and bench script finds them through these names.
#: The repository's root folder (its README, its examples).
REPO_ROOT = Path(__file__).resolve().parents[1]
EXAMPLES_ROOT = REPO_ROOT / "examples"
#: Nine picks from a proxy orchard, in every recording form pedloc reads.
EXAMPLES = EXAMPLES_ROOT / "proxy_picks"
#: One noiseless pick on which the paper method once stopped early.
EARLY_STOP = EXAMPLES_ROOT / "paper_early_stop"

DATASET_TOML = """\
[model]
stiffness = 632.0
rest_length = 0.08
fruit_in_sensor = [0.0, 0.0, 0.12]
[signal]
tension_threshold = 5.0
force_sign = 1
[robot]
model = "ur5e"
flange_to_sensor = [0.0, 0.0, 0.0375, 0.0, 0.0, 0.0]
"""


def noiseless_pick(
    *,
    r_o=(0.6, 0.05, 0.5),
    stem_dir=(0.2, 0.0, 1.0),
    rpy=(0.3, -1.2, 0.4),
    k=632.0,
    l=0.08,
    fruit_in_sensor=(0.0, 0.0, 0.12),
    speed=0.03,
    still_s=0.4,
    duration_s=1.2,
    rate_hz=500.0,
    gravity_tare=(1.0, -2.0, -9.0),
):
    """A pick drawn from the paper's own model: a rigid grasp pulled straight back.

    The hand stays still for `still_s`, then moves along −z_S at constant `speed`.
    The recorded force is the stem's spring force (tension only) plus a constant
    weight (in {S}), the torque the stem force's moment about {S}'s origin applied
    at the fruit centre plus the weight's moment.

    Returns a dict with the arrays and the truth.
    """
    rot = rpy_to_matrix(rpy)
    u = np.asarray(stem_dir, float)
    u /= np.linalg.norm(u)
    r_o = np.asarray(r_o, float)
    fruit0 = r_o - l * u
    c = np.asarray(fruit_in_sensor, float)
    p0 = fruit0 - rot @ c
    pull = -rot[:, 2]
    if pull @ (-u) < 0:  # keep the stem tensioning from the start
        raise ValueError("pull direction would slacken the stem")
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    s = speed * np.clip(t - still_s, 0.0, None)
    pos = p0 + s[:, None] * pull
    fruit = pos + rot @ c
    d = r_o - fruit
    dist = np.linalg.norm(d, axis=1)
    f_w = (k * np.clip(dist - l, 0.0, None))[:, None] * d / dist[:, None]
    tau_w = np.cross(fruit, f_w)
    f_s = f_w @ rot  # R^T f
    tau_s = (tau_w - np.cross(pos, f_w)) @ rot
    g = np.asarray(gravity_tare, float)
    f_s = f_s + g
    tau_s = tau_s + np.cross([0.0, 0.0, 0.05], g)
    quat = np.tile(matrix_to_quat(rot), (t.size, 1))
    return {"t": t, "force_s": f_s, "torque_s": tau_s, "pos": pos, "quat": quat,
            "r_o": r_o, "fruit0": fruit0, "rot": rot}


def write_pose_csv(path: Path, pick: dict) -> Path:
    data = np.column_stack([pick["t"], pick["force_s"], pick["torque_s"], pick["pos"], pick["quat"]])
    header = "t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw"
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.12g")
    return path


def write_noiseless_dataset(root: Path, trials: list[tuple[str, tuple, tuple, str]]) -> Path:
    """A dataset folder of noiseless pose-form picks, each trial (name, rpy, stem
    direction, outcome) probed at its true r_O."""
    (root / "picks").mkdir(parents=True)
    (root / "dataset.toml").write_text(DATASET_TOML)
    rows = ["trial,file,outcome,probe_x,probe_y,probe_z"]
    for name, rpy, stem, outcome in trials:
        pick = noiseless_pick(rpy=rpy, stem_dir=stem)
        write_pose_csv(root / "picks" / f"{name}.csv", pick)
        rows.append(f"{name},picks/{name}.csv,{outcome},"
                    + ",".join(f"{v:.9f}" for v in pick["r_o"]))
    (root / "trials.csv").write_text("\n".join(rows) + "\n")
    return root


@pytest.fixture
def tiny_dataset(tmp_path: Path) -> Path:
    """A dataset folder with two noiseless pose-form picks."""
    return write_noiseless_dataset(tmp_path / "ds", [
        ("p0", (0.3, -1.2, 0.4), (0.2, 0.0, 1.0), "success"),
        ("p1", (0.2, -0.3, 1.0), (0.1, 0.3, 1.0), "success")])
