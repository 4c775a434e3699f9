"""What every localisation method shares: one signature, one result type."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, Protocol

import numpy as np

from .._typing import Array
from ..errors import ConfigError, FitError, UsageError
from ..limits import REACH_M, check_in_range
from ..model import StemModel
from ..window import Window

__all__ = ["STATUSES", "CheckedMethod", "Estimate", "Method", "check_estimate", "make_estimate"]

#: Every status a pick can get, with what it means (``estimates.csv``, ``fit --json``).
STATUSES: dict[str, str] = {
    "ok": "localised: a finite estimate within reach of the fruit",
    "threshold_not_reached": "the tared |F| never reaches tension_threshold after the pull starts",
    "window_too_short": "the window holds fewer than min_window_samples samples",
    "no_still_segment": "too few still samples before the pull to tare on",
    "force_along_motion": "the tared force points with the fruit's motion (force_sign or the "
                          "sensor's frame is wrong)",
    "unreadable": "the file cannot be read or parsed",
    "missing_stream": "a topic or column is absent (or the pose stream ends too soon)",
    "outside_dataset": "trials.csv names a file outside the dataset folder",
    "invalid_trial": "a bad row of trials.csv",
    "non_finite": "the fit gave no finite estimate (or a non-finite final MSE)",
    "diverged": f"the estimate lies more than rest_length + {REACH_M:g} m from r_a0",
    "saturated": "too many samples of the window beyond the sensor's range to exclude them",
    "bad_config": "dataset.toml, a trials.csv override or an option is out of range",
    "fit_failed": "the method raised an error for this pick",
}


@dataclass(frozen=True, eq=False)
class Estimate:
    """A method's estimate of the attachment point for one pick.

    Carries what scipy's ``OptimizeResult`` carries (success, status, message, cost,
    iterations) plus what the domain needs. Estimates compare (and hash) by identity,
    so ``est in estimates`` and ``estimates.index(est)`` work; compare their fields
    (``np.allclose(a.position_w, b.position_w)``) for equal values.

    Attributes
    ----------
    method : str
        The method's registry name.
    position_w : ndarray, shape (3,)
        r_O in {W}, m.
    position_s0 : ndarray, shape (3,)
        r_O in {S0}, m.
    final_mse : float
        (1/n) Σ ‖F_meas − F_pred‖² at the estimate (the paper's model), N².
    iterations : int
        Solver iterations, all restarts together.
    restarts : int
        Re-seeded runs after the first.
    runtime_s : float
        The solver's time for this pick (in a batch: the batch's time / its picks), s.
    converged : bool
        Whether the solver met its convergence criterion.
    status : str
        ``"ok"``, or why the estimate is not usable (``non_finite``, ``diverged``: see
        :data:`STATUSES` and :func:`check_estimate`).
    message : str
        The solver's last word.
    window : Window
        The data it was fitted to.
    stem : StemModel
        The k and l used.
    covariance_w : ndarray, shape (3, 3), or None
        Covariance of r_O in {W}, m², where the method estimates one.
    radius95_cm : float or None
        Radius of the sphere about the estimate holding r_O with 95 % probability, cm.
    quality : float or None
        Trust in the estimate, 0 (poor) to 1 (good), where the method rates it.
    path_w : ndarray, shape (k, 3)
        Iterates (all restarts), the first being the initial guess.
    cost_path : ndarray, shape (k,)
        The cost at each iterate, N².
    details : mapping
        Method-specific extras (e.g. each part's estimate).
    objective : float or None
        The method's own minimised objective where it is not ``final_mse`` (see
        :attr:`cost`).
    direction_radius95_deg : float or None
        95 % angular radius of :attr:`stem_direction_w` (the cone about it holding the
        true direction with 95 % probability), degrees, where the method estimates one.
    """

    method: str
    position_w: Array
    position_s0: Array
    final_mse: float
    iterations: int
    restarts: int
    runtime_s: float
    converged: bool
    window: Window
    stem: StemModel
    status: str = "ok"
    message: str = ""
    covariance_w: Array | None = None
    radius95_cm: float | None = None
    quality: float | None = None
    path_w: Array = field(default_factory=lambda: np.zeros((0, 3)))
    cost_path: Array = field(default_factory=lambda: np.zeros(0))
    details: Mapping[str, Any] = field(default_factory=dict)
    objective: float | None = None
    direction_radius95_deg: float | None = None

    @property
    def stem_direction_w(self) -> Array:
        """The stem's direction: the unit vector from the fruit centre r_a0 to r_O, in {W}
        (NaN where r_O coincides with r_a0 or is not finite)."""
        v = np.asarray(self.position_w, dtype=float) - self.window.fruit0_w
        n = float(np.linalg.norm(v))
        return v / n if n > 0.0 else np.full(3, np.nan)

    @property
    def stem_direction_s0(self) -> Array:
        """:attr:`stem_direction_w` in {S0}'s axes (a direction: rotated, not shifted)."""
        return np.asarray(self.window.sensor2world_rot[0].T @ self.stem_direction_w)

    @property
    def success(self) -> bool:
        """``status == "ok"`` and converged."""
        return self.status == "ok" and self.converged

    @property
    def cost(self) -> float:
        """The objective the method minimised, at the estimate (scipy's meaning):
        ``objective`` where the method has its own, else ``final_mse``."""
        return self.final_mse if self.objective is None else self.objective

    @property
    def fruit0_w(self) -> Array:
        """r_a0, the fruit centre at the window's first sample, in {W}."""
        return self.window.fruit0_w


