"""Where the bench scripts find the example recordings kept in the repository.

The tests find the same folders through ``tests/conftest.py``; both point at
``examples/`` at the repository's root.
"""

from __future__ import annotations

from pathlib import Path

EXAMPLES_ROOT = Path(__file__).resolve().parents[1] / "examples"
#: Nine picks from a proxy orchard, in every recording form pedloc reads.
PROXY_PICKS = EXAMPLES_ROOT / "proxy_picks"
#: One noiseless pick on which the paper method once stopped early.
PAPER_EARLY_STOP = EXAMPLES_ROOT / "paper_early_stop"
