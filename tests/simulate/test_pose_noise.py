"""``--pose-noise-m`` / ``--orientation-noise-rad``: white noise on the recorded pose, off by
default, drawn apart from everything else; and the window and estimates survive it."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

import pedloc
from pedloc.errors import ConfigError
from pedloc.frames import quat_to_matrix
from pedloc.simulate import SimParams, simulate_dataset, simulate_picks
from pedloc.simulate.cli import add_arguments, params_from_args

from .conftest import config_for, to_pick

NOISY = SimParams(pose_noise_m=5e-5, orientation_noise_rad=1e-4)


def test_off_by_default_and_the_default_picks_unchanged(tmp_path: Path) -> None:
    assert SimParams().pose_noise_m == 0.0
    assert SimParams().orientation_noise_rad == 0.0
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--out", "x", "--pose-noise-m", "2e-5",
                              "--orientation-noise-rad", "3e-4"])
    assert params_from_args(args).pose_noise_m == 2e-5
    assert params_from_args(args).orientation_noise_rad == 3e-4
    # an explicit zero writes the very same files as the default
    a = simulate_dataset(tmp_path / "a", n_success=2, n_failed=1, seed=5, progress=False)
    simulate_dataset(tmp_path / "b", n_success=2, n_failed=1, seed=5, progress=False,
                     params=SimParams(pose_noise_m=0.0, orientation_noise_rad=0.0))
    for sim in a.picks:
        name = f"picks/{sim.trial}.csv"
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert ((tmp_path / "a" / "truth.csv").read_bytes()
            == (tmp_path / "b" / "truth.csv").read_bytes())


def test_noise_has_the_sigma_asked_for_and_nothing_else_moves() -> None:
    off = simulate_picks(n_success=3, n_failed=2, seed=7, progress=False)
    on = simulate_picks(n_success=3, n_failed=2, seed=7, progress=False, params=NOISY)
    dpos, angles = [], []
    for a, b in zip(off.picks, on.picks, strict=True):
        assert a.truth == b.truth
        for name in ("stamps_s", "force_s", "torque_s"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        dpos.append(b.sensor2world_pos - a.sensor2world_pos)
        turn = quat_to_matrix(b.sensor2world_quat) @ quat_to_matrix(a.sensor2world_quat
                                                                   ).transpose(0, 2, 1)
        # the small rotation's vector, from the skew part
        angles.append(0.5 * np.stack([turn[:, 2, 1] - turn[:, 1, 2], turn[:, 0, 2]
                                      - turn[:, 2, 0], turn[:, 1, 0] - turn[:, 0, 1]], axis=1))
    dp, ang = np.concatenate(dpos), np.concatenate(angles)
    assert dp.shape[0] > 1000
    np.testing.assert_allclose(dp.std(axis=0), 5e-5, rtol=0.1)
    np.testing.assert_allclose(dp.mean(axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(ang.std(axis=0), 1e-4, rtol=0.1)


def test_bad_noise_levels_name_the_option() -> None:
    with pytest.raises(ConfigError, match="--pose-noise-m"):
        SimParams(pose_noise_m=-1e-5)
    with pytest.raises(ConfigError, match="--orientation-noise-rad"):
        SimParams(orientation_noise_rad=float("inf"))
    assert SimParams(pose_noise_m=1e-5).idealised().pose_noise_m == 0.0


def test_no_pick_lost_to_pose_noise_and_estimates_stay_put() -> None:
    off = simulate_picks(n_success=8, n_failed=4, seed=3, progress=False)
    on = simulate_picks(n_success=8, n_failed=4, seed=3, progress=False, params=NOISY)
    config = config_for(off)
    for method in ("fused", "paper"):
        shifts = []
        for a, b in zip(off.picks, on.picks, strict=True):
            x0 = pedloc.localize(to_pick(a), config, method=method).position_w
            x1 = pedloc.localize(to_pick(b), config, method=method).position_w
            shifts.append(float(np.linalg.norm(x1 - x0)))
        # fused's priors on l and on the stem's exit are as wide as real trees need
        # (PHYSICS.md §2), so r_O is pinned by the data more, and by nominal values less
        assert np.median(shifts) < 2.5e-3, (method, shifts)
        assert max(shifts) < 1e-2, (method, shifts)