def make_estimate(method: str, position_w: Array, window: Window, stem: StemModel,
                  **fields: Any) -> Estimate:
    """Build an :class:`Estimate`, computing {S0} coordinates and the final MSE."""
    from ..model import mse

    position_w = np.asarray(position_w, dtype=float)
    if "final_mse" not in fields:
        fields["final_mse"] = mse(position_w, window.fruit_w, window.force_w, stem)
    return Estimate(
        method=method,
        position_w=position_w,
        position_s0=window.world_to_s0(position_w),
        window=window,
        stem=stem,
        **fields,
    )


class Method(Protocol):
    """A localisation method: one module, one registry entry.

    ``fit`` localises one window; ``fit_batch`` many at once (a method without a faster
    batch path loops over ``fit``). Options are keyword-only and documented by each method.
    """

    name: str
    description: str

    def fit(self, window: Window, stem: StemModel, **options: Any) -> Estimate: ...

    def fit_batch(
        self, windows: Sequence[Window], stems: Sequence[StemModel], **options: Any
    ) -> list[Estimate]: ...


def check_estimate(est: Estimate) -> Estimate:
    """`est`, or a copy whose ``status`` says why it is not a usable estimate.

    ``non_finite``: r_O or the final MSE is not finite. ``diverged``: r_O lies more than
    ``rest_length`` + :data:`pedloc.limits.REACH_M` (1 m) from r_a0, a stem stretched
    farther than an arm moves the hand in the first small tensioning pull.
    """
    if est.status != "ok":
        return est
    position = np.asarray(est.position_w, dtype=float)
    if position.shape != (3,) or not np.isfinite(position).all() or not np.isfinite(est.final_mse):
        return replace(est, status="non_finite",
                       message=f"no finite estimate (r_O {_vec(position)}, final MSE "
                               f"{est.final_mse:.3g} N^2); {est.message}".rstrip("; "))
    reach = float(np.linalg.norm(position - est.window.fruit0_w))
    bound = est.stem.rest_length + REACH_M
    if reach > bound:
        return replace(est, status="diverged",
                       message=f"r_O is {reach:.3g} m from r_a0, beyond rest_length + "
                               f"{REACH_M:g} m = {bound:.3g} m; {est.message}".rstrip("; "))
    return est


def _vec(v: Array) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in np.ravel(v)) + ")"


def _kind(value: Any) -> str:
    return "None" if value is None else f"a {type(value).__name__}"


