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
    """A barrier's rows at one state.

    Attributes:
        h (numpy.ndarray): The values h, shape (k,) [the barrier's units].
        grad (numpy.ndarray): Their gradients dh/dx, shape (k, n).
    """

    h: np.ndarray
    grad: np.ndarray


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
    """h(x) and dh/dx for a fixed number of rows ``n_rows`` (unused rows: h = +inf).

    A subclass sets ``n_rows`` and ``labels`` and implements ``evaluate``.

    Attributes:
        n_rows (int): The number of rows k.
        labels (list[str]): A name per row, for figures and records.
        sample_margin (float | None): The filter keeps h >= sample_margin at the control
            samples, a margin for what happens between them [the barrier's units]; default
            None: the filter's sampled-data term, learned online, where the filter knows its
            control period (``control_dt``), else h >= 0 at the samples.
        rows_reassigned (bool): Whether the rows are slots that different obstacles fill
            from step to step (the filter's sampled-data term then shares what it learns
            among them); default False.
    """

    n_rows: int
    labels: list[str]
    sample_margin: float | None = None
    rows_reassigned: bool = False

    @abstractmethod
    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        """The rows' values and gradients at a state.

        Args:
            system: The system the barrier reads.
            x: The state, shape (n,).

        Returns:
            h (k,) and dh/dx (k, n).
        """

    def check_system(self, system: ControlAffineSystem) -> None:
        """Raise :class:`~mjcbf.exceptions.ModelError` when the barrier was made for another
        system's sizes (the filter calls this once, when it is built). Default: no sizes.

        Args:
            system: The system the barrier will read.
        """
        return None

    def values(self, system: ControlAffineSystem, x: np.ndarray) -> np.ndarray:
        """The rows' values alone (the checks between control samples need no gradient);
        barriers whose values come cheaper than their gradients override this.

        Args:
            system: The system the barrier reads.
            x: The state, shape (n,).

        Returns:
            h, shape (n_rows,); by default ``evaluate(system, x).h``.
        """
        return self.evaluate(system, x).h

    def values_batch(self, system: ControlAffineSystem, xs: np.ndarray) -> np.ndarray:
        """The rows' values at many states (the physics substeps of a control period);
        barriers that can evaluate them together override this.

        Args:
            system: The system the barrier reads.
            xs: The states, shape (N, n).

        Returns:
            h, shape (N, n_rows); by default :meth:`values` state by state.
        """
        return np.array([self.values(system, x) for x in xs]).reshape(len(xs), self.n_rows)

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """How figures show the rows.

        Args:
            units: The system's units, or None when it declares none.

        Returns:
            The display; by default titled with the class name, no unit, linear.
        """
        return BarrierDisplay(title=type(self).__name__)
