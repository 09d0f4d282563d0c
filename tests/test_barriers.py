"""Barrier values and gradients: the paper's closed form for the 2-link arm against the generic
eigenvalue barrier on the MuJoCo model, finite differences, and eigenvalue crossings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjcbf.barriers import EigenvalueBarrier
from mjcbf.cases.arm.two_link import (
    TwoLinkAnalyticBarrier,
    two_link_eigenvalues,
    two_link_lambda1_derivative,
)
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.mujoco_arm import MujocoArm

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "two_link.xml"
EPS = 0.05


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.from_xml(MODEL, site="end_effector", joints=["shoulder", "elbow"])


def _random_states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-np.pi, np.pi, (n, 2))
    # Include the singular and the special points of the paper (zeros of d lambda_1 / d q2).
    special = np.array([0.0, 2 * np.pi / 3, np.pi, -2 * np.pi / 3, 1e-6, -1e-6, np.pi - 1e-6])
    x[: len(special), 1] = special
    return x


def _paper_lambda1(q2):
    c = np.cos(q2)
    return c - 0.5 * np.sqrt(12 * c + 8 * c**2 + 5) + 1.5


def _paper_lambda2(q2):
    c = np.cos(q2)
    return c + 0.5 * np.sqrt(12 * c + 8 * c**2 + 5) + 1.5


def _paper_dlambda1(q2):
    c, s = np.cos(q2), np.sin(q2)
    return -s + (12 * s + 16 * c * s) / (4 * np.sqrt(12 * c + 8 * c**2 + 5))


# --- closed form -----------------------------------------------------------------------------
def test_closed_form_equals_paper_formula() -> None:
    q2 = np.linspace(-2 * np.pi, 2 * np.pi, 2001)
    lam1, lam2 = two_link_eigenvalues(q2)
    np.testing.assert_allclose(lam1, _paper_lambda1(q2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lam2, _paper_lambda2(q2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(two_link_lambda1_derivative(q2), _paper_dlambda1(q2), atol=1e-12)
    assert np.all(lam1 <= lam2)


def test_closed_form_trace_and_determinant() -> None:
    q2 = np.linspace(-2 * np.pi, 2 * np.pi, 2001)
    lam1, lam2 = two_link_eigenvalues(q2)
    np.testing.assert_allclose(lam1 + lam2, 3 + 2 * np.cos(q2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(lam1 * lam2, np.sin(q2) ** 2, rtol=0, atol=1e-12)
    # lambda_1 = det / lambda_2 keeps full relative accuracy near the singularity.
    small = np.array([1e-9, 1e-6, 1e-3])
    lam1_small, _ = two_link_eigenvalues(small)
    exact = np.sin(small) ** 2 / _paper_lambda2(small)
    np.testing.assert_allclose(lam1_small, exact, rtol=1e-12)
    assert two_link_eigenvalues(0.0)[0] == 0.0


def test_closed_form_general_lengths_match_numeric_eigenvalues() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        l1, l2 = rng.uniform(0.3, 2.0, 2)
        q1, q2 = rng.uniform(-np.pi, np.pi, 2)
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
        J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        np.testing.assert_allclose(
            two_link_eigenvalues(q2, l1, l2), np.linalg.eigvalsh(J @ J.T), atol=1e-12
        )
        h = 1e-6
        fd = (two_link_eigenvalues(q2 + h, l1, l2)[0] - two_link_eigenvalues(q2 - h, l1, l2)[0]) / (
            2 * h
        )
        assert two_link_lambda1_derivative(q2, l1, l2) == pytest.approx(fd, abs=1e-7)


def test_closed_form_derivative_vs_finite_differences() -> None:
    q2 = np.linspace(-3.1, 3.1, 301)
    h = 1e-6
    fd = (two_link_eigenvalues(q2 + h)[0] - two_link_eigenvalues(q2 - h)[0]) / (2 * h)
    np.testing.assert_allclose(two_link_lambda1_derivative(q2), fd, rtol=0, atol=1e-8)
    # The paper's zeros of the gradient on [0, 2 pi).
    zeros = np.array([0.0, 2 * np.pi / 3, np.pi, 4 * np.pi / 3])
    np.testing.assert_allclose(two_link_lambda1_derivative(zeros), 0.0, atol=1e-12)


# --- analytic barrier vs generic barrier on the MuJoCo arm ------------------------------------
def test_analytic_barrier_matches_generic_on_mujoco_arm(arm: MujocoArm) -> None:
    analytic = TwoLinkAnalyticBarrier(EPS, *arm.planar_link_lengths())
    generic = EigenvalueBarrier(arm.n_task, arm.n_input, EPS)
    assert generic.n_rows == 2 and generic.labels[0] == "lambda_1"
    for x in _random_states(300, seed=0):
        a = analytic.evaluate(arm, x)
        g = generic.evaluate(arm, x)
        assert a.h.shape == (1,) and a.grad.shape == (1, 2)
        assert g.h.shape == (2,) and g.grad.shape == (2, 2)
        np.testing.assert_allclose(g.h[0], a.h[0], rtol=0, atol=1e-8)
        np.testing.assert_allclose(g.grad[0], a.grad[0], rtol=0, atol=1e-8)
        # Row 1 is lambda_2, the paper's second eigenvalue.
        np.testing.assert_allclose(g.h[1], _paper_lambda2(x[1]) - EPS, atol=1e-8)
        # h = lambda_1 - eps, lambda_1 = sigma_min(J)^2.
        sigma = np.linalg.svd(arm.task_jacobian(x), compute_uv=False)[-1]
        np.testing.assert_allclose(a.h[0] + EPS, sigma**2, atol=1e-12)
        np.testing.assert_allclose(a.h[0], _paper_lambda1(x[1]) - EPS, atol=1e-12)


def test_arm_link_lengths_are_the_papers(arm: MujocoArm) -> None:
    np.testing.assert_allclose(arm.planar_link_lengths(), (1.0, 1.0), atol=1e-12)


@pytest.mark.parametrize("kind", ["analytic", "generic"])
def test_barrier_gradients_vs_finite_differences(arm: MujocoArm, kind: str) -> None:
    if kind == "analytic":
        barrier = TwoLinkAnalyticBarrier(EPS)
    else:
        barrier = EigenvalueBarrier(arm.n_task, arm.n_input, EPS)
    h = 1e-6
    rng = np.random.default_rng(7)
    for x in rng.uniform(-np.pi, np.pi, (100, 2)):
        grad = barrier.evaluate(arm, x).grad
        fd = np.zeros_like(grad)
        for k in range(2):
            e = np.zeros(2)
            e[k] = h
            fd[:, k] = (barrier.evaluate(arm, x + e).h - barrier.evaluate(arm, x - e).h) / (2 * h)
        np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7)
        # Neither eigenvalue of J^T J depends on the shoulder angle.
        np.testing.assert_allclose(grad[:, 0], 0.0, atol=1e-12)


def test_barrier_rejects_nonpositive_eps() -> None:
    with pytest.raises(ValueError):
        TwoLinkAnalyticBarrier(0.0)
    with pytest.raises(ValueError):
        EigenvalueBarrier(2, 2, -1.0)


# --- toy systems with exact phi and d phi / dx -----------------------------------------------
class PhiToy(ControlAffineSystem):
    """A system defined only through phi(x) and its exact derivatives (for barrier tests)."""

    driftless = True

    def __init__(self, n: int, d: int, m: int, phi_fn, dphi_fn) -> None:
        self.n_state, self.n_task, self.n_input = n, d, m
        self._phi, self._dphi = phi_fn, dphi_fn
        self._x = np.zeros(n)

    def state(self):
        return self._x.copy()

    def set_state(self, x):
        self._x = np.array(x, dtype=float)

    def drift(self, x):
        return np.zeros(self.n_state)

    def input_matrix(self, x):
        return np.eye(self.n_state, self.n_input)

    def task(self, x):
        return np.zeros(self.n_task)

    def task_jacobian(self, x):
        return np.zeros((self.n_task, self.n_state))

    def compute_phi(self, x):
        return self._phi(np.asarray(x, dtype=float))

    def compute_phi_derivatives(self, x):
        return self._dphi(np.asarray(x, dtype=float))

    def step(self, u, dt):
        self._x = self._x + dt * np.asarray(u)


def _rotation(t: float) -> np.ndarray:
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def _crossing_toy(theta: float) -> PhiToy:
    """phi = R diag(1 + x0, 1 - x0) R^T: eigenvalues (1 -+ x0)^2 of M cross at x0 = 0.

    The rotation makes the eigenvectors at the crossing arbitrary (M is a multiple of I there).
    """
    R = _rotation(theta)
    D = np.diag([1.0, -1.0])

    def phi(x):
        return R @ np.diag([1 + x[0], 1 - x[0]]) @ R.T

    def dphi(x):
        return (R @ D @ R.T)[None]

    return PhiToy(1, 2, 2, phi, dphi)


@pytest.mark.parametrize("theta", [0.0, 0.3, np.pi / 4])
def test_generic_barrier_at_eigenvalue_crossing(theta: float) -> None:
    toy = _crossing_toy(theta)
    barrier = EigenvalueBarrier(2, 2, EPS)
    xs = np.concatenate([[0.0, 1e-15, -1e-15, 1e-12, -1e-12], np.linspace(-1e-2, 1e-2, 201)])
    xs = np.sort(xs)
    lam_min = []
    for x0 in xs:
        x = np.array([x0])
        bv = barrier.evaluate(toy, x)
        assert bv.h.shape == (2,) and bv.grad.shape == (2, 1)  # both rows, always
        assert np.all(np.isfinite(bv.h)) and np.all(np.isfinite(bv.grad))
        # ||dM/dx||_2 = ||dphi^T phi + phi^T dphi||_2 = 2 max |1 +- x0|
        phi, dphi = toy.compute_phi(x), toy.compute_phi_derivatives(x)[0]
        dM = dphi.T @ phi + phi.T @ dphi
        bound = np.linalg.norm(dM, 2)
        assert np.all(np.abs(bv.grad[:, 0]) <= bound * (1 + 1e-12))
        # The gradients of an orthonormal eigenbasis always sum to d trace(M) / dx = 4 x0.
        assert bv.grad[:, 0].sum() == pytest.approx(np.trace(dM), abs=1e-12)
        assert bv.grad[:, 0].sum() == pytest.approx(4 * x0, abs=1e-12)
        np.testing.assert_allclose(
            np.sort(bv.h), np.sort([(1 + x0) ** 2, (1 - x0) ** 2]) - EPS, atol=1e-13
        )
        lam_min.append(bv.h.min() + EPS)
        if abs(x0) > 1e-6:  # away from the crossing: the one-sided derivatives, exactly
            expect = -2 * (1 - x0) if x0 > 0 else 2 * (1 + x0)
            assert bv.grad[0, 0] == pytest.approx(expect, abs=1e-9)
    # lambda_min = (1 - |x0|)^2 is continuous (Lipschitz with constant ~2) through the crossing.
    lam_min = np.array(lam_min)
    np.testing.assert_allclose(lam_min, (1 - np.abs(xs)) ** 2, atol=1e-13)
    slopes = np.abs(np.diff(lam_min)) / np.maximum(np.diff(xs), 1e-300)
    assert np.all(slopes[np.diff(xs) > 1e-9] <= 2.0 + 1e-6)


def _smooth_toy(d: int, m: int, seed: int) -> PhiToy:
    """phi(x) = A0 + x0 A1 + sin(x1) A2 + x2^2 A3 (n = 3), with exact derivatives."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(4, d, m))

    def phi(x):
        return A[0] + x[0] * A[1] + np.sin(x[1]) * A[2] + x[2] ** 2 * A[3]

    def dphi(x):
        return np.stack([A[1], np.cos(x[1]) * A[2], 2 * x[2] * A[3]])

    return PhiToy(3, d, m, phi, dphi)


