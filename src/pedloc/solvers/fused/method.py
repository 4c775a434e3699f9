"""``--method fused`` as a method of the registry: one front door that checks its options,
then signal, bins, context, steps and uncertainty for each group of similar windows."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._typing import Array
from ...errors import ConfigError
from ...model import StemModel
from ...window import Window
from ..base import Estimate
from .arrays import TINY, matvec, vecdot
from .bins import Packed, bin_samples, pack
from .context import build_context
from .gauss_newton import Step, objective, steps
from .layout import (
    BLOCKS,
    COMPLIANCE,
    FRUIT_OFFSET,
    GRAVITY_SHIFT,
    LINE_SHIFT,
    MAGNITUDE,
    R_O,
    REST_LENGTH,
    STEM_END,
)
from .options import DEFAULT_OPTIONS, FusedOptions
from .signal import Flat, flatten, sample_noise
from .spring import paper_mse, paper_terms, spring_start
from .uncertainty import Uncertainty, direction_radius95_deg, uncertainty

__all__ = ["FusedMethod"]


@dataclass
class _Group:
    """One group's results, in {W} where a position."""

    x: Array                 # (m, 14), r_O in {W}
    x_s0: Array              # (m, 3), r_O in {S0}
    cost: Array              # (m,) the minimised objective (gauss_newton.objective)
    lag1: Array              # (m,) the magnitude block's lag-1 autocorrelation
    step: Step
    unc: Uncertainty
    start_w: Array           # (m, 3) the closed-form start in {W}
    origin: Array            # (m, 3) r_a0
    sigma: Array             # (m, 2) sigma_F, sigma_tau
    direction_normal: Array  # (m, 3, 3), for the spring part


def _fit_group(p: Packed, opts: FusedOptions) -> _Group:
    ctx = build_context(p, opts)
    step = steps(ctx, opts)
    unc = uncertainty(ctx, step, opts)
    lin = step.lin
    x = step.x
    origin = p.origin
    xw = x.copy()
    xw[:, R_O] += origin
    # {S0}: r_O - sensor position at sample 0 (r_a0 is the origin), in the sensor's axes
    x_s0 = matvec(p.rot0.transpose(0, 2, 1), x[:, R_O] - p.pos0)
    # the magnitude block's lag-1 autocorrelation at the last linearisation
    lag1 = vecdot(matvec(lin.lag6, lin.model_coords), lin.model_coords) / np.maximum(
        lin.chi2[:, MAGNITUDE] + ctx.within_counts[:, MAGNITUDE], TINY)
    return _Group(x=xw, x_s0=x_s0, cost=objective(ctx, lin, x, step.scales, step.prior_weights), lag1=lag1,
                  step=step, unc=unc, start_w=ctx.start[:, R_O] + origin, origin=origin,
                  sigma=p.sigma, direction_normal=ctx.direction_normal)


class _Details(Mapping[str, Any]):
    """An estimate's ``details``, built from its batch's arrays on first access (most of a
    batch's are never read). The spring part's tension and its MSE are then worked out
    over the pick's own raw samples."""

    __slots__ = ("_args", "_items")

    def __init__(self, group: _Group, j: int, window: Window, stem: StemModel) -> None:
        self._args = (group, j, window, stem)
        self._items: dict[str, Any] | None = None

    def _get(self) -> dict[str, Any]:
        if self._items is None:
            group, j, window, stem = self._args
            first, sc0 = group.step.first, group.step.first_scales
            pick = slice(j, j + 1)
            start = spring_start(first.stem_map[pick, :3, R_O], first.gram[pick, :3, :3],
                                 group.direction_normal[pick], 1.0 / sc0[pick],
                                 first.grad_magnitude[pick, :3], first.grad_direction[pick],
                                 group.start_w[pick])
            spring, spring_mse = paper_mse(paper_terms(flatten([window], [stem])),
                                           start[:, None], taut=0)
            x = group.x[j]
            unc = group.unc
            origin = group.origin[j]
            compliance = float(x[COMPLIANCE])
            self._items = {
                "parts": {"direction": group.start_w[j],
                          "torque": unc.torque_part[j] + origin,
                          "direction_magnitude": unc.direction_magnitude_part[j] + origin,
                          "spring": spring[0, 0]},
                "fruit_offset_s": x[FRUIT_OFFSET],
                "stem_end_offset_m": float(x[STEM_END]),
                "torque_gravity_shift_m": float(x[GRAVITY_SHIFT]),
                "torque_line_shift_m": float(x[LINE_SHIFT]),
                "rest_length_m": float(x[REST_LENGTH]),
                "effective_stiffness_n_m": 1.0 / compliance if compliance > 0 else math.inf,
                "block_scales": dict(zip(BLOCKS, group.step.scales[j].tolist(), strict=True)),
                "block_lag1": {"magnitude": float(group.lag1[j])},
                "block_chi2": dict(zip(BLOCKS, group.step.lin.chi2[j].tolist(), strict=True)),
                "force_noise_n": float(group.sigma[j, 0]),
                "torque_noise_nm": float(group.sigma[j, 1]),
                "parts_disagreement": float(unc.disagreement[j]),
                "spring_mse": float(spring_mse[0, 0]),
                "spring_iterations": 1,
                "covariance_widened_w": unc.widened[j],
                "last_step_m": float(group.step.step_m[j]),
            }
        return self._items

    def __getitem__(self, key: str) -> Any:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __repr__(self) -> str:
        return repr(self._get())


