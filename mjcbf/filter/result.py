"""What one filter step gives back: the QP it built (:class:`CbfProblem`), how it found its
input (:class:`FilterStatus`) and the answer (:class:`FilterResult`)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np


@dataclass
class CbfProblem:
    """One step's QP in solver form (normalized), plus what built it.

    The QP is ``min 1/2 x^T H x + g^T x  s.t.  C x >= l,  lb <= x <= ub`` with
    ``x = u`` [input units], or ``x = (u, s)`` with the slack s when ``slack_penalty`` is set.
    The arrays are the filter's reused buffers: copy them to keep them past the next step.

    Attributes:
        H: Cost matrix (n, n): ``Q / (trace(Q) / m) + regularization I`` (the slack's entry 1).
        g: Linear cost (n,): ``-H v`` (the slack's entry the penalty).
        C: Rows (k, n): each barrier row's input gradient divided by its norm (the slack's
            column 1).
        l: Row bounds (k,), divided by the same norms; ``-INF`` for unused rows.
        lb: Lower bounds on x (n,) [input units], ``-INF`` where absent; None without bounds
            and slack.
        ub: Upper bounds on x (n,), ``INF`` where absent; None as ``lb``.
        h: Barrier values (k,) [barrier units].
        row_scale: The norm of each row's input gradient (k,) [barrier units per input unit],
            1 where it is below 1e-12.
        v: Nominal input (m,) [input units].
    """

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    lb: np.ndarray | None
    ub: np.ndarray | None
    h: np.ndarray
    row_scale: np.ndarray
    v: np.ndarray


class FilterStatus(StrEnum):
    """How a filter step found its input (the values are the strings rollouts record).

    Attributes:
        INACTIVE: ``"inactive"``: the nominal input already met every row and bound, u = v,
            no QP solved.
        SOLVED: ``"solved"``: the QP's optimum (by the solver, a closed form or a certified
            active set).
        RELAXED: ``"relaxed"``: the slack relaxed at least one row (only with
            ``slack_penalty``): a real violation.
    """

    INACTIVE = "inactive"
    SOLVED = "solved"
    RELAXED = "relaxed"


@dataclass(slots=True)
class FilterResult:
    """One filter step's answer.

    Attributes:
        u: The filtered input (m,) [input units, e.g. rad/s]; a new array.
        h: Barrier values at the state (k,) [barrier units].
        active: Rows tight at u (k,) (bool): normalized margin at most ``active_tolerance``.
        status: How u was found (a :class:`FilterStatus`, compares equal to its string).
        solver_called: Whether a QP backend was called (False for the exact shortcuts).
        slack: The slack's value (0.0 without ``slack_penalty``) [normalized row units].
        max_violation: The largest normalized row violation ``max(l - C u)``, at least 0
            [normalized row units].
        iterations: The backend's iterations (0 without a solver call).
        time_s: The whole filter call [s].
    """

    u: np.ndarray
    h: np.ndarray
    active: np.ndarray
    status: FilterStatus
    solver_called: bool
    slack: float
    max_violation: float
    iterations: int
    time_s: float
