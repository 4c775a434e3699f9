"""The public entry points: read a pick or a dataset, localise it."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config
from .errors import DataError, UsageError
from .io import Dataset, Trial, read_pick
from .limits import FRUIT_IN_SENSOR_MAX_M, check_in_range, check_vector_norm
from .model import StemModel
from .pick import Pick, make_pick
from .solvers import DEFAULT_METHOD, Estimate, get_method
from .window import Window, extract_window

__all__ = [
    "calibrated_options",
    "localize",
    "localize_many",
    "stem_for",
    "trial_inputs",
    "trial_overrides",
    "trial_stem",
    "trial_window",
    "window_for",
    "window_settings",
]


def stem_for(config: Config, *, stiffness: float | None = None,
             rest_length: float | None = None) -> StemModel:
    """The stem model from the configuration, with optional per-pick overrides.

    Raises
    ------
    ConfigError
        If k or l lies outside :mod:`pedloc.limits`' plausible range.
    UsageError
        If `config` is not a :class:`Config`.
    """
    _check_config(config)
    k = config.model.stiffness if stiffness is None else stiffness
    l = config.model.rest_length if rest_length is None else rest_length
    return StemModel(
        stiffness=check_in_range("stiffness" if stiffness is not None else
                                 f"{_source(config)}: [model] stiffness", "stiffness", k),
        rest_length=check_in_range("rest_length" if rest_length is not None else
                                   f"{_source(config)}: [model] rest_length", "rest_length", l),
    )


def _source(config: Config) -> str:
    return str(config.path) if config.path is not None else "config"


def _check_config(config: Any) -> Config:
    if not isinstance(config, Config):
        raise UsageError(f"config: expected a pedloc Config (pedloc.read_config(path)), found "
                         f"{'None' if config is None else 'a ' + type(config).__name__}")
    return config


def window_settings(config: Config) -> tuple[float, float, float]:
    """Check what the window takes from `config` (a Config may be built or replaced by
    hand, past read_config's checks): ``fruit_in_sensor`` (returned, m) and
    ``tension_threshold``.

    Raises
    ------
    ConfigError
        If either is out of range (:mod:`pedloc.limits`).
    UsageError
        If ``fruit_in_sensor`` is not 3 numbers.
    """
    src = _source(config)
    fruit = tuple(float(v) for v in np.asarray(config.model.fruit_in_sensor, dtype=float).ravel())
    if len(fruit) != 3:
        raise UsageError(f"{src}: [model] fruit_in_sensor: expected 3 numbers, found {len(fruit)}")
    check_vector_norm(f"{src}: [model] fruit_in_sensor", fruit, FRUIT_IN_SENSOR_MAX_M, "m")
    check_in_range(f"{src}: [signal] tension_threshold", "tension_threshold",
                   config.signal.tension_threshold)
    return fruit[0], fruit[1], fruit[2]


def window_for(pick: Pick, config: Config, *, pull_start_s: float | None = None) -> Window:
    """The pull window of `pick` under `config` (see :func:`pedloc.window.extract_window`).

    Raises
    ------
    UsageError
        If `pick` is not a :class:`Pick` or `config` not a :class:`Config`.
    ConfigError
        If ``fruit_in_sensor`` or ``tension_threshold`` is out of range.
    DataError
        If a hand-built pick's arrays are malformed (see :func:`pedloc.pick.make_pick`).
    WindowError
        If the pick has no usable window (its ``status`` says why).
    """
    _check_config(config)
    if not isinstance(pick, Pick):
        raise UsageError(f"pick: expected a pedloc Pick (pedloc.read_pick(path, config)), found "
                         f"{'None' if pick is None else 'a ' + type(pick).__name__}")
    pick = _checked_pick(pick)
    if pull_start_s is not None and (isinstance(pull_start_s, bool)
                                     or not isinstance(pull_start_s, int | float | np.number)):
        raise UsageError(f"pull_start_s: expected a number of seconds or None, found "
                         f"a {type(pull_start_s).__name__}")
    fruit = window_settings(config)
    with np.errstate(all="ignore"):  # a garbage sample overflows; the window leaves it out
        return extract_window(
            pick,
            fruit_in_sensor=np.asarray(fruit, dtype=float),
            signal=config.signal,
            pull_start_s=pull_start_s,
            wrench_correction=config.calibration.wrench_correction,
        )


def _checked_pick(pick: Pick) -> Pick:
    """`pick` with its arrays checked as a reader checks them (:func:`pedloc.pick.make_pick`):
    a Pick built by hand (lists, mismatched lengths, no samples, time that does not
    increase) is named in one line instead of failing deep in the window or fitting a
    window that mixes samples. A reader's pick passed the same checks and is not copied
    again (a 10-million-row pick's rotation check alone is gigabytes of temporaries)."""
    if pick.checked:
        return pick
    try:
        return make_pick(pick.stamp_s, pick.force_s, pick.torque_s, pick.sensor2world_rot,
                         pick.sensor2world_pos, source=pick.source or "pick", row_label="sample",
                         streams=pick.streams, notes=pick.notes, pose_end_s=pick.pose_end_s)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"{pick.source or 'pick'}: expected arrays of numbers "
                        f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
                        ) from None


def localize(
    pick: Pick | str | Path,
    config: Config,
    *,
    method: str = DEFAULT_METHOD,
    pull_start_s: float | None = None,
    stiffness: float | None = None,
    rest_length: float | None = None,
    **options: Any,
) -> Estimate:
    """Localise the attachment point of one pick.

    Parameters
    ----------
    pick : Pick or path
        A pick, or a path any reader accepts.
    config : Config
        The dataset's configuration.
    method : str
        A registered method (``pedloc.solvers.METHODS``).
    pull_start_s : float, optional
        When the pull began; found from the hand's motion when omitted.
    stiffness, rest_length : float, optional
        Override the configuration's k (N/m) and l (m) for this pick.
    **options
        The method's own options.

    Returns
    -------
    Estimate
        Its ``status`` is ``ok``, or ``non_finite`` / ``diverged`` where the fit gave no
        usable point (:func:`pedloc.solvers.base.check_estimate`): check it before use.

    Raises
    ------
    DataError
        The pick cannot be read, or a hand-built :class:`Pick`'s arrays are malformed.
    WindowError
        The pick has no usable window (its ``status`` says why).
    ConfigError
        An unknown method or option, or k, l, ``fruit_in_sensor`` or
        ``tension_threshold`` out of range.
    FitError
        The window's data are not finite (``non_finite``).
    UsageError
        `pick` or `config` is of the wrong type.
    """
    _check_config(config)
    if not isinstance(pick, Pick):
        if not isinstance(pick, str | os.PathLike) or (isinstance(pick, str) and not pick):
            raise UsageError(f"pick: expected a pedloc Pick or the path of a recording, found "
                             f"{'None' if pick is None else 'a ' + type(pick).__name__}")
        pick = read_pick(pick, config)
    window = window_for(pick, config, pull_start_s=pull_start_s)
    stem = stem_for(config, stiffness=stiffness, rest_length=rest_length)
    return get_method(method).fit(window, stem, **calibrated_options(config, method, options))


def calibrated_options(config: Config, method: str, options: dict[str, Any]) -> dict[str, Any]:
    """`options` over the priors ``[calibration]`` sets for `method` (the fused method's
    spreads of l and k; the paper's method takes l and k as given and has none)."""
    if method != "fused":
        return dict(options)
    return {**config.calibration.fused_options(), **options}


def localize_many(
    windows: Iterable[Window],
    stems: Iterable[StemModel],
    *,
    method: str = DEFAULT_METHOD,
    **options: Any,
) -> list[Estimate]:
    """Localise many windows at once with the method's batch path.

    Unlike :func:`localize` it is given no config, so ``[calibration]``'s priors for the
    fused method are not applied unless passed: ``**calibrated_options(config, method,
    {})`` gives the options :func:`localize` would use.

    Raises
    ------
    UsageError
        If `windows` or `stems` is not a sequence (a single Window or StemModel, None) or
        their lengths differ, or an item is not a Window (StemModel).
    """
    return get_method(method).fit_batch(_listed(windows, "windows", Window),
                                        _listed(stems, "stems", StemModel), **options)


def _listed(items: Any, name: str, kind: type) -> list[Any]:
    """`items` as a list (a generator too), refusing a single item or a non-iterable."""
    if isinstance(items, str | bytes | Window | StemModel | Pick) or not isinstance(
            items, Iterable):
        raise UsageError(f"{name}: expected a sequence (list or tuple) of {kind.__name__}, "
                         f"found {'None' if items is None else 'a ' + type(items).__name__}")
    return list(items)


def trial_overrides(trial: Trial | None) -> dict[str, float]:
    """What a row of ``trials.csv`` sets over ``dataset.toml`` for its pick, as
    :func:`localize`'s keyword arguments: ``pull_start_s``, ``stiffness`` and
    ``rest_length``, each where the row gives it (none for no row)."""
    if trial is None:
        return {}
    given = (("pull_start_s", trial.pull_start_s), ("stiffness", trial.stiffness),
             ("rest_length", trial.rest_length))
    return {name: value for name, value in given if value is not None}


def trial_window(pick: Pick, config: Config, trial: Trial) -> Window:
    """The pull window of a trial's pick: from the row's ``pull_start`` if it gives one."""
    return window_for(pick, config, pull_start_s=trial.pull_start_s)


def trial_stem(config: Config, trial: Trial) -> StemModel:
    """A trial's stem model: the row's stiffness and rest length over ``[model]``'s."""
    return stem_for(config, stiffness=trial.stiffness, rest_length=trial.rest_length)


def trial_inputs(dataset: Dataset, trial: Trial) -> tuple[Pick, StemModel]:
    """Read a trial's pick and its stem model (with the row's overrides)."""
    pick = read_pick(dataset.pick_path(trial), dataset.config)
    return pick, trial_stem(dataset.config, trial)
