"""Barrier functions h(x) >= 0 and their gradients; they know nothing of solvers.

A barrier returns its values h (k,) and gradients dh/dx (k, n) at a state; the safety filter
turns them into CBF rows  dh/dx (f + g u) >= -alpha(h).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits


@dataclass(frozen=True)
class BarrierValues:
    h: np.ndarray  # (k,)
    grad: np.ndarray  # (k, n) dh/dx


@dataclass(frozen=True)
class BarrierDisplay:
    """How figures show a barrier's rows."""

    #: what the rows keep, in words ("joint ranges")
    title: str
    #: the unit of h (None: unknown)
    unit: str | None = None
    #: where h + offset > 0 by construction (the eigenvalue barriers: lambda_i = h_i + eps),
    #: every row is drawn as h + offset on one log axis; None: the smallest row, linear
    offset: float | None = None
    #: the name of h + offset ("lambda")
    symbol: str = "h"


class Barrier(ABC):
    """h(x) and dh/dx for a fixed number of rows ``n_rows`` (unused rows: h = +inf)."""

    n_rows: int
    labels: list[str]
    #: the filter keeps h >= sample_margin at the control samples (0: h >= 0), a margin for
    #: what happens between them; in the barrier's units
    sample_margin: float = 0.0

    @abstractmethod
    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues: ...

    def values(self, system: ControlAffineSystem, x: np.ndarray) -> np.ndarray:
        """h (n_rows,) at x alone (the checks between control samples need no gradient);
        barriers whose values come cheaper than their gradients override this."""
        return self.evaluate(system, x).h

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """How figures show the rows, given the system's units (None: undeclared)."""
        return BarrierDisplay(title=type(self).__name__)
