"""The solver comparison of ``mjcbf bench``: the QPs a real rollout sent to its solver,
replayed through every solver, each answer compared with an exact reference (quadprog's dual
active-set method, certified by its KKT residuals and cross-checked with DAQP)."""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.app.bench.timing import ns, quiet, stats
from mjcbf.filter.active_set import GuessThenSolve, minimize_one_row
from mjcbf.qp import BACKEND_SETTINGS, ProxsuiteSolver, QpSolution, QpSolver, make_solver

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout

EXACT_TOL = 1e-6  # the acceptance threshold on max |x - x_exact|
NO_BOUND = 1e19  # |bound| >= this is ProxSuite's INF (1e20): no bound


class RecordingSolver(QpSolver):
    """Passes every QP to ``inner`` and keeps a copy of it, with the solve time [ns]."""

    def __init__(self, inner: QpSolver) -> None:
        super().__init__(inner.n, inner.n_rows, inner.box)
        self.inner, self.name = inner, inner.name
        self.problems: list[tuple] = []
        self.times_ns: list[int] = []

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray,
        l: np.ndarray,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
    ) -> QpSolution:
        t0 = ns()
        sol = self.inner.solve(H, g, C, l, lb, ub)
        self.times_ns.append(ns() - t0)
        self.problems.append(
            tuple(None if a is None else np.array(a) for a in (H, g, C, l, lb, ub))
        )
        return sol

    def settings_summary(self) -> dict:
        return self.inner.settings_summary()


def record_qps(scn: Scenario) -> tuple[list[tuple], list[int], Rollout]:
    """Simulate with the default filter, recording every QP sent to its solver.

    Returns (problems (H, g, C, l, lb, ub) copies, in-rollout solve times [ns], rollout).
    The filter's solver is wrapped in a RecordingSolver; the answers are unchanged. The
    single-row closed form is switched off here, so every QP of the rollout reaches the solver
    and the comparison replays the whole sequence (the closed form is one of the compared
    methods).
    """
    import dataclasses

    from mjcbf.scenario.build import build
    from mjcbf.sim.loop import simulate

    scn = dataclasses.replace(
        scn, filter=dataclasses.replace(scn.filter, single_row_closed_form=False)
    )
    setup = build(scn, cbf=True)
    flt = setup.safety_filter
    assert flt is not None
    recorder = flt.solver = RecordingSolver(flt.solver)
    rollout = simulate(
        setup.system, setup.controller, scn.duration, scn.control_dt, safety_filter=flt
    )
    return recorder.problems, recorder.times_ns, rollout


def _rows_form(H, g, C, l, lb, ub):
    """All constraints as rows A x >= b, unbounded ones dropped."""
    n = H.shape[0]
    A, b = [C], [l]
    if lb is not None:
        A.append(np.eye(n))
        b.append(lb)
    if ub is not None:
        A.append(-np.eye(n))
        b.append(-ub)
    A_all, b_all = np.vstack(A), np.concatenate(b)
    keep = b_all > -NO_BOUND
    return A_all[keep], b_all[keep]


def exact_reference(problems: list[tuple]) -> tuple[list[np.ndarray], dict]:
    """Exact solutions: quadprog (Goldfarb-Idnani dual active set), certified by KKT residuals
    and cross-checked with DAQP (primal active set). Returns (solutions, summary)."""
    import quadprog

    xs, kkt, diff_daqp = [], 0.0, 0.0
    daqp_solve = _daqp_native()
    for H, g, C, l, lb, ub in problems:
        A, b = _rows_form(H, g, C, l, lb, ub)
        x, _, _, _, lam, _ = quadprog.solve_qp(H, -g, A.T, b)
        slack = A @ x - b
        res = max(
            float(np.abs(H @ x + g - A.T @ lam).max()),  # stationarity
            float(max(0.0, -slack.min())) if slack.size else 0.0,  # primal feasibility
            float(max(0.0, -lam.min())) if lam.size else 0.0,  # dual feasibility
            float(np.abs(lam * slack).max()) if lam.size else 0.0,  # complementarity
        )
        kkt = max(kkt, res)
        if daqp_solve is not None:
            xd = daqp_solve(H, g, C, l, lb, ub)
            diff_daqp = max(diff_daqp, float(np.abs(xd - x).max()) if xd is not None else math.inf)
        xs.append(x)
    summary = {
        "method": "quadprog.solve_qp (Goldfarb-Idnani dual active set, exact up to rounding), "
        "box bounds as rows, unbounded rows dropped",
        "max_kkt_residual": kkt,
        "max_abs_diff_daqp": diff_daqp if daqp_solve is not None else None,
    }
    return xs, summary


