"""The CBF-QP safety filter against an independent solver and the KKT conditions; failure
handling (no solution, slack); solver selection; class-K functions."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from scipy.optimize import nnls
from stubs import StubSystem  # noqa: E402 - shared with test_properties

from mjcbf.barriers import Barrier, BarrierValues
from mjcbf.barriers.class_k import CLASS_K_TYPES, LinearClassK, OddQuadraticClassK
from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import SafetyFilter
from mjcbf.qp import QpError, make_solver, solver_names

ROW_TOL = 1e-7  # rows, relative to their gradient norm
U_TOL = 1e-6


class StubBarrier(Barrier):
    """Settable rows h (k,) and dh/dx (k, n)."""

    def __init__(self, k: int, n: int) -> None:
        self.n_rows = k
        self.labels = [f"row{i}" for i in range(k)]
        self.h = np.ones(k)
        self.grad = np.zeros((k, n))

    def evaluate(self, system, x):
        return BarrierValues(self.h.copy(), self.grad.copy())


def _random_phi(rng, d: int, m: int) -> np.ndarray:
    """phi with singular values in [0.3, 2] (conditioning of a robot away from singularity)."""
    r = min(d, m)
    U, _ = np.linalg.qr(rng.normal(size=(d, d)))
    V, _ = np.linalg.qr(rng.normal(size=(m, m)))
    S = np.zeros((d, m))
    S[range(r), range(r)] = rng.uniform(0.3, 2.0, r)
    return U @ S @ V.T


def _reference_solve(Q, v, A, b, lb, ub):
    """min (u - v)^T Q (u - v) s.t. A u >= b, lb <= u <= ub, by quadprog (exact active set)."""
    u = qpsolvers.solve_qp(2 * Q, -2 * Q @ v, -A, -b, lb=lb, ub=ub, solver="quadprog")
    assert u is not None
    return u


def _kkt_residual(Q, v, u, A, b, lb, ub) -> float:
    """Stationarity residual with non-negative multipliers on the active constraints."""
    normals = []
    scale = np.linalg.norm(A, axis=1)
    for i in range(len(b)):
        if A[i] @ u - b[i] <= 1e-6 * scale[i]:
            normals.append(A[i])
    m = len(u)
    if lb is not None:
        for j in range(m):
            if u[j] - lb[j] <= 1e-7:
                normals.append(np.eye(m)[j])
            if ub[j] - u[j] <= 1e-7:
                normals.append(-np.eye(m)[j])
    grad = 2 * Q @ (u - v)
    if not normals:
        return float(np.linalg.norm(grad))
    _, residual = nnls(np.array(normals).T, grad)
    return float(residual)


CASES = [
    # (d, m, k, bounds, class_k, slack)
    (2, 2, 1, False, "linear", None),
    (2, 2, 2, True, "linear", None),
    (3, 3, 2, False, "odd_quadratic", None),
    (3, 3, 4, True, "linear", None),
    (4, 3, 3, True, "odd_quadratic", None),
    (2, 4, 3, True, "linear", None),  # over-actuated: Q = phi^T phi + Gamma
]


@pytest.mark.parametrize(("d", "m", "k", "bounds", "class_k", "slack"), CASES)
def test_filter_matches_exact_solver_and_kkt(d, m, k, bounds, class_k, slack) -> None:
    rng = np.random.default_rng(100 * d + 10 * m + k)
    system = StubSystem(d, m)
    barrier = StubBarrier(k, m)
    alpha = CLASS_K_TYPES[class_k](rng.uniform(0.5, 3.0))
    gamma_reg = np.diag(rng.uniform(0.05, 0.5, m)) if d < m else None
    weight = np.diag(rng.uniform(0.5, 2.0, d))
    lb = -rng.uniform(0.5, 2.0, m) if bounds else None
    ub = rng.uniform(0.5, 2.0, m) if bounds else None
    flt = SafetyFilter(
        system,
        [barrier],
        class_k=alpha,
        weight=weight,
        gamma_reg=gamma_reg,
        input_lower=lb,
        input_upper=ub,
        slack_penalty=slack,
    )
    x = np.zeros(m)
    n_solved = n_inactive = 0
    for _ in range(150):
        system.phi = _random_phi(rng, d, m)
        A = rng.normal(size=(k, m))
        # Rows hold strictly at a point u0 inside the bounds: the QP is feasible.
        u0 = rng.uniform(0.5 * lb, 0.5 * ub) if bounds else rng.normal(size=m)
        target = A @ u0 - rng.uniform(0.05, 1.0, k)  # = -alpha(h) < A u0
        h = -np.sign(target) * np.sqrt(np.abs(target) / alpha.gamma)
        if class_k == "linear":
            h = -target / alpha.gamma
        barrier.h, barrier.grad = h, A
        b = -alpha(h)
        np.testing.assert_allclose(b, target, atol=1e-12)
        v = rng.normal(scale=2.0, size=m)

        res = flt.filter(x, v)
        Q = system.phi.T @ weight @ system.phi + (0 if gamma_reg is None else gamma_reg)
        np.testing.assert_allclose(flt.compute_cost_matrix(x), Q, atol=1e-12)
        u_ref = _reference_solve(Q, v, A, b, lb, ub)
        assert res.u.shape == (m,)
        np.testing.assert_allclose(res.u, u_ref, rtol=0, atol=U_TOL)
        scale = np.linalg.norm(A, axis=1)
        assert np.all(A @ res.u - b >= -ROW_TOL * scale)
        assert res.max_violation <= ROW_TOL
        if bounds:
            assert np.all(res.u >= lb - 1e-9) and np.all(res.u <= ub + 1e-9)
        assert _kkt_residual(Q, v, res.u, A, b, lb, ub) <= 1e-6 * (1 + np.linalg.norm(v))
        np.testing.assert_array_equal(res.h, h)
        if res.status == "inactive":
            n_inactive += 1
            np.testing.assert_array_equal(res.u, v)
        else:
            assert res.status == "solved"  # by the solver, or exactly in closed form (one row)
            assert res.slack <= 1e-7
            n_solved += 1
            # Tight rows are flagged active; rows with margin are not.
            margin = (A @ res.u - b) / scale
            assert np.all(res.active[margin > 1e-5] == False)  # noqa: E712
            assert res.active.any() or bounds
    assert n_solved > 20  # the solver path is exercised ...
    assert n_inactive > 0 or k >= 3  # ... and, where it is likely, the shortcut too


def test_inactive_returns_v_exactly_without_calling_the_solver() -> None:
    system = StubSystem(2, 2)
    system.phi = np.array([[1.0, 0.3], [0.2, 0.8]])
    barrier = StubBarrier(2, 2)
    barrier.h = np.array([0.5, 2.0])
    barrier.grad = np.array([[1.0, 0.0], [0.3, -1.0]])
    flt = SafetyFilter(system, [barrier], input_lower=-np.ones(2), input_upper=np.ones(2))

    def boom(*args, **kwargs):
        raise AssertionError("the solver must not be called")

    flt.solver.solve = boom
    v = np.array([0.123456789, -0.3])
    res = flt.filter(np.zeros(2), v)
    assert res.status == "inactive" and not res.solver_called
    np.testing.assert_array_equal(res.u, v)
    assert res.u is not v  # a copy
    assert not res.active.any() and res.slack == 0.0 and res.max_violation == 0.0
    # Out of bounds (rows hold): the solver is needed.
    with pytest.raises(AssertionError, match="must not be called"):
        flt.filter(np.zeros(2), np.array([1.5, 0.0]))
    # A row violated: the solver is needed.
    with pytest.raises(AssertionError, match="must not be called"):
        flt.filter(np.zeros(2), np.array([-0.6, 0.0]))


def test_filter_is_well_posed_where_q_degenerates() -> None:
    """phi singular (Q only PSD): the regularization keeps the QP solvable."""
    system = StubSystem(2, 2)
    system.phi = np.array([[1.0, 0.0], [0.0, 0.0]])
    barrier = StubBarrier(1, 2)
    barrier.h = np.array([-0.1])
    barrier.grad = np.array([[0.0, 1.0]])
    flt = SafetyFilter(system, [barrier])
    res = flt.filter(np.zeros(2), np.array([0.7, -1.0]))
    assert res.status == "solved"
    assert res.u[1] >= 0.1 - 1e-7  # the row: u_1 >= -alpha(h) = 0.1
    assert res.u[0] == pytest.approx(0.7, abs=1e-6)  # the metric's direction is kept
    assert np.all(np.isfinite(res.u))


def _infeasible(bounds: bool):
    system = StubSystem(2, 2)
    barrier = StubBarrier(2, 2)
    if bounds:  # u_0 >= 2 but u_0 <= 1
        barrier.h = np.array([-2.0, 1.0])
        barrier.grad = np.array([[1.0, 0.0], [0.0, 1.0]])
    else:  # u_0 >= 1 and -u_0 >= 1
        barrier.h = np.array([-1.0, -1.0])
        barrier.grad = np.array([[1.0, 0.0], [-1.0, 0.0]])
    return system, barrier


@pytest.mark.parametrize("solver", ["proxsuite", "qpsolvers:daqp"])
@pytest.mark.parametrize("bounds", [False, True])
def test_infeasible_raises_no_solution_found(solver: str, bounds: bool) -> None:
    system, barrier = _infeasible(bounds)
    kw = {"input_lower": -np.ones(2), "input_upper": np.ones(2)} if bounds else {}
    flt = SafetyFilter(system, [barrier], solver=solver, **kw)
    with pytest.raises(NoSolutionFound) as info:
        flt.filter(np.zeros(2), np.zeros(2))
    exc = info.value
    assert not isinstance(exc, AssertionError)
    assert isinstance(exc, RuntimeError)
    assert not exc.solution.solved
    np.testing.assert_array_equal(exc.problem.h, barrier.h)
    assert "not solved" in str(exc)


def test_violated_row_without_input_gradient_fails_at_once() -> None:
    """h < 0 where dh/dx g = 0 (the arm's barrier at q2 = 0): no input helps, no solver call."""
    system = StubSystem(2, 2)
    system.phi = np.array([[1.0, 0.0], [0.0, 1e-3]])  # nearly singular Q, as at the singularity
    barrier = StubBarrier(2, 2)
    barrier.h = np.array([-0.05, 1.0])
    barrier.grad = np.array([[0.0, 0.0], [1.0, 0.0]])
    flt = SafetyFilter(system, [barrier])

    def boom(*args, **kwargs):
        raise AssertionError("the solver must not be called")

    flt.solver.solve = boom
    with pytest.raises(NoSolutionFound) as info:
        flt.filter(np.zeros(2), np.array([-2.0, 0.0]))
    assert info.value.solution.status == "row_without_input_gradient"
    # The same row satisfied (h >= 0) is harmless.
    barrier.h = np.array([0.05, 1.0])
    res = flt.filter(np.zeros(2), np.array([0.5, 0.0]))
    assert res.status == "inactive"
    # With a slack the row is relaxed instead.
    barrier.h = np.array([-0.05, 1.0])
    relaxed = SafetyFilter(system, [barrier], slack_penalty=1e3).filter(
        np.zeros(2), np.array([-2.0, 0.0])
    )
    assert relaxed.status == "relaxed" and relaxed.slack == pytest.approx(0.05, rel=1e-3)


def test_slack_relaxes_infeasible_rows_and_respects_bounds() -> None:
    system, barrier = _infeasible(bounds=True)
    lb, ub = -np.ones(2), np.ones(2)
    flt = SafetyFilter(system, [barrier], input_lower=lb, input_upper=ub, slack_penalty=1000.0)
    res = flt.filter(np.zeros(2), np.zeros(2))
    assert res.status == "relaxed" and res.solver_called
    # min u^T u + 1000 s + s^2 / 2  s.t.  u_0 + s >= 2, u_1 + s >= -1, |u| <= 1: u = (1, 0), s = 1.
    np.testing.assert_allclose(res.u, [1.0, 0.0], atol=1e-6)
    assert res.slack == pytest.approx(1.0, abs=1e-6)
    assert np.all(res.u >= lb - 1e-9) and np.all(res.u <= ub + 1e-9)
    assert res.max_violation == pytest.approx(1.0, abs=1e-6)
    # A feasible problem: the exact (L1) penalty leaves it unrelaxed, u_0 = 0.5 exactly.
    barrier.h = np.array([-0.5, 1.0])
    res = flt.filter(np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(res.u, [0.5, 0.0], atol=1e-7)
    assert res.slack < 1e-7 and res.status == "solved"
    # Both rows contradictory: the slack splits the difference.
    system2, barrier2 = _infeasible(bounds=False)
    flt2 = SafetyFilter(system2, [barrier2], slack_penalty=1000.0)
    res2 = flt2.filter(np.zeros(2), np.zeros(2))
    assert res2.status == "relaxed" and res2.slack == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(res2.u, [0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize(
    "backend",
    [
        "qpsolvers:daqp",
        "qpsolvers:quadprog",
        "qpsolvers:proxqp",
        "qpsolvers:osqp",
        "qpsolvers:clarabel",
    ],
)
def test_qpsolvers_backend_agrees_with_default(backend: str) -> None:
    # The backend alone (no active-set guess in front), with mjcbf's settings for it.
    rng = np.random.default_rng(42)
    d = m = 3
    k = 2
    systems = [StubSystem(d, m), StubSystem(d, m)]
    barriers = [StubBarrier(k, m), StubBarrier(k, m)]
    lb, ub = -np.full(m, 1.5), np.full(m, 1.5)
    default = SafetyFilter(systems[0], [barriers[0]], input_lower=lb, input_upper=ub)
    other = SafetyFilter(
        systems[1],
        [barriers[1]],
        input_lower=lb,
        input_upper=ub,
        solver=backend,
        active_set_guess=False,
    )
    assert default.solver.name == "proxsuite" and other.solver.name == backend
    n_solved = 0
    for _ in range(100):
        phi = _random_phi(rng, d, m)
        A = rng.normal(size=(k, m))
        h = rng.uniform(0.0, 1.0, k)  # u = 0 is feasible
        v = rng.normal(scale=2.0, size=m)
        for s, b in zip(systems, barriers, strict=True):
            s.phi, b.h, b.grad = phi, h, A
        r0 = default.filter(np.zeros(m), v)
        r1 = other.filter(np.zeros(m), v)
        assert r0.status == r1.status
        np.testing.assert_allclose(r1.u, r0.u, rtol=0, atol=U_TOL)
        n_solved += r0.status == "solved"
    assert n_solved > 20


def test_proxsuite_warm_start_never_declares_feasible_box_problems_infeasible() -> None:
    """Regression: with ProxSuite's default infeasibility tolerance (1e-4) about 3 % of these
    feasible, warm-started box-constrained problems came back PRIMAL_INFEASIBLE."""
    rng = np.random.default_rng(0)
    m, k = 3, 2
    solver = make_solver("proxsuite", m, k, box=True)
    lb, ub = -np.full(m, 1.5), np.full(m, 1.5)
    for _ in range(300):
        phi = _random_phi(rng, m, m)
        Q = phi.T @ phi
        Q /= np.trace(Q) / m
        v = rng.normal(scale=2.0, size=m)
        A = rng.normal(size=(k, m))
        C = A / np.linalg.norm(A, axis=1)[:, None]
        low = -rng.uniform(0.0, 1.0, k)  # u = 0 is feasible
        sol = solver.solve(Q, -Q @ v, C, low, lb, ub)
        assert sol.solved, sol.status
        exact = qpsolvers.solve_qp(Q, -Q @ v, -C, -low, lb=lb, ub=ub, solver="quadprog")
        np.testing.assert_allclose(sol.x, exact, rtol=0, atol=U_TOL)


def test_unknown_solver_names() -> None:
    names = solver_names()
    assert names[0] == "proxsuite"
    assert "qpsolvers:daqp" in names and "qpsolvers:quadprog" in names
    with pytest.raises(QpError) as info:
        SafetyFilter(StubSystem(2, 2), [StubBarrier(1, 2)], solver="gurobi-ish")
    message = str(info.value)
    assert "gurobi-ish" in message
    for name in names:
        assert name in message
    with pytest.raises(QpError, match="daqp"):
        make_solver("qpsolvers:no_such_backend", 2, 1, False)


def test_over_actuated_filter_gets_a_default_gamma() -> None:
    """d < m: Q = phi^T W phi alone is singular; Gamma defaults to 1e-3 of the mean gain."""
    system = StubSystem(2, 3)
    system.phi = np.array([[1.0, 0.0, 2.0], [0.0, 3.0, 0.0]])
    flt = SafetyFilter(system, [StubBarrier(1, 3)])
    np.testing.assert_allclose(flt.gamma_reg, 1e-3 * (1 + 4 + 9) / 3 * np.eye(3))
    assert np.linalg.eigvalsh(flt.compute_cost_matrix(np.zeros(3))).min() > 0
    given = SafetyFilter(system, [StubBarrier(1, 3)], gamma_reg=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(given.gamma_reg, np.diag([0.1, 0.2, 0.3]))


def test_filter_describe() -> None:
    flt = SafetyFilter(
        StubSystem(2, 2), [StubBarrier(2, 2)], class_k=OddQuadraticClassK(2.0), slack_penalty=5.0
    )
    info = flt.describe()
    assert info["barriers"] == ["row0", "row1"]
    assert info["class_k"] == "odd_quadratic(gamma=2)"
    assert info["solver"]["name"] == "proxsuite" and info["solver"]["eps_abs"] == 1e-9
    assert info["slack_penalty"] == 5.0 and info["input_bounds"] is False


# --- class-K functions ------------------------------------------------------------------------
def test_odd_quadratic_is_odd_and_the_papers_on_the_safe_set() -> None:
    h = np.linspace(-3, 3, 601)
    for gamma in (0.5, 1.0, 4.0):
        alpha = OddQuadraticClassK(gamma)
        np.testing.assert_allclose(alpha(-h), -alpha(h), rtol=0, atol=0)
        safe = h >= 0
        np.testing.assert_allclose(alpha(h[safe]), gamma * h[safe] ** 2, rtol=1e-15)
        assert np.all(alpha(h[~safe]) < 0)  # pushes back outside the safe set
        assert np.all(np.diff(alpha(h)) > 0)  # strictly increasing: extended class K
        assert alpha(0.0) == 0.0
        assert alpha(-2.0) == pytest.approx(-4.0 * gamma)


def test_linear_class_k() -> None:
    alpha = LinearClassK(2.5)
    h = np.linspace(-3, 3, 61)
    np.testing.assert_allclose(alpha(h), 2.5 * h)
    assert alpha.describe() == "linear(gamma=2.5)"
    assert set(CLASS_K_TYPES) == {"linear", "odd_quadratic"}
