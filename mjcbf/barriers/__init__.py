"""Barriers h(x) >= 0 with their gradients, class-K functions, and the barrier types a scenario
names."""

from typing import Any

from mjcbf.barriers.base import Barrier, BarrierDisplay, BarrierValues
from mjcbf.barriers.class_k import (
    CLASS_K_TYPES,
    ClassK,
    LinearClassK,
    OddQuadraticClassK,
    make_class_k,
)
from mjcbf.barriers.eigenvalue import EigenvalueBarrier

__all__ = [
    "CLASS_K_TYPES",
    "Barrier",
    "BarrierDisplay",
    "BarrierValues",
    "ClassK",
    "EigenvalueBarrier",
    "LinearClassK",
    "OddQuadraticClassK",
    "make_class_k",
]


def __getattr__(name: str) -> Any:  # names of the old flat module (mjcbf._legacy)
    from mjcbf._legacy import legacy_attribute

    return legacy_attribute("barriers", name)