@pytest.mark.parametrize(("d", "m"), [(2, 3), (2, 4), (3, 2), (3, 3)])
def test_generic_barrier_vs_finite_differences_any_shape(d: int, m: int) -> None:
    toy = _smooth_toy(d, m, seed=10 * d + m)
    barrier = EigenvalueBarrier(d, m, EPS)
    assert barrier.side == ("left" if d < m else "right")
    assert barrier.n_rows == min(d, m)
    rng = np.random.default_rng(d * m)
    h = 1e-6
    for x in rng.uniform(-1, 1, (40, 3)):
        bv = barrier.evaluate(toy, x)
        phi = toy.compute_phi(x)
        M = phi @ phi.T if d < m else phi.T @ phi
        assert M.shape == (min(d, m), min(d, m))
        np.testing.assert_allclose(bv.h, np.linalg.eigvalsh(M) - EPS, atol=1e-12)
        sv = np.linalg.svd(phi, compute_uv=False)
        np.testing.assert_allclose(np.sort(bv.h + EPS), np.sort(sv**2), atol=1e-10)
        fd = np.zeros_like(bv.grad)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd[:, k] = (barrier.evaluate(toy, x + e).h - barrier.evaluate(toy, x - e).h) / (2 * h)
        np.testing.assert_allclose(bv.grad, fd, rtol=1e-6, atol=1e-6)
