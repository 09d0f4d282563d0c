"""The arm's plant with motors: ``system.plant: torque``.

u is handed to the motors of the chosen joints as their controls (joint torques per unit gear,
[N m] for Menagerie's arms made torque controlled by
:func:`~mjcbf.systems.torque_model.with_motors`), held over the control period while MuJoCo
integrates the dynamics at the model's timestep; the states after every physics substep are
kept (``substep_states``) so that the loop checks the barriers between control samples.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjcbf.exceptions import ModelError
from mjcbf.systems.servo_plant import step_physics


class MotorPlant:
    """The motors of the chosen joints and the dynamics step (see the module docstring).

    Raises:
        ModelError: A chosen joint without exactly one motor (fixed gain, no bias).
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, joint_ids: list[int], qpos_adr: np.ndarray
    ) -> None:
        self.model, self.data = model, data
        self.qpos_adr = np.asarray(qpos_adr, dtype=int)
        acts = []
        for j in joint_ids:
            found = [
                a
                for a in range(model.nu)
                if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and model.actuator_trnid[a, 0] == j
                and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            ]
            if len(found) != 1:
                raise ModelError(
                    f"plant 'torque' needs one motor on joint '{model.joint(j).name}', found "
                    f"{len(found)}"
                )
            acts.append(found[0])
        self.actuator_ids = np.array(acts, dtype=np.intp)
        self.max_lag = 0.0  # (no servo lags behind a target)
        self.substeps = 0
        self.substep_states = np.zeros((0, len(joint_ids)))

    def reset(self, q: np.ndarray) -> None:
        """A new state was set: the motors start at zero torque."""
        self.data.ctrl[self.actuator_ids] = 0.0

    def step(self, u: np.ndarray, dt: float) -> None:
        """Hold the controls u [ctrl units, N m for unit gear] for dt [s]."""
        self.data.ctrl[self.actuator_ids] = u
        step_physics(self, dt)

    def tracking_lag(self) -> np.ndarray:
        """Zeros: a motor has no target to lag behind."""
        return np.zeros(len(self.qpos_adr))
