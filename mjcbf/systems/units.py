"""Units of a system's signals, as figures and tables write them ('rad', 'm/s', '(m/s)/A')."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class SignalUnits:
    """The unit of each state, input and task entry, and of phi's singular values.

    M's eigenvalues (lambda_i = sigma_i^2) have the square of ``phi``. A system whose task or
    inputs mix units (a pose task: m and rad) lists both in ``phi`` (``'m/rad, rad/rad'``).
    """

    state: tuple[str, ...]  # (n,)
    input: tuple[str, ...]  # (m,)
    task: tuple[str, ...]  # (d,)
    phi: str


def ratio(numerator: str, denominator: str) -> str:
    """``numerator`` per ``denominator``: ratio('m', 'rad') = 'm/rad', ratio('m/s', 'A') =
    '(m/s)/A'."""
    return f"{_grouped(numerator)}/{_grouped(denominator)}"


def squared(unit: str) -> str:
    """The unit's square: 'm' -> 'm^2', 'm/rad' -> '(m/rad)^2', '1' -> '1'; a list
    ('m/rad, rad/rad') term by term."""
    terms = [t.strip() for t in unit.split(",")]
    return ", ".join("1" if t == "1" else f"{_grouped(t)}^2" for t in terms)


def joined(units: Iterable[str]) -> str:
    """The distinct units in order of appearance, comma-separated ('m, rad')."""
    return ", ".join(dict.fromkeys(units))


def _grouped(unit: str) -> str:
    return f"({unit})" if any(c in unit for c in "/ *^") else unit
