"""Nominal controllers. They never know that a safety filter exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf import accel
from mjcbf.control.references import Reference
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
