"""Nominal controllers. They never know that a safety filter exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf import accel
from mjcbf.control.detour import DetourPlanner, JointPolyline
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

#: a planner's escapes per waypoint at most (each one plans from where the arm stalled)
MAX_ESCAPES = 3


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
        interpolate: How each waypoint with joints is approached: 'task' (the task-space
            step), 'joint' (along the straight joint path from the state at its start, the
            task reference its forward kinematics) or 'planned' (along the ``planner``'s
            detour where it finds one, else the straight joint path). True means 'joint'.
        escape: Whether a stalled waypoint with joints is then approached along a joint path
            from where the arm is: the ``planner``'s detour where there is a planner (only to
            a waypoint whose joints are regular and inside the ranges; at most
            :data:`MAX_ESCAPES` a waypoint), else the straight path to its joints.
        planner: Plans detours around the singular set (None: straight joint paths only).
        speed_limit: The joints' speed limits (n,) [rad/s or m/s] the paths are timed by
            (None: :data:`~mjcbf.control.joint_space.DEFAULT_PATH_SPEED`).
        dt: The control step [s] (the stall detector's window).
        tolerance: The task error norm under which a waypoint counts as reached [task
            units]; default 5e-3: the position rows' (or every row's, for a system
            without ``task_split``).
        rotation_tolerance: The orientation rows' [rad]; default 0.02.

    Attributes:
        escapes (list[tuple[float, int]]): (time [s], waypoint index) of every escape taken.
        plans (list[dict]): Every detour planned: time [s], waypoint, whether one was found,
            its via-points, the planning time [s].
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        reference: WaypointReference,
        kp: Any,
        kinematics: ControlAffineSystem,
        joints: list[np.ndarray | None],
        posture: Posture | None = None,
        interpolate: bool | str = False,
        escape: bool = True,
        speed_limit: np.ndarray | None = None,
        dt: float = 0.002,
        tolerance: float = 5e-3,
        planner: DetourPlanner | None = None,
        rotation_tolerance: float = 0.02,
    ) -> None:
        super().__init__(system, reference, kp)
        self.waypoints: WaypointReference = reference
        self.kinematics = kinematics
        self.joints = list(joints)
        self.posture = posture
        if interpolate is True or interpolate is False:
            interpolate = "joint" if interpolate else "task"
        self.interpolate, self.escape = str(interpolate), bool(escape)
        self.speed_limit = speed_limit
        self.planner = planner
        split = getattr(system, "task_split", None)
        pos, rot = split() if split is not None else (list(range(system.n_task)), [])
        self._groups = [g for g in (pos, rot) if g]
        tolerances = tuple(tolerance if g is pos else rotation_tolerance for g in self._groups)
        self.stall = StallDetector(dt, tolerances, float(np.min(self.kp)))
        self.escapes: list[tuple[float, int]] = []
        self.plans: list[dict] = []
        self._segment = -1
        self._path: JointPath | JointPolyline | None = None
        self._escapes_here = 0
        self._redundant = system.n_input > system.n_task
        # a planner escapes only toward waypoints whose joints are regular, in range and the
        # waypoint's pose (one given at a singular pose or past a range, its joints clipped, is
        # the filter's to hold short of)
        self._plannable = [
            q is not None
            and planner is not None
            and planner.regular_goal(q)
            and float(np.linalg.norm(kinematics.task_error(w.target, kinematics.task(q)))) < 1e-6
            for q, w in zip(self.joints, reference.waypoints, strict=False)
        ]
        self._plannable += [False] * (len(self.joints) - len(self._plannable))

    def _latest(self, k: int, t: float) -> float:
        return t + PATH_TIME_FRACTION * max(self.waypoints.waypoints[k].until - t, 0.0)

    def _plan(self, k: int, t: float, x: np.ndarray) -> JointPolyline | None:
        """The planner's detour from x to waypoint k (None: none found)."""
        assert self.planner is not None
        z_goal = self.waypoints.waypoints[k].target
        plan = self.planner.plan(x, self.joints[k], z_goal)
        self.plans.append({
            "t": t, "waypoint": k, "found": plan is not None,
            "planning_time_s": self.planner.attempts[-1].planning_time_s,
            "via_points": 0 if plan is None else len(plan.points) - 2,
            "goal": None if plan is None else plan.goal,
        })  # fmt: skip
        if plan is None:
            return None
        return JointPolyline(plan.points, t, self.speed_limit, latest=self._latest(k, t))

    def _start_segment(self, k: int, t: float, x: np.ndarray) -> None:
        self._segment, self._path, self._escapes_here = k, None, 0
        self.stall.reset()
        q = self.joints[k] if k < len(self.joints) else None
        if self.interpolate == "task" or q is None:
            return
        if self.interpolate == "planned" and self._plannable[k]:
            self._path = self._plan(k, t, x)
        if self._path is None:
            self._path = JointPath.timed(x, q, t, self.speed_limit, self._latest(k, t))

    def _escaped(self, k: int, t: float, x: np.ndarray) -> JointPath | JointPolyline | None:
        """A path out of a stall toward waypoint k (None: none)."""
        goal = self.joints[k]
        if goal is None or self._escapes_here >= MAX_ESCAPES:
            return None
        if self.planner is None:  # the straight joint path, once
            self._escapes_here = MAX_ESCAPES
            return JointPath.timed(x, goal, t, self.speed_limit)
        if not self._plannable[k]:
            return None
        self._escapes_here += 1
        return self._plan(k, t, x)

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nominal input: task tracking and the posture in the null space (the task
        reference a joint path's forward kinematics while one is followed), or, for a
        redundant arm on a joint path, ``qdot_d + kp (q_d - q)`` (kp: the smallest task
        gain); the escape.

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
        # a redundant arm tracks a joint path in joint space (so its free joints follow it
        # too); a non-redundant one its forward kinematics, corrected in task space (on the
        # UR5e, joint-space tracking held far more runs on a path that crosses the boundary)
        on_path = self._path is not None and t < self._path.t0 + self._path.duration
        joint_tracking = on_path and self._redundant
        if joint_tracking:
            u = qdot_d + float(np.min(self.kp)) * (q_d - x)
        else:
            u = self.pinv_times(x, zdot_ref + self.kp * err)
        if posture_q is not None and self._redundant and not joint_tracking:
            gain = self.posture.gain if self.posture is not None else 1.0
            _, s, vt = sys.phi_svd(x)
            u = u + null_space_term(vt, s, gain * (posture_q - x))
        path_done = self._path is None or t >= self._path.t0 + self._path.duration
        if self.escape and path_done and self.joints[k] is not None:
            target = self.reference(t)[0]
            e = sys.task_error(target, sys.task(x))
            if self.stall.stalled(np.array([np.linalg.norm(e[g]) for g in self._groups])):
                self.stall.reset()  # a new window before the next try
                path = self._escaped(k, t, x)
                if path is not None:
                    self._path = path
                    self.escapes.append((t, k))
        return u, z_ref
