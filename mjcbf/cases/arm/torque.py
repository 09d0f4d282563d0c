"""``system.plant: torque`` for arms: the nominal and the filter of a torque-controlled run.

The scenario's model gets motors in place of its servos on the chosen joints
(:func:`~mjcbf.systems.torque_model.with_motors`, the servos' force ranges as torque limits);
u is the motors' controls [N m]. The nominal is an operational-space PD toward the waypoints'
task targets (:class:`~mjcbf.control.operational_space.OperationalSpaceController`: stiffness
``(5 kp)^2`` [1/s^2] from ``controller.kp``, critically damped, gravity compensated, the null
space pulled toward the initial posture). The filter is the torque-level CBF-QP
(:class:`~mjcbf.filter.torque_filter.TorqueSafetyFilter`) with, from the scenario:

- ``barrier.eps``: the singularity rows at relative degree two, kept at
  ``(1 + SAMPLE_MARGIN)^2 eps`` at the samples so that sigma_min >= sqrt(eps) holds between
  them; ``barrier.gamma`` is both gains alpha_1 = alpha_2 [1/s];
- ``barrier.joint_limit_margin``: the joint-range rows (relative degree two);
- ``filter.velocity_limit``: joint-speed rows (relative degree one, gain ``SPEED_GAIN`` gamma)
  at ``1 - SPEED_MARGIN`` of it, so that the limit holds between the samples;
- ``filter.input_lower`` / ``input_upper``: the torque box in place of the motors' limits;
  ``filter.slack_penalty`` the slack's cost where the box leaves no safe input.

The run's recorded barriers are the scenario's first-order ones (``lambda_i - eps`` and the
ranges) evaluated at the true states, every physics substep included: the guarantee is checked
with the user's eps, not the filter's raised one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.barriers.second_order import (
    JointRangeBarrier,
    JointSpeedBarrier,
    SecondOrderEigenvalueBarrier,
)
from mjcbf.control.operational_space import OperationalSpaceController
from mjcbf.filter.result import FilterResult
from mjcbf.filter.torque_filter import TorqueSafetyFilter
from mjcbf.systems.arm_dynamics import ArmDynamics

if TYPE_CHECKING:
    from mjcbf.barriers.base import Barrier
    from mjcbf.scenario.model import Scenario
    from mjcbf.systems.mujoco_arm import MujocoArm

#: the samples keep sigma_min >= (1 + SAMPLE_MARGIN) sqrt(eps)
SAMPLE_MARGIN = 0.05
#: the joint-speed rows' gain, in units of barrier.gamma
SPEED_GAIN = 5.0
#: the speed rows hold (1 - SPEED_MARGIN) filter.velocity_limit at the samples
SPEED_MARGIN = 0.05
#: the OSC's natural frequency in units of controller.kp
OSC_FREQUENCY = 5.0


#: compiled torque models by (MJCF file, joints): each run gets a copy
_MOTOR_MODELS: dict[tuple[str, tuple[str, ...]], Any] = {}


def motor_model(path: Any, joints: list[str]) -> Any:
    """The MJCF file's model with motors on ``joints`` (a fresh copy of the compiled one)."""
    import copy

    from mjcbf.systems.torque_model import with_motors

    key = (str(path), tuple(joints))
    if key not in _MOTOR_MODELS:
        if len(_MOTOR_MODELS) >= 8:
            _MOTOR_MODELS.clear()
        _MOTOR_MODELS[key] = with_motors(path, joints)
    return copy.copy(_MOTOR_MODELS[key])


class TorqueTaskController:
    """The nominal torques toward the scenario's task reference: ``compute(t, x)`` ->
    (u_ref (n,) [N m], z_ref (d,)), saturated at the motors' limits."""

    def __init__(self, arm: MujocoArm, reference: Any, kp: float | np.ndarray) -> None:
        self.arm = arm
        self.dynamics = ArmDynamics(arm)
        self.reference = reference
        omega = OSC_FREQUENCY * float(np.mean(kp))
        self.osc = OperationalSpaceController(
            self.dynamics, kp=omega**2, posture=arm.state(), null_kp=10.0
        )

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z_ref = np.asarray(self.reference(t)[0], dtype=float)
        dyn = self.dynamics
        dyn.update()  # the arm's data: positions and velocities
        # saturated at the motors' limits, as the plant applies it
        return np.clip(self.osc.compute(z_ref), dyn.input_lower, dyn.input_upper), z_ref


