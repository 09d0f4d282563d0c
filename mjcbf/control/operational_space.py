"""A nominal torque controller: operational-space PD through the task-space inertia, gravity
compensated. It never knows that a safety filter exists.

With the task Jacobian J, the joint-space inertia M and the bias forces c (gravity, Coriolis,
less passive damping), all from :class:`~mjcbf.systems.arm_dynamics.ArmDynamics`::

    Lambda = (J M^-1 J^T + delta I)^-1                       task-space inertia
    F      = Lambda (kp e - kd J qdot - Jdot qdot)           e on SO(3) for rotation rows
    tau    = J^T F + c + N^T M (kn (q_posture - q) - dn qdot),   N^T = I - J^T Lambda J M^-1

At a singularity J M^-1 J^T loses rank and Lambda grows as 1/delta along the singular
direction: the nominal asks for its largest torques there (the controls are then clipped to
the motors' limits by whoever applies them).
"""

from __future__ import annotations

import numpy as np

from mjcbf.systems.arguments import checked_number
from mjcbf.systems.arm_dynamics import ArmDynamics


class OperationalSpaceController:
    """Task-space PD on the task-space inertia, with gravity and bias compensation.

    Args:
        dynamics: The arm's second-order model; :meth:`compute` reads its last ``update``.
        kp: The task stiffness [1/s^2], > 0 (keyword only); default 100.0.
        kd: The task damping [1/s] (keyword only); default None: ``2 sqrt(kp)`` (critical).
        posture: Joint positions the null space is pulled toward (n,) [rad] (keyword only);
            default None: none (null-space damping only).
        null_kp: The posture stiffness [1/s^2] (keyword only); default 10.0.
        null_kd: The null-space damping [1/s] (keyword only); default None: ``2 sqrt(null_kp)``.
        delta: The regularization of J M^-1 J^T [task units^2 per N m s^2] (keyword only);
            default 1e-4.

    Attributes:
        dynamics (ArmDynamics): The model it reads.
        kp, kd (float): The task gains.
    """

    def __init__(
        self,
        dynamics: ArmDynamics,
        *,
        kp: float = 100.0,
        kd: float | None = None,
        posture: np.ndarray | None = None,
        null_kp: float = 10.0,
        null_kd: float | None = None,
        delta: float = 1e-4,
    ) -> None:
        self.dynamics = dynamics
        self.kp = checked_number("kp", kp, min=0, strict_min=True)
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else checked_number("kd", kd, min=0)
        self.null_kp = checked_number("null_kp", null_kp, min=0)
        self.null_kd = (
            2.0 * np.sqrt(self.null_kp) if null_kd is None else checked_number("null_kd", null_kd)
        )
        self.delta = checked_number("delta", delta, min=0, strict_min=True)
        self.posture = None if posture is None else np.asarray(posture, dtype=float).copy()
        B = dynamics.B[dynamics.dofs]  # (n, n_u): one motor per joint, or fewer
        self._per_ctrl = np.linalg.pinv(B)  # joint torque -> controls

    def compute(self, z_ref: np.ndarray) -> np.ndarray:
        """The nominal controls toward the task target at the dynamics' last state.

        Args:
            z_ref: The task target (d,), as ``arm.task`` writes it (positions [m], rotation
                vectors [rad]).

        Returns:
            The controls (n_u,) [ctrl units], unclipped (a new array).
        """
        dyn = self.dynamics
        arm, q, qd = dyn.arm, dyn.q, dyn.qdot
        J = dyn.J
        e = arm.task_error(np.asarray(z_ref, dtype=float), arm.task(q))
        M = dyn.mass_matrix()
        Minv_Jt = np.linalg.solve(M, J.T)
        inv_lambda = J @ Minv_Jt
        inv_lambda[np.diag_indices_from(inv_lambda)] += self.delta
        Lam = np.linalg.inv(inv_lambda)
        F = Lam @ (self.kp * e - self.kd * (J @ qd) - dyn.Jdot @ qd)
        tau = J.T @ F + dyn.gravity_and_bias()
        # null space: the joint-space acceleration toward the posture, through M, projected
        qdd_null = -self.null_kd * qd
        if self.posture is not None:
            qdd_null += self.null_kp * (self.posture - q)
        tau_null = M @ qdd_null
        tau += tau_null - J.T @ (Lam @ (J @ np.linalg.solve(M, tau_null)))
        return self._per_ctrl @ tau
