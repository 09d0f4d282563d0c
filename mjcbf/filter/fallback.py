"""The filter's last resorts: what no solver can answer (refused before any solve), a solve in
scaled variables where the data are large, and after a failed solve the least violation any
input within the bounds reaches (an LP), then the QP at that violation. Results are never
applied unless they meet every row to ACCURACY."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.exceptions import QpError
from mjcbf.qp import INF, QpSolution, QpSolver
from mjcbf.qp.registry import checked_solver
from mjcbf.systems.linalg import all_finite, entries_sum

if TYPE_CHECKING:
    from mjcbf.filter.safety_filter import SafetyFilter

#: Above this magnitude of the nominal input or of a (normalized) row bound the QP is solved in
#: scaled variables (see :func:`solve_scaled`); below it, exactly as built.
SCALE_ABOVE = 1e2
#: A returned input meets every (normalized) row to ACCURACY * max(1, |v|, the largest row
#: demand), beyond the slack; a solver answer that does not is treated as a failed solve.
ACCURACY = 1e-6


def solve_scaled(
    solver: QpSolver,
    H,
    g,
    C,
    l,
    lb,
    ub,
    sigma: float,  # noqa: E741
) -> QpSolution:
    """Solve, in w = x / sigma when the data are large (|v| or a row's demand above
    SCALE_ABOVE): an exact reformulation (cost / sigma^2, rows and bounds / sigma, the
    slack's penalty / sigma) where the solver's absolute tolerance would be below what
    double precision resolves. A backend that raises gives a failed solve."""
    try:
        if sigma <= SCALE_ABOVE:
            return solver.solve(H, g, C, l, lb, ub)
        l = np.where(l <= -INF, -INF, l / sigma)
        if lb is not None:
            lb = np.where(lb <= -INF, -INF, lb / sigma)
            ub = np.where(ub >= INF, INF, ub / sigma)
        sol = solver.solve(H, g / sigma, C, l, lb, ub)
        sol.x = sol.x * sigma
        return sol
    except (QpError, ValueError, RuntimeError, ArithmeticError) as exc:  # backend faults
        status = f"solver_error ({type(exc).__name__}: {exc})"
        return QpSolution(np.full(len(g), np.nan), False, status, 0, 0.0)


def meets_rows(flt: SafetyFilter, x: np.ndarray, slack: float, sigma: float) -> bool:
    """x finite and (clipped into the bounds) no row failing by more than the slack plus
    ACCURACY * max(1, sigma)."""
    u = x[: flt._m]
    if not all_finite(u):
        return False
    if flt.has_bounds:
        u = np.minimum(np.maximum(u, flt.lower), flt.upper)
    worst = float((flt._l - flt._C[:, : flt._m] @ u).max(initial=-np.inf))
    return worst <= slack + ACCURACY * max(1.0, sigma)


def least_violation_fallback(flt: SafetyFilter, sigma: float) -> tuple[np.ndarray, float] | None:
    """After a failed solve: the least violation s* any input within the bounds reaches (an
    LP, HiGHS through scipy), then the QP without the slack with every row relaxed by s*
    (feasible by construction), else the LP's input itself. Without filter.slack_penalty only
    s* = 0 is acceptable. Returns (x, slack), or None (s* > 0 without the slack, or no
    answer meets the rows)."""
    from scipy.optimize import linprog

    m = flt._m
    Cu = flt._C[:, :m]
    flt._least = None
    rows = flt._l > -INF
    bounds = [
        (None if lo <= -INF else lo, None if hi >= INF else hi)
        for lo, hi in zip(flt.lower, flt.upper, strict=True)
    ]
    cost = np.zeros(m + 1)
    cost[m] = 1.0
    try:
        lp = linprog(
            cost,
            A_ub=-np.hstack([Cu[rows], np.ones((int(rows.sum()), 1))]),
            b_ub=-flt._l[rows],
            bounds=[*bounds, (0.0, None)],
            method="highs",
        )
    except ValueError:  # data HiGHS refuses
        return None
    if lp.status != 0:
        return None
    least = flt._least = max(float(lp.x[m]), 0.0)
    tol = ACCURACY * max(1.0, sigma)
    if flt.slack_penalty is None:
        if least > 1e-9:
            return None  # no input meets every row: infeasible, certified by the LP
        least = 0.0
    if flt._hard_solver is None:
        flt._hard_solver = checked_solver(
            flt._factory(m, flt.n_rows, flt.has_bounds),
            m,
            flt.n_rows,
            flt.has_bounds,
            "for the fallback",
        )
    l = np.where(flt._unreachable | ~rows, -INF, flt._l - least)
    lb, ub = (flt.lower, flt.upper) if flt.has_bounds else (None, None)
    sol = solve_scaled(
        flt._hard_solver, flt._H[:m, :m], flt._g[:m], flt._C[:, :m], l, lb, ub, sigma
    )
    if sol.solved and meets_rows(flt, sol.x, least, sigma):
        return sol.x, least
    if meets_rows(flt, lp.x, least + tol, sigma):  # HiGHS meets rows to ~1e-7
        return lp.x[:m], least
    return None


def refusal(flt: SafetyFilter, v: np.ndarray) -> str | None:
    """Why the filled QP has no answer worth a solver's time, or None. Certain cases only:
    non-finite data (input, rows or cost), and (without the slack) a violated row no input
    changes or no input within the bounds meets (exact tests: ProxSuite would run to its
    iteration limit)."""
    Cu = flt._C[:, : flt._m]
    # Cheap first: finite sums mean no inf or NaN (the compiled assembly has already summed
    # C, l's NaNs and H: one flag). The exact checks run only when that fails.
    compiled_ok = flt._assemble is not None and flt._assembled_finite
    cheap = math.isfinite(entries_sum(v)) and (
        compiled_ok or math.isfinite(float(Cu.sum()) + float(flt._l.sum()))
    )
    if not cheap and not (
        np.isfinite(v).all() and np.isfinite(Cu).all() and not np.isnan(flt._l).any()
    ):
        return "non_finite_input_or_barrier_row"  # no solver can give a meaningful answer
    # e.g. phi^T W phi overflowed: ProxSuite never returns (one sum first, as above)
    if not compiled_ok and (not math.isfinite(flt._H.sum()) and not np.isfinite(flt._H).all()):
        return "non_finite_cost"
    if flt.slack_penalty is not None:
        return None
    if flt._any_unreachable and (flt._unreachable & (flt._l > 1e-9)).any():
        return "row_without_input_gradient"  # e.g. h < 0 where dh/dx g = 0
    if flt.has_bounds:
        best = np.where(Cu > 0.0, Cu * flt.upper, Cu * flt.lower).sum(axis=1)
        if (best < flt._l - 1e-9).any():
            return "row_unattainable_within_input_bounds"
    return None
