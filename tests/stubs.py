"""Test doubles shared by the filter tests."""

import numpy as np

from mjcbf.systems.base import ControlAffineSystem


class StubSystem(ControlAffineSystem):
    """xdot = u (g = I, f = 0) with a settable phi (d, m)."""

    driftless = True
    identity_input = True

    def __init__(self, d: int, m: int) -> None:
        self.n_state = self.n_input = m
        self.n_task = d
        self.phi = np.eye(d, m)

    def state(self):
        return np.zeros(self.n_state)

    def set_state(self, x):
        pass

    def drift(self, x):
        return np.zeros(self.n_state)

    def input_matrix(self, x):
        return np.eye(self.n_state)

    def task(self, x):
        return np.zeros(self.n_task)

    def task_jacobian(self, x):
        return self.phi

    def step(self, u, dt):
        pass
