"""Control-affine systems built on MuJoCo models."""

from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.mujoco_arm import MujocoArm

__all__ = ["ControlAffineSystem", "MujocoArm"]
