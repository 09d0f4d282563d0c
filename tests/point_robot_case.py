"""A third case, defined outside the package: a planar point robot whose second actuator loses
its authority on the line x = 0.

    xdot = g(x) u,  g(x) = diag(1, k x_1),  task z = x  ->  phi = g,  sigma_min = min(1, |k x_1|)

so the singular set is the line x_1 = 0, and the generic eigenvalue barrier keeps |k x_1| >=
sqrt(eps). The robot is a sphere on two slide joints of a MuJoCo model built from a string, so
the default plots and the default video apply. Used by tests/test_house.py to show that a case
registers and runs through every general path without a change to the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mjcbf
import mjcbf.scenario
from mjcbf.app.presenters.base import Presenter
from mjcbf.scenario import Section, parse_waypoints

XML = """
<mujoco model="point_robot">
  <option timestep="0.01" gravity="0 0 0"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.2 0.22 0.25 1"/>
    <geom name="singular_line" type="box" size="0.01 3 0.001" rgba="0.9 0.2 0.2 1"/>
    <camera name="top" pos="0 0 5" xyaxes="1 0 0 0 1 0"/>
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="sphere" size="0.1" rgba="0.95 0.75 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
"""


class PointRobot(mjcbf.ControlAffineSystem):
    """x = (x_1, x_2) [m], u = (u_1, u_2) [m/s per unit], z = x."""

    n_state = n_input = n_task = 2
    driftless = True

    def __init__(self, gain: float) -> None:
        import mujoco

        self.gain = float(gain)
        self.model = mujoco.MjModel.from_xml_string(XML)
        self.data = mujoco.MjData(self.model)
        self._mujoco = mujoco

    def state(self) -> np.ndarray:
        return self.data.qpos[:2].copy()

    def set_state(self, x: np.ndarray) -> None:
        self.data.qpos[:2] = x
        self._mujoco.mj_kinematics(self.model, self.data)

    def drift(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(2)

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        return np.diag([1.0, self.gain * x[0]])

    def task(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)

    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        return np.eye(2)

    def compute_phi_derivatives(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros((2, 2, 2))
        out[0, 1, 1] = self.gain  # d phi / d x_1; phi does not depend on x_2
        return out

    def step(self, u: np.ndarray, dt: float) -> None:
        """Exact for the first coordinate; the second with the midpoint of x_1 (x_1 is linear
        in time under a held u)."""
        x = self.state()
        x1_mid = x[0] + 0.5 * dt * u[0]
        self.set_state(x + dt * np.array([u[0], self.gain * x1_mid * u[1]]))


@dataclass
class PointRobotConfig:
    gain: float
    initial_state: np.ndarray

    @property
    def components(self) -> list[str]:
        return ["x", "y"]


class PointRobotCase(mjcbf.scenario.Case):
    name = "point_robot"
    description = "a point robot whose second actuator loses authority on the line x = 0"
    barrier_types = ("eigenvalue",)
    metric_keys = ("time_near_singular_line_s",)
    presenter = "point_robot_case:PointRobotPresenter"

    def parse_system(self, sec: Section, base: Path) -> PointRobotConfig:
        return PointRobotConfig(
            gain=sec.number("gain", 1.0, min=0, strict_min=True, unit="1/m"),
            initial_state=sec.vector("initial_state", 2, unit="m"),
        )

    def input_count(self, cfg: PointRobotConfig) -> int:
        return 2

    def parse_reference(self, ctl: Section, cfg: PointRobotConfig):
        return parse_waypoints(ctl, lambda wp: wp.vector("target", 2, unit="m"))

    def build_system(self, scn) -> PointRobot:
        robot = PointRobot(scn.system.gain)
        robot.set_state(scn.system.initial_state)
        return robot

    def extra_metrics(self, scn, setup, rollout) -> dict:
        near = np.abs(rollout.x[:, 0]) < 0.05 if rollout.steps else np.zeros(0, bool)
        return {"time_near_singular_line_s": float(near.sum() * rollout.dt)}


class PointRobotPresenter(Presenter):
    """The application's side of the case: the default figures and video, one summary line."""

    summary_keys = (("time_near_singular_line_s", "time near the singular line [s]"),)


SCENARIO = """
name: point_robot_crossing
description: the point robot sent across its singular line
system:
  type: point_robot
  gain: 1.0
  initial_state: [-0.6, 0.0]
simulation:
  duration: 4.0
  control_dt: 0.01
controller:
  kp: 2.0
  waypoints:
    - target: [0.6, 0.8]
      until: 4.0
barrier:
  type: eigenvalue
  eps: 0.04
video:
  fps: 10
  width: 160
  height: 120
  camera: top
"""
