"""The CBF-QP safety filter and its exact shortcuts before a QP solver.

Numerics, all exact reformulations unless stated:

- the cost is divided by ``trace(Q) / m`` (the minimizer does not change) and each row by the
  norm of its input gradient, so solver tolerances mean the same thing on every system;
- ``regularization`` (default 1e-9, relative to that normalized cost) is added to the diagonal
  so the problem stays strictly convex where Q degenerates, i.e. at the singularity the barrier
  keeps away; where Q = 0 altogether (phi = 0: no input moves the task) the cost is
  ``|u - v|^2``;
- when ``|v|`` or a row's bound exceeds ``SCALE_ABOVE``, the QP is solved in the scaled
  variable ``u / sigma``, where the solver's absolute tolerance is meaningful in double
  precision; a solution is clipped into the input bounds (the solver meets them only to its
  tolerance);
- with ``active_set_guess`` (default), DAQP (or the last step's certified active set) answers
  first and the configured solver gets the QPs it leaves (``mjcbf.filter.active_set``);
- with ``slack_penalty`` set, one slack s >= 0 relaxes every row (``C u + s >= l``) at the
  exact penalty cost ``penalty s + s^2 / 2`` (normalized units): s stays 0 whenever the rows
  can be met, so input bounds can never make the QP infeasible (Remark 2) and each relaxed step
  is a real violation, counted and reported. Without it, a QP without a solution raises
  :class:`~mjcbf.exceptions.NoSolutionFound`.
"""

from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.fallback import ACCURACY, SCALE_ABOVE
from mjcbf.filter.safety_filter import (
    CbfProblem,
    FilterResult,
    FilterStatus,
    SafetyFilter,
)

__all__ = [
    "ACCURACY",
    "SCALE_ABOVE",
    "CbfProblem",
    "FilterResult",
    "FilterStatus",
    "NoSolutionFound",
    "SafetyFilter",
]
