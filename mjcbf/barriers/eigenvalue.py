"""The generic singularity barrier h_i = lambda_i(M(x)) - eps, for any system with d phi/dx."""

from __future__ import annotations

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierValues
from mjcbf.singularity import gram_side
from mjcbf.systems.base import ControlAffineSystem


class EigenvalueBarrier(Barrier):
    """h_i = lambda_i(M(x)) - eps for every eigenvalue of M (paper eq. for C_i), any model.

    The gradient is d lambda_i / dx_k = v_i^T (dM/dx_k) v_i with dphi/dx exact from the system
    (for MuJoCo arms, ``mj_jacDot`` with unit velocities). Where two eigenvalues cross, lambda_i
    is not differentiable; eigh still returns an orthonormal basis of the eigenspace, so each row's
    gradient stays bounded by ||dM/dx|| and the rows of all crossing eigenvalues are present
    together, which constrains every direction in which the smallest one could decrease.

    ``n_task`` and ``n_input`` (d, m) may be given instead of ``system`` (the sizes of phi).
    """

    def __init__(
        self,
        system: ControlAffineSystem | int | None = None,
        n_input: int | None = None,
        eps: float | None = None,
        *,
        n_task: int | None = None,
    ) -> None:
        d: int | None
        m: int | None
        if isinstance(system, ControlAffineSystem):
            d, m = system.n_task, system.n_input
        else:
            d = n_task if system is None else int(system)
            m = n_input
        if d is None or m is None:
            raise TypeError("EigenvalueBarrier needs a system, or n_task and n_input")
        if eps is None or not eps > 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        self.eps = float(eps)
        self.side = gram_side(d, m)
        self.n_rows = min(d, m)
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