def _daqp_native():
    try:
        import daqp
    except ImportError:
        return None

    def solve(H, g, C, l, lb, ub):
        rows = C.shape[0]
        if lb is not None:
            bu = np.concatenate((np.minimum(ub, 1e30), np.full(rows, 1e30)))
            bl = np.concatenate((np.maximum(lb, -1e30), l))
        else:
            bu, bl = np.full(rows, 1e30), l
        x, _, flag, _ = daqp.solve(H, g, C, bu, bl, np.zeros(bu.size, dtype=np.intc))
        return np.asarray(x) if flag > 0 else None

    return solve


def _quadprog_native():
    import quadprog

    def solve(H, g, C, l, lb, ub):
        A, b = _rows_form(H, g, C, l, lb, ub)
        return quadprog.solve_qp(H, -g, A.T, b)[0]

    return solve


def _qpsolvers_defaults(backend: str):
    """A qpsolvers backend with its own default settings (mjcbf passes tight ones)."""
    import qpsolvers

    def solve(H, g, C, l, lb, ub):
        problem = qpsolvers.Problem(H, g, -C, -l, lb=lb, ub=ub)
        sol = qpsolvers.solve_problem(problem, solver=backend)
        return np.array(sol.x) if sol.found and sol.x is not None else None

    return solve


def _mjcbf_solver(name: str, n: int, rows: int, box: bool):

    solver = make_solver(name, n, rows, box)

    def solve(H, g, C, l, lb, ub):
        sol = solver.solve(H, g, C, l, lb, ub)
        return sol.x if sol.solved else None

    return solve


def _mjcbf_default(n: int, rows: int, box: bool):
    """What the default SafetyFilter runs on a QP it has built: one row without bounds, the
    closed-form projection (filter.single_row_closed_form; the filter calls it with v known,
    here in QP form); otherwise the certified guess, then ProxSuite."""

    if rows == 1 and not box:
        return lambda H, g, C, l, lb, ub: minimize_one_row(H, g, C[0], float(l[0]))
    solver = GuessThenSolve(ProxsuiteSolver(n, rows, box))

    def solve(H, g, C, l, lb, ub):
        sol = solver.solve(H, g, C, l, lb, ub)
        return sol.x if sol.solved else None

    return solve


def _cvxpy_rebuilt(info: dict):
    import cvxpy as cp

    def solve(H, g, C, l, lb, ub):
        x = cp.Variable(H.shape[0])
        cons = [C @ x >= l]
        if lb is not None:
            cons += [x >= lb, x <= ub]
        prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, H) + g @ x), cons)
        prob.solve()
        info.setdefault("solver", prob.solver_stats.solver_name)
        return None if x.value is None else np.array(x.value)

    return solve


def closed_form_numpy(H, g, C, l, lb=None, ub=None):
    """One row, no box: u = v + max(0, (l - c.v) / (c H^-1 c)) H^-1 c with v = -H^-1 g."""
    w = np.linalg.solve(H, np.column_stack((g, C[0])))
    v, hc = -w[:, 0], w[:, 1]
    gap = l[0] - C[0] @ v
    return v if gap <= 0.0 else v + (gap / (C[0] @ hc)) * hc


