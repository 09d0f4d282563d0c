"""The sampled-data term (mjcbf.filter.sampled_data) through the public API: it learns the
second-order loss of a kinematic hold along a run, and nothing from states set by hand."""

from __future__ import annotations

import math

import numpy as np

from mjcbf.barriers import Barrier, BarrierValues
from mjcbf.filter import SafetyFilter
from mjcbf.filter.sampled_data import SampledDataTerm
from mjcbf.systems.base import ControlAffineSystem


class Point(ControlAffineSystem):
    """xdot = u in the plane, the task the point itself."""

    n_state = n_input = n_task = 2
    driftless = identity_input = True

    def __init__(self) -> None:
        self.x = np.zeros(2)

    def state(self):
        return self.x.copy()

    def set_state(self, x):
        self.x = np.asarray(x, dtype=float).copy()

    def drift(self, x):
        return np.zeros(2)

    def input_matrix(self, x):
        return np.eye(2)

    def task(self, x):
        return np.asarray(x, dtype=float)

    def task_jacobian(self, x):
        return np.eye(2)

    def step(self, u, dt):
        self.x = self.x + dt * np.asarray(u)


class InsideDisk(Barrier):
    """h = 1 - |x|^2: stay inside the unit disk (a boundary that curves away: a step along
    it loses dt^2 |u|^2 to the tangent)."""

    n_rows = 1
    labels = ["disk"]

    def evaluate(self, system, x):
        return BarrierValues(h=np.array([1.0 - x @ x]), grad=-2.0 * x[None, :])


def _slide(flt: SafetyFilter, dt: float, steps: int = 2000) -> float:
    """Push the point outward and along the circle (it slides on the boundary); the least h
    over the second half, once settled."""
    x = np.array([0.0, 0.8])
    worst = math.inf
    for i in range(steps):
        radial = x / np.linalg.norm(x)
        v = 2.0 * np.array([-radial[1], radial[0]]) + radial  # along the circle and outward
        x = x + dt * flt.filter(x, v).u
        if i >= steps // 2:
            worst = min(worst, float(1.0 - x @ x))
    return worst


def test_the_term_removes_the_settled_deficit_of_a_curved_boundary() -> None:
    dt = 0.01
    plain = SafetyFilter(Point(), [InsideDisk()])
    held = SafetyFilter(Point(), [InsideDisk()], control_dt=dt)
    assert _slide(plain, dt) < -1e-3  # the continuous-time row alone settles outside
    assert _slide(held, dt) >= 0.0
    assert held.sampled_data is not None and held.sampled_data.observed_steps > 100
    assert held.describe()["sampled_data"]["control_dt"] == dt


def test_states_set_by_hand_teach_nothing() -> None:
    flt = SafetyFilter(Point(), [InsideDisk()], control_dt=0.01)
    rng = np.random.default_rng(0)
    for _ in range(200):
        flt.filter(rng.uniform(-3, 3, 2), rng.uniform(-1, 1, 2))
    term = flt.sampled_data
    assert isinstance(term, SampledDataTerm)
    assert term.largest == 0.0 and float(term.curvature.max()) == 0.0
