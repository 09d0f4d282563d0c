"""The safety filter's arguments checked and shaped: matrices given by their diagonal, vectors
given as one number, the solver given by name, factory or instance, and the default Gamma."""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.exceptions import ConcurrentUseError, ModelError, NoSolutionFound, QpError
from mjcbf.qp import QpSolver, SolverFactory
from mjcbf.qp.registry import solver_factory
from mjcbf.systems.arguments import MAX_REGULARIZATION, checked_number
from mjcbf.systems.base import ControlAffineSystem

if TYPE_CHECKING:
    from mjcbf.filter.result import FilterResult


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


def _checked_numbers(
    class_k: object, regularization: float, slack_penalty: float | None, active_tolerance: float
) -> tuple[float, float | None, float]:
    """The filter's scalar arguments under the scenario loader's rules (ModelError otherwise):
    regularization in [0, MAX_REGULARIZATION], slack_penalty None or > 0, tolerance >= 0; and
    class_k None or callable."""
    if class_k is not None and not callable(class_k):
        raise ModelError(f"class_k must be a class-K function, got {type(class_k).__name__}")
    return (
        checked_number("regularization", regularization, min=0, max=MAX_REGULARIZATION),
        None
        if slack_penalty is None
        else checked_number("slack_penalty", slack_penalty, min=0, strict_min=True),
        checked_number("active_tolerance", active_tolerance, min=0),
    )


def _checked_array(name: str, value: object, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (a new array); ModelError naming
    ``name`` otherwise (the slow path of SafetyFilter.filter's checks)."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{name} ({what}) must be numbers, got {type(value).__name__}") from None
    if a.shape != shape:
        raise ModelError(f"{name} ({what}) must have shape {shape}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ModelError(f"{name} ({what}) must be finite, got {a.tolist()}")
    return a


#: the message of a call while another thread's call of the same filter runs
BUSY = (
    "SafetyFilter.filter() called from a second thread while another call runs; a filter and "
    "its system serve one thread at a time (make one per thread)"
)


def one_caller() -> tuple[Callable[[bool], bool], Callable[[], None]]:
    """(acquire, release) of a new lock, bound once: ``acquire(False)`` is the filter's cheap
    non-blocking test that no other thread is inside it (~0.1 us)."""
    lock = threading.Lock()
    return lock.acquire, lock.release


def checked_filter(step: Callable[..., FilterResult]) -> Callable[..., FilterResult]:
    """``SafetyFilter.filter``: ``step`` behind a non-blocking test that no other thread is in
    the filter (:class:`~mjcbf.exceptions.ConcurrentUseError` otherwise) and a test of x's and
    v's exact type and shape (~0.1 us); an odd argument takes the exact path (converted, or a
    ModelError naming it). Finiteness costs nothing on the way: a non-finite x or v fails the
    step (an SVD's LinAlgError, or non-finite rows refused: NoSolutionFound), and a non-finite
    x is then reported as a ModelError naming it (a non-finite v keeps NoSolutionFound's
    status ``non_finite_input_or_barrier_row``); an entry no row or cost reads cannot change
    the answer."""

    @functools.wraps(step)
    def filter(self, x, v=None, *, task_velocity=None):
        if not self._acquire(False):
            raise ConcurrentUseError(BUSY)
        try:
            if type(x) is not np.ndarray or x.shape != self._x_shape:
                x = _checked_array("x", x, self._x_shape, "the state")
            if v is not None and (type(v) is not np.ndarray or v.shape != self._v_shape):
                v = _checked_array("v", v, self._v_shape, "the nominal")
            try:
                return step(self, x, v, task_velocity=task_velocity)
            except NoSolutionFound:  # non-finite rows: a non-finite state is named as such
                _checked_array("x", x, self._x_shape, "the state")
                raise
            except (ArithmeticError, ValueError):  # e.g. an SVD's LinAlgError
                _checked_array("x", x, self._x_shape, "the state")
                if v is not None:
                    _checked_array("v", v, self._v_shape, "the nominal")
                raise
        finally:
            self._release()

    return filter
