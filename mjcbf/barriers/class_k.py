"""Extended class-K functions alpha(h) for the CBF condition hdot >= -alpha(h)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LinearClassK:
    """alpha(h) = gamma h [1/s]."""

    gamma: float = 1.0

    def __call__(self, h: Any) -> Any:
        return self.gamma * h

    def negated(self, h: Any) -> Any:
        """-alpha(h) in one product ((-gamma) h is exactly -(gamma h))."""
        return -self.gamma * h

    def describe(self) -> str:
        return f"linear(gamma={self.gamma:g})"


@dataclass(frozen=True)
class OddQuadraticClassK:
    """alpha(h) = gamma h |h|: the paper's gamma h^2 for h >= 0, made odd.

    The paper's gamma h^2 is positive for h < 0, so outside the safe set it would allow h to
    keep decreasing. The odd extension agrees on the safe set and pushes back outside it.
    """

    gamma: float = 1.0

    def __call__(self, h: Any) -> Any:
        return self.gamma * h * abs(h)

    def negated(self, h: Any) -> Any:
        """-alpha(h)."""
        return -(self.gamma * h * abs(h))

    def describe(self) -> str:
        return f"odd_quadratic(gamma={self.gamma:g})"


ClassK = LinearClassK | OddQuadraticClassK

CLASS_K_TYPES: dict[str, type[LinearClassK] | type[OddQuadraticClassK]] = {
    "linear": LinearClassK,
    "odd_quadratic": OddQuadraticClassK,
}


def make_class_k(name: str, gamma: float) -> ClassK:
    """The class-K function a scenario's ``barrier.class_k`` names, with its gamma."""
    try:
        return CLASS_K_TYPES[name](gamma)
    except KeyError:
        raise ValueError(f"unknown class_k '{name}'; allowed: {list(CLASS_K_TYPES)}") from None
