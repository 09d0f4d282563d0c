"""The CBF-QP safety filter and its exact shortcuts before a QP solver."""

from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import (
    ACCURACY,
    SCALE_ABOVE,
    CbfProblem,
    FilterResult,
    SafetyFilter,
)

__all__ = [
    "ACCURACY",
    "SCALE_ABOVE",
    "CbfProblem",
    "FilterResult",
    "NoSolutionFound",
    "SafetyFilter",
]
