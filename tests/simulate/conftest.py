"""Shared fixtures for the simulator's tests: the default dataset, built once per session."""

from __future__ import annotations

from pathlib import Path
from typing import TypedDict

import numpy as np
import pytest

import pedloc
from pedloc.config import Config, ModelConfig, SignalConfig
from pedloc.frames import quat_to_matrix
from pedloc.pick import Pick, make_pick
from pedloc.simulate import SimPick, SimResult, simulate_dataset


def to_pick(sim: SimPick) -> Pick:
    """A simulated pick as the typed pick a reader would produce."""
    return make_pick(sim.stamps_s, sim.force_s, sim.torque_s, quat_to_matrix(sim.sensor2world_quat),
                     sim.sensor2world_pos, source=sim.trial)


def config_for(result: SimResult) -> Config:
    """The configuration ``dataset.toml`` would hold for `result`."""
    m = result.nominal
    return Config(model=ModelConfig(stiffness=m.stiffness, rest_length=m.rest_length,
                                    fruit_in_sensor=m.fruit_in_sensor),
                  signal=SignalConfig(tension_threshold=m.tension_threshold))


def paper_errors_cm(result: SimResult) -> dict[str, np.ndarray]:
    """The paper method's localisation error (cm, against the probe) per outcome."""
    config = config_for(result)
    out: dict[str, list[float]] = {"success": [], "failed": []}
    for sim in result.picks:
        est = pedloc.localize(to_pick(sim), config, method="paper")
        out[sim.outcome].append(100 * float(np.linalg.norm(est.position_w - sim.probe_w)))
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="session")
def default_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SimResult]:
    """The reference dataset (defaults, seed 0: 70 + 35 picks), written once."""
    path = tmp_path_factory.mktemp("sim") / "proxy"
    result = simulate_dataset(path, seed=0, progress=False)
    return path, result


@pytest.fixture(scope="session")
def default_result(default_dataset: tuple[Path, SimResult]) -> SimResult:
    """The reference dataset in memory."""
    return default_dataset[1]


class Counts(TypedDict, total=False):
    """How many picks to simulate, and from which seed."""

    n_success: int
    n_failed: int
    seed: int


class QuietCounts(Counts, total=False):
    """Counts and seed, and whether to show progress."""

    progress: bool
