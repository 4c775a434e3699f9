"""What every localisation method shares: one signature, one result type."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..model import StemModel
from ..window import Window

__all__ = ["Estimate", "Method", "make_estimate"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """A method's estimate of the attachment point for one pick.

    Carries what scipy's ``OptimizeResult`` carries (success, status, message, cost,
    iterations) plus what the domain needs.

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
        ``"ok"``.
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
