"""The CBF-QP at torque level: the controls of an arm's motors, filtered through second-order
barriers (:mod:`mjcbf.barriers.second_order`) on MuJoCo's dynamics at the current state.

Each barrier row ``a qddot >= b`` becomes, with ``qddot = a0 + A u``
(:class:`~mjcbf.systems.arm_dynamics.ArmDynamics`), the input row ``(a A) u >= b - a a0``. The
QP::

    min_u 1/2 (u - v)^T W (u - v)   s.t.  the rows,   u_lo <= u <= u_hi

with the box from the model (``ctrlrange``, ``forcerange``, ``actuatorfrcrange``), each row
divided by its norm. The nominal v (clipped into the box) is returned as is when it meets every
row; else DAQP (or the backend named) solves it. Where the box leaves no input that meets every
row (the arm too fast to stop in time), one slack s >= 0 on the singularity and range rows is
taken at the cost ``penalty s + s^2 / 2`` (the speed rows stay hard), and where even that has
no solution, on every row (the box alone is always feasible); the step is reported
``relaxed``: never a silent violation. The box always holds. A relaxed QP the backend cannot
solve raises :class:`~mjcbf.exceptions.NoSolutionFound`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from mjcbf.barriers.second_order import (
    AccelerationRows,
    JointRangeBarrier,
    JointSpeedBarrier,
    SecondOrderEigenvalueBarrier,
)
from mjcbf.exceptions import ModelError, NoSolutionFound
from mjcbf.filter.result import CbfProblem, FilterStatus
from mjcbf.qp.base import INF, QpSolver
from mjcbf.qp.registry import make_solver
from mjcbf.systems.arguments import checked_number
from mjcbf.systems.arm_dynamics import ArmDynamics

Barrier2 = SecondOrderEigenvalueBarrier | JointRangeBarrier | JointSpeedBarrier


@dataclass(slots=True)
class TorqueFilterResult:
    """One torque filter step's answer.

    Attributes:
        u: The filtered controls (n_u,) [ctrl units], inside the box; a new array.
        status: ``inactive`` (u = the clipped nominal), ``solved`` or ``relaxed`` (a
            :class:`~mjcbf.filter.FilterStatus`).
        acted: Whether the rows changed the (clipped) nominal.
        h: Every barrier row's value, in barrier order (k,).
        psi: Every row's psi (k,) (``hdot + alpha_1 h``; h for speed rows).
        sigma_min: The task Jacobian's least singular value at the state [task per joint unit].
        slack: The slack used (0.0 unless relaxed) [normalized row units].
        max_violation: The largest normalized row violation at u, at least 0.
        time_s: The whole call [s].
    """

    u: np.ndarray
    status: FilterStatus
    acted: bool
    h: np.ndarray
    psi: np.ndarray
    sigma_min: float
    slack: float
    max_violation: float
    time_s: float


class TorqueSafetyFilter:
    """Filters an arm's motor controls so second-order barriers hold (module docstring).

    Args:
        dynamics: The arm's second-order model (its ``update`` is called by :meth:`filter`).
        barriers: The barriers, each a :class:`SecondOrderEigenvalueBarrier`,
            :class:`JointRangeBarrier` or :class:`JointSpeedBarrier`.
        weight: W, the cost on the control change: one number, a diagonal (n_u,) or a matrix
            (n_u, n_u), positive definite [1/ctrl unit^2] (keyword only); default None: I.
        input_lower: Lower bounds on u replacing the model's (n_u,) (keyword only); default
            None: ``dynamics.input_lower``.
        input_upper: As ``input_lower``, upper; default None: ``dynamics.input_upper``.
        solver: The QP backend's registered name (keyword only); default ``"daqp"``.
        slack_penalty: The slack's linear cost where the rows cannot all be met, > 0
            (keyword only); default 1e3.
        tolerance: How far (normalized) the nominal may miss a row and still count as meeting
            it (keyword only); default 1e-9.

    Raises:
        ModelError: A barrier sized for another arm, a bad weight or bound.
    """

    def __init__(
        self,
        dynamics: ArmDynamics,
        barriers: Sequence[Barrier2],
        *,
        weight: float | Sequence[float] | np.ndarray | None = None,
        input_lower: Sequence[float] | np.ndarray | None = None,
        input_upper: Sequence[float] | np.ndarray | None = None,
        solver: str = "daqp",
        slack_penalty: float = 1e3,
        tolerance: float = 1e-9,
    ) -> None:
        self.dynamics = dynamics
        self.barriers = list(barriers)
        for b in self.barriers:
            b.bind(dynamics)
        m = dynamics.n_input
        self.n_input = m
        self.n_rows = sum(b.n_rows for b in self.barriers)
        self.labels = [label for b in self.barriers for label in b.labels]
        self._eigen = next(
            (b for b in self.barriers if isinstance(b, SecondOrderEigenvalueBarrier)), None
        )
        W = np.eye(m) if weight is None else np.asarray(weight, dtype=float)
        if W.ndim == 0:
            W = float(W) * np.eye(m)
        elif W.ndim == 1:
            W = np.diag(W)
        if W.shape != (m, m) or not np.all(np.isfinite(W)):
            raise ModelError(f"weight must be a number, ({m},) or ({m}, {m}), finite")
        if np.linalg.eigvalsh(0.5 * (W + W.T)).min() <= 0:
            raise ModelError("weight must be positive definite")
        self._H = np.ascontiguousarray(0.5 * (W + W.T))
        lo = dynamics.input_lower if input_lower is None else np.asarray(input_lower, float)
        hi = dynamics.input_upper if input_upper is None else np.asarray(input_upper, float)
        if lo.shape != (m,) or hi.shape != (m,) or (lo > hi).any():
            raise ModelError(f"input bounds must be two ({m},) vectors with lower <= upper")
        self.input_lower, self.input_upper = lo.copy(), hi.copy()
        self._lb = np.where(np.isfinite(lo), lo, -INF)
        self._ub = np.where(np.isfinite(hi), hi, INF)
        self.slack_penalty = checked_number("slack_penalty", slack_penalty, min=0, strict_min=True)
        self.tolerance = checked_number("tolerance", tolerance, min=0)
        k = self.n_rows
        self._solver: QpSolver = make_solver(solver, m, k, True)
        self._slack_solver: QpSolver = make_solver(solver, m + 1, k, True)
        self.solver_name = solver
        # buffers reused every step
        self._C = np.zeros((k, m))
        self._l = np.zeros(k)
        self._g = np.zeros(m)
        self._Hs = np.zeros((m + 1, m + 1))
        self._Hs[:m, :m] = self._H
        self._Hs[m, m] = 1.0
        self._gs = np.zeros(m + 1)
        self._Cs = np.zeros((k, m + 1))
        self._lbs = np.append(self._lb, 0.0)
        self._ubs = np.append(self._ub, INF)
        self._barrier_rows = np.zeros(k, dtype=bool)
        start = 0
        for b in self.barriers:
            if not isinstance(b, JointSpeedBarrier):  # speed rows stay hard: they are
                self._barrier_rows[start : start + b.n_rows] = True  # always feasible at rest
            start += b.n_rows
        self._Cs[:, m] = self._barrier_rows
        self._h = np.zeros(k)
        self._psi = np.zeros(k)
        self.last_rows: list[AccelerationRows] = []

    def rows(
        self,
        data: mujoco.MjData | None = None,
        ctrl: np.ndarray | None = None,
        update: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The QP's normalized rows ``C u >= l`` at the state in ``data`` (default the arm's).

        Args:
            data: The ``MjData`` to read; default None: the arm's.
            ctrl: Every actuator's control for the step (see ``ArmDynamics.update``).
            update: Whether to update the dynamics first; False: the caller did, at this
                state (a nominal controller reading the same model).

        Returns:
            (C (k, n_u), l (k,)): the filter's buffers (copy them to keep them).
        """
        dyn = self.dynamics
        if update:
            dyn.update(data, ctrl)
        C, l = self._C, self._l
        start = 0
        self.last_rows = []
        for b in self.barriers:
            r = b.evaluate(dyn)
            self.last_rows.append(r)
            stop = start + b.n_rows
            C[start:stop] = r.a @ dyn.A
            l[start:stop] = r.b - r.a @ dyn.a0
            self._h[start:stop] = r.h
            self._psi[start:stop] = r.psi
            start = stop
        norm = np.sqrt(np.einsum("ij,ij->i", C, C))
        tiny = norm < 1e-12
        norm[tiny] = 1.0
        C /= norm[:, None]
        l /= norm
        # a row no control moves: met (drop it) or not (kept: the slack will report it)
        l[tiny & (l <= 0.0)] = -INF
        return C, l

    def last_problem(self) -> tuple[np.ndarray, np.ndarray]:
        """The last step's normalized rows ``C u >= l`` (the filter's buffers: copy to keep)."""
        return self._C, self._l

    def sigma_min(self) -> float:
        """The task Jacobian's least singular value at the last state [task per joint unit]."""
        if self._eigen is not None and self.last_rows:
            i = self.barriers.index(self._eigen)
            return float(np.sqrt(max(self.last_rows[i].h[0] + self._eigen.eps, 0.0)))
        s = np.linalg.svd(self.dynamics.J, compute_uv=False)
        return float(s[-1])

    def filter(
        self,
        u_nominal: np.ndarray,
        data: mujoco.MjData | None = None,
        ctrl: np.ndarray | None = None,
        update: bool = True,
    ) -> TorqueFilterResult:
        """The safe controls nearest ``u_nominal`` at the state in ``data``.

        Args:
            u_nominal: The nominal controls (n_u,) [ctrl units, e.g. N m for a unit-gear motor].
            data: The ``MjData`` to read the state from; default None: the arm's ``data``.
            ctrl: Every actuator's control for the step, for those that are not filtered
                (see ``ArmDynamics.update``); default None: ``data.ctrl``.
            update: False where the caller updated ``dynamics`` at this state already
                (``data`` and ``ctrl`` are then unused); default True.

        Returns:
            The answer (see :class:`TorqueFilterResult`).

        Raises:
            NoSolutionFound: The backend solved neither the QP nor its relaxed forms.
        """
        t0 = time.perf_counter()
        C, l = self.rows(data, ctrl, update)
        v = np.clip(np.asarray(u_nominal, dtype=float), self.input_lower, self.input_upper)
        margin = C @ v - l
        status, slack = FilterStatus.INACTIVE, 0.0
        if margin.min(initial=np.inf) >= -self.tolerance:
            u = v
        else:
            H, m = self._H, self.n_input
            np.matmul(H, v, out=self._g)
            self._g *= -1.0
            sol = self._solver.solve(H, self._g, C, l, self._lb, self._ub)
            if sol.solved:
                u, status = np.array(sol.x[:m]), FilterStatus.SOLVED
            else:
                self._gs[:m] = self._g
                self._gs[m] = self.slack_penalty
                self._Cs[:, :m] = C
                sol = self._slack_solver.solve(
                    self._Hs, self._gs, self._Cs, l, self._lbs, self._ubs
                )
                if not sol.solved:  # the speed rows too: with the box alone always feasible
                    self._Cs[:, m] = 1.0
                    sol = self._slack_solver.solve(
                        self._Hs, self._gs, self._Cs, l, self._lbs, self._ubs
                    )
                    self._Cs[:, m] = self._barrier_rows
                if not sol.solved:
                    problem = CbfProblem(
                        H=self._Hs, g=self._gs, C=self._Cs, l=l, lb=self._lbs, ub=self._ubs,
                        h=self._h, row_scale=np.ones(self.n_rows), v=v,
                    )  # fmt: skip
                    raise NoSolutionFound(problem, sol)
                u, slack = np.array(sol.x[:m]), float(sol.x[m])
                status = FilterStatus.RELAXED if slack > 1e-9 else FilterStatus.SOLVED
            np.clip(u, self.input_lower, self.input_upper, out=u)
            margin = C @ u - l
        acted = status != FilterStatus.INACTIVE and bool(np.abs(u - v).max() > 1e-9)
        violation = float(max(0.0, -margin.min(initial=0.0)))
        return TorqueFilterResult(
            u=u,
            status=status,
            acted=acted,
            h=self._h.copy(),
            psi=self._psi.copy(),
            sigma_min=self.sigma_min(),
            slack=slack,
            max_violation=violation,
            time_s=time.perf_counter() - t0,
        )
