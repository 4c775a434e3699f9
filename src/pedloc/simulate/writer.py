"""Writing a simulated dataset in SPEC.md's format.

The folder holds ``dataset.toml`` (the nominal model), ``trials.csv``,
``picks/<trial>.csv`` (``t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw``: wrench in {S},
torque about {S}'s origin, pose of {S} in {W}, quaternion x y z w), and beside them
``truth.csv`` (one :class:`~pedloc.simulate.result.PickTruth` row per pick) and
``simulation.toml`` (seed and parameters) — pedloc itself reads neither.

Numbers are written with ``%.9g`` (1 nm, 10 nN, 10 ns at the magnitudes involved). The
folder is written into a temporary sibling and renamed into place, so an error leaves
nothing half-written. Other recording forms (joint CSV, ROS bags) are further writers
of the same :class:`~pedloc.simulate.result.SimResult`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..errors import ConfigError
from ..io.atomic import atomic_folder, check_output_folder
from .formats import FLOAT_FORMAT, write_pick
from .result import SimResult

__all__ = ["check_target", "write_dataset"]


def check_target(out_dir: Path, *, overwrite: bool) -> None:
    """Refuse an existing `out_dir` unless `overwrite` (before any work is done).

    An empty folder may always be used; with `overwrite`, a folder is replaced only if
    it holds nothing but an earlier output of pedloc, as its manifest proves
    (:func:`pedloc.io.atomic.check_output_folder`).

    Raises
    ------
    ConfigError
        If `out_dir` exists and `overwrite` is false, or it may not be replaced.
    """
    if (out_dir.is_dir() and not out_dir.is_symlink() and any(out_dir.iterdir())
            and not overwrite):
        raise ConfigError(f"--out: {out_dir} already exists (use --overwrite to replace it)")
    check_output_folder(out_dir, replace_dataset=True)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return FLOAT_FORMAT % float(value)
    return str(value)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    text = str(value).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{text}"'


def _toml_table(name: str, values: Mapping[str, Any], comments: Mapping[str, str]) -> str:
    lines = [f"[{name}]"]
    for key, value in values.items():
        line = f"{key} = {_toml_value(value)}"
        if key in comments:
            line = f"{line:<40} # {comments[key]}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def dataset_toml(result: SimResult) -> str:
    """The text of ``dataset.toml`` for `result`."""
    m = result.nominal
    head = (f"# Simulated proxy orchard (pedloc simulate, seed {result.seed}"
            f"{', ideal' if result.ideal else ''}); truth.csv holds what was drawn.\n")
    return "\n".join([
        head + _toml_table("model", {
            "stiffness": m.stiffness, "rest_length": m.rest_length,
            "fruit_in_sensor": list(m.fruit_in_sensor)},
            {"stiffness": "k, N/m (nominal)", "rest_length": "l, m (nominal)",
             "fruit_in_sensor": "fruit centre r_a in {S}, m (nominal grasp)"}),
        _toml_table("signal", {"tension_threshold": m.tension_threshold,
                               "force_sign": m.force_sign},
                    {"tension_threshold": "N", "force_sign": "+1: what the environment "
                                                             "exerts on the hand"}),
        _toml_table("robot", {"model": m.robot_model,
                              "flange_to_sensor": list(m.flange_to_sensor)},
                    {"flange_to_sensor": "{S} in tool0: x y z (m), roll pitch yaw (rad)"}),
        _toml_table("ros", {"wrench_topic": m.wrench_topic, "pose_topic": m.pose_topic,
                            "joint_states_topic": m.joint_states_topic}, {}),
    ])


def simulation_toml(result: SimResult) -> str:
    """The text of ``simulation.toml``: how to make this dataset again."""
    run = {"seed": result.seed, "ideal": result.ideal,
           "n_success": len(result.outcome("success")),
           "n_failed": len(result.outcome("failed")),
           "redraws": result.redraws, "pedloc_version": __version__}
    text = ("# pedloc simulate: the run and its parameters (pedloc does not read this file)\n"
            + _toml_table("run", run, {}) + "\n"
            + _toml_table("params", result.params.as_dict(), {}))
    if result.params.sensor_crosstalk > 0 or result.params.grasp_offset_m > 0:
        # What the dataset drew once. SPEC's [calibration] wrench_correction C is defined
        # by W = C W_recorded; this is the true M with W_recorded = M W_true, so C = M^-1.
        drawn = {"sensor_matrix": [list(map(float, r)) for r in result.sensor_matrix],
                 "grasp_offset_s": list(result.grasp_offset_s)}
        text += "\n" + _toml_table("drawn", drawn, {
            "sensor_matrix": "true M (rows): W_recorded = M W_true, W = (F N, tau N m); "
                             "SPEC's wrench_correction C = inverse(M)",
            "grasp_offset_s": "fruit centre in {S} minus fruit_in_sensor, every pick, m"})
    return text


def _write_rows(path: Path, header: Iterable[str], rows: Iterable[Iterable[Any]]) -> None:
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(header) + "\n")
        for row in rows:
            fh.write(",".join(_fmt(v) for v in row) + "\n")


def _write_into(result: SimResult, root: Path, formats: Sequence[str], pose_every: int) -> None:
    (root / "picks").mkdir()
    (root / "dataset.toml").write_text(dataset_toml(result), encoding="utf-8")
    (root / "simulation.toml").write_text(simulation_toml(result), encoding="utf-8")
    files = [write_pick(pick, formats[i % len(formats)], root / "picks", result.nominal,
                        pose_every=pose_every)
             for i, pick in enumerate(result.picks)]
    _write_rows(root / "trials.csv", ("trial", "file", "outcome", "probe_x", "probe_y", "probe_z"),
                ((p.trial, file, p.outcome, *map(float, p.probe_w))
                 for p, file in zip(result.picks, files, strict=True)))
    rows = [p.truth.as_row() for p in result.picks]
    header = list(rows[0]) if rows else []
    _write_rows(root / "truth.csv", header, ([r[k] for k in header] for r in rows))


def write_dataset(result: SimResult, out_dir: str | Path, *, overwrite: bool = False,
                  formats: Sequence[str] = ("csv",), pose_every: int = 1) -> Path:
    """Write `result` as a dataset folder, atomically.

    Parameters
    ----------
    result : SimResult
    out_dir : path
        The folder to create; its parent is created if needed.
    formats : sequence of str
        Recording forms (:data:`pedloc.simulate.formats.FORMATS`), cycled over the picks;
        the default writes every pick as a pose-form CSV.
    pose_every : int
        In bags, record the pose stream at every k-th wrench sample.
    overwrite : bool
        Replace an existing `out_dir` (it is swapped out only once the new one is complete).

    Returns
    -------
    Path
        `out_dir`.

    Raises
    ------
    ConfigError
        If `out_dir` exists and `overwrite` is false.
    """
    out = Path(out_dir)
    check_target(out, overwrite=overwrite)
    with atomic_folder(out, replace_dataset=True) as tmp:
        _write_into(result, tmp, formats, pose_every)
    return out
