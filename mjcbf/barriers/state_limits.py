"""Barriers that keep state entries inside their ranges, e.g. an arm's joint limits.

For each bounded entry i one row per side:  h = x_i - (lo_i + margin)  and
h = (hi_i - margin) - x_i  [rad or m, as the state], with constant gradients +-e_i. They share
the QP with the singularity rows, so the filter avoids both at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierDisplay, BarrierValues
from mjcbf.exceptions import ModelError
from mjcbf.systems.arguments import checked_number
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits, joined


class StateLimitBarrier(Barrier):
    """Rows ``x_i - (lo_i + margin) >= 0`` and ``(hi_i - margin) - x_i >= 0`` for the finite
    ``lower`` / ``upper`` entries, joint by joint, lower side first.

    Args:
        lower: The lower bounds, shape (n,) [the state's units]; -inf where unbounded.
        upper: The upper bounds, shape (n,) [the state's units]; +inf where unbounded.
        margin: How far inside each bound the rows keep the state [the state's units], >= 0
            and less than half of every finite range; default 0.0.
        names: A name per state entry, for the row labels (``<name>_lower``,
            ``<name>_upper``); default None: ``x1``, ``x2``, ...

    Raises:
        ModelError: The bounds are not two vectors of one length, ``margin`` is negative, or
            a range leaves no room inside the margin.

    Attributes:
        n_rows (int): The number of finite bounds.
        labels (list[str]): A label per row.
        margin (float): The margin [the state's units].
    """

    def __init__(
        self,
        lower: Sequence[float] | np.ndarray,
        upper: Sequence[float] | np.ndarray,
        margin: float = 0.0,
        names: Sequence[str] | None = None,
    ) -> None:
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lo.ndim != 1 or lo.shape != hi.shape:
            raise ModelError(
                f"lower and upper must be vectors of one length, got {lo.shape}, {hi.shape}"
            )
        margin = checked_number("margin", margin, min=0)
        if np.isnan(lo).any() or np.isnan(hi).any():
            i = int(np.argmax(np.isnan(lo) | np.isnan(hi)))
            raise ModelError(
                f"the range of state entry {i} [{lo[i]:g}, {hi[i]:g}] has a NaN end; use "
                "-inf / inf for no bound"
            )
        width = hi - lo
        tight = np.isfinite(width) & (width <= 2 * margin)
        if tight.any() or (width < 0).any():
            i = int(np.argmax(tight | (width < 0)))
            raise ModelError(
                f"the range of state entry {i} [{lo[i]:g}, {hi[i]:g}] leaves no room inside a "
                f"margin of {margin:g} on each side"
            )
        n = lo.size
        names = list(names) if names is not None else [f"x{i + 1}" for i in range(n)]
        # rows joint by joint, lower side first: h = sign * x[index] + offset, all at once
        rows = [(i, +1) for i in range(n) if np.isfinite(lo[i])]
        rows += [(i, -1) for i in range(n) if np.isfinite(hi[i])]
        rows.sort(key=lambda r: (r[0], -r[1]))
        self.n_rows = len(rows)
        self.labels = [f"{names[i]}_{'lower' if s > 0 else 'upper'}" for i, s in rows]
        self._index = np.array([i for i, _ in rows], dtype=int)
        self._sign = np.array([float(s) for _, s in rows])
        self._offset = np.array([-(lo[i] + margin) if s > 0 else hi[i] - margin for i, s in rows])
        grad = np.zeros((self.n_rows, n))
        grad[np.arange(self.n_rows), self._index] = self._sign
        grad.flags.writeable = False
        self._grad = grad
        self.margin = float(margin)
        self.n_state = n

    @classmethod
    def for_system(
        cls, system: ControlAffineSystem, margin: float = 0.0
    ) -> StateLimitBarrier | None:
        """The rows of a system's own state bounds (``system.state_limits()``).

        Args:
            system: The system; its ``state_names()`` label the rows.
            margin: As for the constructor [the state's units]; default 0.0.

        Returns:
            The barrier, or None when the system has no bounds.

        Raises:
            ModelError: A range leaves no room inside the margin.
        """
        limits = system.state_limits()
        if limits is None:
            return None
        return cls(limits[0], limits[1], margin, system.state_names())

    def check_system(self, system: ControlAffineSystem) -> None:
        """The ranges must be one per entry of ``system``'s state."""
        if system.n_state != self.n_state:
            raise ModelError(
                f"StateLimitBarrier has ranges for {self.n_state} state entries; this system's "
                f"state has {system.n_state}"
            )

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """How figures show the rows: titled with the margin, in the state's units.

        Args:
            units: The system's units, or None when it declares none.

        Returns:
            The display.
        """
        unit = None if units is None else joined(units.state[i] for i in self._index)
        margin = f"margin {self.margin:g}" + (f" {unit}" if unit else "")
        return BarrierDisplay(title=f"state ranges ({margin})", unit=unit or None)

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        """The rows at a state (constant gradients +-e_i).

        Args:
            system: The system (unused: the rows read x alone).
            x: The state, shape (n,).

        Returns:
            h (n_rows,) [the state's units] and dh/dx (n_rows, n) (read-only).
        """
        h = self._sign * np.asarray(x, dtype=float)[self._index] + self._offset
        return BarrierValues(h=h, grad=self._grad)
