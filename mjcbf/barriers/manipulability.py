"""Yoshikawa's manipulability as a barrier: h = w - w_min, w = sqrt(det(phi phi^T)).

The OSCBF-style choice, next to mjcbf's eigenvalue rows: one row that keeps the product of the
singular values above a floor. It does not keep each singular value above a threshold (a
small one can hide behind large ones), which is why mjcbf bounds every eigenvalue instead;
``mjcbf compare --targets`` measures the difference.
"""

from __future__ import annotations

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierValues
from mjcbf.barriers.eigenvalue import EigenvalueBarrier
from mjcbf.exceptions import ModelError
from mjcbf.systems.base import ControlAffineSystem


class ManipulabilityBarrier(Barrier):
    """h = w(x) - w_min with w = prod_i sigma_i = sqrt(prod_i lambda_i(M)), one row.

    The gradient from the eigenvalues' (:class:`EigenvalueBarrier`):
    dw/dx = (w / 2) sum_i (dlambda_i/dx) / lambda_i.

    Args:
        system: The system (it must give d phi/dx).
        w_min: The floor of w [task units^d per input unit^d], > 0.
    """

    def __init__(self, system: ControlAffineSystem, w_min: float) -> None:
        if not w_min > 0:
            raise ModelError(f"w_min must be > 0, got {w_min}")
        self.w_min = float(w_min)
        self.n_rows = 1
        self.labels = ["manipulability"]
        self._eig = EigenvalueBarrier(system, eps=1e-300)  # h_i = lambda_i (less 1e-300)

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        ev = self._eig.evaluate(system, x)
        lam = np.maximum(ev.h + self._eig.eps, 1e-300)
        w = float(np.sqrt(np.prod(lam)))
        grad = (0.5 * w) * (ev.grad / lam[:, None]).sum(axis=0)
        return BarrierValues(h=np.array([w - self.w_min]), grad=grad[None, :])
