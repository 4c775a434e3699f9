"""Read a dataset's probed picks and calibrate on them (the I/O around :mod:`.fit`)."""

from __future__ import annotations

import warnings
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

__all__ = ["ProbedPicks", "calibrate_dataset", "probed_picks", "starting_config"]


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


def starting_config(config: Config, *, cv: bool = False) -> Config:
    """The configuration a calibration from `config` starts from: the one a calibrated
    `config` started from itself (its ``[calibration.prior]``), so that calibrating the
    same picks again gives the same values rather than counting their evidence twice, and
    a cross-validation's held-out folds stay held out (`cv`). A calibrated `config`
    without a recorded prior is started from as it is, with a warning."""
    if config.calibration.prior is not None:
        return config.uncalibrated()
    if config.calibration.is_set:
        where = config.path or "the config"
        if cv:
            warnings.warn(f"{where}: calibrated ([calibration] is set) without "
                          "[calibration.prior], so every fold calibrates on top of it: if it "
                          "was calibrated on these picks, the held-out folds are not held out; "
                          "cross-validate from the original dataset.toml", stacklevel=2)
        else:
            warnings.warn(f"{where}: already calibrated ([calibration] is set) without "
                          "[calibration.prior], so its values are the priors' centres: on new "
                          "probed picks that updates it, but calibrating the same picks again "
                          "counts their evidence twice (k moved about 5 se more per run); "
                          "calibrate those from the original dataset.toml", stacklevel=2)
    return config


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
    """Calibrate on every probed pick of `dataset`; returns the calibration and the picks.

    `config` (by default the dataset's own) is started from as given; for a calibrated
    one, pass :func:`starting_config`'s, as ``pedloc calibrate`` does."""
    config = dataset.config if config is None else config
    probed = probed_picks(dataset, config) if probed is None else probed
    probes = np.array([t.probe_w for t in probed.trials], dtype=float).reshape(-1, 3)
    cal = calibrate_windows(list(probed.windows), probes, [t.name for t in probed.trials],
                            config, options=options,
                            groups=[t.outcome for t in probed.trials],
                            overrides=[(t.stiffness, t.rest_length) for t in probed.trials])
    return cal, probed
