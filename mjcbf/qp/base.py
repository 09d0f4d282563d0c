"""The interface every QP backend implements, and its solution type.

Problem form (all backends)::

    min 1/2 x^T H x + g^T x   s.t.   C x >= l,   lb <= x <= ub

with ``x`` (n,), ``C`` (n_rows, n) and, where the solver was made with ``box=True``, the bounds
``lb``, ``ub`` (n,). An absent bound is :data:`INF` (or ``-INF``), not ``inf``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: "No bound" in every backend's arrays (ProxSuite's convention): a row bound of ``-INF`` or a
#: variable bound of ``-INF`` / ``INF`` never binds.
INF = 1e20


@dataclass(slots=True)
class QpSolution:
    """A backend's answer to one QP.

    Attributes:
        x: The minimizer (n,) [the problem's units]; all NaN where the backend gave none.
        solved: Whether the backend reports the QP solved to its tolerances.
        status: The backend's verdict in words: ``"solved"``, or why not (for example
            ``"PROXQP_MAX_ITER_REACHED"``, ``"primal_infeasible"``).
        iterations: The backend's iteration count (0 for a closed-form answer, -1 where the
            backend does not report one).
        solve_time_s: Wall-clock time of the solve [s].
    """

    x: np.ndarray
    solved: bool
    status: str
    iterations: int
    solve_time_s: float


class QpSolver(ABC):
    """A reusable solver for QPs of one fixed size, set up once and then called every step.

    A backend subclasses this, sets :attr:`name` and implements :meth:`solve`. Its constructor
    takes the size ``(n, n_rows, box)`` first, so the class itself is a :data:`SolverFactory`
    (further settings as keyword arguments with defaults).

    Args:
        n: Number of variables.
        n_rows: Number of inequality rows ``C x >= l`` (0 allowed: bounds only).
        box: Whether the problems have bounds ``lb <= x <= ub`` (then :meth:`solve` gets them).

    Attributes:
        name: The backend's name, as reported in metrics (subclasses set it).
        n: Number of variables.
        n_rows: Number of inequality rows.
        box: Whether the problems have bounds on the variables.
    """

    name: str = "custom"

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
    ) -> QpSolution:
        """Solve ``min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub``.

        The arrays may be the caller's reused buffers: a solver must not keep references to
        them beyond the call, nor return a view of them.

        Args:
            H: Cost matrix (n, n), symmetric positive definite.
            g: Linear cost (n,).
            C: Row matrix (n_rows, n).
            l: Row lower bounds (n_rows,); ``-INF`` where a row is unused.
            lb: Variable lower bounds (n,), given exactly when the solver was made with
                ``box=True``; ``-INF`` where absent. Default None.
            ub: Variable upper bounds (n,), as ``lb``; ``INF`` where absent. Default None.

        Returns:
            The backend's answer; a failure is a :class:`QpSolution` with ``solved`` False.

        Raises:
            QpError: The backend itself failed (the filter treats it as a failed solve).
        """

    def like(self, n: int, n_rows: int, box: bool) -> QpSolver:
        """A fresh solver of the same backend and settings for another problem size.

        The filter asks for one for its fallback QP (the problem without the slack variable).
        The default calls ``type(self)(n, n_rows, box)``; a backend whose constructor needs
        more arguments overrides it.

        Args:
            n: Number of variables.
            n_rows: Number of inequality rows.
            box: Whether the problems have bounds on the variables.

        Returns:
            A new, unused solver.
        """
        return type(self)(n, n_rows, box)

    def settings_summary(self) -> dict:
        """Everything that decides the backend's answers, for metrics.

        Returns:
            At least ``{"name": name}``; backends add their tolerances.
        """
        return {"name": self.name}


#: What the filter accepts besides a registered name: a callable ``(n, n_rows, box)`` that
#: returns a new :class:`QpSolver` for problems of that size (a :class:`QpSolver` subclass is
#: one).
SolverFactory = Callable[[int, int, bool], QpSolver]
