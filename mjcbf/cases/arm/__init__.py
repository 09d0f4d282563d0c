"""The arm case: any MJCF arm driven as qdot = u (``system.type: mujoco_arm``)."""

from typing import Any

from mjcbf.cases.arm.case import ArmCase

CASE = ArmCase()

__all__ = ["CASE", "ArmCase", "MujocoArm", "TwoLinkAnalyticBarrier"]


def __getattr__(name: str) -> Any:  # the system imports mujoco: only when asked for
    if name == "MujocoArm":
        from mjcbf.systems.mujoco_arm import MujocoArm

        return MujocoArm
    if name == "TwoLinkAnalyticBarrier":
        from mjcbf.cases.arm.two_link import TwoLinkAnalyticBarrier

        return TwoLinkAnalyticBarrier
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
