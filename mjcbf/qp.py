"""QP backends behind one interface.

Problem form (all backends):  min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub.
ProxSuite is the default: one dense QP object per filter, initialized once and then updated and
warm-started each step. Any qpsolvers backend can be selected by name instead.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

INF = 1e20  # ProxSuite's "no bound"


class QpError(RuntimeError):
    """A QP backend could not be created or failed to solve."""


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
        return {"name": self.name}


class ProxsuiteSolver(QpSolver):
    """ProxSuite dense QP, reused across steps.

    Tolerances follow what agreed with an exact active-set solver to 1e-6 on these small
    problems: eps_abs 1e-9, eps_rel 0, duality-gap check at 1e-9. The first solve is cold (a
    warm start before any solve crashes ProxSuite 0.8); later ones warm-start from the last.

    With box constraints, ProxSuite's default infeasibility tolerances (1e-4) declared about 3 %
    of feasible warm-started problems PRIMAL_INFEASIBLE; they are tightened to 1e-10, and a
    warm-started solve that still fails is retried once, cold, on a fresh QP object.
    """

    name = "proxsuite"

    #: Iteration limit (ProxSuite's default is 10000, about 10 s on these problems when a solve
    #: cannot converge). The shipped scenarios need at most ~20; 1000 leaves a wide margin.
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

    def settings_summary(self) -> dict:
        return {
            "name": self.name,
            "eps_abs": self.eps_abs,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "warm_start": True,
        }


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
    """Any backend of the qpsolvers library, by its name (daqp, quadprog, osqp, clarabel, ...),
    with the tight settings of ``BACKEND_SETTINGS`` where the defaults are too loose."""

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

    def settings_summary(self) -> dict:
        return {"name": self.name, **self.settings}


def solver_names() -> list[str]:
    """Names accepted by make_solver."""
    import qpsolvers

    return ["proxsuite"] + [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]


def make_solver(name: str, n: int, n_rows: int, box: bool) -> QpSolver:
    """'proxsuite' (default, reused dense QP) or 'qpsolvers:<backend>'."""
    if name == "proxsuite":
        return ProxsuiteSolver(n, n_rows, box)
    if name.startswith("qpsolvers:"):
        return QpsolversSolver(n, n_rows, box, name.split(":", 1)[1])
    raise QpError(f"unknown solver '{name}'; allowed: {solver_names()}")
