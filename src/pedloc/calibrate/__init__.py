"""``pedloc calibrate``: learn a robot's systematic errors from probed picks.

* :mod:`.residuals` — the model: the default method's physics over many picks, with the
  dataset-wide unknowns θ (``fruit_in_sensor``'s correction, the wrench correction, the
  nominal l and k and their spreads) shared by all;
* :mod:`.fit` — the robust sparse least-squares fit of θ;
* :mod:`.run` — reading a dataset's probed picks for it;
* :mod:`.write` — the calibrated ``dataset.toml``.
"""

from .fit import Calibration, CalibrationOptions, calibrate_windows
from .run import ProbedPicks, calibrate_dataset, probed_picks

__all__ = ["Calibration", "CalibrationOptions", "ProbedPicks", "calibrate_dataset",
           "calibrate_windows", "probed_picks"]
