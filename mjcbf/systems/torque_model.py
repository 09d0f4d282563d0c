"""A model's joint actuators turned into motors, for torque control (``mujoco.MjSpec``).

Menagerie's arms ship position servos (force = kp (ctrl - q) - kv qdot, clamped to their
``forcerange``). For a torque-level filter each servo on a chosen joint becomes a motor with
unit gain: ``ctrl`` is the joint torque [N m] (or force [N]), its ``ctrlrange`` the servo's
``forcerange`` (the torque limits), the gear kept. Every other actuator (a gripper) is left as
it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjcbf.exceptions import ModelError


def with_motors(
    source: str | Path | mujoco.MjSpec,
    joints: Sequence[str],
    torque_limits: Sequence[float] | np.ndarray | None = None,
) -> mujoco.MjModel:
    """Compile the model with motors in place of the actuators on ``joints``.

    Args:
        source: An MJCF file or an ``MjSpec`` (not modified: a copy is edited).
        joints: The joints whose actuators become motors; each needs exactly one.
        torque_limits: The joint torque limits [N m or N] (one per joint; ctrl's limit is
            this over the gear); default None: each actuator's ``forcerange`` (required then).

    Returns:
        The compiled model.

    Raises:
        ModelError: A joint with no actuator or several, or no torque limit to use.
    """
    spec = (
        source.copy() if isinstance(source, mujoco.MjSpec) else mujoco.MjSpec.from_file(str(source))
    )
    limits = None if torque_limits is None else np.asarray(torque_limits, dtype=float)
    if limits is not None and limits.shape != (len(joints),):
        raise ModelError(f"torque_limits must have one entry per joint ({len(joints)})")
    for k, joint in enumerate(joints):
        found = [
            a
            for a in spec.actuators
            if a.trntype == mujoco.mjtTrn.mjTRN_JOINT and a.target == joint
        ]
        if len(found) != 1:
            raise ModelError(
                f"joint '{joint}' has {len(found)} actuators; a motor replaces exactly one"
            )
        act = found[0]
        if limits is not None:
            limit = float(limits[k]) / abs(float(act.gear[0]))  # joint torque -> ctrl
        else:
            lo, hi = (float(v) for v in act.forcerange)
            if not (act.forcelimited != mujoco.mjtLimited.mjLIMITED_FALSE and hi > lo):
                raise ModelError(
                    f"actuator '{act.name}' on joint '{joint}' has no forcerange, so no torque "
                    "limit: give the actuator a forcerange in the MJCF (or torque_limits= in "
                    "the API)"
                )
            limit = min(abs(lo), abs(hi))
        act.set_to_motor()
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-limit, limit]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec.compile()
