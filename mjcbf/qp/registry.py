"""One registry of QP backends, by name: each backend module registers its factory."""

from __future__ import annotations

from mjcbf.exceptions import QpError, RegistryError
from mjcbf.qp.base import QpSolver, SolverFactory

#: The prefix of the names that select a backend of the qpsolvers library (not registered one
#: by one: every backend qpsolvers finds installed is available).
QPSOLVERS_PREFIX = "qpsolvers:"
#: The backend a filter uses unless told otherwise (listed first by :func:`solver_names`)
DEFAULT_SOLVER = "proxsuite"

_FACTORIES: dict[str, SolverFactory] = {}


def register_solver(name: str, factory: SolverFactory, *, replace: bool = False) -> None:
    """Make a QP backend available by name (``filter.solver`` in scenarios, ``solver=`` of
    :class:`~mjcbf.filter.SafetyFilter`, :func:`make_solver`).

    Args:
        name: The backend's name: a non-empty string, not starting with ``"qpsolvers:"``
            (those names select the qpsolvers library's backends).
        factory: A callable ``(n, n_rows, box) -> QpSolver`` that makes a solver for problems of
            ``n`` variables, ``n_rows`` inequality rows and (``box``) bounds on the variables;
            a :class:`~mjcbf.qp.QpSolver` subclass is one.
        replace: Whether an existing registration of ``name`` may be replaced. Default False.

    Raises:
        RegistryError: ``name`` is empty, reserved or already registered (without
            ``replace``), or ``factory`` is not callable.
    """
    if not isinstance(name, str) or not name or name.startswith(QPSOLVERS_PREFIX):
        raise RegistryError(
            f"a QP backend's name must be a non-empty string not starting with "
            f"'{QPSOLVERS_PREFIX}', got {name!r}"
        )
    if not callable(factory):
        raise RegistryError(f"QP backend '{name}': the factory must be callable")
    if name in _FACTORIES and not replace:
        raise RegistryError(f"QP backend '{name}' is already registered")
    _FACTORIES[name] = factory


def solver_names() -> list[str]:
    """The names :func:`make_solver` accepts.

    Returns:
        The registered names, the default ``"proxsuite"`` first, the others in registration
        order, then
        ``"qpsolvers:<backend>"`` for every qpsolvers backend installed, sorted.
    """
    import qpsolvers

    qps = [f"{QPSOLVERS_PREFIX}{s}" for s in sorted(qpsolvers.available_solvers)]
    return sorted(_FACTORIES, key=lambda name: name != DEFAULT_SOLVER) + qps


def solver_factory(name: str) -> SolverFactory:
    """The factory registered under ``name`` (or the qpsolvers backend it names).

    Args:
        name: A name from :func:`solver_names`.

    Returns:
        A callable ``(n, n_rows, box) -> QpSolver``.

    Raises:
        QpError: ``name`` is not registered.
    """
    factory = _FACTORIES.get(name)
    if factory is not None:
        return factory
    if isinstance(name, str) and name.startswith(QPSOLVERS_PREFIX):
        from mjcbf.qp.qpsolvers_backend import QpsolversSolver

        backend = name[len(QPSOLVERS_PREFIX) :]
        return lambda n, n_rows, box: QpsolversSolver(n, n_rows, box, backend)
    raise QpError(f"unknown solver '{name}'; allowed: {solver_names()}")


def make_solver(name: str, n: int, n_rows: int, box: bool) -> QpSolver:
    """A new solver of the backend ``name`` for problems of one size.

    Args:
        name: ``"proxsuite"`` (ProxSuite's dense QP, reused and warm-started), ``"daqp"``
            (DAQP called natively), ``"qpsolvers:<backend>"`` (a backend of the qpsolvers
            library, with the settings of ``BACKEND_SETTINGS``) or a name given to
            :func:`register_solver`.
        n: Number of variables.
        n_rows: Number of inequality rows ``C x >= l`` (0: bounds only).
        box: Whether the problems have bounds ``lb <= x <= ub``.

    Returns:
        The solver, set up for that size.

    Raises:
        QpError: ``name`` is unknown, the backend is not installed, or the factory did not
            return a :class:`~mjcbf.qp.QpSolver`.
    """
    return checked_solver(solver_factory(name)(n, n_rows, box), n, n_rows, box, name)


def checked_solver(solver: object, n: int, n_rows: int, box: bool, source: str) -> QpSolver:
    """``solver`` itself, once it is a :class:`~mjcbf.qp.QpSolver` of the size asked for.

    Args:
        solver: What a factory returned, or what a caller passed.
        n: Number of variables it must take.
        n_rows: Number of inequality rows it must take.
        box: Whether it must take bounds on the variables.
        source: Where it came from, for the message.

    Returns:
        ``solver``.

    Raises:
        QpError: ``solver`` is not a :class:`~mjcbf.qp.QpSolver`, or it is sized for another
            problem.
    """
    if not isinstance(solver, QpSolver):
        raise QpError(f"solver {source}: expected a mjcbf.QpSolver, got {type(solver).__name__}")
    got = (solver.n, solver.n_rows, bool(solver.box))
    if got != (n, n_rows, bool(box)):
        raise QpError(
            f"solver {source}: sized for (n={got[0]}, n_rows={got[1]}, box={got[2]}) but the "
            f"problem is (n={n}, n_rows={n_rows}, box={bool(box)}); pass a factory "
            f"(n, n_rows, box) -> QpSolver (a QpSolver subclass is one) to have it sized"
        )
    return solver
