"""The control-affine system interface. The systems of the case studies live in their cases
(``mjcbf.cases.arm``, ``mjcbf.cases.needle``); ``mjcbf.MujocoArm`` is exported at the top."""

from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits

__all__ = ["ControlAffineSystem", "SignalUnits"]
