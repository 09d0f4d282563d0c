"""Barrier functions h(x) >= 0 and their gradients; they know nothing of solvers.

A barrier returns its values h (k,) and gradients dh/dx (k, n) at a state; the safety filter
turns them into CBF rows  dh/dx (f + g u) >= -alpha(h).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mjcbf.singularity import gram_side
from mjcbf.systems.base import ControlAffineSystem


@dataclass(frozen=True)
class BarrierValues:
    h: np.ndarray  # (k,)
    grad: np.ndarray  # (k, n) dh/dx


class Barrier(ABC):
    """h(x) and dh/dx for a fixed number of rows ``n_rows`` (unused rows: h = +inf)."""

    n_rows: int
    labels: list[str]

    @abstractmethod
    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues: ...


class EigenvalueBarrier(Barrier):
    """h_i = lambda_i(M(x)) - eps for every eigenvalue of M (paper eq. for C_i), any model.

    The gradient is d lambda_i / dx_k = v_i^T (dM/dx_k) v_i with dphi/dx exact from the system
    (for MuJoCo arms, ``mj_jacDot`` with unit velocities). Where two eigenvalues cross, lambda_i
    is not differentiable; eigh still returns an orthonormal basis of the eigenspace, so each row's
    gradient stays bounded by ||dM/dx|| and the rows of all crossing eigenvalues are present
    together, which constrains every direction in which the smallest one could decrease.
    """

    def __init__(self, n_task: int, n_input: int, eps: float) -> None:
        if eps <= 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self.eps = float(eps)
        self.side = gram_side(n_task, n_input)
        self.n_rows = min(n_task, n_input)
        self.labels = [f"lambda_{i + 1}" for i in range(self.n_rows)]

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        phi = system.compute_phi(x)  # (d, m)
        dphi = system.compute_phi_derivatives(x)  # (n, d, m)
        if self.side == "left":
            lam, vec = np.linalg.eigh(phi @ phi.T)  # vec (d, k)
            a = phi.T @ vec  # (m, k): phi^T v_i
            b = np.einsum("ndm,dk->nmk", dphi, vec)  # dphi_n^T v_i
            grad = 2.0 * np.einsum("mk,nmk->kn", a, b)
        else:
            lam, vec = np.linalg.eigh(phi.T @ phi)  # vec (m, k)
            a = phi @ vec  # (d, k): phi v_i
            b = np.einsum("ndm,mk->ndk", dphi, vec)  # dphi_n v_i
            grad = 2.0 * np.einsum("dk,ndk->kn", a, b)
        return BarrierValues(h=lam - self.eps, grad=grad)


def two_link_eigenvalues(q2, l1: float = 1.0, l2: float = 1.0):
    """Closed-form eigenvalues (lambda_1 <= lambda_2) of J J^T for a planar 2-link arm.

    trace = l1^2 + 2 l2^2 + 2 l1 l2 cos q2, det = (l1 l2 sin q2)^2; with l1 = l2 = 1 this is the
    paper's lambda_{1,2} = cos q2 -+ 0.5 sqrt(12 cos q2 + 8 cos^2 q2 + 5) + 1.5.
    """
    c, s = np.cos(q2), np.sin(q2)
    tr = l1**2 + 2 * l2**2 + 2 * l1 * l2 * c
    det = (l1 * l2 * s) ** 2
    root = np.sqrt(tr**2 - 4 * det)
    lam2 = 0.5 * (tr + root)
    # lambda_1 = det / lambda_2 avoids the cancellation of (tr - root) / 2 near the singularity.
    return det / lam2, lam2


def two_link_lambda1_derivative(q2, l1: float = 1.0, l2: float = 1.0):
    """d lambda_1 / d q2 (paper eq. for the gradient when l1 = l2 = 1)."""
    c, s = np.cos(q2), np.sin(q2)
    tr = l1**2 + 2 * l2**2 + 2 * l1 * l2 * c
    det = (l1 * l2 * s) ** 2
    dtr = -2 * l1 * l2 * s
    ddet = 2 * (l1 * l2) ** 2 * s * c
    root = np.sqrt(tr**2 - 4 * det)
    return 0.5 * (dtr - (tr * dtr - 2 * ddet) / root)


class TwoLinkAnalyticBarrier(Barrier):
    """The paper's analytic barrier h = lambda_1(q2) - eps for a planar 2-link arm."""

    n_rows = 1
    labels = ["lambda_1"]

    def __init__(self, eps: float, l1: float = 1.0, l2: float = 1.0, elbow_index: int = 1):
        if eps <= 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self.eps, self.l1, self.l2, self.elbow_index = float(eps), l1, l2, elbow_index

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        # Scalar math on floats: numpy's per-call overhead would dominate this hot path.
        l1, l2 = self.l1, self.l2
        q2 = float(x[self.elbow_index])
        c, s = math.cos(q2), math.sin(q2)
        tr = l1 * l1 + 2 * l2 * l2 + 2 * l1 * l2 * c
        det = (l1 * l2 * s) ** 2
        root = math.sqrt(tr * tr - 4 * det)
        lam1 = det / (0.5 * (tr + root))
        dtr = -2 * l1 * l2 * s
        ddet = 2 * (l1 * l2) ** 2 * s * c
        grad = np.zeros((1, system.n_state))
        grad[0, self.elbow_index] = 0.5 * (dtr - (tr * dtr - 2 * ddet) / root)
        h = np.empty(1)
        h[0] = lam1 - self.eps
        return BarrierValues(h=h, grad=grad)
