"""ProxSuite's dense QP, reused and warm-started across the steps of a run (the default)."""

from __future__ import annotations

import time

import numpy as np

from mjcbf.qp.base import INF, QpSolution, QpSolver
from mjcbf.qp.registry import register_solver


class ProxsuiteSolver(QpSolver):
    """ProxSuite's dense QP, one object initialized once, then updated and warm-started.

    Tolerances follow what agreed with an exact active-set solver to 1e-6 on these small
    problems: eps_abs 1e-9, eps_rel 0, duality-gap check at 1e-9. The first solve is cold (a
    warm start before any solve crashes ProxSuite 0.8); later ones warm-start from the last.

    With box constraints, ProxSuite's default infeasibility tolerances (1e-4) declared about 3 %
    of feasible warm-started problems PRIMAL_INFEASIBLE; they are tightened to 1e-10, and a
    warm-started solve that still fails is retried once, cold, on a fresh QP object.

    Args:
        n: Number of variables.
        n_rows: Number of inequality rows ``C x >= l``.
        box: Whether the problems have bounds ``lb <= x <= ub``.
        eps_abs: Absolute tolerance on the primal and dual residuals and the duality gap [the
            problem's units]. Default 1e-9.

    Attributes:
        max_iter: Iteration limit of every solve: 1000 (ProxSuite's default of 10000 takes
            about 10 s on these problems when a solve cannot converge; the shipped scenarios
            need at most about 20).
        eps_abs: The absolute tolerance.

    Raises:
        ImportError: ProxSuite is not installed.
    """

    name = "proxsuite"

    max_iter = 1000

    def __init__(self, n: int, n_rows: int, box: bool, eps_abs: float = 1e-9) -> None:
        super().__init__(n, n_rows, box)
        import proxsuite

        self._proxsuite = proxsuite
        self.eps_abs = eps_abs
        self._qp = self._new_qp()
        self._initialized = False
        self._upper = np.full(n_rows, INF)
        self._solved_status = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED

    def _new_qp(self):
        qp = self._proxsuite.proxqp.dense.QP(self.n, 0, self.n_rows, box_constraints=self.box)
        st = qp.settings
        st.eps_abs = self.eps_abs
        st.eps_rel = 0.0
        st.check_duality_gap = True
        st.eps_duality_gap_abs = self.eps_abs
        st.eps_duality_gap_rel = 0.0
        st.eps_primal_inf = st.eps_dual_inf = 1e-10  # the default 1e-4 gives false verdicts
        st.max_iter = self.max_iter  # a failing solve says so in ms, not tens of seconds
        st.verbose = False
        return qp

    def solve(self, H, g, C, l, lb=None, ub=None) -> QpSolution:
        """See :meth:`mjcbf.qp.QpSolver.solve`; the first call is cold, later ones warm."""
        qp = self._qp
        box = {}
        if self.box:
            box = {"l_box": lb, "u_box": ub}  # by keyword: positional picks another overload
        t0 = time.perf_counter()
        if not self._initialized:
            qp.init(H=H, g=g, A=None, b=None, C=C, l=l, u=self._upper, **box)
            qp.solve()
            qp.settings.initial_guess = (
                self._proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._initialized = True
        else:
            # The upper row bounds never change (+inf): not re-sent. The problem comes normalized
            # (unit-trace cost, unit-norm rows), so the preconditioner from the first solve
            # stays adequate; recomputing it every step cost a third of the solve time and
            # changed no answer by more than 1e-9 on the shipped scenarios.
            qp.update(H=H, g=g, C=C, l=l, update_preconditioner=False, **box)
            qp.solve()
            if qp.results.info.status != self._solved_status:
                # A warm start can fail where a cold solve succeeds: retry once from scratch.
                qp = self._qp = self._new_qp()
                qp.init(H=H, g=g, A=None, b=None, C=C, l=l, u=self._upper, **box)
                qp.solve()
                qp.settings.initial_guess = (
                    self._proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                )
        elapsed = time.perf_counter() - t0
        info = qp.results.info
        solved = info.status == self._solved_status
        return QpSolution(
            x=np.array(qp.results.x),  # copy: results.x is a view into solver memory
            solved=solved,
            status="solved" if solved else str(info.status).rsplit(".", 1)[-1],
            iterations=int(info.iter),
            solve_time_s=elapsed,
        )

    def like(self, n: int, n_rows: int, box: bool) -> ProxsuiteSolver:
        """A fresh ProxSuite solver with this one's tolerance for another size."""
        return ProxsuiteSolver(n, n_rows, box, eps_abs=self.eps_abs)

    def settings_summary(self) -> dict:
        """The name, the tolerances and the warm start, for metrics."""
        return {
            "name": self.name,
            "eps_abs": self.eps_abs,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "warm_start": True,
        }


register_solver("proxsuite", ProxsuiteSolver, replace=True)  # (replace: safe to reload)
