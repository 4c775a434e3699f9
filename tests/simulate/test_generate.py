"""Simulated datasets: ideal recovery, violations, window statistics, reproducibility."""

from __future__ import annotations

import math
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pedloc
from pedloc.errors import ConfigError
from pedloc.simulate import PAPER, SimParams, SimResult, simulate_dataset, simulate_picks

from .conftest import Counts, config_for, paper_errors_cm, to_pick

IDEAL = SimParams().idealised()


def test_counts_outcomes_and_names(default_result: SimResult) -> None:
    """70 held and 35 failed grasps by default, named pick_001..., outcomes interleaved."""
    assert len(default_result.outcome("success")) == 70
    assert len(default_result.outcome("failed")) == 35
    names = [p.trial for p in default_result.picks]
    assert names == [f"pick_{i:03d}" for i in range(1, 106)]
    first_ten = {p.outcome for p in default_result.picks[:10]}
    assert first_ten == {"success", "failed"}
    assert all(p.truth.newton_max_residual < 1e-8 for p in default_result.picks)


def test_ideal_data_is_recovered_by_the_paper_method() -> None:
    """With every violation off, the paper's SQP finds r_O to well under 1 mm."""
    res = simulate_picks(n_success=8, n_failed=4, seed=2, ideal=True, progress=False)
    err = paper_errors_cm(res)
    assert max(err["success"].max(), err["failed"].max()) < 0.1


def _median_error_cm(params: SimParams, seed: int = 7) -> float:
    res = simulate_picks(n_success=8, n_failed=0, seed=seed, params=params, progress=False)
    return float(np.median(paper_errors_cm(res)["success"]))


@pytest.mark.parametrize(
    ("name", "mild", "strong"),
    [
        ("grasp_stiffness_success_n_m", (3000.0, 3000.0), (400.0, 400.0)),
        ("branch_stiffness_n_m", (8000.0, 8000.0), (1500.0, 1500.0)),
        ("stiffness_log_sigma", 0.1, 0.4),
    ],
    ids=["grasp softness", "branch compliance", "wrong nominal stiffness"],
)
def test_each_violation_alone_degrades_the_paper_method(
    name: str, mild: Any, strong: Any   # each the type of the field it sets
) -> None:
    """Dialled up alone on ideal data (same seed, same geometry), a violation moves the error up."""
    e0 = _median_error_cm(IDEAL)
    e1 = _median_error_cm(replace(IDEAL, **{name: mild}))
    e2 = _median_error_cm(replace(IDEAL, **{name: strong}))
    assert e0 < 0.1
    assert e0 < e1 < e2
    assert e2 > 0.5


def test_window_statistics_match_the_paper(default_dataset: tuple[Path, SimResult]) -> None:
    """Held grasps reach 5 N in ~0.45 s / ~226 samples on average (paper), within 20 %."""
    path, result = default_dataset
    succ = result.outcome("success")
    t5 = np.array([p.truth.time_to_threshold_s for p in succ])
    n5 = np.array([p.truth.window_samples for p in succ])
    assert t5.mean() == pytest.approx(PAPER["mean_time_to_threshold_s"], rel=0.2)
    assert n5.mean() == pytest.approx(PAPER["mean_window_samples"], rel=0.2)
    # pedloc's own window on the written files agrees.
    ds = pedloc.read_dataset(path)
    windows = [pedloc.window_for(pedloc.read_pick(ds.pick_path(t), ds.config), ds.config)
               for t in ds.trials if t.outcome == "success"]
    assert np.mean([w.n_samples for w in windows]) == pytest.approx(226, rel=0.2)
    assert np.mean([w.duration_s for w in windows]) == pytest.approx(0.45, rel=0.2)
    # Failed grasps flex and slip: centimetres in the hand before 5 N, hence longer windows;
    # held grasps give millimetres.
    fail = result.outcome("failed")
    assert np.median([p.truth.fruit_shift_at_threshold_m for p in fail]) > 0.01
    assert np.median([p.truth.fruit_shift_at_threshold_m for p in succ]) < 0.005
    assert np.mean([p.truth.time_to_threshold_s for p in fail]) > t5.mean()


def test_failures_localise_worse_than_successes(default_result: SimResult) -> None:
    """The paper: median 3.8 cm on held grasps, 9.8 cm on failed ones; the ordering holds here."""
    err = paper_errors_cm(default_result)
    assert np.median(err["failed"]) > 2 * np.median(err["success"])


def test_same_seed_same_files_different_seed_different(tmp_path: Path) -> None:
    """Reproducible bit for bit: same seed, identical files; another seed, other files."""
    simulate = partial(simulate_dataset, n_success=3, n_failed=2, progress=False)
    a = simulate(tmp_path / "a", seed=4)
    simulate(tmp_path / "b", seed=4)
    simulate(tmp_path / "c", seed=5)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == 5 + len(a.picks)  # with the manifest
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    differ = [rel for rel in files if rel.parts[0] == "picks"
              and (tmp_path / "a" / rel).read_bytes() != (tmp_path / "c" / rel).read_bytes()]
    assert len(differ) == len(a.picks)


def test_adding_failures_leaves_successes_alone() -> None:
    """Per-pick streams: a success's draw does not depend on how many failures there are."""
    a = simulate_picks(n_success=3, n_failed=0, seed=9, progress=False)
    b = simulate_picks(n_success=3, n_failed=2, seed=9, progress=False)
    key = sorted((p.truth.r_o_w, p.n_samples) for p in a.picks)
    assert key == sorted((p.truth.r_o_w, p.n_samples) for p in b.outcome("success"))


