"""The generic singularity barrier h_i = lambda_i(M(x)) - eps, for any system with d phi/dx."""

from __future__ import annotations

from typing import overload

import numpy as np

from mjcbf import accel
from mjcbf.barriers.base import Barrier, BarrierDisplay, BarrierValues
from mjcbf.exceptions import ModelError
from mjcbf.systems.arguments import checked_number
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.linalg import singular_values
from mjcbf.systems.singularity import gram_side
from mjcbf.systems.units import SignalUnits, squared


class EigenvalueBarrier(Barrier):
    """h_i = lambda_i(M(x)) - eps for every eigenvalue of M (paper eq. for C_i), any model.

    With phi = U S V^T (thin SVD, k = min(d, m) singular values) the eigenvalues of M, on
    either side, are lambda_i = s_i^2, and their gradient is::

        d lambda_i / dx_j = 2 s_i u_i^T (d phi / dx_j) v_i

    (the same as v_i^T (dM/dx_j) v_i with M's eigenvectors), with dphi/dx exact from the system
    (for MuJoCo arms, from the Jacobian's own columns). One SVD serves the barrier, the nominal
    pseudo-inverse and the recorded sigma_min (``system.phi_svd``, cached per state). Rows are
    in ascending order, lambda_1 the smallest. Where two eigenvalues cross, lambda_i is not
    differentiable; the SVD still returns orthonormal singular vectors, so each row's gradient
    stays bounded by ||dphi/dx|| and the rows of all crossing eigenvalues are present together,
    which constrains every direction in which the smallest one could decrease.

    Three ways to call it, ``eps`` required in each::

        EigenvalueBarrier(arm, eps=0.01)                     # sizes from the system
        EigenvalueBarrier(2, 3, 0.01)                        # d, m, eps
        EigenvalueBarrier(n_task=2, n_input=3, eps=0.01)

    Args:
        system: The system whose phi the barrier reads (its ``n_task`` and ``n_input`` give the
            sizes), or the task dimension d as an int; default None: give ``n_task``.
        n_input: The input dimension m (when ``system`` is not a system); default None.
        eps: The smallest eigenvalue of M allowed, > 0 [the square of phi's unit, e.g.
            m^2/rad^2 for an arm's position rows]: lambda_i >= eps, i.e. sigma_i >= sqrt(eps).
            Required (no default).
        n_task: The task dimension d (keyword only, when ``system`` is not given); default
            None.

    Raises:
        TypeError: ``eps`` is missing, or neither a system nor both sizes are given.
        ModelError: ``eps`` is not a finite number > 0 (a ValueError).

    Attributes:
        eps (float): The threshold on the eigenvalues [the square of phi's unit].
        n_task (int): d, the rows of the phi it reads.
        n_input (int): m, the columns of the phi it reads.
        side (str): ``"left"`` (M = phi phi^T, d < m) or ``"right"`` (M = phi^T phi).
        n_rows (int): The number of rows, min(d, m).
        labels (list[str]): ``lambda_1`` ... ``lambda_k``, ascending.
    """

    @overload
    def __init__(self, system: ControlAffineSystem, *, eps: float) -> None: ...

    @overload
    def __init__(self, system: int, n_input: int, eps: float) -> None: ...

    @overload
    def __init__(self, *, n_task: int, n_input: int, eps: float) -> None: ...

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
        if eps is None:
            raise TypeError(
                "EigenvalueBarrier needs eps, the smallest eigenvalue of M allowed (> 0, in the "
                "square of phi's unit), e.g. EigenvalueBarrier(arm, eps=0.01) for "
                "sigma_min >= 0.1"
            )
        self.eps = checked_number("eps", eps, min=0, strict_min=True)
        self.n_task, self.n_input = int(d), int(m)
        if self.n_task < 1 or self.n_input < 1:
            raise ModelError(f"n_task and n_input must be >= 1, got {d} and {m}")
        self.side = gram_side(d, m)
        self.n_rows = min(d, m)
        self.labels = [f"lambda_{i + 1}" for i in range(self.n_rows)]
        self._kernel = accel.compiled().eigenvalue_rows if accel.wanted(d, m) else None

    def check_system(self, system: ControlAffineSystem) -> None:
        """phi of ``system`` must be (n_task, n_input), the sizes the barrier was made for."""
        if (system.n_task, system.n_input) != (self.n_task, self.n_input):
            raise ModelError(
                f"EigenvalueBarrier was made for phi of shape ({self.n_task}, {self.n_input}); "
                f"this system's phi is ({system.n_task}, {system.n_input})"
            )

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """How figures show the rows: lambda_i = h_i + eps on a log axis.

        Args:
            units: The system's units, or None when it declares none.

        Returns:
            The display, in the square of phi's unit.
        """
        return eigenvalue_display(self.eps, units)

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        """The rows and their exact gradients at a state.

        Args:
            system: The system (its ``phi_svd`` and ``compute_phi_derivatives``).
            x: The state, shape (n,).

        Returns:
            h = lambda_i - eps, ascending, shape (k,) [phi's unit squared], and dh/dx (k, n).

        Raises:
            NotImplementedError: The system does not provide d phi/dx.
        """
        u, s, vt = system.phi_svd(x)  # (d, k), (k,) descending, (k, m)
        dphi = system.compute_phi_derivatives(x)  # (n, d, m)
        if self._kernel is not None:  # the same in one compiled call (mjcbf.accel)
            h, grad = self._kernel(u, s, vt, dphi, self.eps)
            return BarrierValues(h=h, grad=grad)
        # s_i u_i^T dphi_j v_i for every (i, j), then ascending order
        grad = np.einsum("jim,im->ij", (u * s).T @ dphi, vt)[::-1]
        grad *= 2.0
        h = np.square(s[::-1])
        h -= self.eps
        return BarrierValues(h=h, grad=grad)

    def values(self, system: ControlAffineSystem, x: np.ndarray) -> np.ndarray:
        """The rows from the singular values alone.

        Args:
            system: The system (its ``compute_phi``).
            x: The state, shape (n,).

        Returns:
            h = s_i^2 - eps, ascending, shape (k,).
        """
        s = singular_values(system.compute_phi(x))[::-1]
        return s * s - self.eps


def eigenvalue_display(eps: float, units: SignalUnits | None) -> BarrierDisplay:
    """lambda_i = h_i + eps on a log axis, in the square of phi's unit."""
    return BarrierDisplay(
        title="eigenvalues of M",
        unit=None if units is None else squared(units.phi),
        offset=eps,
        symbol="lambda",
    )
