"""Type aliases shared across pedloc."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["Array"]

#: A float64 array (shapes are given in each docstring).
Array = NDArray[np.float64]
