"""``mjcbf bench``'s torque-level step for arms: the same model, waypoints and rate, torque
controlled, timed per step in lockstep with mjcbf's velocity-level step and mink's.

The scenario's model with motors in place of its servos on the chosen joints
(:func:`~mjcbf.systems.torque_model.with_motors`: the servos' force ranges as torque limits),
an operational-space PD toward each waypoint's pose, and the torque-level filter
(:class:`~mjcbf.filter.torque_filter.TorqueSafetyFilter`: the singularity at relative degree
two with the scenario's eps, raised 5 % in sigma for the samples, the joint ranges less the
scenario's margin, the scenario's joint speed limits). A step is ``dynamics.update``, the
nominal, the filter and the physics steps of one control period. The summary gives the filter
(``dynamics.update`` and ``TorqueSafetyFilter.filter``, the nominal excluded: its median), the
least sigma_min after every control period, and the relaxed steps.
"""

from __future__ import annotations

import bisect
import time
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

#: the samples keep sigma_min at (1 + this) sqrt(eps), the physics steps between at sqrt(eps)
SAMPLE_MARGIN = 0.05
#: the exponential CBF's gains [1/s] (both poles at -10 /s) and the speed rows' [1/s]
ALPHA, SPEED_ALPHA = 10.0, 50.0


class TorqueStepper:
    """The torque-level control step on the scenario's path (see the module docstring)."""

    key = "mjcbf_torque"

    def __init__(self, scn: Scenario) -> None:
        from mjcbf.systems.torque_model import with_motors

        cfg = scn.system
        self.scn = scn
        self.model = with_motors(cfg.model, cfg.chosen_joints)
        self.dt = scn.control_dt
        self.n_sub = max(1, int(round(self.dt / self.model.opt.timestep)))
        waypoints = scn.controller.waypoints or []
        self.targets = [np.asarray(w.target, dtype=float) for w in waypoints]
        self.ends = [float(w.until) for w in waypoints]
        self.min_sigma = np.inf
        self.filter_ns: list[int] = []
        self.relaxed = 0

    def reset(self) -> None:
        from mjcbf.barriers.second_order import (
            JointRangeBarrier,
            JointSpeedBarrier,
            SecondOrderEigenvalueBarrier,
        )
        from mjcbf.control.operational_space import OperationalSpaceController
        from mjcbf.filter.torque_filter import TorqueSafetyFilter
        from mjcbf.systems.arm_dynamics import ArmDynamics
        from mjcbf.systems.mujoco_arm import MujocoArm

        scn, cfg = self.scn, self.scn.system
        self.data = mujoco.MjData(self.model)
        self.arm = MujocoArm(
            self.model,
            site=cfg.site,
            joints=cfg.chosen_joints,
            components=cfg.components,
            body=cfg.body,
            offset=cfg.offset,
            data=self.data,
        )
        self.arm.set_state(cfg.initial_state)
        self.dyn = ArmDynamics(self.arm)
        if scn.barrier.eps is None:  # bench_peers skips such scenarios
            raise ValueError("TorqueStepper needs a barrier with eps")
        eps = float(scn.barrier.eps) * (1.0 + SAMPLE_MARGIN) ** 2
        barriers: list[Any] = [SecondOrderEigenvalueBarrier(eps, alpha1=ALPHA, alpha2=ALPHA)]
        margin = float(getattr(scn.barrier, "joint_limit_margin", 0.0) or 0.0)
        ranges = JointRangeBarrier.for_arm(self.dyn, margin=margin, alpha1=ALPHA, alpha2=ALPHA)
        if ranges is not None:
            barriers.append(ranges)
        if scn.filter.velocity_limit is not None:
            barriers.append(
                JointSpeedBarrier(scn.filter.velocity_limit, self.arm.n_state, alpha=SPEED_ALPHA)
            )
        self.flt = TorqueSafetyFilter(self.dyn, barriers)
        self.osc = OperationalSpaceController(self.dyn, kp=100.0, posture=self.arm.state())
        self.ids = self.dyn.actuator_ids

    def step(self, i: int) -> None:
        k = min(bisect.bisect_right(self.ends, i * self.dt), len(self.targets) - 1)
        t0 = time.perf_counter_ns()
        self.dyn.update()
        self._update_ns = time.perf_counter_ns() - t0
        res = self.flt.filter(self.osc.compute(self.targets[k]), update=False)
        self.data.ctrl[self.ids] = res.u
        self._last = res
        for _ in range(self.n_sub):
            mujoco.mj_step(self.model, self.data)

    def after_step(self, i: int) -> None:
        res = self._last
        self.filter_ns.append(self._update_ns + int(res.time_s * 1e9))  # the model's update too
        self.relaxed += res.status == "relaxed"
        q = self.data.qpos[self.arm.qpos_adr].copy()
        self.min_sigma = min(self.min_sigma, float(self.arm.phi_svd(q)[1][-1]))

    def summary(self) -> dict[str, Any]:
        us = np.asarray(self.filter_ns) / 1e3
        return {
            "definition": "dynamics.update(); u = filter.filter(osc.compute(z_ref)).u; "
            f"{self.n_sub} mj_step",
            "filter_median_us": float(np.median(us)) if us.size else None,
            "filter_p90_us": float(np.percentile(us, 90)) if us.size else None,
            "min_sigma": self.min_sigma,
            "relaxed_steps": self.relaxed,
            "physics_substeps": self.n_sub,
        }
