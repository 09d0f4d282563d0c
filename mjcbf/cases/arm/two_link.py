"""The paper's analytic barrier for a planar 2-link arm (Section IV.A), and its barrier type."""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierDisplay, BarrierValues
from mjcbf.barriers.eigenvalue import eigenvalue_display
from mjcbf.exceptions import ModelError, ScenarioError
from mjcbf.scenario.barrier_types import EigenvalueType, numeric_margin, refuse_unsatisfiable_eps
from mjcbf.systems.arguments import checked_number
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario


def two_link_eigenvalues(q2: Any, l1: float = 1.0, l2: float = 1.0) -> tuple[Any, Any]:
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


def two_link_lambda1_derivative(q2: Any, l1: float = 1.0, l2: float = 1.0) -> Any:
    """d lambda_1 / d q2 (paper eq. for the gradient when l1 = l2 = 1)."""
    c, s = np.cos(q2), np.sin(q2)
    tr = l1**2 + 2 * l2**2 + 2 * l1 * l2 * c
    det = (l1 * l2 * s) ** 2
    dtr = -2 * l1 * l2 * s
    ddet = 2 * (l1 * l2) ** 2 * s * c
    root = np.sqrt(tr**2 - 4 * det)
    return 0.5 * (dtr - (tr * dtr - 2 * ddet) / root)


class TwoLinkAnalyticBarrier(Barrier):
    """The paper's analytic barrier h = lambda_1(q2) - eps for a planar 2-link arm.

    lambda_1 is the smaller eigenvalue of J J^T of the arm's 2-D position task, in closed form
    in the elbow angle q2 alone.

    Args:
        eps: The smallest lambda_1 allowed, > 0 [m^2/rad^2].
        l1: The first link's length [m]; default 1.0.
        l2: The second link's length [m]; default 1.0.
        elbow_index: The state entry of the elbow angle q2; default 1.

    Raises:
        ModelError: ``eps``, ``l1`` or ``l2`` is not a finite number > 0, or ``elbow_index`` is
            not an int >= 0 (a ValueError).

    Attributes:
        eps (float): The threshold [m^2/rad^2].
        l1 (float): The first link's length [m].
        l2 (float): The second link's length [m].
        elbow_index (int): The elbow's state entry.
        n_rows (int): 1.
        labels (list[str]): ``["lambda_1"]``.
    """

    n_rows = 1
    labels = ["lambda_1"]

    def __init__(self, eps: float, l1: float = 1.0, l2: float = 1.0, elbow_index: int = 1):
        self.eps = checked_number("eps", eps, min=0, strict_min=True)
        self.l1 = checked_number("l1", l1, min=0, strict_min=True, unit="m")
        self.l2 = checked_number("l2", l2, min=0, strict_min=True, unit="m")
        if isinstance(elbow_index, bool) or not isinstance(elbow_index, int) or elbow_index < 0:
            raise ModelError(f"elbow_index must be an int >= 0, got {elbow_index!r}")
        self.elbow_index = elbow_index

    def check_system(self, system: ControlAffineSystem) -> None:
        """The elbow must be an entry of ``system``'s state."""
        if self.elbow_index >= system.n_state:
            raise ModelError(
                f"TwoLinkAnalyticBarrier reads state entry {self.elbow_index} (the elbow); this "
                f"system's state has {system.n_state} entries"
            )

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """How figures show the row: lambda_1 = h + eps on a log axis.

        Args:
            units: The system's units, or None when it declares none.

        Returns:
            The display.
        """
        return eigenvalue_display(self.eps, units)

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        """The row and its gradient at a state.

        Args:
            system: The arm (its ``n_state`` sizes the gradient).
            x: The joint angles [rad], shape (n,).

        Returns:
            h = lambda_1 - eps (1,) [m^2/rad^2] and dh/dx (1, n), nonzero at the elbow only.
        """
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


@functools.lru_cache(maxsize=64)
def _largest_lambda1(l1: float, l2: float) -> float:
    """max over q2 of lambda_1, on a grid of 20001 angles (a sweep asks once per process)."""
    return float(np.max(two_link_eigenvalues(np.linspace(-np.pi, np.pi, 20001), l1, l2)[0]))


class TwoLinkAnalyticType(EigenvalueType):
    """``two_link_analytic``: the paper's closed form, on a planar arm of 2 joints and a 2-D
    task (link lengths read from the model)."""

    name = "two_link_analytic"

    def _lengths(self, scn: Scenario, system: ControlAffineSystem) -> tuple[float, float]:
        from mjcbf.systems.mujoco_arm import MujocoArm

        lengths = system.planar_link_lengths() if isinstance(system, MujocoArm) else ()
        if len(lengths) != 2 or system.n_task != 2:
            raise ScenarioError(
                f"{scn.file}: barrier.type: 'two_link_analytic' needs a planar arm with 2 joints "
                f"and a 2-D task; use 'eigenvalue' for this model"
            )
        return float(lengths[0]), float(lengths[1])

    def check(self, scn: Scenario, system: ControlAffineSystem) -> None:
        l1, l2 = self._lengths(scn, system)
        refuse_unsatisfiable_eps(scn, _largest_lambda1(l1, l2), "its largest value over q2")

    def build(
        self, scn: Scenario, system: ControlAffineSystem, log: TextIO | None = None
    ) -> list[Barrier]:
        assert scn.barrier.eps is not None  # parse() requires it
        barrier = TwoLinkAnalyticBarrier(scn.barrier.eps, *self._lengths(scn, system))
        barrier.sample_margin = numeric_margin(scn.barrier.sample_margin)
        return [barrier, *self.limit_barriers(scn, system)]
