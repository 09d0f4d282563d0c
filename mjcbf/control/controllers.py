"""Nominal controllers. They never know that a safety filter exists."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf import exact_kernels, kernels
from mjcbf.control.references import Reference
from mjcbf.linalg import PINV_RCOND, pinv_from_svd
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
        # phi^+ zdot in one compiled call: the kernel's where the SVD is the kernel's
        # (mjcbf.kernels), numpy's own arithmetic where phi is 2 x m (mjcbf.exact_kernels)
        d, m = system.n_task, system.n_input
        exact = exact_kernels.usable(d, m)
        self._pinv_times = None
        if kernels.wanted(d, m):
            self._pinv_times = kernels.compiled().pinv_times
        elif exact:
            self._pinv_times = exact_kernels.compiled().pinv_times
        # the task velocity and phi^+ in one call where the task error is a plain difference
        fused = exact and system.driftless and system.task_error_is_difference
        self._tracking = exact_kernels.pinv_times_tracking if fused else None

    def task_velocity(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z_ref, desired task velocity) at time t [s] and state x."""
        z_ref, zdot_ref = self.reference(t)
        err = self.system.task_error(z_ref, self.system.task(x))
        return z_ref, zdot_ref + self.kp * err

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u_ref (m,), z_ref (d,))."""
        if self._tracking is not None:  # the same arithmetic, one compiled call
            z_ref, zdot_ref = self.reference(t)
            sys = self.system
            return self._tracking(*sys.phi_svd(x), zdot_ref, self.kp, z_ref, sys.task(x)), z_ref
        z_ref, zdot_des = self.task_velocity(t, x)
        sys = self.system
        if not sys.driftless:
            zdot_des = zdot_des - sys.task_jacobian(x) @ sys.drift(x)
        return self.pinv_times(x, zdot_des), z_ref

    def pinv_times(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """phi(x)^+ v (m,), from the SVD the system caches for this state: numpy.linalg.pinv's
        arithmetic, or the compiled kernel's for 3x3 and larger phi where numba is installed.
        The baselines' plain pseudo-inverse steps come here too, so methods that agree on
        paper agree bit for bit."""
        if self._pinv_times is not None:
            return self._pinv_times(*self.system.phi_svd(x), v, PINV_RCOND)
        return pinv_from_svd(*self.system.phi_svd(x)) @ v
