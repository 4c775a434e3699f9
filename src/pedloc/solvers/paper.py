"""``--method paper``: the paper's procedure, as SPEC.md fixes it.

SQP (scipy's SLSQP) on the MSE subject to ‖d_t‖ − l ≥ 0 at every sample, with analytic
gradients of the cost and the constraints; the initial guess r_a0 plus a small offset;
re-seeded from the previous result, with the same *relative* convergence criterion
(so the absolute tolerance tightens as the cost falls), until the MSE is at most 5 N²,
at most five times; at most 10,000 iterations per run, as the paper allowed.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ..errors import ConfigError
from ..model import StemModel, mse_and_gradient, tension, tension_jacobian
from ..window import Window
from .base import Estimate, make_estimate
from .threads import single_threaded_blas

__all__ = ["PaperMethod", "PaperOptions"]


@dataclass(frozen=True)
class PaperOptions:
    """Settings of the paper's procedure.

    The cost SLSQP minimises is the MSE divided by 2k² (m²; the same minimiser, the same
    constraint, the same relative criterion). SLSQP starts its quasi-Newton model of the
    cost's curvature at the identity, while the MSE's curvature about r_O is 2k² times the
    mean of u uᵀ (~8e5 N²/m² at 632 N/m): on the MSE in N² its first step is −∇J, hundreds
    of metres to kilometres, its line searches climb to 1e15 N², the BFGS updates from
    those steps leave a model of wildly wrong curvature, and its stop (the change of the
    cost, and the change its model predicts, both below ``ftol``) fires on the tiny steps
    that model takes: on a noiseless pick it stopped "converged" after 10 iterations at
    0.15 N², 1.1 cm from r_O. Scaled, the curvature is at most ~1 and the first step is
    the right size; the same relative criterion then reaches r_O within hundredths of a
    millimetre on noiseless data.

    Attributes
    ----------
    initial_offset_m : tuple of 3 floats
        Added to r_a0 for the initial guess (the paper: "a small offset to avoid cost
        function evaluation failure"), m.
    relative_ftol : float
        Each run stops when the cost changes by less than this times the cost at its seed
        (SLSQP's ``ftol``, which also bounds the constraints' violation in the scaled cost's
        units). The seed r_a0 + offset costs thousands of N² (the model pushes hard from
        on top of the fruit), so 1e-10 of it is ~1e-7 N², a stop comparable to MATLAB's
        default first-order-optimality and step tolerances. Positive, below 1.
    target_mse : float
        Re-seed while the MSE is above this, N² (the paper: 5 N²). Non-negative.
    max_restarts : int
        Re-seeds after the first run (the paper: at most five). A non-negative integer.
    max_iterations : int
        Iteration cap per run (the paper: 10,000). A positive integer.

    Raises
    ------
    ConfigError
        For a value of the wrong type or out of range, naming the field.
    """

    initial_offset_m: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)
    relative_ftol: float = 1e-10
    target_mse: float = 5.0
    max_restarts: int = 5
    max_iterations: int = 10_000

    def __post_init__(self) -> None:
        offset = self.initial_offset_m
        if (not isinstance(offset, Sequence) or isinstance(offset, str) or len(offset) != 3
                or not all(_is_number(v) and math.isfinite(v) for v in offset)):
            raise ConfigError(f"paper: initial_offset_m = {offset!r}: expected 3 finite numbers")
        ftol = self.relative_ftol
        if not _is_number(ftol) or not 0.0 < ftol < 1.0:
            raise ConfigError(f"paper: relative_ftol = {ftol!r}: expected a number in (0, 1)")
        if not _is_number(self.target_mse) or not self.target_mse >= 0.0:
            raise ConfigError(f"paper: target_mse = {self.target_mse!r}: expected a "
                              "non-negative number")
        for name, low in (("max_restarts", 0), ("max_iterations", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
                raise ConfigError(f"paper: {name} = {v!r}: expected an integer >= {low}")


def _is_number(v: object) -> bool:
    """A real number that is not a bool (``True`` is an int in Python) nor NaN."""
    return (not isinstance(v, bool) and isinstance(v, int | float | np.integer | np.floating)
            and not math.isnan(v))


class PaperMethod:
    """The paper's SQP fit of the spring model (Cravetz, Grimm, Davidson)."""

    name = "paper"
    description = "the paper's SQP on the force MSE with the stem-tension constraint"

    def fit(self, window: Window, stem: StemModel, **options: Any) -> Estimate:
        """Localise r_O for one window; `options` are :class:`PaperOptions` fields."""
        known = {f.name for f in fields(PaperOptions)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"paper: unknown option {unknown[0]!r}, expected one of "
                              f"{', '.join(sorted(known))}")
        opts = PaperOptions(**options)
        fruit, force = window.fruit_w, window.force_w
        # SLSQP sees the MSE in units of 2k² (m²): its curvature about r_O is then at
        # most ~1, matching the identity its quasi-Newton model starts from (see
        # PaperOptions). The MSE itself (N²) is what is recorded and compared.
        scale = 1.0 / (2.0 * stem.stiffness**2)

        def cost(x: np.ndarray) -> tuple[float, np.ndarray]:
            return mse_and_gradient(x, fruit, force, stem)

        def scaled_cost(x: np.ndarray) -> tuple[float, np.ndarray]:
            value, grad = mse_and_gradient(x, fruit, force, stem)
            return value * scale, grad * scale

        constraint = {
            "type": "ineq",
            "fun": lambda x: tension(x, fruit, stem),
            "jac": lambda x: tension_jacobian(x, fruit),
        }
        x = window.fruit0_w + np.asarray(opts.initial_offset_m, dtype=float)
        path = [x.copy()]
        costs = [cost(x)[0]]

        def record(xk: np.ndarray) -> None:
            path.append(np.array(xk, dtype=float))
            costs.append(cost(xk)[0])

        start = time.perf_counter()
        with single_threaded_blas():
            x, iterations, restarts, converged, message = self._restarts(
                x, opts, cost, scaled_cost, constraint, record, scale)
        runtime = time.perf_counter() - start
        return make_estimate(
            self.name, x, window, stem,
            iterations=iterations, restarts=restarts, runtime_s=runtime,
            converged=converged, message=message,
            path_w=np.array(path), cost_path=np.array(costs),
        )

    @staticmethod
    def _restarts(x: np.ndarray, opts: PaperOptions, cost: Any, scaled_cost: Any,
                  constraint: dict[str, Any], record: Any,
                  scale: float) -> tuple[np.ndarray, int, int, bool, str]:
        """SLSQP from `x`, re-seeded from its result while the MSE is above the target."""
        iterations, restarts, converged, message = 0, 0, False, ""
        for run in range(opts.max_restarts + 1):
            seed_cost = cost(x)[0]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                res = minimize(
                    scaled_cost, x, jac=True, method="SLSQP", constraints=[constraint],
                    callback=record,
                    options={"maxiter": opts.max_iterations,
                             "ftol": opts.relative_ftol * max(seed_cost, 1e-12) * scale},
                )
            iterations += int(res.nit)
            restarts = run
            if np.all(np.isfinite(res.x)):
                x = np.asarray(res.x, dtype=float)
            converged, message = bool(res.success), str(res.message)
            if cost(x)[0] <= opts.target_mse:
                break
        return x, iterations, restarts, converged, message

    def fit_batch(self, windows: Sequence[Window], stems: Sequence[StemModel],
                  **options: Any) -> list[Estimate]:
        """The paper's procedure has no batch form: one fit per window."""
        return [self.fit(w, s, **options) for w, s in zip(windows, stems, strict=True)]
