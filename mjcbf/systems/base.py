"""The control-affine system interface: xdot = f(x) + g(x) u, z = gamma(x) (paper eq. 1)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from mjcbf.systems.linalg import svd_thin
from mjcbf.systems.units import SignalUnits


class ControlAffineSystem(ABC):
    """A system the safety filter can reason about.

    It knows its dynamics, its task output and the input-output map phi(x) = J(x) g(x)
    (paper eq. 3); it knows nothing of barriers or solvers.
    """

    #: state dimension n
    n_state: int
    #: input dimension m
    n_input: int
    #: task-output dimension d
    n_task: int
    #: f(x) = 0 everywhere (lets the filter skip L_f h)
    driftless: bool = False
    #: g(x) = I everywhere (lets the filter skip a product)
    identity_input: bool = False
    #: the MuJoCo model and data a system simulates (None for a system without MuJoCo); a
    #: rollout records ``data.qpos`` for rendering
    model: Any = None
    data: Any = None
    #: states (n_sub, n) after each physics substep of the last ``step`` (None: the plant has
    #: no substeps, e.g. a kinematic arm's exact zero-order hold); the loop checks the
    #: barriers at them, between control samples
    substep_states: Any = None

    @abstractmethod
    def state(self) -> np.ndarray:
        """Current state x (n,) (a copy)."""

    @abstractmethod
    def set_state(self, x: np.ndarray) -> None:
        """Overwrite the simulated state with x (n,)."""

    @abstractmethod
    def drift(self, x: np.ndarray) -> np.ndarray:
        """f(x) (n,)."""

    @abstractmethod
    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """g(x) (n, m)."""

    @abstractmethod
    def task(self, x: np.ndarray) -> np.ndarray:
        """Task output z = gamma(x) (d,)."""

    @abstractmethod
    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        """J(x) = d gamma / dx (d, n)."""

    def state_limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) bounds of the state (n,) each, +-inf where unbounded; None: none at
        all. Barriers may keep the state inside them (e.g. an arm's joint ranges)."""
        return None

    def state_names(self) -> list[str] | None:
        """Names of the state's entries, for figures (None: numbered)."""
        return None

    def task_names(self) -> list[str] | None:
        """Names of the task rows, for figures (None: numbered z1, z2, ...)."""
        return None

    def units(self) -> SignalUnits | None:
        """Units of the state, input and task entries and of phi's singular values, for
        figures (None: not declared; the figures then name none)."""
        return None

    def task_split(self) -> tuple[list[int], list[int]]:
        """Task rows that are positions and rows that are orientations, for systems whose
        errors are reported separately ([], [] when the task has no such split)."""
        return [], []

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        """z_ref - z (d,); systems with angular task components wrap them here."""
        return z_ref - z

    @property
    def task_error_is_difference(self) -> bool:
        """Whether ``task_error`` is exactly z_ref - z (compiled paths may then fuse it)."""
        return type(self).task_error is ControlAffineSystem.task_error

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        """phi(x) = J(x) g(x) (d, m), the input-to-task-velocity map."""
        return self.task_jacobian(x) @ self.input_matrix(x)

    def phi_svd(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Thin SVD (U (d, k), s (k,) descending, Vt (k, m)) of phi(x), k = min(d, m); systems
        that can cache it per state do (the barrier, the nominal controller and the recorder
        all ask at the same x)."""
        return svd_thin(self.compute_phi(x))

    def compute_phi_derivatives(self, x: np.ndarray) -> np.ndarray:
        """d phi / d x_k stacked as (n, d, m). Needed by the generic eigenvalue barrier."""
        raise NotImplementedError(
            f"{type(self).__name__} does not provide d phi/dx; "
            "the generic eigenvalue barrier cannot be used with it"
        )

    @abstractmethod
    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance the simulation by dt [s] holding the input u (m,) constant."""
