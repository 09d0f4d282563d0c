"""Nominal controllers. They never know that a safety filter exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf.control.references import Reference
from mjcbf.linalg import pinv_from_svd
from mjcbf.systems.base import ControlAffineSystem


class TaskSpaceController:
    """u_ref = phi^+ (zdot_ref + Kp (z_ref - z) - L_f gamma); paper Sec. IV.A: u_ref = J^+ zdot_des.

    ``phi^+`` is the Moore-Penrose pseudo-inverse: near a singularity it is what produces the
    input spikes the barrier is there to prevent.
    """

    def __init__(self, system: ControlAffineSystem, reference: Reference, kp: Any) -> None:
        self.system = system
        self.reference = reference
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (system.n_task,)).copy()

    def task_velocity(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z_ref, desired task velocity) at time t [s] and state x."""
        z_ref, zdot_ref = self.reference(t)
        err = self.system.task_error(z_ref, self.system.task(x))
        return z_ref, zdot_ref + self.kp * err

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u_ref (m,), z_ref (d,))."""
        z_ref, zdot_des = self.task_velocity(t, x)
        sys = self.system
        if not sys.driftless:
            zdot_des = zdot_des - sys.task_jacobian(x) @ sys.drift(x)
        # numpy.linalg.pinv's arithmetic, from the SVD the system caches for this state
        u_ref = pinv_from_svd(*sys.phi_svd(x)) @ zdot_des
        return u_ref, z_ref
