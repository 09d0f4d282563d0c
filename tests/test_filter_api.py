"""The filter's API edges: no barriers (bounds alone, or nothing), QP backends given as objects
or factories and the open registry, and the planar arm's plain-float closed form against the
general path."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from stubs import StubSystem

import mjcbf.qp.registry as registry
from mjcbf.barriers import Barrier, BarrierValues
from mjcbf.exceptions import NoSolutionFound, QpError, RegistryError
from mjcbf.filter import FilterStatus, SafetyFilter
from mjcbf.qp import (
    DaqpSolver,
    ProxsuiteSolver,
    QpSolution,
    QpSolver,
    make_solver,
    register_solver,
    solver_names,
)


class RowsBarrier(Barrier):
    """Settable rows h (k,) and dh/dx (k, n)."""

    def __init__(self, h, grad) -> None:
        self.h, self.grad = np.asarray(h, float), np.asarray(grad, float)
        self.n_rows = len(self.h)
        self.labels = [f"row{i}" for i in range(self.n_rows)]

    def evaluate(self, system, x):
        return BarrierValues(self.h.copy(), self.grad.copy())


def _no_solver(flt: SafetyFilter) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("the solver must not be called")

    flt.solver.solve = boom


def _box_qp(Q, v, lb, ub):
    return qpsolvers.solve_qp(Q, -Q @ v, lb=lb, ub=ub, solver="quadprog")


# --- no barriers ----------------------------------------------------------------------------
def test_no_barriers_no_bounds_gives_v() -> None:
    flt = SafetyFilter(StubSystem(3, 3), [])
    _no_solver(flt)
    v = np.array([0.3, -7.0, 2.5])
    res = flt.filter(np.zeros(3), v)
    assert res.status == FilterStatus.INACTIVE and not res.solver_called
    np.testing.assert_array_equal(res.u, v)
    assert res.h.shape == (0,) and res.active.shape == (0,)
    assert flt.n_rows == 0 and flt.labels == []
    problem = flt.build_problem(np.zeros(3), v)
    assert problem.C.shape == (0, 3) and problem.l.shape == (0,)


def test_no_barriers_diagonal_cost_clips_exactly() -> None:
    system = StubSystem(2, 2)
    system.phi = np.diag([2.0, 0.5])  # Q diagonal: the box-QP is separable
    flt = SafetyFilter(system, [], velocity_limit=0.1)
    _no_solver(flt)
    res = flt.filter(np.zeros(2), np.array([0.5, -0.05]))
    assert res.status == "solved" and not res.solver_called
    np.testing.assert_array_equal(res.u, [0.1, -0.05])
    inside = flt.filter(np.zeros(2), np.array([0.05, -0.05]))
    assert inside.status == "inactive"


@pytest.mark.parametrize("solver", ["proxsuite", "daqp", "qpsolvers:quadprog"])
@pytest.mark.parametrize("slack", [None, 1e3])
def test_no_barriers_coupled_cost_solves_the_box_qp(solver, slack) -> None:
    """A non-diagonal Q(x): the box-constrained optimum is not the clipped nominal."""
    rng = np.random.default_rng(3)
    system = StubSystem(3, 3)
    lb, ub = -np.array([0.1, 0.2, 0.1]), np.array([0.1, 0.2, 0.3])
    flt = SafetyFilter(
        system, [], input_lower=lb, input_upper=ub, solver=solver, slack_penalty=slack
    )
    differs = 0
    for _ in range(30):
        system.phi = rng.normal(size=(3, 3))
        v = rng.normal(scale=0.5, size=3)
        res = flt.filter(np.zeros(3), v)
        Q = system.phi.T @ system.phi
        ref = _box_qp(Q, v, lb, ub)
        np.testing.assert_allclose(res.u, ref, rtol=0, atol=1e-6)
        assert np.all(res.u >= lb) and np.all(res.u <= ub)
        assert res.status in ("solved", "inactive") and res.slack == 0.0
        differs += np.abs(np.clip(v, lb, ub) - ref).max() > 1e-3
    assert differs > 10


def test_no_barriers_redundant_arm_gets_its_box_qp_optimum() -> None:
    """The issue's check on a redundant system (d < m, Q = phi^T phi + Gamma)."""
    rng = np.random.default_rng(5)
    system = StubSystem(3, 6)
    system.phi = rng.normal(size=(3, 6))
    flt = SafetyFilter(system, [], velocity_limit=0.1)
    Q = flt.compute_cost_matrix(np.zeros(6))
    v = rng.normal(scale=0.3, size=6)
    res = flt.filter(np.zeros(6), v)
    ref = _box_qp(Q, v, -0.1 * np.ones(6), 0.1 * np.ones(6))
    np.testing.assert_allclose(res.u, ref, rtol=0, atol=1e-6)
    clipped = np.clip(v, -0.1, 0.1)
    assert (res.u - v) @ Q @ (res.u - v) < (clipped - v) @ Q @ (clipped - v)


# --- solvers as objects, the registry ---------------------------------------------------------
class CountingSolver(QpSolver):
    """Delegates to DAQP and counts its calls."""

    name = "counting"

    def __init__(self, n: int, n_rows: int, box: bool) -> None:
        super().__init__(n, n_rows, box)
        self.inner = DaqpSolver(n, n_rows, box)
        self.calls = 0

    def solve(self, H, g, C, l, lb=None, ub=None) -> QpSolution:
        self.calls += 1
        return self.inner.solve(H, g, C, l, lb, ub)


