"""The certified active-set guess: an answer is either the exact optimum or none at all."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog

from mjcbf.filter.active_set import (
    ActiveSetGuess,
    GuessThenSolve,
    minimize_one_row,
    project_onto_row,
)
from mjcbf.qp import INF, ProxsuiteSolver


def exact(H, g, C, l, lb=None, ub=None) -> np.ndarray:
    """quadprog (dual active set, exact up to rounding), bounds as rows, unused rows dropped."""
    rows = l > -INF
    A, b = [C[rows]], [l[rows]]
    if lb is not None:
        n = len(g)
        for sign, bound in ((1.0, lb), (-1.0, ub)):
            finite = np.abs(bound) < INF
            A.append(sign * np.eye(n)[finite])
            b.append(sign * bound[finite])
    return quadprog.solve_qp(H, -g, np.vstack(A).T, np.concatenate(b))[0]


FEASIBLE = np.array([0.5, -0.4, 0.3, -0.2, 0.1, 0.0])


def random_qp(rng, n: int, k: int, box: bool):
    """A strictly convex QP whose unconstrained minimizer violates some rows (as in the filter)."""
    M = rng.normal(size=(n, n))
    H = M @ M.T + 1e-3 * np.eye(n)
    H /= np.trace(H) / n
    v = rng.normal(size=n) * 2.0
    g = -H @ v
    C = rng.normal(size=(k, n))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    l = C @ v + rng.uniform(-0.5, 1.0, size=k)  # some rows violated at v, some not
    if box:
        l = np.minimum(l, C @ FEASIBLE[:n])  # a point inside the box meets every row
        lb, ub = -3.0 * np.ones(n), 3.0 * np.ones(n)
        return H, g, C, l, lb, ub
    return H, g, C, l, None, None


@pytest.mark.parametrize("box", [False, True])
def test_certified_answers_are_exact_and_fallback_answers_the_rest(box) -> None:
    rng = np.random.default_rng(7)
    certified = uncertified = 0
    for n, k in [(2, 1), (3, 2), (5, 4), (6, 3)]:
        guess = ActiveSetGuess(n, k)
        solver = GuessThenSolve(ProxsuiteSolver(n, k, box), first=None)  # the guess first
        base = random_qp(rng, n, k, box)
        for _ in range(60):
            # A slowly drifting sequence (like control steps), with an occasional jump.
            H, g, C, l, lb, ub = base
            step = 0.05 if rng.random() < 0.9 else 1.0
            C2 = C + step * rng.normal(size=C.shape)
            C2 /= np.linalg.norm(C2, axis=1, keepdims=True)
            l2 = l + step * rng.normal(size=k)
            if box:
                l2 = np.minimum(l2, C2 @ FEASIBLE[:n])
            qp = (H, g + step * rng.normal(size=n), C2, l2, lb, ub)
            base = qp
            ref = exact(*qp)
            x = guess.solve(*qp)
            if x is not None:
                assert np.abs(x - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max())
            sol = solver.solve(*qp)
            assert sol.solved and np.abs(sol.x - ref).max() <= 1e-6
        certified += solver.first_solves
        uncertified += solver.fallback_solves
    # Seeded by the fallback's answers, the guess answers most of a drifting sequence (else it
    # would only be overhead): 232 of 240 with bounds, 239 without, on this seed.
    assert certified > 10 * uncertified


@pytest.mark.parametrize("box", [False, True])
def test_daqp_first_answers_exactly(box) -> None:
    """The default first stage: native DAQP, exact on its final working set."""
    rng = np.random.default_rng(11)
    for n, k in [(2, 1), (3, 2), (5, 4), (6, 5)]:
        solver = GuessThenSolve(ProxsuiteSolver(n, k, box))
        assert solver.first is not None and solver.first.name == "daqp"
        for _ in range(40):
            qp = random_qp(rng, n, k, box)
            ref = exact(*qp)
            sol = solver.solve(*qp)
            assert sol.solved and np.abs(sol.x - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())
        assert solver.fallback_solves == 0 and solver.first_solves == 40


def test_a_wrong_remembered_active_set_is_never_certified() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        H, g, C, l, lb, ub = random_qp(rng, 4, 3, True)
        ref = exact(H, g, C, l, lb, ub)
        guess = ActiveSetGuess(4, 3, max_guesses=1)
        wrong = ref + rng.normal(size=4)  # a point whose tight set is unrelated
        guess.remember(wrong, C, l, lb, ub)
        x = guess.solve(H, g, C, l, lb, ub)
        assert x is None or np.abs(x - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max())


def test_dependent_rows_and_non_finite_data_give_no_answer_not_a_wrong_one() -> None:
    H = np.eye(3)
    g = -np.array([1.0, 1.0, 1.0])
    row = np.array([[-1.0, 0.0, 0.0]])
    C = np.vstack([row, row, row])  # the same row three times: a singular KKT guess
    l = np.array([-0.5, -0.5, -0.5])
    guess = ActiveSetGuess(3, 3)
    x = guess.solve(H, g, C, l)
    assert x is None or np.allclose(x, [0.5, 1.0, 1.0], atol=1e-12)
    assert ActiveSetGuess(3, 3).solve(H, g * np.nan, C, l) is None


def test_bounds_changing_between_calls_are_honoured() -> None:
    H, g = np.eye(2), -np.array([5.0, 5.0])
    C, l = np.array([[1.0, 0.0]]), np.array([-INF])
    guess = ActiveSetGuess(2, 1)
    x = guess.solve(H, g, C, l, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-12)
    x = guess.solve(H, g, C, l, np.array([-1.0, -1.0]), np.array([2.0, INF]))
    np.testing.assert_allclose(x, [2.0, 5.0], atol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_one_row_projection_matches_quadprog(n) -> None:
    rng = np.random.default_rng(n)
    for _ in range(100):
        H, g, C, l, _, _ = random_qp(rng, n, 1, False)
        ref = exact(H, g, C, l)
        x = minimize_one_row(H, g, C[0], float(l[0]))
        assert np.abs(x - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())
        v = np.linalg.solve(H, -g)
        u = project_onto_row(H, v, C[0], float(l[0]))
        assert np.abs(u - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())


def test_one_row_projection_refuses_what_it_cannot_answer() -> None:
    v, a = np.array([1.0, 2.0]), np.array([1.0, 0.0])
    assert project_onto_row(np.eye(2), v, a, float("nan")) is None
    assert project_onto_row(np.diag([1.0, 0.0]) * 0.0, v, a, 5.0) is None  # H = 0 along a
    u = project_onto_row(np.eye(2), v, a, 0.0)  # already satisfied: v itself
    np.testing.assert_array_equal(u, v)
