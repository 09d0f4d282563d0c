"""The input that minimizes the safety filter's own cost for a desired task velocity."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcbf.exceptions import ModelError


def task_space_input(flt: Any, x: np.ndarray, task_velocity: np.ndarray) -> np.ndarray:
    """``(Q + reg)^-1 phi^T W (zdot - J f)`` in the normalization of the filter ``flt`` (a
    :class:`~mjcbf.SafetyFilter`): see :meth:`~mjcbf.SafetyFilter.task_space_input`."""
    zdot = np.asarray(task_velocity, dtype=float)
    if zdot.shape != (flt.system.n_task,):
        raise ModelError(
            f"task_velocity must be ({flt.system.n_task},) [task units/s], got {zdot.shape}"
        )
    sys = flt.system
    phi = sys.compute_phi(x)
    if not sys.driftless:
        zdot = zdot - sys.task_jacobian(x) @ sys.drift(x)
    rhs = phi.T @ (zdot if flt._unit_weight else flt.weight @ zdot)
    Q = flt.compute_cost_matrix(x)
    q_scale = Q.trace() / flt._m
    if q_scale > 0:
        Q /= q_scale
        rhs /= q_scale
    Q += flt._reg_eye
    return np.linalg.solve(Q, rhs)


def nominal_input(
    flt: Any, x: np.ndarray, v: np.ndarray | None, task_velocity: np.ndarray | None
) -> np.ndarray:
    """v from the arguments of :meth:`~mjcbf.SafetyFilter.filter` where it is not simply
    given: the task-space input of ``task_velocity``."""
    if task_velocity is None:
        raise ModelError("filter() needs the nominal input v or task_velocity")
    if v is not None:
        raise ModelError("give the nominal input v or task_velocity, not both")
    return task_space_input(flt, x, task_velocity)


def within(lower: list[float], v: np.ndarray, upper: list[float]) -> bool:
    """lower <= v <= upper (False for NaN), in plain floats: cheaper than four array ops."""
    return all(lo <= a <= hi for lo, a, hi in zip(lower, v.tolist(), upper, strict=True))
