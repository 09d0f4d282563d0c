"""Barriers h(x) >= 0 with their gradients, and class-K functions."""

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