def test_stem_friction_changes_nothing_else_that_is_drawn() -> None:
    """The friction's draw comes last in a pick's stream: the same seed gives the same
    geometry with or without it, and with it off the recordings are the same."""
    off = simulate_picks(n_success=2, n_failed=1, seed=4, progress=False)
    zero = simulate_picks(n_success=2, n_failed=1, seed=4, progress=False,
                          params=replace(SimParams(), stem_friction_n=(0.0, 0.0)))
    on = simulate_picks(n_success=2, n_failed=1, seed=4, progress=False,
                        params=replace(SimParams(), stem_friction_n=(0.5, 1.0)))
    for a, b, c in zip(off.picks, zero.picks, on.picks, strict=True):
        np.testing.assert_array_equal(a.force_s, b.force_s)
        assert a.truth.r_o_w == c.truth.r_o_w
        assert a.truth.palm_normal_w == c.truth.palm_normal_w
        assert a.truth.slip_threshold_n == c.truth.slip_threshold_n
        assert a.truth.stem_friction_n == 0.0
        assert 0.5 <= c.truth.stem_friction_n <= 1.0
        n = min(a.n_samples, c.n_samples)
        assert np.abs(a.force_s[:n] - c.force_s[:n]).max() > 0.1     # the friction shows


def test_picks_that_miss_the_threshold_are_drawn_again() -> None:
    """A short pull makes some picks miss 5 N: they are redrawn; every recording reaches it."""
    res = simulate_picks(n_success=6, n_failed=0, seed=1, progress=False,
                         params=SimParams(pull_distance_m=0.02, still_duration_s=(0.3, 0.3)))
    assert res.redraws > 0
    assert max(p.truth.attempt for p in res.picks) > 0
    config = config_for(res)
    for sim in res.picks:
        assert sim.truth.travel_at_threshold_m <= 0.02
        pedloc.window_for(to_pick(sim), config)  # the recording reaches the threshold


def test_impossible_parameters_are_reported() -> None:
    """A pull too short to ever reach the threshold ends in one clear error."""
    with pytest.raises(ConfigError, match=r"never reached 5 N within 0\.001 m"):
        simulate_picks(n_success=1, n_failed=0, seed=0, progress=False,
                       params=SimParams(pull_distance_m=0.001, still_duration_s=(0.25, 0.25)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fruit_mass_kg": (0.3, 0.2)}, r"--fruit-mass-kg: low 0\.3 is above high 0\.2"),
        ({"sample_rate_hz": 0.0}, r"--sample-rate-hz: expected a positive number"),
        ({"probe_noise_sigma_m": -1.0}, r"--probe-noise-sigma-m: expected a non-negative"),
        ({"stem_friction_n": (-0.5, 1.0)}, r"--stem-friction-n: expected non-negative values"),
        ({"stem_friction_stiffness_n_m": 0.0},
         r"--stem-friction-stiffness-n-m: expected a positive number"),
        ({"min_pull_stem_cosine": 1.5}, r"--min-pull-stem-cosine: expected a value in \[-1, 1\)"),
        # far beyond any pick: 1e300 kg overflowed the integration into NaN samples
        ({"fruit_mass_kg": (0.0, 1e300)},
         r"^--fruit-mass-kg: expected values within 100 kg, found \(0\.0, 1e\+300\)$"),
        ({"branch_stiffness_n_m": (1500.0, 1e12)}, r"^--branch-stiffness-n-m: expected values "
                                                   r"within 1e\+08 N/m"),
        ({"sensor_crosstalk": 3.0}, r"^--sensor-crosstalk: expected values within 0\.5, found 3"),
        ({"branch_stiffness_n_m": (0.0, 10.0)}, r"--branch-stiffness-n-m: expected positive"),
        ({"stamp_jitter_sigma_s": 1e-3}, r"--stamp-jitter-sigma-s: .* too large"),
        ({"palm_elevation_deg": (0.0, 120.0)}, r"--palm-elevation-deg: expected values in"),
    ],
)
def test_bad_parameters_name_the_option(kwargs: dict[str, object], message: str) -> None:
    """Every bad value is refused at construction with the option's name."""
    with pytest.raises(ConfigError, match=message):
        SimParams(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"n_success": -1}, r"--success: expected a non-negative integer, found -1"),
    ({"seed": -3}, r"--seed: expected a non-negative integer, found -3"),
    ({"n_success": 0, "n_failed": 0}, r"nothing to simulate"),
])
def test_bad_counts_are_refused(kwargs: Counts, message: str) -> None:
    """Counts and seed are checked at the front door."""
    with pytest.raises(ConfigError, match=message):
        simulate_picks(progress=False, **kwargs)


def test_idealised_turns_every_violation_off() -> None:
    """The ideal parameters are rigid, noise-free and nominal."""
    p = IDEAL
    assert math.isinf(p.grasp_stiffness_failed_n_m[0])
    assert math.isinf(p.branch_stiffness_n_m[1])
    assert not p.stem_at_surface
    assert p.stem_friction_n == (0.0, 0.0)
    assert p.ramp_time_s == (0.0, 0.0)
    assert p.force_noise_n == (0.0, 0.0)
    assert p.probe_noise_sigma_m == 0.0
    assert p.min_pull_stem_cosine >= 0.0
    res = simulate_picks(n_success=2, n_failed=2, seed=3, ideal=True, progress=False)
    for sim in res.picks:
        assert sim.truth.pull_stem_cosine >= 0.0
        assert sim.truth.fruit_shift_at_threshold_m == 0.0
        assert sim.truth.fruit_offset_s == (0.0, 0.0, 0.0)
