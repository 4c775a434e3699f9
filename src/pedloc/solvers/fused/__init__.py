r"""``--method fused``: every piece of physics a recording holds, each weighed by how well
this pick determines it.

The paper fits one model, the spring :math:`F = k(\lVert d\rVert - l)\,d/\lVert d\rVert`,
to the force alone, and leans on all of its assumptions at once (a rigid grasp at the
nominal place, a fixed attachment point, the nominal k and l). A recording holds more:
the force's *direction*, its *magnitude* and the *torque*, and each leans on different
assumptions. This method writes each as a block of residuals, lets nuisance parameters
carry what is uncertain, estimates every block's noise scale from the pick itself, and
solves one weighted nonlinear least-squares problem with two vectorised Gauss–Newton
steps from a closed-form start.

The package follows the physics, one module per piece, each with its formulas:

* :mod:`.options` — the settings; :mod:`.layout` — the unknowns
  :math:`x = (r_O, \delta, l, c, \rho, s, o, t)` and their slots;
* :mod:`.signal` — the raw samples' noise levels and the hand's acceleration;
  :mod:`.bins` — the bin means the fit runs on;
* :mod:`.context` — the closed-form start, the weights held from it and the blocks'
  sufficient statistics (with the errors-in-variables terms);
* the residual blocks, each with a plain ``residuals(x, ctx)``: :mod:`.torque` (the
  torque lines), :mod:`.direction` (the force's direction), :mod:`.magnitude` (the
  spring law along the stem), :mod:`.rest` (the rest length at the pull's start),
  :mod:`.priors`;
* :mod:`.gauss_newton` — the steps, the block scales and the minimised objective
  (``Estimate.cost``: ½ Σ of the blocks' weighted chi-squares and the priors');
* :mod:`.uncertainty` — covariance, parts, widening, ``radius95_cm``, ``quality``;
* :mod:`.spring` — the paper's model inside the method (``final_mse``, the spring part);
* :mod:`.method` — the registry's :class:`FusedMethod`.

Parts (``details``): ``direction`` (the closed-form start), ``torque`` and
``direction_magnitude`` (:mod:`.uncertainty`), ``spring`` (the paper's model from the
start, one Gauss–Newton step, moved until taut; :mod:`.spring`), and the fused
nuisances, block scales and noise levels.
"""

from __future__ import annotations

from .layout import BLOCKS
from .method import FusedMethod
from .options import FusedOptions
from .uncertainty import CHI2_3_95, chi2_3_cdf

__all__ = ["BLOCKS", "CHI2_3_95", "FusedMethod", "FusedOptions", "chi2_3_cdf"]
