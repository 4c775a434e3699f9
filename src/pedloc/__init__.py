"""pedloc: find a fruit's stem attachment point by touch.

Fit the wrench a wrist force/torque sensor records during the first small tensioning
pull of a robotic pick to a physical model of the stem, and return the attachment point,
how sure the fit is, and how well the model fits.

Quick use::

    import pedloc
    ds = pedloc.read_dataset("DATASET")
    trial = ds.trials[0]
    est = pedloc.localize(ds.pick_path(trial), ds.config, method="paper")
    print(est.position_w, est.final_mse)
"""

from ._version import __version__
from .api import localize, localize_many, stem_for, window_for
from .config import Config, read_config
from .errors import ConfigError, DataError, FitError, PedlocError, UsageError
from .io import Dataset, Trial, read_dataset, read_pick
from .model import StemModel
from .pick import Pick
from .solvers import DEFAULT_METHOD, METHODS, Estimate, get_method
from .stream import StreamingLocalizer
from .window import Window, WindowError, extract_window

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "Config",
    "ConfigError",
    "DataError",
    "Dataset",
    "Estimate",
    "FitError",
    "PedlocError",
    "Pick",
    "StemModel",
    "StreamingLocalizer",
    "Trial",
    "UsageError",
    "Window",
    "WindowError",
    "__version__",
    "extract_window",
    "get_method",
    "localize",
    "localize_many",
    "read_config",
    "read_dataset",
    "read_pick",
    "stem_for",
    "window_for",
]
