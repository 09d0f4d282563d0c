"""The CBF-QP safety filter (paper eq. 8 with the task-space cost Q(x), eq. 9).

    min_u (u - v)^T Q(x) (u - v)   s.t.  dh_i/dx (f + g u) >= -alpha(h_i),  lb <= u <= ub

with Q = phi^T W phi (+ Gamma when d < m, or whenever Gamma is given).

Numerics, all exact reformulations unless stated:
- the cost is divided by trace(Q)/m (the minimizer does not change) and each row by the norm of
  its input gradient, so solver tolerances mean the same thing on every system;
- ``regularization`` (default 1e-9, relative to that normalized cost) is added to the diagonal so
  the problem stays strictly convex where Q degenerates, i.e. at the singularity the barrier
  keeps away (a state that starts there still gets a well-posed QP); where Q = 0 altogether
  (phi = 0: no input moves the task) the cost is |u - v|^2;
- when |v| or a row's bound exceeds SCALE_ABOVE, the QP is solved in the scaled variable
  u / sigma, where the solver's absolute tolerance is meaningful in double precision; a
  solution is clipped into the input bounds (the solver meets them only to its tolerance);
- when v already satisfies every row and bound, u = v is optimal (zero cost) and the solver is not
  called;
- with ``active_set_guess`` (default), the solver is asked only when the last step's active set
  (or a few active-set updates from it) fails the KKT conditions: a certified answer is the exact
  optimum (``mjcbf.active_set``);
- with ``slack_penalty`` set, one slack s >= 0 relaxes every row (C u + s >= l) at the exact
  penalty cost penalty * s + s^2 / 2 (normalized units): s stays 0 whenever the rows can be met,
  so input bounds can never make the QP infeasible (Remark 2) and each relaxed step is a real
  violation, counted and reported. Without it, a QP without a solution raises NoSolutionFound;
- a solve that fails (iteration limit, a backend that raises, an answer failing a row by more
  than ACCURACY) is never applied: the fallback is an LP for the least violation within the
  bounds, then the QP without the slack at that violation (``fallback_steps`` counts them).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from mjcbf import accel
from mjcbf.barriers.base import Barrier, BarrierValues
from mjcbf.barriers.class_k import ClassK, LinearClassK
from mjcbf.exceptions import ModelError, NoSolutionFound, QpError
from mjcbf.filter.active_set import GuessThenSolve, project_2, project_onto_row
from mjcbf.qp import INF, QpSolution, QpSolver, make_solver
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.linalg import all_finite, entries_sum


@dataclass
class CbfProblem:
    """One step's QP in solver form (normalized), plus what built it."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    lb: np.ndarray | None
    ub: np.ndarray | None
    h: np.ndarray  # barrier values (k,)
    row_scale: np.ndarray  # norm of each row's input gradient (k,)
    v: np.ndarray  # nominal input (m,)


class FilterStatus(StrEnum):
    """How a filter step found its input (the values are the strings rollouts record)."""

    #: the nominal input already met every row and bound: u = v, no QP solved
    INACTIVE = "inactive"
    #: the QP's optimum (by the solver, the one-row projection or a certified active set)
    SOLVED = "solved"
    #: the slack relaxed at least one row (only with ``slack_penalty``): a real violation
    RELAXED = "relaxed"


@dataclass(slots=True)
class FilterResult:
    u: np.ndarray  # filtered input (m,)
    h: np.ndarray  # barrier values (k,)
    active: np.ndarray  # rows tight at the solution (k,) bool
    status: FilterStatus
    solver_called: bool
    slack: float
    max_violation: float  # largest normalized row violation l - C u (>= 0)
    iterations: int
    time_s: float  # the whole filter call [s]


