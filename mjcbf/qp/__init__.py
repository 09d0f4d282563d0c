"""QP backends behind one interface, chosen by name (``filter.solver``).

``proxsuite`` (default): ProxSuite's dense QP, one object per filter, initialized once, then
updated and warm-started each step. ``daqp``: DAQP called natively (a dual active-set method,
exact on its final working set; the filter's first answer by default, see
``mjcbf.filter.active_set``). ``qpsolvers:<backend>``: any backend of the qpsolvers library,
with the tight settings of ``BACKEND_SETTINGS``. One module per backend.
"""

from __future__ import annotations

from mjcbf.exceptions import QpError
from mjcbf.qp.base import INF, QpSolution, QpSolver
from mjcbf.qp.daqp_backend import DaqpSolver
from mjcbf.qp.proxsuite_backend import ProxsuiteSolver
from mjcbf.qp.qpsolvers_backend import BACKEND_SETTINGS, QpsolversSolver


def solver_names() -> list[str]:
    """Names accepted by make_solver."""
    import qpsolvers

    return ["proxsuite", "daqp"] + [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]


def make_solver(name: str, n: int, n_rows: int, box: bool) -> QpSolver:
    """'proxsuite' (default, reused dense QP), 'daqp' (native) or 'qpsolvers:<backend>', for
    problems of ``n`` variables, ``n_rows`` inequality rows and (``box``) bounds on the
    variables."""
    if name == "proxsuite":
        return ProxsuiteSolver(n, n_rows, box)
    if name == "daqp":
        return DaqpSolver(n, n_rows, box)
    if name.startswith("qpsolvers:"):
        return QpsolversSolver(n, n_rows, box, name.split(":", 1)[1])
    raise QpError(f"unknown solver '{name}'; allowed: {solver_names()}")


__all__ = [
    "BACKEND_SETTINGS",
    "INF",
    "DaqpSolver",
    "ProxsuiteSolver",
    "QpError",
    "QpSolution",
    "QpSolver",
    "QpsolversSolver",
    "make_solver",
    "solver_names",
]
