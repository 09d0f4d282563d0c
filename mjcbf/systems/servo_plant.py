"""The arm's plant with its dynamics: the model's own servos, inertia, gravity and damping.

``system.plant: actuated``. The filter reasons about the kinematic model (qdot = u); here u is
handed to the model's actuators instead, and MuJoCo integrates the dynamics at the model's
timestep between control steps:

- a position servo (bias -kp q - kv qdot) gets the target q_ref, integrated from u
  (q_ref <- q_ref + u dt each control step, starting at the state set);
- a velocity servo (bias -kv qdot only) gets u itself.

Each chosen joint needs one of these acting on it (a motor would need a torque controller of
its own). Joints that are not chosen keep their actuators' current controls. The states after
every physics substep are kept (``substep_states``) so that the loop can check the barriers
between control samples.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from mjcbf.exceptions import ModelError

PLANTS = ("kinematic", "actuated", "torque")  # torque: mjcbf.systems.motor_plant


def step_physics(plant: Any, dt: float) -> None:
    """MuJoCo's steps of one control period dt [s] (at least one) with the controls already
    set, the joint positions after each kept in ``plant.substep_states`` (its buffer reused
    while the count stays): what a servo or a motor plant does between control samples."""
    m, d = plant.model, plant.data
    n = max(1, int(round(dt / m.opt.timestep)))
    if plant.substep_states.shape[0] != n:
        plant.substep_states = np.zeros((n, len(plant.qpos_adr)))
        plant.substeps = n
    for k in range(n):
        mujoco.mj_step(m, d)
        plant.substep_states[k] = d.qpos[plant.qpos_adr]


class ServoPlant:
    """The actuators of the chosen joints and the dynamics step (see the module docstring)."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, joint_ids: list[int], qpos_adr: np.ndarray
    ) -> None:
        self.model, self.data = model, data
        self.qpos_adr = np.asarray(qpos_adr, dtype=int)
        position: list[tuple[int, int]] = []  # (actuator, joint index) pairs
        velocity: list[tuple[int, int]] = []
        for k, j in enumerate(joint_ids):
            act = _servo_of(model, j)
            kind = _kind(model, act)
            (position if kind == "position" else velocity).append((act, k))
        # velocity feed-forward through the target: with force kp (ctrl - q) - kv qdot, the
        # target q_ref + (kv / kp) u gives kp (q_ref - q) + kv (u - qdot): no steady lag on a ramp
        self._feedforward = np.array(
            [-model.actuator_biasprm[a, 2] / model.actuator_gainprm[a, 0] for a, _ in position]
        )
        self._pos_act = np.array([a for a, _ in position], dtype=np.intp)
        self._pos_joint = np.array([k for _, k in position], dtype=np.intp)
        self._vel_act = np.array([a for a, _ in velocity], dtype=np.intp)
        self._vel_joint = np.array([k for _, k in velocity], dtype=np.intp)
        self._q_ref = data.qpos[self.qpos_adr].copy()
        #: the largest |q_ref - q| [rad or m] over the steps so far (position servos)
        self.max_lag = 0.0
        self.substeps = 0
        self.substep_states = np.zeros((0, len(joint_ids)))

    def reset(self, q: np.ndarray) -> None:
        """A new state was set: the position targets start there, at rest."""
        self._q_ref[:] = q
        self.max_lag = 0.0
        self.data.ctrl[self._pos_act] = q[self._pos_joint]
        self.data.ctrl[self._vel_act] = 0.0

    def step(self, u: np.ndarray, dt: float) -> None:
        """Hold the command u [rad/s or m/s] for dt [s] through the servos."""
        d = self.data
        self._q_ref += u * dt
        d.ctrl[self._pos_act] = (
            self._q_ref[self._pos_joint] + self._feedforward * u[self._pos_joint]
        )
        d.ctrl[self._vel_act] = u[self._vel_joint]
        step_physics(self, dt)
        self.max_lag = max(self.max_lag, float(np.abs(self.tracking_lag()).max(initial=0.0)))

    def tracking_lag(self) -> np.ndarray:
        """q_ref - q [rad or m] of the chosen joints now (0 for velocity servos' joints)."""
        lag = self._q_ref - self.data.qpos[self.qpos_adr]
        lag[self._vel_joint] = 0.0
        return lag


def _servo_of(model: mujoco.MjModel, joint: int) -> int:
    """The actuator acting on joint ``joint`` through its transmission."""
    found = [
        a
        for a in range(model.nu)
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        and model.actuator_trnid[a, 0] == joint
    ]
    name = model.joint(joint).name
    if not found:
        raise ModelError(
            f"plant 'actuated' needs an actuator on joint '{name}' (a position or velocity "
            "servo); the model has none. Use plant: kinematic, or add one to the MJCF"
        )
    if len(found) > 1:
        names = [model.actuator(a).name for a in found]
        raise ModelError(f"plant 'actuated': joint '{name}' has several actuators {names}")
    return found[0]


def _kind(model: mujoco.MjModel, act: int) -> str:
    """'position' or 'velocity' servo, from the actuator's affine bias (a motor is refused)."""
    gain, bias = model.actuator_gainprm[act], model.actuator_biasprm[act]
    name = model.actuator(act).name or f"#{act}"
    if model.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_FIXED and gain[0] > 0:
        if bias[1] < 0:
            return "position"
        if bias[1] == 0 and bias[2] < 0:
            return "velocity"
    raise ModelError(
        f"plant 'actuated': actuator '{name}' is not a position or velocity servo (fixed gain "
        "with a position or velocity bias); a motor needs a torque controller mjcbf does not "
        "provide. Use plant: kinematic"
    )