class TorqueFilterAdapter:
    """The torque filter in the loop's terms: ``filter(x, u_ref)`` gives a
    :class:`~mjcbf.filter.FilterResult` whose ``h`` are the recorded first-order barriers'
    rows at x (the scenario's eps) and whose ``active`` marks those whose torque-level row is
    tight.

    Attributes:
        barriers (list): The recorded barriers (the loop's labels and substep checks).
        torque_filter (TorqueSafetyFilter): The filter.
    """

    sampled_data = None  # the sample margin is built into the rows (SAMPLE_MARGIN)

    def __init__(self, scn: Scenario, arm: MujocoArm, barriers: list[Barrier]) -> None:
        self.arm, self.barriers = arm, list(barriers)
        self.labels = [label for b in self.barriers for label in b.labels]
        self.n_rows = len(self.labels)
        dyn = ArmDynamics(arm)
        gamma = float(getattr(scn.barrier, "gamma", 1.0) or 1.0)
        eps = scn.barrier.eps
        if scn.barrier.type != "eigenvalue" or eps is None:
            from mjcbf.exceptions import ScenarioError

            raise ScenarioError(
                f"{scn.file}: barrier.type: system.plant: torque needs 'eigenvalue' (its rows "
                f"are enforced at relative degree two), got '{scn.barrier.type}'"
            )
        rows: list[Any] = [
            SecondOrderEigenvalueBarrier(
                float(eps) * (1.0 + SAMPLE_MARGIN) ** 2, alpha1=gamma, alpha2=gamma
            )
        ]
        margin = float(getattr(scn.barrier, "joint_limit_margin", 0.0) or 0.0)
        ranges = JointRangeBarrier.for_arm(dyn, margin=margin, alpha1=gamma, alpha2=gamma)
        if ranges is not None:
            rows.append(ranges)
        f = scn.filter
        if f.velocity_limit is not None:
            limit = (1.0 - SPEED_MARGIN) * np.asarray(f.velocity_limit, dtype=float)
            rows.append(JointSpeedBarrier(limit, arm.n_state, alpha=SPEED_GAIN * gamma))
        self.torque_filter = TorqueSafetyFilter(
            dyn,
            rows,
            input_lower=f.input_lower,
            input_upper=f.input_upper,
            solver=f.solver,
            slack_penalty=f.slack_penalty or 1e3,
        )
        # the recorded rows that are also torque rows, in the same order: the eigenvalues and
        # (lower first, joint by joint) the ranges
        self._shared = min(self.n_rows, sum(r.n_rows for r in rows[:2]))

    def filter(self, x: np.ndarray, u_ref: np.ndarray) -> FilterResult:
        """The safe torques at the arm's state (x: the recorded joint positions)."""
        res = self.torque_filter.filter(u_ref)
        h = np.concatenate([b.evaluate(self.arm, x).h for b in self.barriers])
        C, l = self.torque_filter.last_problem()
        active = np.zeros(self.n_rows, dtype=bool)
        k = self._shared
        active[:k] = (C[:k] @ res.u - l[:k]) <= 1e-9
        return FilterResult(
            u=res.u,
            h=h,
            active=active,
            status=res.status,
            solver_called=res.status != "inactive",
            slack=res.slack,
            max_violation=res.max_violation,
            iterations=0,
            time_s=res.time_s,
        )

    def describe(self) -> dict:
        """The torque filter's settings, for metrics."""
        tf = self.torque_filter
        eigen = tf.barriers[0]
        assert isinstance(eigen, SecondOrderEigenvalueBarrier)
        return {
            "barriers": self.labels,
            "level": "torque",
            "rows": tf.labels,
            "eps_at_samples": eigen.eps,
            "alpha1": eigen.alpha1,
            "alpha2": eigen.alpha2,
            "solver": tf.solver_name,
            "slack_penalty": tf.slack_penalty,
            "input_lower": tf.input_lower.tolist(),
            "input_upper": tf.input_upper.tolist(),
            "sampled_data": None,
        }
