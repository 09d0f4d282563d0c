"""The control-affine system interface: xdot = f(x) + g(x) u, z = gamma(x) (paper eq. 1)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from mjcbf.systems.linalg import svd_thin
from mjcbf.systems.units import SignalUnits


class ControlAffineSystem(ABC):
    """A system the safety filter can reason about: xdot = f(x) + g(x) u, z = gamma(x).

    It knows its dynamics, its task output and the input-output map phi(x) = J(x) g(x)
    (paper eq. 3); it knows nothing of barriers or solvers. A subclass sets the three sizes
    and implements the abstract methods; the others have working defaults.

    Attributes:
        n_state (int): The state dimension n.
        n_input (int): The input dimension m.
        n_task (int): The task-output dimension d.
        driftless (bool): f(x) = 0 everywhere (lets the filter skip L_f h); default False.
        identity_input (bool): g(x) = I everywhere (lets the filter skip a product); default
            False.
        model (Any): The MuJoCo model a system simulates; default None (a system without
            MuJoCo).
        data (Any): Its MuJoCo data (a rollout records ``data.qpos`` for rendering); default
            None.
        substep_states (Any): States (n_sub, n) after each physics substep of the last
            ``step``, at which the loop checks the barriers between control samples; default
            None (the plant has no substeps, e.g. a kinematic arm's exact zero-order hold).
    """

    n_state: int
    n_input: int
    n_task: int
    driftless: bool = False
    identity_input: bool = False
    model: Any = None
    data: Any = None
    substep_states: Any = None

    @abstractmethod
    def state(self) -> np.ndarray:
        """The current state.

        Returns:
            x, shape (n,) (a copy).
        """

    @abstractmethod
    def set_state(self, x: np.ndarray) -> None:
        """Overwrite the simulated state.

        Args:
            x: The new state, shape (n,).
        """

    def pending_motion(self) -> np.ndarray | None:
        """The motion the plant will still make toward what was already commanded (a
        servo's tracking lag), which the safety filter's sampled-data margin covers.

        Returns:
            The state change still to come (n,), or None (default): none (a plant that
            moves as commanded within the control period, e.g. a kinematic one).
        """
        return None

    @abstractmethod
    def drift(self, x: np.ndarray) -> np.ndarray:
        """The drift f(x).

        Args:
            x: The state, shape (n,).

        Returns:
            f(x), shape (n,).
        """

    @abstractmethod
    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """The input matrix g(x).

        Args:
            x: The state, shape (n,).

        Returns:
            g(x), shape (n, m).
        """

    @abstractmethod
    def task(self, x: np.ndarray) -> np.ndarray:
        """The task output z = gamma(x).

        Args:
            x: The state, shape (n,).

        Returns:
            z, shape (d,).
        """

    @abstractmethod
    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        """The task Jacobian J(x) = d gamma / dx.

        Args:
            x: The state, shape (n,).

        Returns:
            J, shape (d, n).
        """

    def state_limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Bounds of the state that barriers may keep it inside (e.g. an arm's joint ranges).

        Returns:
            (lower, upper), shape (n,) each, -inf / +inf where unbounded; or None (the
            default): no bounds at all.
        """
        return None

    def state_names(self) -> list[str] | None:
        """Names of the state's entries, for figures.

        Returns:
            n names, or None (the default): numbered.
        """
        return None

    def task_names(self) -> list[str] | None:
        """Names of the task rows, for figures.

        Returns:
            d names, or None (the default): numbered z1, z2, ...
        """
        return None

    def units(self) -> SignalUnits | None:
        """Units of the state, input and task entries and of phi's singular values, for figures.

        Returns:
            The units, or None (the default): not declared (the figures then name none).
        """
        return None

    def task_split(self) -> tuple[list[int], list[int]]:
        """Task rows that are positions and rows that are orientations, for systems whose
        errors are reported separately.

        Returns:
            (position rows, orientation rows), task indices each; ``([], [])`` (the default)
            when the task has no such split.
        """
        return [], []

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The task error; systems with angular task components wrap them here.

        Args:
            z_ref: The reference, shape (d,).
            z: The task output, shape (d,).

        Returns:
            z_ref - z (the default), shape (d,).
        """
        return z_ref - z

    @property
    def task_error_is_difference(self) -> bool:
        """Whether ``task_error`` is exactly z_ref - z (compiled paths may then fuse it)."""
        return type(self).task_error is ControlAffineSystem.task_error

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        """The input-to-task-velocity map phi(x) = J(x) g(x).

        Args:
            x: The state, shape (n,).

        Returns:
            phi, shape (d, m).
        """
        return self.task_jacobian(x) @ self.input_matrix(x)

    def compute_phi_batch(self, xs: np.ndarray) -> np.ndarray:
        """phi at many states (the physics substeps of a control period); systems that can
        evaluate them together override this. Leaves the system's state as it was.

        Args:
            xs: The states, shape (N, n).

        Returns:
            phi, shape (N, d, m); by default :meth:`compute_phi` state by state.
        """
        return np.array([self.compute_phi(x) for x in xs]).reshape(
            len(xs), self.n_task, self.n_input
        )

    def phi_svd(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The thin SVD of phi(x); systems that can cache it per state do (the barrier, the
        nominal controller and the recorder all ask at the same x).

        Args:
            x: The state, shape (n,).

        Returns:
            (U (d, k), s (k,) descending, Vt (k, m)), k = min(d, m).
        """
        return svd_thin(self.compute_phi(x))

    def compute_phi_derivatives(self, x: np.ndarray) -> np.ndarray:
        """The derivatives of phi along each state entry (needed by the generic eigenvalue
        barrier).

        Args:
            x: The state, shape (n,).

        Returns:
            d phi / d x_k stacked as (n, d, m).

        Raises:
            NotImplementedError: The system does not provide them (the default).
        """
        raise NotImplementedError(
            f"{type(self).__name__} does not provide d phi/dx; "
            "the generic eigenvalue barrier cannot be used with it"
        )

    @abstractmethod
    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance the simulation holding the input constant.

        Args:
            u: The input, shape (m,).
            dt: The step [s].
        """
