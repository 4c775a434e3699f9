"""Physical constants pedloc uses, each defined here once."""

from __future__ import annotations

__all__ = ["STANDARD_GRAVITY_M_S2"]

#: Standard gravity g_n, m/s² (exact by definition, 3rd CGPM 1901); {W}'s z is up, so
#: gravity in {W} is (0, 0, −g_n).
STANDARD_GRAVITY_M_S2 = 9.80665
