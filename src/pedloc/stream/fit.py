"""How the streaming localiser fits a window: through the method's front door, or, for the
fused method, from the pull's rows where they were written.

The fused method lays a window's samples out component-major and sums over them before
it fits (:mod:`pedloc.solvers.fused.signal`); :class:`~pedloc.stream.pull.WorldRows`
writes each row of the pull in that layout as it comes and keeps those sums, so the fit
at the threshold copies nothing and passes over the samples only where it must. The
options and the stem are checked once, when the localiser is built (as the front door
would check them at every fit; for every method), and every push's numbers were checked finite.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FitError
from ..model import StemModel
from ..solvers import Estimate, Method
from ..solvers.base import check_estimate, check_stem
from ..solvers.fused import FusedMethod, FusedOptions
from ..solvers.fused.options import DEFAULT_OPTIONS
from ..window import Window
from .pull import SampleBuffers, WorldRows

__all__ = ["WindowFit"]


class WindowFit:
    """Fit the localiser's windows with a registered method.

    Parameters
    ----------
    method : Method
        The registry's entry (:func:`pedloc.get_method`).
    options : mapping
        The method's options.
    stem : StemModel
        k and l of the pick.

    Raises
    ------
    ConfigError
        An unknown or bad option, or an implausible stem.
    """

    def __init__(self, method: Method, options: Mapping[str, Any], stem: StemModel) -> None:
        self.method = method
        self.options = options
        self.stem = stem
        self._fused: tuple[FusedMethod, FusedOptions] | None = None
        impl = getattr(method, "method", method)
        # every method's options and stem are refused here, not at the threshold's fit
        # (whose error would end the pull with an error event)
        check_stem(stem)
        method.fit_batch([], [], **options)       # an empty batch checks the names
        if isinstance(impl, FusedMethod):
            # built once, not per fit (the fused front door builds them at every call)
            self._fused = (impl, FusedOptions(**options) if options else DEFAULT_OPTIONS)
        else:
            options_type = getattr(method, "options_type", None)
            if options_type is not None:
                options_type(**options)           # the values (PaperOptions checks them)

    def __call__(self, window: Window, rows: WorldRows | None, end: int,
                 samples: SampleBuffers, saturated: NDArray[np.bool_]) -> Estimate:
        """The estimate on `window`, the pull's rows through `end` less the `saturated`
        ones (a clean window: read from `rows` where they were written)."""
        if self._fused is None or rows is None or saturated.any():
            return self.method.fit(window, self.stem, **self.options)
        flat = rows.flat(end, samples, self.stem)
        with np.errstate(all="ignore"):   # as the front door: check_estimate names overflow
            if not np.isfinite(flat.samples[:3]).all():
                raise FitError(f"stream: the pull's rows in {{W}} up to t = {window.end_s:.4g} s "
                               "hold non-finite values", status="non_finite")
            return check_estimate(self._fused[0].fit_flat(flat, window, self.stem,
                                                          self._fused[1]))