def closed_form_floats(H, g, C, l, lb=None, ub=None):
    """The same projection for two inputs, in plain float arithmetic."""
    (a, b), (c, d) = H.tolist()
    g0, g1 = g.tolist()
    c0, c1 = C[0].tolist()
    det = a * d - b * c
    v0, v1 = (b * g1 - d * g0) / det, (c * g0 - a * g1) / det  # -H^-1 g
    h0, h1 = (d * c0 - b * c1) / det, (a * c1 - c * c0) / det  # H^-1 c
    gap = float(l[0]) - (c0 * v0 + c1 * v1)
    if gap > 0.0:
        k = gap / (c0 * h0 + c1 * h1)
        v0, v1 = v0 + k * h0, v1 + k * h1
    return np.array((v0, v1))


def _available(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def solver_table(n: int, rows: int, box: bool, cvxpy_info: dict) -> list[dict]:
    """The solvers compared: label, settings, factory (None: unavailable), applicability."""
    import qpsolvers

    have = set(qpsolvers.available_solvers)
    single = rows == 1 and not box

    prox_tight = BACKEND_SETTINGS["proxqp"]
    osqp_tight = BACKEND_SETTINGS["osqp"]
    clarabel_tight = BACKEND_SETTINGS["clarabel"]

    def fmt(d):
        return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items())

    def qps(backend):
        return (lambda: _qpsolvers_defaults(backend)) if backend in have else None

    def mj(name, backend=None):
        if backend is not None and backend not in have:
            return None
        return lambda: _mjcbf_solver(name, n, rows, box)

    table = [
        dict(
            key="mjcbf_default",
            label="mjcbf default: one-row closed form, else certified active-set guess + ProxSuite",
            settings="one row without box (the arm): mjcbf.active_set.minimize_one_row, the "
            "filter's closed form; otherwise GuessThenSolve(ProxsuiteSolver)",
            make=lambda: _mjcbf_default(n, rows, box),
        ),
        dict(
            key="proxsuite",
            label="ProxSuite alone, reused + warm start (filter.active_set_guess: false)",
            settings="mjcbf.qp.ProxsuiteSolver: eps_abs=1e-9, eps_rel=0, duality-gap check 1e-9",
            make=mj("proxsuite"),
        ),
        dict(
            key="qpsolvers:proxqp",
            label="ProxSuite via qpsolvers (filter.solver: qpsolvers:proxqp)",
            settings=fmt(prox_tight) + " (mjcbf.qp.BACKEND_SETTINGS); rebuilt each step",
            make=mj("qpsolvers:proxqp", "proxqp"),
        ),
        dict(
            key="qpsolvers:proxqp-defaults",
            label="ProxSuite via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("proxqp"),
        ),
        dict(
            key="qpsolvers:daqp",
            label="DAQP via qpsolvers (filter.solver: qpsolvers:daqp)",
            settings="backend defaults (active set)",
            make=mj("qpsolvers:daqp", "daqp"),
        ),
        dict(
            key="daqp",
            label="DAQP, native daqp.solve",
            settings="defaults (active set)",
            make=(lambda: _daqp_native()) if _available("daqp") else None,
        ),
        dict(
            key="qpsolvers:quadprog",
            label="quadprog via qpsolvers (filter.solver: qpsolvers:quadprog)",
            settings="exact dual active set",
            make=mj("qpsolvers:quadprog", "quadprog"),
        ),
        dict(
            key="quadprog",
            label="quadprog, native solve_qp",
            settings="exact dual active set",
            make=_quadprog_native if _available("quadprog") else None,
        ),
        dict(
            key="qpsolvers:osqp",
            label="OSQP via qpsolvers (filter.solver: qpsolvers:osqp)",
            settings=fmt(osqp_tight) + " (mjcbf.qp.BACKEND_SETTINGS)",
            make=mj("qpsolvers:osqp", "osqp"),
        ),
        dict(
            key="qpsolvers:osqp-defaults",
            label="OSQP via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("osqp"),
        ),
        dict(
            key="qpsolvers:clarabel",
            label="Clarabel via qpsolvers (filter.solver: qpsolvers:clarabel)",
            settings=fmt(clarabel_tight) + " (mjcbf.qp.BACKEND_SETTINGS)",
            make=mj("qpsolvers:clarabel", "clarabel"),
        ),
        dict(
            key="qpsolvers:clarabel-defaults",
            label="Clarabel via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("clarabel"),
        ),
        dict(
            key="cvxpy",
            label="cvxpy, problem rebuilt each step",
            settings="cvxpy defaults (solver chosen by cvxpy)",
            make=(lambda: _cvxpy_rebuilt(cvxpy_info)) if _available("cvxpy") else None,
            slow=True,
        ),
        dict(
            key="closed_form",
            label="closed-form projection, numpy",
            settings="exact for one row and no box",
            make=(lambda: closed_form_numpy) if single else None,
            applicable=single,
        ),
        dict(
            key="closed_form_floats",
            label="closed-form projection, plain floats (2 inputs)",
            settings="exact for one row, no box, n = 2",
            make=(lambda: closed_form_floats) if single and n == 2 else None,
            applicable=single and n == 2,
        ),
    ]
    for row in table:
        row.setdefault("applicable", True)
        row.setdefault("slow", False)
    return table


