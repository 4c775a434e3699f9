"""Every recording form: a mixed dataset evaluates to the same estimates as its CSV twin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pedloc
from pedloc.api import trial_inputs, window_for
from pedloc.errors import ConfigError
from pedloc.evaluate.run import evaluate_dataset
from pedloc.io import read_dataset
from pedloc.io.readers import reader_for
from pedloc.simulate import simulate_dataset
from pedloc.simulate.formats import FORMATS, expand_formats
from pedloc.window import Window

from .conftest import QuietCounts

N_SUCCESS, N_FAILED = 10, 4  # 14 picks: every one of the 14 forms once


def _estimates(path: Path, method: str) -> dict[str, np.ndarray]:
    ev = evaluate_dataset(read_dataset(path), method=method, progress=False)
    out = {}
    for r in ev.results:
        assert r.status == "ok", (r.trial.name, r.status, r.message)
        assert r.estimate is not None, "an ok result holds its estimate"
        out[r.trial.name] = r.estimate.position_w
    return out


@pytest.fixture(scope="module")
def twins(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("twins")
    kw: QuietCounts = {"n_success": N_SUCCESS, "n_failed": N_FAILED, "seed": 5, "progress": False}
    simulate_dataset(root / "csv", **kw)
    simulate_dataset(root / "mixed", formats=("all",), **kw)
    simulate_dataset(root / "mixed_slow_pose", formats=("all",), pose_every=4, **kw)
    return {"csv": root / "csv", "mixed": root / "mixed", "slow": root / "mixed_slow_pose"}


def test_every_form_is_written(twins: dict[str, Path]) -> None:
    ds = read_dataset(twins["mixed"])
    forms = {reader_for(ds.pick_path(t))[0] for t in ds.trials}
    assert forms == {"csv", "ros2 bag", "ros1 bag"}
    assert len(FORMATS) == len(ds.trials)
    headers = {(ds.root / t.file).read_text().split("\n", 1)[0]
               for t in ds.trials if t.file.endswith(".csv")}
    assert any("qw" in h for h in headers)
    assert any("q6" in h for h in headers)


def _windows(path: Path) -> dict[str, Window]:
    ds = read_dataset(path)
    return {t.name: window_for(trial_inputs(ds, t)[0], ds.config, pull_start_s=t.pull_start_s)
            for t in ds.trials}


# What separates a pick read from a pose CSV from the same pick read from a bag or a
# joint CSV: the CSV's 9 significant digits (5e-9 of a value: 5e-9 s on stamps of ~1 s
# against a bag's integer nanoseconds; 8e-8 N on the ~15 N of weight and pull, tared and
# rotated by a quaternion written to 1e-9), and inverse kinematics to 1e-9 (rad, m).
# Each bound is a few times what these allow; none depends on how a CPU rounds.
WINDOW_ATOL = {"stamp_s": 2e-8, "force_w": 3e-7, "torque_w": 3e-7, "fruit_w": 1e-8,
               "sensor2world_pos": 1e-8}

# What an estimate can promise across inputs that differ by the above. The paper's
# SLSQP stops where the MSE changes by less than its relative tolerance (1e-10 of the
# seed's cost, ~1e-7 N²): along the flat valley of the MSE that leaves ~1e-6 m of slack,
# and a different last iteration (72 or 73) moves the stop by that much. The fused fit is
# two Gauss–Newton steps, a fixed sequence of linear solves: a smooth function of the
# window, it moves by about as much as its input (~1e-8 m here), bounded at 100 times that.
ESTIMATE_ATOL_M = {"paper": 1e-5, "fused": 1e-6}


def test_mixed_forms_give_the_csv_twins_windows(twins: dict[str, Path]) -> None:
    ref, same = _windows(twins["csv"]), _windows(twins["mixed"])
    assert ref.keys() == same.keys()
    for name, w in ref.items():
        other = same[name]
        assert (other.start_index, other.end_index, other.n_samples, other.n_still) == (
            w.start_index, w.end_index, w.n_samples, w.n_still), name
        for field, atol in WINDOW_ATOL.items():
            np.testing.assert_allclose(getattr(other, field), getattr(w, field), rtol=0,
                                       atol=atol, err_msg=f"{name}: {field}")


@pytest.mark.parametrize("method", sorted(pedloc.METHODS))
def test_mixed_forms_match_the_csv_twin(twins: dict[str, Path], method: str) -> None:
    assert set(ESTIMATE_ATOL_M) == set(pedloc.METHODS)
    ref = _estimates(twins["csv"], method)
    same = _estimates(twins["mixed"], method)
    slow = _estimates(twins["slow"], method)
    for name, pos in ref.items():
        # The same windows (to the bounds above): the same estimate, to what the method promises.
        assert np.linalg.norm(same[name] - pos) < ESTIMATE_ATOL_M[method], name
        # Poses at a quarter of the wrench rate, interpolated at the wrench stamps.
        assert np.linalg.norm(slow[name] - pos) < 1e-3, name


def test_unknown_form_rejected() -> None:
    with pytest.raises(ConfigError, match=r"--format: unknown form 'hdf5'"):
        expand_formats("csv,hdf5")
    assert expand_formats("all") == FORMATS
