"""The interface every QP backend implements, and its solution type.

Problem form (all backends):  min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

INF = 1e20  # ProxSuite's "no bound"


@dataclass(slots=True)
class QpSolution:
    x: np.ndarray
    solved: bool
    status: str
    iterations: int
    solve_time_s: float


class QpSolver(ABC):
    """Reusable solver for problems of fixed size (n variables, n_rows inequality rows)."""

    name: str

    def __init__(self, n: int, n_rows: int, box: bool) -> None:
        self.n, self.n_rows, self.box = n, n_rows, box

    @abstractmethod
    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray,
        l: np.ndarray,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
    ) -> QpSolution: ...

    def settings_summary(self) -> dict:
        """Everything that decides the backend's answers (name, tolerances), for metrics."""
        return {"name": self.name}
