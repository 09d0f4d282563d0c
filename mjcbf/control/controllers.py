"""Nominal controllers. They never know that a safety filter exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf import accel
from mjcbf.control.joint_space import (
    PATH_TIME_FRACTION,
    JointPath,
    Posture,
    StallDetector,
    null_space_term,
)
from mjcbf.control.references import Reference, WaypointReference
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.linalg import PINV_RCOND, pinv_from_svd


class TaskSpaceController:
    """u_ref = phi^+ (zdot_ref + Kp (z_ref - z) - L_f gamma); paper Sec. IV.A: u_ref = J^+ zdot_des.

    ``phi^+`` is the Moore-Penrose pseudo-inverse: near a singularity it is what produces the
    input spikes the barrier is there to prevent.

    Args:
        system: The system to drive.
        reference: A callable of time t [s] giving (z_ref (d,), zdot_ref (d,)), e.g. a
            :class:`WaypointReference`.
        kp: The task-space gain [1/s], a number or d numbers.

    Attributes:
        system (ControlAffineSystem): The system.
        reference (Callable): The reference.
        kp (numpy.ndarray): The gain per task row [1/s], shape (d,).
    """

    def __init__(self, system: ControlAffineSystem, reference: Reference, kp: Any) -> None:
        self.system = system
        self.reference = reference
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (system.n_task,)).copy()
        # phi^+ zdot in one compiled call where the numba backend is selected (mjcbf.accel)
        d, m = system.n_task, system.n_input
        self._pinv_times = accel.compiled().pinv_times if accel.wanted(d, m) else None

    def task_velocity(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference and the desired task velocity.

        Args:
            t: The time [s].
            x: The state, shape (n,).

        Returns:
            (z_ref (d,), zdot_ref + Kp (z_ref - z) (d,)) [task units, task units per s].
        """
        z_ref, zdot_ref = self.reference(t)
        err = self.system.task_error(z_ref, self.system.task(x))
        return z_ref, zdot_ref + self.kp * err

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nominal input.

        Args:
            t: The time [s].
            x: The state, shape (n,).

        Returns:
            (u_ref (m,), z_ref (d,)).
        """
        z_ref, zdot_des = self.task_velocity(t, x)
        sys = self.system
        if not sys.driftless:
            zdot_des = zdot_des - sys.task_jacobian(x) @ sys.drift(x)
        return self.pinv_times(x, zdot_des), z_ref

    def pinv_times(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """phi(x)^+ v, from the SVD the system caches for this state (singular values below
        ``PINV_RCOND`` times the largest are dropped, as ``numpy.linalg.pinv`` does). The
        baselines' plain pseudo-inverse steps come here too.

        Args:
            x: The state, shape (n,).
            v: A task velocity, shape (d,).

        Returns:
            The input, shape (m,).
        """
        if self._pinv_times is not None:
            return self._pinv_times(*self.system.phi_svd(x), v, PINV_RCOND)
        return pinv_from_svd(*self.system.phi_svd(x)) @ v


class JointSpaceAwareController(TaskSpaceController):
    """:class:`TaskSpaceController` with the joint-space objectives of an arm
    (:mod:`mjcbf.control.joint_space`): a posture in the null space, joint-space paths to the
    waypoints' joints (``interpolate``), and the escape along such a path when the task error
    stalls.

    Args:
        system: The arm to drive (its joints are the state).
        reference: The waypoints (a :class:`WaypointReference`).
        kp: The task-space gain [1/s], a number or d numbers.
        kinematics: A copy of the arm whose state the controller may set (forward kinematics
            of the joint paths: never the simulated one).
        joints: Each waypoint's joint vector (n,) [rad or m], or None where it was given as
            a task target; already inside the ranges.
        posture: The null-space posture (None: none). Its target is replaced by the joint
            path's q(t) while one is followed.
        interpolate: Whether each waypoint with joints is approached along a joint path
            (the task reference its forward kinematics) from the state at its start.
        escape: Whether a stalled waypoint with joints is then approached along a joint path
            from where the arm is.
        speed_limit: The joints' speed limits (n,) [rad/s or m/s] the paths are timed by
            (None: :data:`~mjcbf.control.joint_space.DEFAULT_PATH_SPEED`).
        dt: The control step [s] (the stall detector's window).
        tolerance: The task error norm under which a waypoint counts as reached [task
            units]; default 5e-3.

    Attributes:
        escapes (list[tuple[float, int]]): (time [s], waypoint index) of every escape taken.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        reference: WaypointReference,
        kp: Any,
        kinematics: ControlAffineSystem,
        joints: list[np.ndarray | None],
        posture: Posture | None = None,
        interpolate: bool = False,
        escape: bool = True,
        speed_limit: np.ndarray | None = None,
        dt: float = 0.002,
        tolerance: float = 5e-3,
    ) -> None:
        super().__init__(system, reference, kp)
        self.waypoints: WaypointReference = reference
        self.kinematics = kinematics
        self.joints = list(joints)
        self.posture = posture
        self.interpolate, self.escape = bool(interpolate), bool(escape)
        self.speed_limit = speed_limit
        self.stall = StallDetector(dt, tolerance)
        self.escapes: list[tuple[float, int]] = []
        self._segment = -1
        self._path: JointPath | None = None
        self._redundant = system.n_input > system.n_task

    def _start_segment(self, k: int, t: float, x: np.ndarray) -> None:
        self._segment, self._path = k, None
        self.stall.reset()
        q = self.joints[k] if k < len(self.joints) else None
        if self.interpolate and q is not None:
            ends = self.waypoints.waypoints
            latest = t + PATH_TIME_FRACTION * max(ends[k].until - t, 0.0)
            self._path = JointPath.timed(x, q, t, self.speed_limit, latest)

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nominal input: task tracking, the posture in the null space, the escape.

        Args:
            t: The time [s].
            x: The joints, shape (n,).

        Returns:
            (u_ref (m,), z_ref (d,)).
        """
        k = self.waypoints.segment(t)
        if k != self._segment:
            self._start_segment(k, t, x)
        sys = self.system
        posture_q: np.ndarray | None
        if self._path is not None:
            q_d, qdot_d = self._path(t)
            z_ref = self.kinematics.task(q_d)
            zdot_ref = self.kinematics.task_jacobian(q_d) @ qdot_d
            posture_q = q_d
        else:
            z_ref, zdot_ref = self.reference(t)
            posture_q = None if self.posture is None else self.posture.at(t, k)
        err = sys.task_error(z_ref, sys.task(x))
        u = self.pinv_times(x, zdot_ref + self.kp * err)
        if posture_q is not None and self._redundant:
            gain = self.posture.gain if self.posture is not None else 1.0
            _, s, vt = sys.phi_svd(x)
            u = u + null_space_term(vt, s, gain * (posture_q - x))
        goal = self.joints[k]
        if self.escape and self._path is None and goal is not None:
            target = self.reference(t)[0]
            if self.stall.stalled(float(np.linalg.norm(sys.task_error(target, sys.task(x))))):
                self._path = JointPath.timed(x, goal, t, self.speed_limit)
                self.escapes.append((t, k))
        return u, z_ref