#: Above this magnitude of the nominal input or of a (normalized) row bound the QP is solved in
#: scaled variables (see SafetyFilter._solve); below it, exactly as built.
SCALE_ABOVE = 1e2
#: A returned input meets every (normalized) row to ACCURACY * max(1, |v|, the largest row
#: demand), beyond the slack; a solver answer that does not is treated as a failed solve.
ACCURACY = 1e-6


def _exact(
    u: np.ndarray, h: np.ndarray, active: np.ndarray, status: FilterStatus, t0: float
) -> FilterResult:
    """A result found without the solver (u = v, or the one-row projection): rows met exactly."""
    # (positional: a dataclass built from nine keywords costs ~0.3 us more, every step)
    # u, h, active, status, solver_called, slack, max_violation, iterations, time_s
    return FilterResult(u, h, active, status, False, 0.0, 0.0, 0, time.perf_counter() - t0)


class SafetyFilter:
    """Minimally modifies a nominal input so every barrier row holds.

    Sizes come from ``system`` (d task rows, m inputs). ``weight`` W is (d,) (its diagonal) or
    (d, d); ``gamma_reg`` Gamma is (m,) or (m, m) (default when d < m: see
    ``default_gamma_reg``); ``input_lower`` / ``input_upper`` [input units] are (m,) or one
    number; ``velocity_limit`` (> 0, one number or (m,)) adds the box |u_j| <= v_j. A wrong
    shape or value raises ModelError naming the argument.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        barriers: Sequence[Barrier],
        class_k: ClassK | None = None,
        weight: np.ndarray | None = None,
        gamma_reg: np.ndarray | None = None,
        input_lower: np.ndarray | float | None = None,
        input_upper: np.ndarray | float | None = None,
        solver: str = "proxsuite",
        slack_penalty: float | None = None,
        regularization: float = 1e-9,
        single_row_closed_form: bool = True,
        active_set_guess: bool = True,
        active_tolerance: float = 1e-7,
        velocity_limit: np.ndarray | float | None = None,
    ) -> None:
        if not isinstance(system, ControlAffineSystem):
            raise ModelError(
                f"system must be a mjcbf.ControlAffineSystem, got {type(system).__name__}"
            )
        m, d = system.n_input, system.n_task
        self.system = system
        self.barriers = list(barriers)
        for b in self.barriers:
            if not isinstance(b, Barrier):
                raise ModelError(f"barriers must be mjcbf.Barrier objects, got {type(b).__name__}")
        self.class_k = class_k or LinearClassK(1.0)
        negated = getattr(self.class_k, "negated", None)  # -alpha(h) in one product, if offered
        self._negated_alpha = negated if negated is not None else (lambda h: -self.class_k(h))
        self.weight = _matrix_arg("weight", weight, d, "task units")
        self._unit_weight = bool(np.array_equal(self.weight, np.eye(d)))
        if gamma_reg is None and d < m:
            gamma_reg = default_gamma_reg(system, self.weight)
        self.gamma_reg = None if gamma_reg is None else _matrix_arg("gamma_reg", gamma_reg, m, "")
        lower = _vector_arg("input_lower", input_lower, m, -INF)
        upper = _vector_arg("input_upper", input_upper, m, INF)
        if velocity_limit is not None:
            vmax = _vector_arg("velocity_limit", velocity_limit, m, INF)
            if not (vmax > 0).all():
                raise ModelError(f"velocity_limit must be > 0, got {np.asarray(velocity_limit)}")
            lower, upper = np.maximum(lower, -vmax), np.minimum(upper, vmax)
        if (lower > upper).any():
            raise ModelError("input_lower must not exceed input_upper (or -velocity_limit)")
        self.has_bounds = bool((lower > -INF).any() or (upper < INF).any())
        self.lower, self.upper = lower, upper
        self._lower_list, self._upper_list = lower.tolist(), upper.tolist()
        self.slack_penalty = slack_penalty
        self.regularization = regularization
        self.active_tolerance = active_tolerance
        self._m = m
        self._reg_eye = regularization * np.eye(m)
        self._no_rows = np.zeros(sum(b.n_rows for b in self.barriers), dtype=bool)
        self._no_rows.flags.writeable = False
        self._unreachable, self._any_unreachable = self._no_rows, False
        # One row, no bounds, no slack (the 2-link arm): the QP's exact solution is a projection
        # in the cost's metric; the solver is needed only where that does not apply.
        n_rows = sum(b.n_rows for b in self.barriers)
        self._one_row = (
            single_row_closed_form and n_rows == 1 and not self.has_bounds and slack_penalty is None
        )
        self._active_row = np.ones(1, dtype=bool)
        self._active_row.flags.writeable = False
        self.n_rows = sum(b.n_rows for b in self.barriers)
        self.labels = [label for b in self.barriers for label in b.labels]
        # rows keep h >= margin at the samples (barrier.sample_margin); none: exactly h >= 0
        self._margin = np.concatenate(
            [np.full(b.n_rows, float(getattr(b, "sample_margin", 0.0))) for b in self.barriers]
        )
        self._has_margin = bool(self._margin.any())

        self._nvar = m + (1 if slack_penalty is not None else 0)
        box = self.has_bounds or slack_penalty is not None
        self.solver: QpSolver = make_solver(solver, self._nvar, self.n_rows, box)
        if active_set_guess:
            # Most steps' QPs are answered exactly by the last step's active set, certified by
            # the KKT conditions; the configured solver gets the rest (mjcbf.active_set).
            self.solver = GuessThenSolve(self.solver)
        self.solver_name = solver
        #: the QP without the slack, made on first use (fallback)
        self._hard_solver: QpSolver | None = None
        self._least: float | None = None  # the fallback's least violation (failure message)
        #: steps answered by the fallback after a failed solve (see ``_fallback``)
        self.fallback_steps = 0
        # Buffers for the solver-form problem, reused every step (C-contiguous: DAQP reads them
        # as such).
        self._H = np.zeros((self._nvar, self._nvar))
        self._g = np.zeros(self._nvar)
        self._C = np.zeros((self.n_rows, self._nvar))
        self._l = np.zeros(self.n_rows)
        self._lb: np.ndarray | None = None
        self._ub: np.ndarray | None = None
        if box:
            self._lb = np.concatenate([self.lower, [0.0]])[: self._nvar]
            self._ub = np.concatenate([self.upper, [INF]])[: self._nvar]
        if slack_penalty is not None:
            # Exact (L1) penalty: cost penalty * s (+ s^2 / 2 for strict convexity). Whenever
            # the hard problem is feasible and its multipliers are below the penalty, s = 0
            # exactly; a quadratic penalty alone would relax every active row a little.
            self._C[:, m] = 1.0
            self._H[m, m] = 1.0
            self._g[m] = slack_penalty
        # The QP's assembly as one compiled call with the numba backend (mjcbf.accel)
        self._assemble = self._margins = self._least_margin = None
        if accel.wanted(d, m):
            self._assemble = accel.compiled().assemble_qp
            self._margins = accel.compiled().clipped_margins
            self._least_margin = accel.compiled().least_margin
        self._assembled_finite = False
        self._size = 0.0  # max(|v|, the rows' demands), from the compiled assembly
        self._weight_c = np.ascontiguousarray(self.weight)
        self._gamma_c = np.zeros((m, m)) if self.gamma_reg is None else self.gamma_reg.copy()

    # ----------------------------------------------------------------------------------------
    def compute_cost_matrix(self, x: np.ndarray) -> np.ndarray:
        """Q(x) = phi^T W phi (+ Gamma) (m, m), in the system's units."""
        phi = self.system.compute_phi(x)
        Q = phi.T @ phi if self._unit_weight else phi.T @ self.weight @ phi
        if self.gamma_reg is not None:
            Q += self.gamma_reg
        return Q

    def task_space_input(self, x: np.ndarray, task_velocity: np.ndarray) -> np.ndarray:
        """The input (m,) that minimizes the filter's own cost for a desired task velocity
        zdot (d,) without the rows: (Q + reg)^-1 phi^T W (zdot - J f), in the filter's
        normalization, so the QP with this v is exactly the task-space QP."""
        zdot = np.asarray(task_velocity, dtype=float)
        if zdot.shape != (self.system.n_task,):
            raise ModelError(
                f"task_velocity must be ({self.system.n_task},) [task units/s], got {zdot.shape}"
            )
        sys = self.system
        phi = sys.compute_phi(x)
        if not sys.driftless:
            zdot = zdot - sys.task_jacobian(x) @ sys.drift(x)
        rhs = phi.T @ (zdot if self._unit_weight else self.weight @ zdot)
        Q = self.compute_cost_matrix(x)
        q_scale = Q.trace() / self._m
        if q_scale > 0:
            Q /= q_scale
            rhs /= q_scale
        Q += self._reg_eye
        return np.linalg.solve(Q, rhs)

    def evaluate_barriers(self, x: np.ndarray) -> list[BarrierValues]:
        """Every barrier's values and gradients at x."""
        return [b.evaluate(self.system, x) for b in self.barriers]

    def _rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Barrier values h (k,) and the raw CBF rows A u >= b (A (k, m), b (k,))."""
        if len(self.barriers) == 1:  # the common case, without a list
            return self.rows_from_values(x, self.barriers[0].evaluate(self.system, x))
        return self.rows_from_values(x, *self.evaluate_barriers(x))

    def rows_from_values(
        self, x: np.ndarray, *values: BarrierValues
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, A, b) of the CBF rows A u >= b from barrier values at x (one per barrier)."""
        sys = self.system
        if len(values) == 1:
            h, grad = values[0].h, values[0].grad
        else:
            h = np.concatenate([bv.h for bv in values])
            grad = np.concatenate([bv.grad for bv in values])
        A = grad if sys.identity_input else grad @ sys.input_matrix(x)  # L_g h (k, m)
        # -alpha(h - margin) - L_f h
        b = self._negated_alpha(h - self._margin if self._has_margin else h)
        if not sys.driftless:
            b -= grad @ sys.drift(x)
        return h, A, b

    def _fill(self, x: np.ndarray, v: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Write the normalized QP into the reused buffers; returns the row scales (k,)."""
        m = self._m
        if self._assemble is not None:
            scale = np.empty(self.n_rows)
            flags, self._size = self._assemble(
                A,
                b,
                self.system.compute_phi(x),
                self._weight_c,
                self._gamma_c,
                self.regularization,
                v,
                self._C,
                self._l,
                self._H,
                self._g,
                scale,
            )
            self._assembled_finite = not flags & accel.NOT_FINITE
            self._any_unreachable = bool(flags & accel.UNREACHABLE)
            if self._any_unreachable:  # rare: the rows' own norms tell which
                self._unreachable = np.sqrt(np.einsum("ij,ij->i", A, A)) < 1e-12
            else:
                self._unreachable = self._no_rows
            return scale
        scale = np.sqrt(np.einsum("ij,ij->i", A, A))
        # rows no input can change (rare: the mask is made only when there is one)
        self._any_unreachable = bool(scale.min() < 1e-12)
        if self._any_unreachable:
            self._unreachable = scale < 1e-12
            scale[self._unreachable] = 1.0
        else:
            self._unreachable = self._no_rows
        np.divide(A, scale[:, None], out=self._C[:, :m])
        np.divide(b, scale, out=self._l)
        np.maximum(self._l, -INF, out=self._l)  # unused rows (h = +inf) are always satisfied
        Q = self.compute_cost_matrix(x)
        q_scale = Q.trace() / m
        if q_scale > 0:
            Q /= q_scale
        else:  # Q = 0 (phi = 0): every input is as close to v; take the Euclidean closest
            Q = np.eye(m)
        Q += self._reg_eye
        self._H[:m, :m] = Q
        g = self._g[:m]
        np.matmul(Q, v, out=g)
        np.negative(g, out=g)
        return scale

    def build_problem(
        self, x: np.ndarray, v: np.ndarray, values: list[BarrierValues] | None = None
    ) -> CbfProblem:
        """The step's QP (without solving it), so tests can inspect it. ``values``: the
        barriers' values at x, if already evaluated (one per barrier)."""
        v = np.asarray(v, dtype=float)
        h, A, b = self._rows(x) if values is None else self.rows_from_values(x, *values)
        scale = self._fill(x, v, A, b)
        return CbfProblem(self._H, self._g, self._C, self._l, self._lb, self._ub, h, scale, v)

    def filter(
        self, x: np.ndarray, v: np.ndarray | None = None, *, task_velocity: np.ndarray | None = None
    ) -> FilterResult:
        """The safe input at state x closest to the nominal one, in the task-space metric Q(x).

        Give the nominal either as an input ``v`` (m,) [input units, e.g. rad/s], or as a
        desired task velocity ``task_velocity`` (d,) [task units/s]: then the cost is the
        paper's ``|phi u + J f - zdot|_W^2 + u^T Gamma u`` itself, no pseudo-inverse needed.
        """
        t0 = time.perf_counter()
        if task_velocity is not None:
            if v is not None:
                raise ModelError("give the nominal input v or task_velocity, not both")
            v = self.task_space_input(x, task_velocity)
        elif v is None:
            raise ModelError("filter() needs the nominal input v or task_velocity")
        v = np.asarray(v, dtype=float)
        h, A, b = self._rows(x)
        early = self._inactive_or_projected(x, v, h, A, b, t0)
        if isinstance(early, FilterResult):
            return early
        least = early
        scale = self._fill(x, v, A, b)
        reason = self._refusal(v, least)
        if reason is not None:
            nan = np.full(self._nvar, np.nan)
            raise NoSolutionFound(
                self._problem(h, scale, v), QpSolution(nan, False, reason, 0, 0.0)
            )
        m = self._m
        Cu = self._C[:, :m]
        # The size of the answer: v, or a row's demand (a negative bound demands nothing).
        if self._assemble is not None:
            sigma = self._size  # the compiled assembly's
        else:
            sigma = max(max(map(abs, v.tolist())), float(self._l.max(initial=0.0)))
        l_qp, lb_qp = self._without_unreachable_rows()
        sol = self._solve(self.solver, self._H, self._g, self._C, l_qp, lb_qp, self._ub, sigma)
        slack = max(float(sol.x[m]), 0.0) if self.slack_penalty is not None else 0.0
        checked = self._clipped_margins(sol.x, Cu) if sol.solved else None
        if checked is None or -checked[2] > slack + ACCURACY * max(1.0, sigma):
            # The solver failed, or its answer fails a row: never applied. The fallback
            # (counted): the least violation any input within the bounds can reach, by an LP,
            # then the input closest to v at that violation.
            found = self._fallback(Cu, sigma)
            if found is None:
                status = sol.status if not sol.solved else "inaccurate_solution"
                if self._least is not None and self._least > 1e-9:
                    status += f"; infeasible: the least violation of a row is {self._least:.3g}"
                raise NoSolutionFound(
                    self._problem(h, scale, v),
                    QpSolution(sol.x, False, status, sol.iterations, sol.solve_time_s),
                )
            x, slack = found
            self.fallback_steps += 1
            checked = self._clipped_margins(x, Cu)
            assert checked is not None  # the fallback's answers are finite
        u, margin, worst = checked
        relaxed = slack > self.active_tolerance
        return FilterResult(  # (positional, as in _exact)
            u,
            h,
            margin <= self.active_tolerance,  # active
            FilterStatus.RELAXED if relaxed else FilterStatus.SOLVED,
            True,  # solver_called
            slack,
            -worst if worst < 0.0 else 0.0,  # max_violation
            sol.iterations,
            time.perf_counter() - t0,  # time_s
        )

    def _inactive_or_projected(
        self, x: np.ndarray, v: np.ndarray, h: np.ndarray, A: np.ndarray, b: np.ndarray, t0: float
    ) -> FilterResult | float:
        """The step's answer where no QP is needed, else the rows' least margin at v."""
        # u = v is optimal (zero cost) when it already meets every row and bound: no QP needed.
        # Checked on the raw rows, before the cost is even formed (positive row scaling does not
        # change which rows hold).
        if self._least_margin is not None:
            least = self._least_margin(A, b, v)
        else:
            margin = A @ v
            margin -= b
            least = float(margin.min())
        if least >= 0.0 and (not self.has_bounds or self._within_bounds(v)):
            return _exact(v.copy(), h, self._no_rows, FilterStatus.INACTIVE, t0)
        if self._one_row:
            u = self._project_one_row(x, v, A[0], float(b[0]))
            if u is not None:
                return _exact(u, h, self._active_row, FilterStatus.SOLVED, t0)
        return least

    def _within_bounds(self, v: np.ndarray) -> bool:
        """lower <= v <= upper (False for NaN), in plain floats: cheaper than four array ops."""
        return all(
            lo <= a <= hi
            for lo, a, hi in zip(self._lower_list, v.tolist(), self._upper_list, strict=True)
        )

    def _clipped_margins(
        self, x: np.ndarray, Cu: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(u, C u - l, its least entry): the input part of a solver's answer clipped into the
        bounds (the solver meets them only to its tolerance) and its normalized row margins;
        None if not finite."""
        if self._margins is not None:  # the same in one compiled call
            u, margin = np.empty(self._m), np.empty(self.n_rows)
            bounds = self.lower, self.upper, self.has_bounds
            worst = self._margins(x, *bounds, Cu, self._l, u, margin)
            return None if math.isnan(worst) else (u, margin, worst)
        u = x[: self._m]
        if not all_finite(u):
            return None
        u = np.minimum(np.maximum(u, self.lower), self.upper) if self.has_bounds else u.copy()
        margin = Cu @ u
        margin -= self._l
        return u, margin, float(margin.min(initial=np.inf))

    def _problem(self, h: np.ndarray, scale: np.ndarray, v: np.ndarray) -> CbfProblem:
        return CbfProblem(self._H, self._g, self._C, self._l, self._lb, self._ub, h, scale, v)

    def _refusal(self, v: np.ndarray, least_margin: float = math.nan) -> str | None:
        """Why the filled QP has no answer worth a solver's time, or None. Certain cases only:
        non-finite data (input, rows or cost), and (without the slack) a violated row no input
        changes or no input within the bounds meets (exact tests: ProxSuite would run to its
        iteration limit)."""
        Cu = self._C[:, : self._m]
        # Cheap first: a finite least margin of the raw rows at v (A v - b) means v, A and b hold
        # no NaN and no inf that reaches a row; a finite sum of the normalized rows, none in
        # them (nor so in l = b / scale). The exact checks run only when that fails.
        # (The compiled assembly has already summed C, l's NaNs and H: one flag.)
        assembled_finite = self._assemble is not None and self._assembled_finite
        cheap = math.isfinite(least_margin) and (assembled_finite or math.isfinite(Cu.sum()))
        if not cheap and not (
            np.isfinite(v).all() and np.isfinite(Cu).all() and not np.isnan(self._l).any()
        ):
            return "non_finite_input_or_barrier_row"  # no solver can give a meaningful answer
        # e.g. phi^T W phi overflowed: ProxSuite never returns (one sum first, as above)
        if not assembled_finite and (
            not math.isfinite(self._H.sum()) and not np.isfinite(self._H).all()
        ):
            return "non_finite_cost"
        if self.slack_penalty is not None:
            return None
        if self._any_unreachable and (self._unreachable & (self._l > 1e-9)).any():
            return "row_without_input_gradient"  # e.g. h < 0 where dh/dx g = 0
        if self.has_bounds:
            best = np.where(Cu > 0.0, Cu * self.upper, Cu * self.lower).sum(axis=1)
            if (best < self._l - 1e-9).any():
                return "row_unattainable_within_input_bounds"
        return None

    def _without_unreachable_rows(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Row bounds (and box) for the solver. A row no input changes holds or not whatever u
        is (violated ones were refused without the slack); as a row it only burdens the
        solver, and with the slack it is parallel to the slack's bound, where ProxSuite stalls
        halfway. Exactly: with the slack it becomes the slack's lower bound, s >= l_i."""
        if not self._any_unreachable:
            return self._l, self._lb
        l_qp = np.where(self._unreachable, -INF, self._l)
        lb_qp = self._lb
        if self.slack_penalty is not None and self._lb is not None:
            lb_qp = self._lb.copy()
            lb_qp[self._m] = max(0.0, float(self._l[self._unreachable].max()))
        return l_qp, lb_qp

    def _project_one_row(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, b: float):
        """Exact minimizer of (u - v)^T H (u - v) s.t. a.u >= b, for a violated row:
        u = v + (b - a.v) / (a.H^-1 a) H^-1 a, with H the same normalized, regularized cost the
        solver would get. None where it does not apply (non-finite data, a row no input
        changes): the general path then reports it."""
        aa = float(a @ a)  # finite only if a is
        if not (math.isfinite(b) and math.isfinite(aa) and math.isfinite(entries_sum(v))):
            return None
        if aa < 1e-24:
            return None
        Q = self.compute_cost_matrix(x)
        if self._m == 2:  # the same operations in plain floats (numpy's calls cost ~1 us each)
            (q00, q01), (q10, q11) = Q.tolist()
            q_scale = (q00 + q11) / 2  # the trace's sum and division, bit for bit
            if q_scale > 0:
                q00, q01, q10, q11 = q00 / q_scale, q01 / q_scale, q10 / q_scale, q11 / q_scale
            reg = self.regularization  # + reg I: diagonal + reg, off-diagonal + 0.0
            v0, v1 = v.tolist()
            return project_2(q00 + reg, q01 + 0.0, q10 + 0.0, q11 + reg, v0, v1, a, b)
        q_scale = Q.trace() / self._m
        if q_scale > 0:
            Q /= q_scale
        Q += self._reg_eye
        return project_onto_row(Q, v, a, b)

    def _meets_rows(self, x: np.ndarray, slack: float, Cu: np.ndarray, sigma: float) -> bool:
        """x finite and (clipped into the bounds) no row failing by more than the slack plus
        ACCURACY * max(1, sigma)."""
        u = x[: self._m]
        if not all_finite(u):
            return False
        if self.has_bounds:
            u = np.minimum(np.maximum(u, self.lower), self.upper)
        worst = float((self._l - Cu @ u).max(initial=-np.inf))
        return worst <= slack + ACCURACY * max(1.0, sigma)

    @staticmethod
    def _solve(solver, H, g, C, l, lb, ub, sigma: float) -> QpSolution:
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

    def _fallback(self, Cu: np.ndarray, sigma: float) -> tuple[np.ndarray, float] | None:
        """After a failed solve: the least violation s* any input within the bounds reaches (an
        LP, HiGHS through scipy), then the QP without the slack with every row relaxed by s*
        (feasible by construction), else the LP's input itself. Without filter.slack_penalty only
        s* = 0 is acceptable. Returns (x, slack), or None (s* > 0 without the slack, or no
        answer meets the rows)."""
        from scipy.optimize import linprog

        m = self._m
        self._least = None
        rows = self._l > -INF
        bounds = [
            (None if lo <= -INF else lo, None if hi >= INF else hi)
            for lo, hi in zip(self.lower, self.upper, strict=True)
        ]
        cost = np.zeros(m + 1)
        cost[m] = 1.0
        try:
            lp = linprog(
                cost,
                A_ub=-np.hstack([Cu[rows], np.ones((int(rows.sum()), 1))]),
                b_ub=-self._l[rows],
                bounds=[*bounds, (0.0, None)],
                method="highs",
            )
        except ValueError:  # data HiGHS refuses
            return None
        if lp.status != 0:
            return None
        least = self._least = max(float(lp.x[m]), 0.0)
        tol = ACCURACY * max(1.0, sigma)
        if self.slack_penalty is None:
            if least > 1e-9:
                return None  # no input meets every row: infeasible, certified by the LP
            least = 0.0
        if self._hard_solver is None:
            self._hard_solver = make_solver(self.solver_name, m, self.n_rows, self.has_bounds)
        l = np.where(self._unreachable | ~rows, -INF, self._l - least)
        lb, ub = (self.lower, self.upper) if self.has_bounds else (None, None)
        sol = self._solve(
            self._hard_solver, self._H[:m, :m], self._g[:m], self._C[:, :m], l, lb, ub, sigma
        )
        if sol.solved and self._meets_rows(sol.x, least, Cu, sigma):
            return sol.x, least
        if self._meets_rows(lp.x, least + tol, Cu, sigma):  # HiGHS meets rows to ~1e-7
            return lp.x[:m], least
        return None

    def describe(self) -> dict:
        """Everything that decides the filter's answer, for metrics and logs."""
        return {
            "barriers": self.labels,
            "class_k": self.class_k.describe(),
            "solver": self.solver.settings_summary(),
            "single_row_closed_form": self._one_row,
            "regularization": self.regularization,
            "slack_penalty": self.slack_penalty,
            "input_bounds": bool(self.has_bounds),
            "fallback_steps": self.fallback_steps,
        }


def _matrix_arg(name: str, value: np.ndarray | None, size: int, unit: str) -> np.ndarray:
    """A (size, size) matrix argument given as its diagonal (size,), the matrix, or None (I)."""
    if value is None:
        return np.eye(size)
    a = np.asarray(value, dtype=float)
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.isfinite(a).all():
        raise ModelError(
            f"{name} must be ({size},) (a diagonal) or ({size}, {size}) finite numbers, got shape "
            f"{np.shape(value)}"
        )
    return a


def _vector_arg(
    name: str, value: np.ndarray | float | None, size: int, absent: float
) -> np.ndarray:
    """A (size,) argument: None (``absent`` everywhere), one number, or (size,) numbers."""
    if value is None:
        return np.full(size, absent)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,) or np.isnan(a).any():
        raise ModelError(
            f"{name} must be one number or ({size},) numbers, got shape {np.shape(value)}"
        )
    return a.copy()


#: Gamma = GAMMA_REG_FRACTION * |phi(x0)|_F^2 / m * I when d < m and none is given
GAMMA_REG_FRACTION = 1e-3


def default_gamma_reg(system: ControlAffineSystem, weight: np.ndarray | None = None) -> np.ndarray:
    """Gamma for a redundant system (d < m), where Q = phi^T W phi alone is singular: 1e-3 of
    the mean input gain at the current state, ``1e-3 trace(phi^T W phi) / m * I`` [task units^2
    per input unit^2] (it picks the least-effort input among the equally good ones)."""
    phi = system.compute_phi(system.state())
    W = np.eye(phi.shape[0]) if weight is None else weight
    gain = float(np.trace(phi.T @ W @ phi)) / phi.shape[1]
    return GAMMA_REG_FRACTION * max(gain, 1e-12) * np.eye(phi.shape[1])
