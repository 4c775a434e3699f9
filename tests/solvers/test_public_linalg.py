"""The fused method gives the same estimate with numpy's public linear algebra only.

Where numpy's private gufunc module or ``np.vecdot``/``np.matvec`` (numpy >= 2.0 / 2.2)
are missing, pedloc falls back to ``np.linalg.solve``, ``np.linalg.eigvalsh`` and
``einsum``. A fresh interpreter with those hidden before pedloc is imported runs that
path through the public API.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pedloc

from ..conftest import EXAMPLES

PICK = EXAMPLES / "picks" / "pick_003.csv"

HIDE_AND_FIT = """
import json, sys
import numpy as np
import numpy.linalg
import numpy.testing  # noqa: F401  (imports the private module by name: before hiding it)
import scipy.optimize, scipy.spatial.transform, scipy.stats  # noqa: E401, F401
for name in ("vecdot", "matvec"):
    if hasattr(np, name):
        delattr(np, name)
if hasattr(numpy.linalg, "_umath_linalg"):
    delattr(numpy.linalg, "_umath_linalg")
sys.modules["numpy.linalg._umath_linalg"] = None   # import fails from here on
try:
    from numpy.linalg import _umath_linalg  # noqa: F401
except ImportError:
    pass
else:
    raise SystemExit("could not hide numpy.linalg._umath_linalg")
import pedloc
config = pedloc.read_config(sys.argv[2])
est = pedloc.localize(pedloc.read_pick(sys.argv[1], config), config, method="fused")
print(json.dumps({"position_w": est.position_w.tolist(), "final_mse": est.final_mse,
                  "quality": est.quality}))
"""


def test_fused_with_public_linear_algebra_only() -> None:
    config = pedloc.read_config(EXAMPLES / "dataset.toml")
    here = pedloc.localize(pedloc.read_pick(PICK, config), config, method="fused")
    src = Path(pedloc.__file__).resolve().parents[1]
    run = subprocess.run(
        [sys.executable, "-c", HIDE_AND_FIT, str(PICK), str(EXAMPLES / "dataset.toml")],
        capture_output=True, text=True, check=False, timeout=120,
        env={"PYTHONPATH": str(src), "PATH": "", "OMP_NUM_THREADS": "1"})
    assert run.returncode == 0, run.stderr
    there = json.loads(run.stdout)
    # Other kernels for the same small solves: rounding, carried through two Gauss–Newton steps.
    np.testing.assert_allclose(there["position_w"], here.position_w, rtol=0, atol=1e-9)
    assert there["final_mse"] == pytest.approx(here.final_mse, rel=1e-9)
    assert there["quality"] == pytest.approx(here.quality, abs=1e-9)
