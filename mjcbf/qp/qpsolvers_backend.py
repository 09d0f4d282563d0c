"""Any backend of the qpsolvers library, by name, with settings tight enough to be exact."""

from __future__ import annotations

import time

import numpy as np

from mjcbf.exceptions import QpError
from mjcbf.qp.base import QpSolution, QpSolver

#: Settings passed to qpsolvers backends: with their defaults, proxqp (eps_abs 1e-5), OSQP (1e-3)
#: and Clarabel (1e-8 relative gap) missed the exact answers of the filter's QPs by up to 1e-3
#: (docs/benchmarks.md); these are the tightest each reaches reliably. Backends not listed
#: (daqp, quadprog: active-set methods, exact up to rounding) run with their defaults.
BACKEND_SETTINGS: dict[str, dict] = {
    "proxqp": {
        "eps_abs": 1e-9,
        "eps_rel": 0.0,
        "check_duality_gap": True,
        "eps_duality_gap_abs": 1e-9,
        "eps_duality_gap_rel": 0.0,
    },
    # Polishing alone left 3e-3 on the needle's QPs (ill-conditioned by the slack's penalty);
    # 20 refinement steps of the polished solution reach 5e-11.
    "osqp": {
        "eps_abs": 1e-10,
        "eps_rel": 0.0,
        "polishing": True,
        "polish_refine_iter": 20,
        "max_iter": 100000,
        # A failure is a status, as with the other backends; said explicitly because osqp 1.x
        # warns on every call that its default will change.
        "raise_error": False,
    },
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12},
}


class QpsolversSolver(QpSolver):
    """Any backend of the qpsolvers library, by its name, with the tight settings of
    ``BACKEND_SETTINGS`` where the defaults are too loose (selected as ``"qpsolvers:<backend>"``).

    Args:
        n: Number of variables.
        n_rows: Number of inequality rows ``C x >= l``.
        box: Whether the problems have bounds ``lb <= x <= ub``.
        backend: The qpsolvers backend (``"daqp"``, ``"quadprog"``, ``"osqp"``, ``"clarabel"``,
            ...).

    Attributes:
        backend: The qpsolvers backend's name.
        settings: The keyword arguments passed to every solve.

    Raises:
        QpError: ``backend`` is not installed.
    """

    def __init__(self, n: int, n_rows: int, box: bool, backend: str) -> None:
        super().__init__(n, n_rows, box)
        import qpsolvers

        if backend not in qpsolvers.available_solvers:
            raise QpError(
                f"qpsolvers backend '{backend}' is not installed; available: "
                f"{sorted(qpsolvers.available_solvers)} (install it with pip, e.g. "
                f"'pip install qpsolvers[{backend}]')"
            )
        self._qpsolvers = qpsolvers
        self.backend = backend
        self.name = f"qpsolvers:{backend}"
        self.settings = dict(BACKEND_SETTINGS.get(backend, {}))
        # Sparse-only backends (OSQP, Clarabel, ...) get CSC matrices, as qpsolvers would convert
        # them anyway, with a SparseConversionWarning on every call.
        self._csc = None
        if backend not in qpsolvers.dense_solvers:
            from scipy.sparse import csc_matrix

            self._csc = csc_matrix

    def solve(self, H, g, C, l, lb=None, ub=None) -> QpSolution:
        """See :meth:`mjcbf.qp.QpSolver.solve`.

        Raises:
            QpError: The backend raised (its exception is chained).
        """
        t0 = time.perf_counter()
        G = -C
        if self._csc is not None:
            H, G = self._csc(H), self._csc(G)
        problem = self._qpsolvers.Problem(H, g, G, -l, lb=lb, ub=ub)
        try:
            sol = self._qpsolvers.solve_problem(problem, solver=self.backend, **self.settings)
        except Exception as exc:  # re-raise backend faults as ours
            raise QpError(f"{self.name} failed: {exc}") from exc
        elapsed = time.perf_counter() - t0
        ok = bool(sol.found) and sol.x is not None
        x = np.array(sol.x) if ok else np.full(self.n, np.nan)
        return QpSolution(x, ok, "solved" if ok else "not_found", -1, elapsed)

    def like(self, n: int, n_rows: int, box: bool) -> QpsolversSolver:
        """A fresh solver of the same qpsolvers backend for another size."""
        return QpsolversSolver(n, n_rows, box, self.backend)

    def settings_summary(self) -> dict:
        """The name and the settings passed to the backend, for metrics."""
        return {"name": self.name, **self.settings}
