"""The CBF-QP safety filter (paper eq. 8 with the task-space cost Q(x), eq. 9)::

    min_u (u - v)^T Q(x) (u - v)   s.t.  dh_i/dx (f + g u) >= -alpha(h_i),  lb <= u <= ub

with ``Q = phi^T W phi`` (``+ Gamma`` when d < m, or whenever Gamma is given).

One step (:meth:`SafetyFilter.filter`) is five named steps, the same for every size:

1. rows: the barrier rows ``A u >= b`` from the barriers' values at x;
2. exact shortcut: ``u = v`` when v already meets every row and bound (zero cost, checked on
   the raw rows before any cost is formed), else the closed form where one applies: the
   projection onto a single row (one row, no bounds, no slack), or the clipped nominal (no
   rows, a diagonal cost);
3. cost: the normalized QP in reused buffers (the cost and rows of the numpy backend, or one
   compiled call of the numba backend, chosen once when the filter is built);
4. solve: the configured QP backend, after refusing what no solver can answer;
5. check: an answer that fails a row by more than ``ACCURACY`` is never applied; the fallback
   (an LP for the least violation, then the QP at that violation) answers instead.

The numerics (normalization, regularization, scaling, the slack) are described in
:mod:`mjcbf.filter`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from mjcbf import accel
from mjcbf.barriers.base import Barrier, BarrierValues
from mjcbf.barriers.class_k import ClassK, LinearClassK
from mjcbf.exceptions import ModelError, NoSolutionFound
from mjcbf.filter.active_set import GuessThenSolve, project_2_floats, project_onto_row
from mjcbf.filter.arguments import (
    _checked_numbers,
    _matrix_arg,
    _solver_source,
    _vector_arg,
    checked_filter,
    default_gamma_reg,
    one_caller,
)
from mjcbf.filter.fallback import (
    ACCURACY,
    least_violation_fallback,
    refusal,
    solve_scaled,
)
from mjcbf.filter.result import CbfProblem, FilterResult, FilterStatus
from mjcbf.filter.sampled_data import SampledDataTerm
from mjcbf.filter.task_space import nominal_input, task_space_input, within
from mjcbf.qp import INF, QpSolution, QpSolver, SolverFactory
from mjcbf.qp.registry import checked_solver
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.linalg import all_finite, entries_sum

#: An exact answer: (u, active rows, status)
_Exact = tuple[np.ndarray, np.ndarray, FilterStatus]


class SafetyFilter:
    """Minimally modifies a nominal input so every barrier row holds (the CBF-QP, eq. 8).

    Sizes come from ``system``: d task rows, m inputs; k barrier rows in all.

    Args:
        system: The control-affine system (its phi(x), f(x), g(x)).
        barriers: The barriers whose rows the input must meet; may be empty (then only the
            input bounds are enforced, and without them u = v).
        class_k: The extended class-K function alpha. Default ``LinearClassK(1.0)``: alpha(h) =
            1 h [1/s].
        weight: W, the task-space weight (d,) (its diagonal) or (d, d) [1 / task units^2].
            Default the identity: 1 m of position weighs like 1 rad of rotation.
        gamma_reg: Gamma, the input regularization (m,) or (m, m) [task units^2 per input
            unit^2]. Default None: none when d >= m, :func:`default_gamma_reg` when d < m.
        input_lower: Lower input bounds, one number or (m,) [input units]. Default None: none.
        input_upper: Upper input bounds, one number or (m,) [input units]. Default None: none.
        solver: The QP backend: a name from :func:`mjcbf.qp.solver_names` (default
            ``"proxsuite"``), a factory ``(n, n_rows, box) -> QpSolver`` (a
            :class:`~mjcbf.qp.QpSolver` subclass is one), or a :class:`~mjcbf.qp.QpSolver`
            instance already sized for this filter's QP (n = m, + 1 with the slack; k rows;
            box when there are input bounds or a slack). The fallback's QP without the slack
            gets a solver of the same kind (the factory's, or ``solver.like``).
        slack_penalty: The exact penalty of one slack variable relaxing every row [normalized
            cost per normalized row unit]. Default None: no slack, a QP without solution raises.
        regularization: Added to the normalized cost's diagonal (its trace is m). Default 1e-9.
        single_row_closed_form: Whether a QP of one row without bounds or slack is answered by
            the closed-form projection instead of the solver. Default True.
        active_set_guess: Whether DAQP (or the certified active-set guess) answers before the
            configured solver (see ``mjcbf.filter.active_set``). Default True.
        active_tolerance: Normalized margin at or below which a row is reported active.
            Default 1e-7.
        velocity_limit: Adds the box ``|u_j| <= velocity_limit_j``: one number or (m,), > 0
            [input units]. Default None: none.
        control_dt: The control period dt [s] over which each answer is held. Given, the
            rows of every barrier without a ``sample_margin`` of its own get the sampled-data
            term (:mod:`mjcbf.filter.sampled_data`): h >= 0 between the samples, not only at
            them. Default None: the continuous-time rows alone.

    Attributes:
        system: The system.
        barriers: The barriers (a list).
        class_k: The class-K function.
        weight: W (d, d).
        gamma_reg: Gamma (m, m), or None.
        lower: The effective lower input bounds (m,) [input units], ``-INF`` where absent.
        upper: The effective upper input bounds (m,), ``INF`` where absent.
        has_bounds: Whether any input bound is finite.
        n_rows: k, the number of barrier rows.
        labels: The rows' labels (k,).
        solver: The QP backend in use (wrapped in ``GuessThenSolve`` with ``active_set_guess``).
        solver_name: The backend's name.
        fallback_steps: Steps answered by the fallback after a failed solve.
        sampled_data: The sampled-data term learned online (``control_dt`` given), else None.

    Raises:
        ModelError: ``system`` or a barrier has the wrong type, or an argument has the wrong
            shape or value (the message names it).
        QpError: ``solver`` is unknown, not installed, or sized for another problem.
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
        solver: str | SolverFactory | QpSolver = "proxsuite",
        slack_penalty: float | None = None,
        regularization: float = 1e-9,
        single_row_closed_form: bool = True,
        active_set_guess: bool = True,
        active_tolerance: float = 1e-7,
        velocity_limit: np.ndarray | float | None = None,
        control_dt: float | None = None,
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
            b.check_system(system)  # made for this system's sizes
        regularization, slack_penalty, active_tolerance = _checked_numbers(
            class_k, regularization, slack_penalty, active_tolerance
        )
        self._x_shape, self._v_shape = (system.n_state,), (m,)
        self._acquire, self._release = one_caller()  # see filter()
        self.class_k = class_k or LinearClassK(1.0)
        negated = getattr(self.class_k, "negated", None)  # -alpha(h) in one product, if offered
        self._negated_alpha = negated if negated is not None else (lambda h: -self.class_k(h))

        # --- the cost's data
        self.weight = _matrix_arg("weight", weight, d, "task units")
        self._unit_weight = bool(np.array_equal(self.weight, np.eye(d)))
        if gamma_reg is None and d < m:
            gamma_reg = default_gamma_reg(system, self.weight)
        self.gamma_reg = None if gamma_reg is None else _matrix_arg("gamma_reg", gamma_reg, m, "")
        self.regularization = regularization
        self._m = m
        self._reg_eye = regularization * np.eye(m)
        self._weight_c = np.ascontiguousarray(self.weight)
        self._gamma_c = np.zeros((m, m)) if self.gamma_reg is None else self.gamma_reg.copy()
        self._gamma_floats = self._gamma_c.ravel().tolist()

        # --- the bounds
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
        # |u|^2 at most (the sampled-data term's speed bound; identity input: the state's)
        self._box_speed2 = float(np.sum(np.maximum(np.abs(lower), np.abs(upper)) ** 2))
        if not system.identity_input:
            self._box_speed2 = math.inf
        self.slack_penalty = slack_penalty
        self.active_tolerance = active_tolerance

        # --- the rows
        self.n_rows = k = sum(b.n_rows for b in self.barriers)
        self.labels = [label for b in self.barriers for label in b.labels]
        # rows keep h >= margin at the samples (barrier.sample_margin); none: exactly h >= 0
        # (a barrier's sample_margin None: the sampled-data term instead, given control_dt)
        margins = [getattr(b, "sample_margin", None) for b in self.barriers]
        per_row = [b.n_rows for b in self.barriers]
        self._margin = np.repeat(np.array([m or 0.0 for m in margins], dtype=float), per_row)
        self._has_margin = bool(self._margin.any())
        self._sampled_rows = np.repeat(np.array([m is None for m in margins], dtype=bool), per_row)
        self._sampled_all = bool(self._sampled_rows.all())
        self.sampled_data = SampledDataTerm.for_filter(self, control_dt)
        self._g_last: np.ndarray | None = None  # g(x) of the last rows (not identity_input)
        self._lfh = np.zeros(k)  # L_f h of the last rows (with drift)
        self._no_rows = np.zeros(k, dtype=bool)  # no row active (shared, read-only)
        self._no_rows.flags.writeable = False
        self._active_row = np.ones(1, dtype=bool)
        self._active_row.flags.writeable = False
        self._unreachable, self._any_unreachable = self._no_rows, False
        self._empty_rows = (np.zeros(0), np.zeros((0, m)), np.zeros(0))  # (h, A, b), no barriers

        # --- step 2, the exact shortcut, chosen once
        # One row, no bounds, no slack (the 2-link arm): the QP's exact solution is a projection
        # in the cost's metric; the solver is needed only where that does not apply.
        self._one_row = (
            single_row_closed_form and k == 1 and not self.has_bounds and slack_penalty is None
        )
        self._shortcut: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], _Exact | None]
        if self._one_row and m == 2:
            self._shortcut = self._shortcut_one_row_2
        else:
            self._shortcut = self._shortcut_general

        # --- step 3, the cost and rows, chosen once: numpy, or the numba backend's kernels
        self._assemble = self._margins = self._least_margin_c = None
        if accel.wanted(d, m):
            self._assemble = accel.compiled().assemble_qp
            self._margins = accel.compiled().clipped_margins
            self._least_margin_c = accel.compiled().least_margin
        self._assembled_finite = False
        self._cost_and_rows = (
            self._cost_and_rows_numpy if self._assemble is None else self._cost_and_rows_compiled
        )

        # --- step 4, the solver
        self._nvar = m + (1 if slack_penalty is not None else 0)
        box = self.has_bounds or slack_penalty is not None
        self._factory, main = _solver_source(solver)
        self.solver: QpSolver = checked_solver(
            main if main is not None else self._factory(self._nvar, k, box),
            self._nvar,
            k,
            box,
            repr(solver) if not isinstance(solver, str) else f"'{solver}'",
        )
        self.solver_name = solver if isinstance(solver, str) else self.solver.name
        if active_set_guess:
            # Most steps' QPs are answered exactly by DAQP or the last step's active set,
            # certified by the KKT conditions; the configured solver gets the rest.
            self.solver = GuessThenSolve(self.solver)
        #: the QP without the slack, made on first use (fallback)
        self._hard_solver: QpSolver | None = None
        self._least: float | None = None  # the fallback's least violation (failure message)
        self.fallback_steps = 0
        # Buffers for the solver-form problem, reused every step (C-contiguous: DAQP reads them
        # as such).
        self._H = np.zeros((self._nvar, self._nvar))
        self._g = np.zeros(self._nvar)
        self._C = np.zeros((k, self._nvar))
        self._l = np.zeros(k)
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

    # ----------------------------------------------------------------------------------------
    # The step
    def _step(
        self, x: np.ndarray, v: np.ndarray | None = None, *, task_velocity: np.ndarray | None = None
    ) -> FilterResult:
        """The safe input at state x closest to the nominal one, in the task-space metric Q(x).

        Give the nominal either as an input ``v`` or as a desired task velocity: then the cost
        is the paper's ``|phi u + J f - zdot|_W^2 + u^T Gamma u`` itself, no pseudo-inverse
        needed. A filter and its system serve one thread at a time (see ConcurrentUseError).

        Args:
            x: The state (n,), finite.
            v: The nominal input (m,) [input units, e.g. rad/s]. Default None: give
                ``task_velocity``.
            task_velocity: The desired task velocity zdot (d,) [task units/s]. Default None.

        Returns:
            The filtered input and how it was found.

        Raises:
            ModelError: x or v of the wrong shape or not finite, both or neither of ``v`` and
                ``task_velocity`` given, or ``task_velocity`` of the wrong shape.
            ConcurrentUseError: Another thread's call of this filter is running.
            NoSolutionFound: No input meets the rows (without ``slack_penalty``), the data are
                not finite, or no solver (nor the fallback) found an answer; no input is applied.
        """
        t0 = time.perf_counter()
        if task_velocity is not None or v is None:
            v = nominal_input(self, x, v, task_velocity)
        v = np.asarray(v, dtype=float)
        h, A, b = self._rows(x)  # 1. rows A u >= b
        term = self.sampled_data
        if term is not None:  # the second-order term of the coming period, at v's speed
            b = b + term.raise_for(self, v, h)
        exact = self._shortcut(x, v, A, b)  # 2. exact shortcut
        if exact is not None:
            u, active, status = exact
            if term is not None:
                term.answered(self, x, h, A, u)
            # (positional: a dataclass built from nine keywords costs ~0.3 us more, every step)
            return FilterResult(u, h, active, status, False, 0.0, 0.0, 0, time.perf_counter() - t0)
        scale, sigma = self._cost_and_rows(x, v, A, b)  # 3. cost (and the normalized rows)
        sol = self._solve_step(h, scale, v, sigma)  # 4. solve
        u, margin, worst, slack, sol = self._check(sol, h, scale, v, sigma)  # 5. check
        if term is not None:
            term.answered(self, x, h, A, u)
        return FilterResult(
            u,
            h,
            margin <= self.active_tolerance,  # active
            FilterStatus.RELAXED if slack > self.active_tolerance else FilterStatus.SOLVED,
            True,  # solver_called
            slack,
            -worst if worst < 0.0 else 0.0,  # max_violation
            sol.iterations,
            time.perf_counter() - t0,
        )

    filter = checked_filter(_step)  # the step, its arguments and its caller checked first

    # ----------------------------------------------------------------------------------------
    # 1. rows
    def _rows(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Barrier values h (k,) and the raw CBF rows A u >= b (A (k, m), b (k,))."""
        if len(self.barriers) == 1:  # the common case, without a list
            return self.rows_from_values(x, self.barriers[0].evaluate(self.system, x))
        return self.rows_from_values(x, *self.evaluate_barriers(x))

    def evaluate_barriers(self, x: np.ndarray) -> list[BarrierValues]:
        """Every barrier's values and gradients at x.

        Args:
            x: The state (n,).

        Returns:
            One :class:`~mjcbf.barriers.BarrierValues` per barrier.
        """
        return [b.evaluate(self.system, x) for b in self.barriers]

    def rows_from_values(
        self, x: np.ndarray, *values: BarrierValues
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The CBF rows ``A u >= b``, i.e. ``L_g h u >= -alpha(h - margin) - L_f h``.

        Args:
            x: The state (n,).
            *values: The barriers' values at x, one per barrier, in order.

        Returns:
            ``(h, A, b)``, the barrier values (k,) [barrier units], A (k, m) [barrier units
            per input unit] and b (k,) [barrier units/s].
        """
        if not values:
            return self._empty_rows
        sys = self.system
        if len(values) == 1:
            h, grad = values[0].h, values[0].grad
        else:
            h = np.concatenate([bv.h for bv in values])
            grad = np.concatenate([bv.grad for bv in values])
        if sys.identity_input:
            A = grad  # L_g h (k, m)
        else:
            self._g_last = sys.input_matrix(x)
            A = grad @ self._g_last
        # -alpha(h - margin) - L_f h
        term = self.sampled_data
        if term is not None:  # the margin between samples, learned (sampled_data.py)
            b = self._negated_alpha(h - term.margins_at(self, x, h, grad))
        else:
            b = self._negated_alpha(h - self._margin if self._has_margin else h)
        if not sys.driftless:
            self._lfh = grad @ sys.drift(x)
            b -= self._lfh
        return h, A, b

    # ----------------------------------------------------------------------------------------
    # 2. exact shortcut
    def _shortcut_general(
        self, x: np.ndarray, v: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> _Exact | None:
        """u = v where v meets every row and bound, else a closed form where one applies: the
        one-row projection (``_one_row``), the clipped nominal (no rows, a diagonal cost);
        None: the QP is needed."""
        # Checked on the raw rows, before the cost is even formed (positive row scaling does
        # not change which rows hold).
        if self._least_margin_c is not None:
            least = self._least_margin_c(A, b, v)
        else:
            margin = A @ v
            margin -= b
            least = float(margin.min(initial=np.inf))
        if least >= 0.0 and (not self.has_bounds or within(self._lower_list, v, self._upper_list)):
            return v.copy(), self._no_rows, FilterStatus.INACTIVE
        if self._one_row:
            u = self._project_one_row(x, v, A[0], float(b[0]))
            return None if u is None else (u, self._active_row, FilterStatus.SOLVED)
        if self.n_rows == 0 and all_finite(v):
            # Bounds alone: separable where the cost is diagonal, so clipping is exact there;
            # any other cost couples the inputs (the box-QP's optimum is not the clipped v).
            Q = self.compute_cost_matrix(x)
            if not np.count_nonzero(Q - np.diag(np.diagonal(Q))):
                u = np.minimum(np.maximum(v, self.lower), self.upper)
                return u, self._no_rows, FilterStatus.SOLVED
        return None

    def _shortcut_one_row_2(
        self, x: np.ndarray, v: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> _Exact | None:
        """``_shortcut_general`` for one row and two inputs without bounds or slack (the
        planar arm), in plain floats: numpy's calls on 2-vectors cost about 1 us each."""
        ((a0, a1),) = A.tolist()
        v0, v1 = v.tolist()
        gap = b.item() - (a0 * v0 + a1 * v1)
        if gap <= 0.0:
            return v.copy(), self._no_rows, FilterStatus.INACTIVE
        aa = a0 * a0 + a1 * a1
        if not (math.isfinite(gap) and 1e-24 <= aa < math.inf):
            return None  # non-finite data, or a row no input changes: the QP path reports it
        h00, h01, h10, h11 = self._normalized_cost_2(x)
        u = project_2_floats(h00, h01, h10, h11, v0, v1, a0, a1, gap)
        return None if u is None else (np.array(u), self._active_row, FilterStatus.SOLVED)

    def _project_one_row(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, b: float):
        """Exact minimizer of ``(u - v)^T H (u - v)  s.t.  a.u >= b`` with H the normalized,
        regularized cost the solver would get; None where it does not apply (non-finite data,
        a row no input changes)."""
        aa = float(a @ a)  # finite only if a is
        if not (math.isfinite(b) and math.isfinite(aa) and math.isfinite(entries_sum(v))):
            return None
        if aa < 1e-24:
            return None
        return project_onto_row(self._normalized_cost(x), v, a, b)

    # ----------------------------------------------------------------------------------------
    # 3. cost
    def compute_cost_matrix(self, x: np.ndarray) -> np.ndarray:
        """The task-space cost ``Q(x) = phi^T W phi (+ Gamma)`` in the system's units.

        Args:
            x: The state (n,).

        Returns:
            Q (m, m) [task units^2 per input unit^2, weighted by W]; a new array.
        """
        phi = self.system.compute_phi(x)
        Q = phi.T @ phi if self._unit_weight else phi.T @ self.weight @ phi
        if self.gamma_reg is not None:
            Q += self.gamma_reg
        return Q

    def _normalized_cost(self, x: np.ndarray) -> np.ndarray:
        """H = Q / (trace(Q) / m) + reg I (m, m), with Q = I where trace(Q) is not positive."""
        Q = self.compute_cost_matrix(x)
        q_scale = Q.trace() / self._m
        if q_scale > 0:
            Q /= q_scale
        else:  # Q = 0 (phi = 0): every input is as close to v; take the Euclidean closest
            Q = np.eye(self._m)
        Q += self._reg_eye
        return Q

    def _normalized_cost_2(self, x: np.ndarray) -> tuple[float, float, float, float]:
        """``_normalized_cost`` for two inputs, in plain floats (h00, h01, h10, h11)."""
        if self._unit_weight:
            q00 = q01 = q11 = 0.0
            for p0, p1 in self.system.compute_phi(x).tolist():
                q00 += p0 * p0
                q01 += p0 * p1
                q11 += p1 * p1
            g00, g01, g10, g11 = self._gamma_floats
            q00, q01, q10, q11 = q00 + g00, q01 + g01, q01 + g10, q11 + g11
        else:
            (q00, q01), (q10, q11) = self.compute_cost_matrix(x).tolist()
        q_scale = (q00 + q11) / 2
        if q_scale > 0:
            q00, q01, q10, q11 = q00 / q_scale, q01 / q_scale, q10 / q_scale, q11 / q_scale
        else:
            q00, q01, q10, q11 = 1.0, 0.0, 0.0, 1.0
        reg = self.regularization
        return q00 + reg, q01, q10, q11 + reg

    def _cost_and_rows_numpy(
        self, x: np.ndarray, v: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """Write the normalized QP into the reused buffers; returns (the row scales (k,),
        sigma = max(|v|, the rows' demands))."""
        m = self._m
        scale = np.sqrt(np.einsum("ij,ij->i", A, A))
        # rows no input can change (rare: the mask is made only when there is one)
        self._any_unreachable = bool(scale.min(initial=np.inf) < 1e-12)
        if self._any_unreachable:
            self._unreachable = scale < 1e-12
            scale[self._unreachable] = 1.0
        else:
            self._unreachable = self._no_rows
        np.divide(A, scale[:, None], out=self._C[:, :m])
        np.divide(b, scale, out=self._l)
        np.maximum(self._l, -INF, out=self._l)  # unused rows (h = +inf) are always satisfied
        H = self._normalized_cost(x)
        self._H[:m, :m] = H
        g = self._g[:m]
        np.matmul(H, v, out=g)
        np.negative(g, out=g)
        # The size of the answer: v, or a row's demand (a negative bound demands nothing).
        sigma = max(max(map(abs, v.tolist())), float(self._l.max(initial=0.0)))
        return scale, sigma

    def _cost_and_rows_compiled(
        self, x: np.ndarray, v: np.ndarray, A: np.ndarray, b: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """``_cost_and_rows_numpy`` in one call of the numba backend's ``assemble_qp``."""
        assert self._assemble is not None
        scale = np.empty(self.n_rows)
        flags, sigma = self._assemble(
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
        return scale, sigma

    def build_problem(
        self, x: np.ndarray, v: np.ndarray, values: list[BarrierValues] | None = None
    ) -> CbfProblem:
        """The step's QP in solver form, without solving it (for tests and benchmarks).

        Args:
            x: The state (n,).
            v: The nominal input (m,) [input units].
            values: The barriers' values at x, if already evaluated (one per barrier).
                Default None: evaluated here.

        Returns:
            The normalized QP (its arrays are the filter's reused buffers).
        """
        v = np.asarray(v, dtype=float)
        h, A, b = self._rows(x) if values is None else self.rows_from_values(x, *values)
        scale, _ = self._cost_and_rows(x, v, A, b)
        return self._problem(h, scale, v)

    def _problem(self, h: np.ndarray, scale: np.ndarray, v: np.ndarray) -> CbfProblem:
        return CbfProblem(self._H, self._g, self._C, self._l, self._lb, self._ub, h, scale, v)

    # ----------------------------------------------------------------------------------------
    # 4. solve
    def _solve_step(
        self, h: np.ndarray, scale: np.ndarray, v: np.ndarray, sigma: float
    ) -> QpSolution:
        """The configured solver's answer to the filled QP, after refusing what it cannot
        answer (NoSolutionFound)."""
        reason = refusal(self, v)
        if reason is not None:
            nan = np.full(self._nvar, np.nan)
            raise NoSolutionFound(
                self._problem(h, scale, v), QpSolution(nan, False, reason, 0, 0.0)
            )
        l_qp, lb_qp = self._without_unreachable_rows()
        return solve_scaled(self.solver, self._H, self._g, self._C, l_qp, lb_qp, self._ub, sigma)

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

    # ----------------------------------------------------------------------------------------
    # 5. check
    def _check(
        self, sol: QpSolution, h: np.ndarray, scale: np.ndarray, v: np.ndarray, sigma: float
    ) -> tuple[np.ndarray, np.ndarray, float, float, QpSolution]:
        """(u, margins, least margin, slack, sol) of an answer that meets every row to
        ACCURACY: the solver's, else the fallback's; NoSolutionFound where neither does."""
        slack = max(float(sol.x[self._m]), 0.0) if self.slack_penalty is not None else 0.0
        checked = self._clipped_margins(sol.x) if sol.solved else None
        if checked is not None and -checked[2] <= slack + ACCURACY * max(1.0, sigma):
            return *checked, slack, sol
        # The solver failed, or its answer fails a row: never applied. The fallback (counted):
        # the least violation any input within the bounds can reach, by an LP, then the input
        # closest to v at that violation.
        found = least_violation_fallback(self, sigma)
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
        checked = self._clipped_margins(x)
        assert checked is not None  # the fallback's answers are finite
        return *checked, slack, sol

    def _clipped_margins(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(u, C u - l, its least entry): the input part of a solver's answer clipped into the
        bounds (the solver meets them only to its tolerance) and its normalized row margins;
        None if not finite."""
        Cu = self._C[:, : self._m]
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

    # ----------------------------------------------------------------------------------------
    def task_space_input(self, x: np.ndarray, task_velocity: np.ndarray) -> np.ndarray:
        """The input that minimizes the filter's own cost for a desired task velocity, without
        the rows: ``(Q + reg)^-1 phi^T W (zdot - J f)`` in the filter's normalization, so the
        QP with this v is exactly the task-space QP.

        Args:
            x: The state (n,).
            task_velocity: The desired task velocity zdot (d,) [task units/s].

        Returns:
            v (m,) [input units].

        Raises:
            ModelError: ``task_velocity`` is not (d,).
        """
        return task_space_input(self, x, task_velocity)

    def describe(self) -> dict:
        """Everything that decides the filter's answer, for metrics and logs.

        Returns:
            The barriers' labels, the class-K function, the solver's settings, whether the
            one-row closed form applies, the regularization, the slack penalty, whether there
            are input bounds, and the fallback steps so far.
        """
        return {
            "barriers": self.labels,
            "class_k": self.class_k.describe(),
            "solver": self.solver.settings_summary(),
            "single_row_closed_form": self._one_row,
            "regularization": self.regularization,
            "slack_penalty": self.slack_penalty,
            "input_bounds": bool(self.has_bounds),
            "fallback_steps": self.fallback_steps,
            "sampled_data": None if self.sampled_data is None else self.sampled_data.describe(),
        }
