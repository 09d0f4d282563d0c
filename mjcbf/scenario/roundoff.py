"""Numbers at the level of floating-point roundoff, as messages print them.

A singular value or barrier value computed at an exactly singular state is zero only up to
roundoff: ``2.8e-17`` on one machine is ``0`` or ``9.7e-19`` on another (the SIMD width and the
LAPACK build change the last bits). A message prints such a value as a bound instead of its
noise digits, ``sigma_min < 1e-12``, so that it reads the same on every machine.
"""

from __future__ import annotations

import math

#: below this magnitude a value in a message prints as ``< ROUNDOFF_FLOOR`` (roundoff of
#: O(1)-scaled quantities is ~1e-16; the floor leaves four decades of margin)
ROUNDOFF_FLOOR = 1e-12


def stated(name: str, value: float, spec: str = ".2g", sep: str = " = ") -> str:
    """``name``, ``sep`` and ``value`` formatted with ``spec`` ('sigma_min = 3.1e-05'); a value
    of magnitude below :data:`ROUNDOFF_FLOOR` as the bound 'sigma_min < 1e-12' (a signed one
    as '|h| < 1e-12')."""
    value = float(value)
    if math.isfinite(value) and abs(value) < ROUNDOFF_FLOOR:
        return f"{name} < {ROUNDOFF_FLOOR:g}" if value >= 0 else f"|{name}| < {ROUNDOFF_FLOOR:g}"
    return f"{name}{sep}{value:{spec}}"
