"""QP backends behind one interface and one registry, chosen by name (``filter.solver``).

``proxsuite`` (default): ProxSuite's dense QP, one object per filter, initialized once, then
updated and warm-started each step. ``daqp``: DAQP called natively (a dual active-set method,
exact on its final working set; the filter's first answer by default, see
``mjcbf.filter.active_set``). ``qpsolvers:<backend>``: any backend of the qpsolvers library,
with the tight settings of ``BACKEND_SETTINGS``. One module per backend; each registers its
factory with :func:`register_solver`, as a new backend does::

    class MySolver(mjcbf.QpSolver):
        name = "mine"

        def solve(self, H, g, C, l, lb=None, ub=None):
            ...

    mjcbf.qp.register_solver("mine", MySolver)  # then filter.solver: mine

A backend object can also be given to :class:`~mjcbf.filter.SafetyFilter` directly.
"""

from __future__ import annotations

from mjcbf.exceptions import QpError
from mjcbf.qp.base import INF, QpSolution, QpSolver, SolverFactory
from mjcbf.qp.daqp_backend import DaqpSolver
from mjcbf.qp.proxsuite_backend import ProxsuiteSolver
from mjcbf.qp.qpsolvers_backend import BACKEND_SETTINGS, QpsolversSolver
from mjcbf.qp.registry import make_solver, register_solver, solver_factory, solver_names

__all__ = [
    "BACKEND_SETTINGS",
    "INF",
    "DaqpSolver",
    "ProxsuiteSolver",
    "QpError",
    "QpSolution",
    "QpSolver",
    "QpsolversSolver",
    "SolverFactory",
    "make_solver",
    "register_solver",
    "solver_factory",
    "solver_names",
]
