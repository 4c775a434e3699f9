"""``--method paper``: converges on noiseless picks, and rejects bad options by name."""

from __future__ import annotations

import numpy as np
import pytest

import pedloc
from pedloc.errors import ConfigError
from pedloc.simulate import simulate_picks
from pedloc.solvers import PaperMethod, PaperOptions

from ..conftest import EARLY_STOP
from ..simulate.conftest import config_for, to_pick
from .synthetic import R_O, STEM, make_window


def test_converges_on_the_early_stop_pick() -> None:
    """An independent simulator's noiseless pick on which SLSQP, fed the MSE in N²,
    stopped "converged" after 10 iterations 1.1 cm from r_O."""
    ds = pedloc.read_dataset(EARLY_STOP)
    (trial,) = ds.trials
    assert trial.probe_w is not None
    est = pedloc.localize(pedloc.read_pick(ds.pick_path(trial), ds.config), ds.config,
                          method="paper")
    assert est.status == "ok"
    assert est.converged
    assert est.restarts == 0
    assert np.linalg.norm(est.position_w - trial.probe_w) < 5e-4
    assert est.final_mse < 1e-3


@pytest.mark.parametrize("seed", [3, 17])
def test_converges_on_noiseless_simulated_picks(seed: int) -> None:
    """pedloc's own noiseless picks across palm poses and both outcomes: within 1 mm
    (`bench/bench_paper_convergence.py` runs this on 500)."""
    result = simulate_picks(n_success=7, n_failed=3, seed=seed, ideal=True, progress=False)
    config = config_for(result)
    for sim in result.picks:
        est = pedloc.localize(to_pick(sim), config, method="paper")
        assert est.converged, sim.trial
        assert np.linalg.norm(est.position_w - sim.truth.r_o_w) < 1e-3, sim.trial


def test_the_cost_scale_leaves_the_recorded_mse_in_newtons_squared() -> None:
    window = make_window(angle_deg=30.0)
    est = PaperMethod().fit(window, STEM)
    assert est.cost_path[0] > 100.0        # the seed, on top of the fruit: thousands of N²
    assert est.final_mse == pytest.approx(est.cost_path[-1], rel=1e-9, abs=1e-12)
    assert np.linalg.norm(est.position_w - R_O) < 1e-4


def test_zero_restarts_still_fits() -> None:
    window = make_window(angle_deg=60.0)
    est = PaperMethod().fit(window, STEM, max_restarts=0)
    assert est.restarts == 0
    assert np.linalg.norm(est.position_w - R_O) < 1e-3


@pytest.mark.parametrize(("field", "value"), [
    ("max_restarts", -1),
    ("max_restarts", 2.0),
    ("max_restarts", True),
    ("max_iterations", 0),
    ("max_iterations", 10.5),
    ("max_iterations", False),
    ("relative_ftol", 0.0),
    ("relative_ftol", -1e-10),
    ("relative_ftol", 1.0),
    ("relative_ftol", float("nan")),
    ("relative_ftol", True),
    ("relative_ftol", "1e-10"),
    ("target_mse", -5.0),
    ("target_mse", float("nan")),
    ("target_mse", True),
    ("initial_offset_m", (1e-3, 1e-3)),
    ("initial_offset_m", (1e-3, 1e-3, float("inf"))),
    ("initial_offset_m", (1e-3, 1e-3, True)),
    ("initial_offset_m", "abc"),
])
def test_bad_option_names_its_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"^paper: {field} = ") as info:
        PaperOptions(**{field: value})  # type: ignore[arg-type]
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=rf"^paper: {field} = "):
        PaperMethod().fit(make_window(angle_deg=0.0), STEM, **{field: value})


def test_unknown_option_is_named() -> None:
    with pytest.raises(ConfigError, match=r"^paper: unknown option 'ftol'"):
        PaperMethod().fit(make_window(angle_deg=0.0), STEM, ftol=1e-6)


def test_good_options_are_accepted() -> None:
    # numpy integers pass the check, though the annotation names int alone
    opts = PaperOptions(initial_offset_m=(0, 0, 2e-3), relative_ftol=1e-8, target_mse=0,
                        max_restarts=np.int64(0), max_iterations=50)  # type: ignore[arg-type]
    assert opts.max_restarts == 0


def test_reseeded_while_above_the_target_at_most_max_restarts_times() -> None:
    """The paper: re-seed from the last result while the MSE is above 5 N², at most five
    times. 2 N of white noise per axis leaves an MSE of about 3 × 4 = 12 N² at any point,
    so all five re-seeds run; a target above it stops after the first run; each run's
    path starts where the last ended (iterations add up over the runs)."""
    window = make_window(angle_deg=30.0, force_noise_n=2.0, rng=np.random.default_rng(0))
    est = PaperMethod().fit(window, STEM)
    assert est.final_mse > 5.0
    assert est.restarts == 5
    assert est.iterations == est.path_w.shape[0] - 1
    assert PaperMethod().fit(window, STEM, max_restarts=2).restarts == 2
    once = PaperMethod().fit(window, STEM, target_mse=1e3)
    assert once.restarts == 0
    assert once.iterations < est.iterations
    np.testing.assert_array_equal(once.path_w, est.path_w[: once.path_w.shape[0]])
