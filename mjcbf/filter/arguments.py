"""The safety filter's arguments checked and shaped: matrices given by their diagonal, vectors
given as one number, the solver given by name, factory or instance, and the default Gamma."""

from __future__ import annotations

import numpy as np

from mjcbf.exceptions import ModelError, QpError
from mjcbf.qp import QpSolver, SolverFactory
from mjcbf.qp.registry import solver_factory
from mjcbf.systems.base import ControlAffineSystem


def _solver_source(solver: object) -> tuple[SolverFactory, QpSolver | None]:
    """(a factory for solvers of any size, the given solver instance or None) from the
    ``solver`` argument: a registered name, a factory, or a QpSolver instance."""
    if isinstance(solver, str):
        return solver_factory(solver), None
    if isinstance(solver, QpSolver):
        return solver.like, solver
    if callable(solver):
        return solver, None
    raise QpError(
        "solver must be a name (see mjcbf.qp.solver_names()), a factory (n, n_rows, box) -> "
        f"QpSolver or a QpSolver, got {type(solver).__name__}"
    )


def _matrix_arg(name: str, value: np.ndarray | None, size: int, unit: str) -> np.ndarray:
    """A (size, size) matrix argument given as its diagonal (size,), the matrix, or None (I)."""
    if value is None:
        return np.eye(size)
    a = np.asarray(value, dtype=float)
    if a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.isfinite(a).all():
        raise ModelError(
            f"{name} must be ({size},) (a diagonal) or ({size}, {size}) finite numbers, got shape "
            f"{np.shape(value)}"
        )
    return a


def _vector_arg(
    name: str, value: np.ndarray | float | None, size: int, absent: float
) -> np.ndarray:
    """A (size,) argument: None (``absent`` everywhere), one number, or (size,) numbers."""
    if value is None:
        return np.full(size, absent)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,) or np.isnan(a).any():
        raise ModelError(
            f"{name} must be one number or ({size},) numbers, got shape {np.shape(value)}"
        )
    return a.copy()


#: Gamma = ``GAMMA_REG_FRACTION |phi(x0)|_F^2 / m I`` when d < m and none is given
GAMMA_REG_FRACTION = 1e-3


def default_gamma_reg(system: ControlAffineSystem, weight: np.ndarray | None = None) -> np.ndarray:
    """Gamma for a redundant system (d < m), where ``Q = phi^T W phi`` alone is singular.

    It is 1e-3 of the mean input gain at the current state, ``1e-3 trace(phi^T W phi) / m I``,
    and picks the least-effort input among the equally good ones.

    Args:
        system: The system, at its current state.
        weight: W (d, d). Default None: the identity.

    Returns:
        Gamma (m, m) [task units^2 per input unit^2].
    """
    phi = system.compute_phi(system.state())
    W = np.eye(phi.shape[0]) if weight is None else weight
    gain = float(np.trace(phi.T @ W @ phi)) / phi.shape[1]
    return GAMMA_REG_FRACTION * max(gain, 1e-12) * np.eye(phi.shape[1])