def check_window(window: Any, where: str = "window") -> Window:
    """`window` if it is a :class:`Window` with finite data.

    Raises
    ------
    UsageError
        For anything that is not a Window (a Pick, an array, None).
    FitError
        ``non_finite`` for a window whose force, torque or fruit positions are not finite.
    """
    if not isinstance(window, Window):
        hint = (": window it first with pedloc.window_for(pick, config), or call "
                "pedloc.localize(pick, config)") if type(window).__name__ == "Pick" else ""
        raise UsageError(f"{where}: expected a pedloc Window, found {_kind(window)}{hint}")
    for name in ("force_w", "torque_w", "fruit_w"):
        if not np.isfinite(getattr(window, name)).all():
            raise FitError(f"{where}: {name} holds non-finite values (t = {window.start_s:.4g}"
                           f"–{window.end_s:.4g} s)", status="non_finite")
    return window


def check_stem(stem: Any, where: str = "stem") -> StemModel:
    """`stem` if it is a :class:`StemModel` with plausible k and l (:mod:`pedloc.limits`)."""
    if not isinstance(stem, StemModel):
        raise UsageError(f"{where}: expected a pedloc StemModel, found {_kind(stem)}")
    check_in_range(f"{where}.stiffness", "stiffness", stem.stiffness)
    check_in_range(f"{where}.rest_length", "rest_length", stem.rest_length)
    return stem


def _sequence(value: Any, where: str, what: str) -> list[Any]:
    if isinstance(value, str | bytes | Window | StemModel) or not isinstance(value, Sequence):
        raise UsageError(f"{where}: expected a sequence (list or tuple) of {what}, "
                         f"found {_kind(value)}")
    return list(value)


class CheckedMethod:
    """The front door every registered method is called through.

    It checks the arguments (types, lengths, k and l in range, option names), hands off
    to the method's own module, and checks each result (:func:`check_estimate`), so that
    every method, single or batch, refuses misuse with the same one-line errors and never
    returns garbage as ``ok``.

    Parameters
    ----------
    method : Method
        The implementation.
    options_type : type
        The dataclass whose fields are the method's options.
    """

    def __init__(self, method: Method, options_type: type) -> None:
        self.method = method
        self.options_type = options_type
        self.name = method.name
        self.description = method.description

    def __getattr__(self, name: str) -> Any:
        # only the implementation's own attributes: while copy or pickle rebuilds this
        # object, `method` is not set yet and asking it for itself would recurse
        if name == "method" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.method, name)

    def __repr__(self) -> str:
        return f"CheckedMethod({self.method!r})"

    def _check_options(self, options: Mapping[str, Any]) -> None:
        known = [f.name for f in fields(self.options_type)]
        for key in options:
            if key not in known:
                raise ConfigError(f"method {self.name!r}: unknown option {key!r}, expected one "
                                  f"of {', '.join(known)}")

    def fit(self, window: Window, stem: StemModel, **options: Any) -> Estimate:
        """Check the arguments, localise r_O for one window, check the result."""
        check_window(window)
        check_stem(stem)
        self._check_options(options)
        with np.errstate(all="ignore"):  # overflow in garbage data: check_estimate names it
            return check_estimate(self.method.fit(window, stem, **options))

    def fit_batch(self, windows: Sequence[Window], stems: Sequence[StemModel],
                  **options: Any) -> list[Estimate]:
        """Check the arguments, localise many windows with the method's batch path, check
        each result."""
        windows = _sequence(windows, "windows", "Window")
        stems = _sequence(stems, "stems", "StemModel")
        if len(windows) != len(stems):
            raise UsageError(f"windows and stems: expected one stem per window, found "
                             f"{len(windows)} window(s) and {len(stems)} stem(s)")
        for i, (window, stem) in enumerate(zip(windows, stems, strict=True)):
            check_window(window, f"windows[{i}]")
            check_stem(stem, f"stems[{i}]")
        self._check_options(options)
        if not windows:
            return []
        with np.errstate(all="ignore"):
            estimates = self.method.fit_batch(windows, stems, **options)
        return [check_estimate(e) for e in estimates]
