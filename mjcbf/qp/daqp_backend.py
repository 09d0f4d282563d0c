"""DAQP, called natively: a dual active-set method whose answer is the exact solution (one
LDL' factorization) of its final working set, in C, for the small dense QPs of the filter.

DAQP's Python binding reads its arrays as C-contiguous doubles without checking: every array is
passed through ``np.ascontiguousarray`` (a no-op for the filter's own buffers).
"""

from __future__ import annotations

import time

import numpy as np

from mjcbf.qp.base import INF, QpSolution, QpSolver
from mjcbf.qp.registry import register_solver

#: DAQP's exit flags (``daqp.h``) and the status each is reported as
EXIT_STATUS = {
    1: "solved",
    2: "solved_soft",
    -1: "primal_infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration_limit",
    -5: "not_convex",
    -6: "initial_working_set_overdetermined",
}


class DaqpSolver(QpSolver):
    """DAQP on ``min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub``.

    Args:
        n: Number of variables.
        n_rows: Number of inequality rows ``C x >= l``.
        box: Whether the problems have bounds ``lb <= x <= ub``.
        primal_tol: How far a constraint may be violated before DAQP adds it to the working set
            [the problem's units; the filter's normalized QPs are O(1)]. Default 1e-11: there
            its answers agree with the exact KKT solutions of mjcbf's certified active-set
            guess to 1e-12 (UR5e, Panda) and 4e-11 (needle).

    Raises:
        ImportError: DAQP is not installed.
    """

    name = "daqp"

    def __init__(self, n: int, n_rows: int, box: bool, primal_tol: float = 1e-11) -> None:
        super().__init__(n, n_rows, box)
        import daqp

        self._daqp_solve = daqp.solve
        self.primal_tol = primal_tol
        # Constraint bounds: n simple bounds on x, then the rows (upper side unbounded).
        self._upper = np.full(n + n_rows, INF)
        self._lower = np.full(n + n_rows, -INF)
        self._sense = np.zeros(n + n_rows, dtype=np.int32)

    def solve(self, H, g, C, l, lb=None, ub=None) -> QpSolution:
        """See :meth:`mjcbf.qp.QpSolver.solve`."""
        n = self.n
        lower, upper = self._lower, self._upper
        if lb is not None and ub is not None:
            lower[:n], upper[:n] = lb, ub
        lower[n:] = l
        t0 = time.perf_counter()
        x, _, exitflag, info = self._daqp_solve(
            np.ascontiguousarray(H, dtype=float),
            np.ascontiguousarray(g, dtype=float),
            np.ascontiguousarray(C, dtype=float),
            upper,
            lower,
            self._sense,
            primal_tol=self.primal_tol,
        )
        status = EXIT_STATUS.get(int(exitflag), f"daqp_exit_{exitflag}")
        return QpSolution(
            x, int(exitflag) == 1, status, int(info["iterations"]), time.perf_counter() - t0
        )

    def like(self, n: int, n_rows: int, box: bool) -> DaqpSolver:
        """A fresh DAQP solver with this one's tolerance for another size."""
        return DaqpSolver(n, n_rows, box, primal_tol=self.primal_tol)

    def settings_summary(self) -> dict:
        """The name and the primal tolerance, for metrics."""
        return {"name": self.name, "primal_tol": self.primal_tol}


register_solver("daqp", DaqpSolver, replace=True)
