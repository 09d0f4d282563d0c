"""Argument checks the constructors share with the scenario loader (the same rules, raised as
:class:`~mjcbf.exceptions.ModelError` naming the argument)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcbf.exceptions import ModelError

__all__ = ["MAX_REGULARIZATION", "checked_number", "checked_vector"]

#: filter.regularization's upper bound, relative to the normalized cost (trace m): far above it
#: the task-space metric no longer counts, and from ~1e200 ProxSuite's arithmetic overflows
MAX_REGULARIZATION = 1e6


def checked_number(
    name: str,
    value: Any,
    *,
    min: float | None = None,
    max: float | None = None,
    strict_min: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a finite float within [min, max] (or (min, max] with ``strict_min``).

    Raises:
        ModelError: Not a real number, not finite, or out of range (the message names
            ``name``, the bound and the value).
    """
    unit_text = f" [{unit}]" if unit else ""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ModelError(f"{name} must be a number{unit_text}, got {type(value).__name__}")
    try:
        number = float(value)
    except OverflowError:
        raise ModelError(f"{name} must be finite, got an integer beyond the float range") from None
    if not math.isfinite(number):
        raise ModelError(f"{name} must be finite, got {number!r}")
    if min is not None and (number <= min if strict_min else number < min):
        raise ModelError(
            f"{name} must be {'>' if strict_min else '>='} {min:g}{unit_text}, got {number:g}"
        )
    if max is not None and number > max:
        raise ModelError(f"{name} must be <= {max:g}{unit_text}, got {number:g}")
    return number


def checked_vector(name: str, value: Any, size: int) -> np.ndarray:
    """``value`` as a finite float vector of shape (size,) (a new array).

    Raises:
        ModelError: Another shape, or a NaN or infinite entry (the message names ``name``).
    """
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{name} must be ({size},) numbers, got {type(value).__name__}") from None
    if a.shape != (size,):
        raise ModelError(f"{name} must have shape ({size},), got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ModelError(f"{name} must be finite, got {a.tolist()}")
    return a