def _length_groups(lengths: Sequence[int], *, slack: float = 2.0) -> list[list[int]]:
    """Picks grouped by length, their numbers of bins (each group padded to its longest).

    Sorted by length, a new group starts where a window is `slack` times longer than the
    group's shortest, so padding wastes at most that factor; each group is one vectorised
    solve.
    """
    order = sorted(range(len(lengths)), key=lambda i: lengths[i])
    groups: list[list[int]] = []
    for i in order:
        if groups and lengths[i] <= slack * lengths[groups[-1][0]]:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


class FusedMethod:
    """Torque lines, force direction and magnitude, the rest length and priors, fused."""

    name = "fused"
    description = ("one weighted nonlinear least squares over the torque lines, the force's "
                   "direction and magnitude and the rest length, scales from the pick itself")

    def fit(self, window: Window, stem: StemModel, **options: Any) -> Estimate:
        """Localise r_O for one window; `options` are :class:`FusedOptions` fields."""
        return self._run([window], [stem], options)[0]

    def fit_batch(self, windows: Sequence[Window], stems: Sequence[StemModel],
                  **options: Any) -> list[Estimate]:
        """Localise many windows at once (one vectorised solve; runtime = batch / picks)."""
        if len(windows) != len(stems):
            raise ConfigError(f"fused: {len(windows)} windows but {len(stems)} stem models")
        if not windows:
            return []
        return self._run(list(windows), list(stems), options)

    def fit_flat(self, flat: Flat, window: Window, stem: StemModel,
                 opts: FusedOptions) -> Estimate:
        """:meth:`fit` for a caller that already holds the window's samples laid out as
        :func:`.signal.flatten` lays them (`flat`, the same values) and its options built:
        the streaming localiser, which writes each row there as it comes, so the fit at
        the threshold does not copy the window again."""
        return self._run([window], [stem], opts, flat)[0]

    def _run(self, windows: Sequence[Window], stems: Sequence[StemModel],
             options: dict[str, Any] | FusedOptions, flat: Flat | None = None
             ) -> list[Estimate]:
        if isinstance(options, FusedOptions):
            opts = options
        else:
            opts = FusedOptions(**options) if options else DEFAULT_OPTIONS
        start = time.perf_counter()
        if flat is None:
            flat = flatten(windows, stems)
        noise = sample_noise(flat, opts)
        bins, means, var = bin_samples(flat, noise, opts.max_bins)
        groups = [[0]] if len(windows) == 1 else _length_groups(bins.n_bins.tolist())
        results = [(_fit_group(pack(flat, bins, means, var, noise.sigma, g), opts), g)
                   for g in groups]
        # the paper's MSE at the estimate (SPEC's final_mse), over every raw sample
        points = np.empty((len(windows), 1, 3))
        for res, g in results:
            points[g, 0] = res.x[:, R_O]
        final_mse = paper_mse(paper_terms(flat), points)[1][:, 0].tolist()
        runtime = (time.perf_counter() - start) / len(windows)
        n_steps = opts.max_iterations
        capped = (f"stopped at the cap of {n_steps} Gauss–Newton step{'s' * (n_steps != 1)}; "
                  "the last")
        out: list[Estimate | None] = [None] * len(windows)
        for res, g in results:
            conv = res.unc.converged.tolist()
            quality, r95 = res.unc.quality.tolist(), (100.0 * res.unc.radius95_m).tolist()
            step_mm = (1e3 * res.step.step_m).tolist()
            # the stem's direction r_a0 -> r_O: its 95 % cone from the widened covariance
            cone = direction_radius95_deg(res.x[:, R_O] - res.origin, res.unc.widened).tolist()
            cost = res.cost.tolist()
            for j, i in enumerate(g):
                converged = conv[j]
                message = "converged" if converged else (
                    f"{capped} moved r_O {step_mm[j]:.1f} mm, over {opts.tolerance_sigma:g} "
                    "of its standard deviation")
                out[i] = Estimate(
                    method=self.name, position_w=res.x[j, :3].copy(), position_s0=res.x_s0[j],
                    final_mse=final_mse[i], iterations=opts.max_iterations,
                    restarts=0, runtime_s=runtime, converged=converged, window=windows[i],
                    stem=stems[i], message=message, objective=cost[j],
                    covariance_w=res.unc.covariance[j], radius95_cm=r95[j],
                    quality=quality[j], direction_radius95_deg=cone[j],
                    details=_Details(res, j, windows[i], stems[i]),
                )
        return [e for e in out if e is not None]
