"""The proxy-orchard simulator, the project's reference dataset generator.

It solves the quasi-static mechanics of a grasped fruit on a stem at every sample (see
:mod:`pedloc.simulate.physics`) and records what a UR5e's wrist F/T sensor would see, in
SPEC.md's dataset format. The defaults, documented in :mod:`pedloc.simulate.params`, are
the project's reference dataset.

Modules:

* ``params`` — :class:`SimParams` (one field per physical or protocol parameter, each a
  ``pedloc simulate`` option) and ``DEFAULTS``, the documented reference values;
  ``validate`` — the checks they pass on construction; ``presets`` — ``--preset orchard``
  and ``--preset paper_proxy``, each value with its source;
* ``stem_angles`` — the measured stem angles of real apples the stems are drawn from;
* ``sampling`` — one pick's draw from its own random streams;
* ``physics`` — the mechanics of a batch of picks (pull profile, plant, trace) and the
  sensor wrench; ``grasp`` — the grasp's elastoplastic law; ``tree`` — the real-tree terms
  (end moments, stem friction, the branch holding the node), ``tree_float`` — the same
  for a few picks in plain floats; ``equilibrium`` — the
  per-sample quasi-static equilibrium (Newton, vectorised across picks);
* ``generate`` — :func:`simulate_picks` (in memory) and :func:`simulate_dataset`;
* ``result`` — what a writer needs (:class:`SimResult`, :class:`SimPick`,
  :class:`PickTruth`);
* ``writer`` — CSV in pose form, written atomically; ``cli`` — ``pedloc simulate``.

Quick use::

    from pedloc.simulate import simulate_dataset
    result = simulate_dataset("proxy", n_success=70, n_failed=35, seed=0)
"""

from .generate import simulate_dataset, simulate_picks
from .params import DEFAULTS, PAPER, ParamDoc, SimParams
from .result import NominalModel, PickState, PickTruth, SimPick, SimResult

__all__ = [
    "DEFAULTS",
    "PAPER",
    "NominalModel",
    "ParamDoc",
    "PickState",
    "PickTruth",
    "SimParams",
    "SimPick",
    "SimResult",
    "simulate_dataset",
    "simulate_picks",
]
