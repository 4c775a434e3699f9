"""``python -m pedloc``: the ``pedloc`` command."""

import sys

from .cli import main

sys.exit(main())