def _two_row_filter(**kwargs) -> tuple[SafetyFilter, np.ndarray]:
    system = StubSystem(2, 2)
    system.phi = np.array([[1.0, 0.4], [0.1, 0.9]])
    barrier = RowsBarrier([-0.5, 1.0], [[1.0, 0.0], [0.3, 1.0]])
    return SafetyFilter(system, [barrier], active_set_guess=False, **kwargs), np.zeros(2)


@pytest.mark.parametrize("how", ["instance", "class", "factory", "name"])
def test_solver_given_as_object_factory_or_name(how, monkeypatch) -> None:
    monkeypatch.setattr(registry, "_FACTORIES", dict(registry._FACTORIES))
    made: list[CountingSolver] = []

    def factory(n, n_rows, box):
        made.append(CountingSolver(n, n_rows, box))
        return made[-1]

    register_solver("counting", factory)
    solver = {
        "instance": CountingSolver(2, 2, False),
        "class": CountingSolver,
        "factory": factory,
        "name": "counting",
    }[how]
    flt, x = _two_row_filter(solver=solver)
    reference, _ = _two_row_filter()
    res = flt.filter(x, np.zeros(2))
    assert res.status == "solved" and res.solver_called
    np.testing.assert_allclose(res.u, reference.filter(x, np.zeros(2)).u, atol=1e-8)
    assert flt.solver.calls == 1 and flt.solver_name in ("counting", solver)
    assert flt.describe()["solver"]["name"] == "counting"
    if how == "instance":
        assert flt.solver is solver


def test_solver_sizes_are_checked() -> None:
    with pytest.raises(QpError, match="sized for"):
        _two_row_filter(solver=CountingSolver(3, 2, False))
    with pytest.raises(QpError, match="sized for"):  # the slack adds a variable and the box
        _two_row_filter(solver=CountingSolver(2, 2, False), slack_penalty=10.0)
    with pytest.raises(QpError, match="expected a mjcbf.QpSolver"):
        _two_row_filter(solver=lambda n, k, box: object())
    with pytest.raises(QpError, match="solver must be"):
        _two_row_filter(solver=3.0)


def test_the_fallback_gets_a_solver_of_the_same_kind() -> None:
    solver = ProxsuiteSolver(3, 2, True, eps_abs=1e-10)
    other = solver.like(2, 2, False)
    assert type(other) is ProxsuiteSolver and other.eps_abs == 1e-10
    assert (other.n, other.n_rows, other.box) == (2, 2, False)
    assert make_solver("qpsolvers:quadprog", 2, 1, False).like(3, 0, True).name == (
        "qpsolvers:quadprog"
    )


def test_registry_is_open_and_guarded(monkeypatch) -> None:
    monkeypatch.setattr(registry, "_FACTORIES", dict(registry._FACTORIES))
    register_solver("mine", CountingSolver)
    names = solver_names()
    assert names[0] == "proxsuite" and "mine" in names and "daqp" in names
    assert isinstance(make_solver("mine", 2, 1, False), CountingSolver)
    with pytest.raises(RegistryError, match="already registered"):
        register_solver("mine", CountingSolver)
    register_solver("mine", DaqpSolver, replace=True)
    assert isinstance(make_solver("mine", 2, 1, False), DaqpSolver)
    for bad in ("", "qpsolvers:mine"):
        with pytest.raises(RegistryError):
            register_solver(bad, CountingSolver)
    with pytest.raises(RegistryError, match="callable"):
        register_solver("x", 3)  # type: ignore[arg-type]
    with pytest.raises(QpError, match="unknown solver"):
        make_solver("nope", 2, 1, False)


# --- the planar arm's plain-float closed form ---------------------------------------------------
@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("weighted", [False, True])
def test_float_projection_matches_the_general_path(d, weighted) -> None:
    rng = np.random.default_rng(10 * d + weighted)
    system = StubSystem(d, 2)
    barrier = RowsBarrier([0.0], [[1.0, 0.0]])
    kw = {"weight": rng.uniform(0.5, 2.0, d)} if weighted else {}
    fast = SafetyFilter(system, [barrier], **kw)
    general = SafetyFilter(system, [barrier], single_row_closed_form=False, **kw)
    assert fast._shortcut == fast._shortcut_one_row_2
    _no_solver(fast)
    n_solved = 0
    for _ in range(50):
        system.phi = rng.normal(size=(d, 2))
        barrier.h = rng.uniform(-1.0, 1.0, 1)
        barrier.grad = rng.normal(size=(1, 2))
        v = rng.normal(size=2)
        r_fast, r_general = fast.filter(np.zeros(2), v), general.filter(np.zeros(2), v)
        assert r_fast.status == r_general.status
        np.testing.assert_allclose(r_fast.u, r_general.u, rtol=0, atol=1e-7)
        n_solved += r_fast.status == "solved"
    assert n_solved > 10
    # A row no input changes, violated: no closed form; the QP path refuses it.
    barrier.h, barrier.grad = np.array([-1.0]), np.zeros((1, 2))
    with pytest.raises(NoSolutionFound, match="row_without_input_gradient"):
        fast.filter(np.zeros(2), np.zeros(2))
