"""Golden results: every method's attachment point on the example picks, to 0.1 mm.

The numbers live in ``tests/golden/proxy_picks.json``; a change to one of them is a commit
of its own that says why the estimate moved.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pedloc.evaluate import evaluate_dataset
from pedloc.solvers import METHODS

from .conftest import EXAMPLES, EXAMPLES_ROOT

GOLDEN = json.loads((Path(__file__).parent / "golden" / "proxy_picks.json")
                    .read_text(encoding="utf-8"))


def test_the_golden_file_covers_every_method_and_pick():
    assert EXAMPLES_ROOT.parent / GOLDEN["dataset"] == EXAMPLES
    assert set(GOLDEN["position_w"]) == set(METHODS)
    trials = {line.split(",")[0] for line in
              (EXAMPLES / "trials.csv").read_text(encoding="utf-8").splitlines()[1:] if line}
    for method, picks in GOLDEN["position_w"].items():
        assert set(picks) == trials, method


@pytest.mark.parametrize("method", sorted(GOLDEN["position_w"]))
def test_each_method_finds_its_golden_attachment_points(method):
    evaluation = evaluate_dataset(EXAMPLES, method=method, progress=False)
    golden = GOLDEN["position_w"][method]
    for result in evaluation.results:
        assert result.status == "ok", (result.trial.name, result.message)
        assert result.estimate is not None
        np.testing.assert_allclose(result.estimate.position_w, golden[result.trial.name],
                                   rtol=0.0, atol=GOLDEN["tolerance_m"],
                                   err_msg=f"{method} {result.trial.name}")
