"""``pedloc calibrate``: learn a robot's systematic errors from probed picks.

* :mod:`.residuals` — the model: the default method's own blocks and priors over many
  picks, with the dataset-wide unknowns θ (``fruit_in_sensor``'s correction, the
  wrench correction's force-to-torque block, the nominal l and k) shared by all;
* :mod:`.fit` — the robust Gauss–Newton fit of θ, the picks' own unknowns eliminated
  at each step, and the spreads of l and k;
* :mod:`.predict` — the nominal l and k refitted to the fused method's own free fits'
  misses from the probes;
* :mod:`.run` — reading a dataset's probed picks for it, and the configuration a
  calibration starts from;
* :mod:`.write` — the calibrated ``dataset.toml``.
"""

from .fit import Calibration, CalibrationOptions, calibrate_windows
from .run import ProbedPicks, calibrate_dataset, probed_picks, starting_config

__all__ = ["Calibration", "CalibrationOptions", "ProbedPicks", "calibrate_dataset",
           "calibrate_windows", "probed_picks", "starting_config"]
