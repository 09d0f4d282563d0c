"""Extended class-K functions alpha(h) for the CBF condition hdot >= -alpha(h)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mjcbf.exceptions import ModelError
from mjcbf.systems.arguments import checked_number


@dataclass(frozen=True)
class LinearClassK:
    """alpha(h) = gamma h.

    Attributes:
        gamma (float): The gain [1/s]; default 1.0.
    """

    gamma: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "gamma", checked_number("gamma", self.gamma, min=0, strict_min=True, unit="1/s")
        )

    def __call__(self, h: Any) -> Any:
        """alpha(h).

        Args:
            h: The barrier values (a number or an array).

        Returns:
            gamma h, of the same shape.
        """
        return self.gamma * h

    def negated(self, h: Any) -> Any:
        """-alpha(h) in one product ((-gamma) h is exactly -(gamma h)).

        Args:
            h: The barrier values (a number or an array).

        Returns:
            -gamma h, of the same shape.
        """
        return -self.gamma * h

    def describe(self) -> str:
        """The function in words, for records and figures.

        Returns:
            ``"linear(gamma=...)"``.
        """
        return f"linear(gamma={self.gamma:g})"


@dataclass(frozen=True)
class OddQuadraticClassK:
    """``alpha(h) = gamma h |h|``: the paper's gamma h^2 for h >= 0, made odd.

    The paper's gamma h^2 is positive for h < 0, so outside the safe set it would allow h to
    keep decreasing. The odd extension agrees on the safe set and pushes back outside it.

    Attributes:
        gamma (float): The gain [1/(s times h's unit)]; default 1.0.
    """

    gamma: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "gamma",
            checked_number(
                "gamma", self.gamma, min=0, strict_min=True, unit="1/(s times h's unit)"
            ),
        )

    def __call__(self, h: Any) -> Any:
        """alpha(h).

        Args:
            h: The barrier values (a number or an array).

        Returns:
            gamma h abs(h), of the same shape.
        """
        return self.gamma * h * abs(h)

    def negated(self, h: Any) -> Any:
        """-alpha(h).

        Args:
            h: The barrier values (a number or an array).

        Returns:
            -gamma h abs(h), of the same shape.
        """
        return -(self.gamma * h * abs(h))

    def describe(self) -> str:
        """The function in words, for records and figures.

        Returns:
            ``"odd_quadratic(gamma=...)"``.
        """
        return f"odd_quadratic(gamma={self.gamma:g})"


ClassK = LinearClassK | OddQuadraticClassK
"""An extended class-K function: :class:`LinearClassK` or :class:`OddQuadraticClassK`."""

CLASS_K_TYPES: dict[str, type[LinearClassK] | type[OddQuadraticClassK]] = {
    "linear": LinearClassK,
    "odd_quadratic": OddQuadraticClassK,
}


def make_class_k(name: str, gamma: float) -> ClassK:
    """The class-K function a scenario's ``barrier.class_k`` names.

    Args:
        name: ``"linear"`` or ``"odd_quadratic"``.
        gamma: Its gain (see the two classes for the unit).

    Returns:
        The class-K function.

    Raises:
        ModelError: ``name`` is not one of the two, or ``gamma`` is not a finite number > 0
            (a ValueError).
    """
    kind = CLASS_K_TYPES.get(name) if isinstance(name, str) else None
    if kind is None:
        raise ModelError(f"unknown class_k '{name}'; allowed: {list(CLASS_K_TYPES)}")
    return kind(gamma)
