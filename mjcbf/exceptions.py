"""Every error mjcbf raises on purpose. Catch :class:`MjcbfError` to catch them all.

Each class also derives from the built-in exception it refines (``ValueError``,
``RuntimeError``), so code written against those keeps working.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mjcbf.filter.safety_filter import CbfProblem
    from mjcbf.qp.base import QpSolution


class MjcbfError(Exception):
    """Base class of mjcbf's own errors."""


class ScenarioError(MjcbfError, ValueError):
    """A user mistake in a scenario or sweep file, an override or an argument.

    The message is one line: the file, the key and what is allowed.
    """


class OutputError(MjcbfError, OSError):
    """An output mjcbf cannot write: its path is something other than a regular file (a link,
    a device, a FIFO, a folder), its folder cannot be made, the disk is full or read-only, or
    another run holds its folder. The message is one line naming the path; the command line
    exits 2. ``strerror`` is the short reason alone ('Is a directory')."""

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.strerror = reason


class ModelError(MjcbfError, ValueError):
    """A model lacks what was asked for (site, body, joint, keyframe, task component), or an
    argument does not fit the model (its shape or its units)."""


class RegistryError(MjcbfError, ValueError):
    """A case, barrier type or presenter is unknown, or a name (also a QP backend's, see
    :func:`mjcbf.qp.register_solver`) is invalid or registered twice."""


class QpError(MjcbfError, RuntimeError):
    """A QP backend is unknown, could not be created or is sized for another problem, or it
    failed while solving."""


class ConcurrentUseError(MjcbfError, RuntimeError):
    """An object that serves one thread at a time (a :class:`~mjcbf.SafetyFilter` and its
    system) was called from a second thread while a call ran."""


class VideoUnavailable(MjcbfError, RuntimeError):
    """Offscreen OpenGL could not be set up; a run's data is still written."""


class NoSolutionFound(MjcbfError, RuntimeError):
    """The CBF-QP had no solution (and no slack was allowed), or no solver found one; no input
    was applied.

    Args:
        problem: The step's QP, as the filter built it.
        solution: The solver's failed answer (its ``status`` says why: the backend's verdict,
            or the filter's refusal such as ``"row_without_input_gradient"``).

    Attributes:
        problem: The step's :class:`~mjcbf.filter.CbfProblem`, for investigation.
        solution: The solver's :class:`~mjcbf.qp.QpSolution`.
    """

    def __init__(self, problem: CbfProblem, solution: QpSolution) -> None:
        hint = ""
        if problem.C.shape[1] == len(problem.v):  # no slack variable in this problem
            hint = "; no input is applied (set filter.slack_penalty to relax the rows instead)"
        super().__init__(
            f"CBF-QP not solved (status {solution.status}); barrier values "
            f"{problem.h.tolist()}{hint}"
        )
        self.problem: Any = problem
        self.solution: Any = solution


__all__ = [
    "ConcurrentUseError",
    "MjcbfError",
    "ModelError",
    "NoSolutionFound",
    "OutputError",
    "QpError",
    "RegistryError",
    "ScenarioError",
    "VideoUnavailable",
]
