"""The needle case: a planar magnetic needle moved by coil currents (Section IV.B)."""

from typing import Any

from mjcbf.cases.needle.case import NeedleCase

CASE = NeedleCase()

__all__ = ["CASE", "CoilArray", "MagneticNeedle", "NeedleCase"]


def __getattr__(name: str) -> Any:  # heavy modules (mujoco): only when asked for
    if name == "MagneticNeedle":
        from mjcbf.cases.needle.system import MagneticNeedle

        return MagneticNeedle
    if name == "CoilArray":
        from mjcbf.cases.needle.magnetics import CoilArray

        return CoilArray
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
