r"""The unknowns of ``--method fused`` and where each sits in the parameter vector.

:math:`x = (r_O, \delta, l, c, \rho, s, o, t)`, 14 numbers:

* ``R_O`` — :math:`r_O`, the attachment point in {W} (centred on r_a0 inside the fit);
* ``FRUIT_OFFSET`` — :math:`\delta`, the stem's fruit end's offset from the nominal
  fruit centre across the stem, in {S}: the grasp's scatter (a few mm) and the stem's exit
  from its cavity off the centre line (5–20 mm; :mod:`.rest`);
* ``REST_LENGTH`` — :math:`l`, attachment to fruit centre at rest (SPEC.md);
* ``COMPLIANCE`` — :math:`c`, the effective compliance of everything in series between
  tree and hand (stem :math:`1/k`, branch, grasp);
* ``STEM_END`` — :math:`\rho`, how far the stem's fruit end lies from the centre, along
  the stem at rest (0 at the centre, the radius when the stem attaches at the surface);
* ``GRAVITY_SHIFT`` — :math:`s`, the torque lines' meeting point shifted upward (a giving
  grasp lets the fruit's tared weight move with the load);
* ``LINE_DRIFT`` — :math:`o`, the meeting point's drift over the pull (branch, slip,
  sensor drift), 3 numbers;
* ``LINE_SHIFT`` — :math:`t`, the meeting point shifted along the lines' mean direction
  (nearly parallel lines fix that poorly).

Only :math:`r_O` is reported; the rest are nuisances, marginalised in its covariance.
"""

from __future__ import annotations

__all__ = ["BLOCKS", "COMPLIANCE", "DIRECTION", "FRUIT_OFFSET", "GRAVITY_SHIFT",
           "LINE_DRIFT", "LINE_SHIFT", "MAGNITUDE", "N_PARAMS", "ONE_SIDED", "REST",
           "REST_LENGTH", "R_O", "STEM_END", "TORQUE"]

R_O = slice(0, 3)
FRUIT_OFFSET = slice(3, 6)
REST_LENGTH = 6
COMPLIANCE = 7
STEM_END = 8
GRAVITY_SHIFT = 9
LINE_DRIFT = slice(10, 13)
LINE_SHIFT = 13
#: Length of the parameter vector.
N_PARAMS = 14

#: The parameters with one-sided priors (c, s), as a slice (a view when indexed).
ONE_SIDED = slice(COMPLIANCE, GRAVITY_SHIFT + 1, GRAVITY_SHIFT - COMPLIANCE)

#: The data blocks, in the order of every per-block array (scales, chi-squares).
BLOCKS: tuple[str, ...] = ("torque", "direction", "magnitude", "rest")
TORQUE, DIRECTION, MAGNITUDE, REST = range(4)
