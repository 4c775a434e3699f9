"""Read a dataset's probed picks and calibrate on them (the I/O around :mod:`.fit`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..api import window_for
from ..config import Config
from ..errors import PedlocError
from ..io import Dataset, Trial, read_pick
from ..pick import Pick
from ..window import Window
from .fit import Calibration, CalibrationOptions, calibrate_windows

__all__ = ["ProbedPicks", "calibrate_dataset", "probed_picks"]


@dataclass(frozen=True)
class ProbedPicks:
    """The picks a calibration can use, read once.

    Attributes
    ----------
    trials : tuple of Trial
        Their rows of ``trials.csv``.
    picks : tuple of Pick
        The recordings.
    windows : tuple of Window
        Their windows under the configuration they were read with.
    skipped : tuple of (str, str)
        (trial, why) for the rows left out: an invalid row of ``trials.csv``, no probe, or
        no window.
    """

    trials: tuple[Trial, ...]
    picks: tuple[Pick, ...]
    windows: tuple[Window, ...]
    skipped: tuple[tuple[str, str], ...]

    def subset(self, names: Sequence[str]) -> ProbedPicks:
        """The probed picks named `names`, in that order."""
        index = {t.name: i for i, t in enumerate(self.trials)}
        keep = [index[n] for n in names]
        return ProbedPicks(trials=tuple(self.trials[i] for i in keep),
                           picks=tuple(self.picks[i] for i in keep),
                           windows=tuple(self.windows[i] for i in keep), skipped=())


def probed_picks(dataset: Dataset, config: Config | None = None) -> ProbedPicks:
    """Read and window every pick of `dataset` that has a probe (under `config`, by
    default the dataset's own)."""
    config = dataset.config if config is None else config
    trials, picks, windows, skipped = [], [], [], []
    for trial in dataset.trials:
        if trial.problem is not None:  # a bad row of trials.csv (a probe that is NaN, ...)
            skipped.append((trial.name, f"invalid_trial: {trial.problem}"))
            continue
        if trial.probe_w is None:
            skipped.append((trial.name, "no probe"))
            continue
        try:
            pick = read_pick(dataset.pick_path(trial), config)
            window = window_for(pick, config, pull_start_s=trial.pull_start_s)
        except PedlocError as exc:
            skipped.append((trial.name, f"{exc.status}: {exc}"))
            continue
        trials.append(trial)
        picks.append(pick)
        windows.append(window)
    return ProbedPicks(trials=tuple(trials), picks=tuple(picks), windows=tuple(windows),
                       skipped=tuple(skipped))


def calibrate_dataset(dataset: Dataset, *, config: Config | None = None,
                      options: CalibrationOptions | None = None,
                      probed: ProbedPicks | None = None) -> tuple[Calibration, ProbedPicks]:
    """Calibrate on every probed pick of `dataset`; returns the calibration and the picks."""
    config = dataset.config if config is None else config
    probed = probed_picks(dataset, config) if probed is None else probed
    probes = np.array([t.probe_w for t in probed.trials], dtype=float).reshape(-1, 3)
    cal = calibrate_windows(list(probed.windows), probes, [t.name for t in probed.trials],
                            config, options=options,
                            groups=[t.outcome for t in probed.trials],
                            overrides=[(t.stiffness, t.rest_length) for t in probed.trials])
    return cal, probed
