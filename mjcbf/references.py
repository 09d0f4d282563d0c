"""Task-space references z_ref(t) and their rates zdot_ref(t)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Waypoint:
    target: np.ndarray  # task-space target (d,)
    until: float  # end time of this task [s]


class WaypointReference:
    """Piecewise-constant targets: target k holds until its ``until`` time (the last one after)."""

    def __init__(self, waypoints: Sequence[Waypoint]) -> None:
        if not waypoints:
            raise ValueError("at least one waypoint is required")
        self.waypoints = list(waypoints)
        self._ends = np.array([w.until for w in self.waypoints])
        self._targets = np.array([w.target for w in self.waypoints], dtype=float)
        self._zero = np.zeros(self._targets.shape[1])

    def segment(self, t: float) -> int:
        """Index of the active waypoint at time t [s]."""
        k = int(np.searchsorted(self._ends, t, side="right"))
        return min(k, len(self.waypoints) - 1)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self._targets[self.segment(t)], self._zero

    @property
    def targets(self) -> np.ndarray:
        return self._targets