@dataclass
class _Tally:
    """One solver's replay: solve times [ns], errors against exact, failed solves."""

    times: list[int] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)
    failures: int = 0


def compare_solvers(problems: list[tuple], passes: int, slow_limit: int | None) -> dict:
    """Replay the recorded QPs through every solver: time per solve and error vs exact."""
    if not problems:
        return {"problems": 0, "reference": None, "solvers": []}
    H, _, C, _, lb, _ = problems[0]
    n, rows, box = H.shape[0], C.shape[0], lb is not None
    with quiet():
        exact, reference = exact_reference(problems)
    cvxpy_info: dict = {}
    table = solver_table(n, rows, box, cvxpy_info)
    results, runnable = [], []
    for row in table:
        entry = {
            "key": row["key"],
            "label": row["label"],
            "settings": row["settings"],
            "applicable": row["applicable"],
            "available": row["make"] is not None or not row["applicable"],
        }
        results.append(entry)
        if not row["applicable"] or row["make"] is None:
            entry.update(median_us=None, p99_us=None, max_abs_error=None, within_tol=None)
            entry["note"] = (
                "n/a (needs one row and no box)" if not row["applicable"] else ("not installed")
            )
            continue
        todo = problems if not row["slow"] or not slow_limit else problems[:slow_limit]
        runnable.append((row, entry, todo, _Tally()))
    # Passes outermost, so a change of machine load spreads over all solvers alike.
    with quiet():
        for p in range(passes):
            for row, _, todo, acc in runnable:
                if row["slow"] and p > 0:
                    continue
                solve = row["make"]()  # fresh per pass: the warm-start chain restarts
                gc.collect()
                for i, (H, g, C, l, lb, ub) in enumerate(todo):
                    t0 = ns()
                    try:
                        x = solve(H, g, C, l, lb, ub)
                    except Exception:  # noqa: BLE001 - a backend fault counts as a failure
                        x = None
                    acc.times.append(ns() - t0)
                    if p == 0:
                        if x is None or not np.all(np.isfinite(x)):
                            acc.failures += 1
                        else:
                            acc.errors.append(float(np.abs(np.asarray(x) - exact[i]).max()))
    for row, entry, todo, acc in runnable:
        st = stats(acc.times)
        err = max(acc.errors) if acc.errors else None
        entry.update(
            median_us=st["median_us"],
            p99_us=st["p99_us"],
            solves=st["n"],
            problems=len(todo),
            failures=acc.failures,
            max_abs_error=err,
            within_tol=bool(acc.failures == 0 and err is not None and err <= EXACT_TOL),
        )
        if row["key"] == "cvxpy" and cvxpy_info.get("solver"):
            entry["settings"] += f": {cvxpy_info['solver']}"
    default = next(r for r in results if r["key"] == "mjcbf_default")
    for r in results:
        base = default.get("median_us")
        r["ratio_to_default"] = r["median_us"] / base if r.get("median_us") and base else None
    return {
        "problems": len(problems),
        "n_variables": n,
        "n_rows": rows,
        "box": box,
        "reference": reference,
        "tolerance": EXACT_TOL,
        "solvers": results,
    }
