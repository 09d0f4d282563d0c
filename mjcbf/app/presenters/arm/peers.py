"""``mjcbf bench``'s peer section for arms: mink's differential IK on the same model, the same
waypoints and the same rates, timed per step like mjcbf's (mjcbf.app.bench.step).

mink (when installed) runs a FrameTask on the scenario's task point toward each waypoint's pose
(gain = kp * dt: the velocity kp * error, as mjcbf's nominal asks), with ConfigurationLimit (the
model's joint ranges) and VelocityLimit (the scenario's ``filter.velocity_limit``), DAQP as its
QP solver; once as is, and once with mjcbf's barrier as a mink Limit
(``mjcbf.integrations.mink.SingularityLimit``, the scenario's eps and gamma). Then mjcbf's
torque-level step on the torque-controlled arm (``torque_peer``). A step is
``set_target`` at a new waypoint, ``solve_ik`` and ``integrate_inplace``. sigma_min is read
after each step, outside the timing. Needs a 6-D pose task (x, y, z, rx, ry, rz).
"""

from __future__ import annotations

import bisect
import importlib.util
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

POSE = ("x", "y", "z", "rx", "ry", "rz")
#: the task point's site in the model mink uses, when the scenario names a body and offset
POINT_SITE = "mjcbf_task_point"


def bench_peers(scn: Scenario) -> list[Any] | dict[str, str]:
    """mink's steppers (alone, and with SingularityLimit) on the scenario's path; [] when the
    task is not the full pose; {'skipped': why} when mink is not installed."""
    if importlib.util.find_spec("mink") is None or importlib.util.find_spec("daqp") is None:
        return {"skipped": "mink is not installed (pip install 'mjcbf[mink]')"}
    if sorted(scn.system.components) != sorted(POSE):
        return []
    if scn.barrier.eps is None:
        return {"skipped": "the barrier has no eps for SingularityLimit to keep"}
    model, frame = _model_with_frame(scn)
    steppers: list[Any] = [
        MinkStepper(scn, model, frame, with_barrier=False),
        MinkStepper(scn, model, frame, with_barrier=True),
    ]
    torque = _torque_stepper(scn)
    if torque is not None:
        steppers.append(torque)
    return steppers


def _torque_stepper(scn: Scenario) -> Any:
    """mjcbf's torque-level step on the same path, where the model's servos on the chosen
    joints can become motors (mjcbf.app.presenters.arm.torque_peer); else None."""
    from mjcbf.app.presenters.arm.torque_peer import TorqueStepper
    from mjcbf.exceptions import ModelError

    try:
        return TorqueStepper(scn)
    except ModelError:
        return None


def _model_with_frame(scn: Scenario) -> tuple[mujoco.MjModel, str]:
    """The scenario's model and the name of a site at its task point (added for a body)."""
    cfg = scn.system
    if cfg.site is not None:
        return mujoco.MjModel.from_xml_path(str(cfg.model)), cfg.site
    spec = mujoco.MjSpec.from_file(str(cfg.model))
    offset = [0.0, 0.0, 0.0] if cfg.offset is None else [float(v) for v in cfg.offset]
    spec.body(cfg.body).add_site(name=POINT_SITE, pos=offset)
    return spec.compile(), POINT_SITE


class MinkStepper:
    """mink's differential-IK step on the scenario's path (see the module docstring)."""

    def __init__(
        self, scn: Scenario, model: mujoco.MjModel, frame: str, with_barrier: bool
    ) -> None:
        import mink

        from mjcbf.integrations.mink import SingularityLimit
        from mjcbf.systems.mujoco_arm import MujocoArm

        self.key = "mink_singularity_limit" if with_barrier else "mink"
        self._mink, self.model, self.frame = mink, model, frame
        cfg = scn.system
        self.probe = MujocoArm(model, site=frame, joints=cfg.chosen_joints, components=list(POSE))
        self.dt = scn.control_dt
        waypoints = scn.controller.waypoints or []
        index = {c: i for i, c in enumerate(cfg.components)}
        self.targets = [
            mink.SE3.from_rotation_and_translation(
                mink.SO3.exp(np.array([w.target[index[c]] for c in ("rx", "ry", "rz")])),
                np.array([w.target[index[c]] for c in ("x", "y", "z")]),
            )
            for w in waypoints
        ]
        self.ends = [float(w.until) for w in waypoints]
        self.kp = float(np.mean(scn.controller.kp))
        self.limits: list[Any] = [mink.ConfigurationLimit(model)]
        vmax = scn.filter.velocity_limit
        if vmax is not None:
            per_joint = np.broadcast_to(np.asarray(vmax, dtype=float), (len(cfg.chosen_joints),))
            rates = dict(zip(cfg.chosen_joints, per_joint.tolist(), strict=True))
            self.limits.append(mink.VelocityLimit(model, rates))
        if with_barrier:
            eps = scn.barrier.eps
            if eps is None:  # bench_peers skips such scenarios
                raise ValueError("MinkStepper with_barrier needs a barrier with eps")
            gamma = float(getattr(scn.barrier, "gamma", 1.0))
            self.limits.append(SingularityLimit(model, frame, eps=eps, gamma=gamma))
        self.q0 = model.qpos0.copy()
        self.q0[self.probe.qpos_adr] = cfg.initial_state
        self.min_sigma = np.inf

    def reset(self) -> None:
        mink = self._mink
        self.conf = mink.Configuration(self.model)
        self.conf.update(self.q0)
        self.task = mink.FrameTask(
            self.frame, "site", position_cost=1.0, orientation_cost=1.0, gain=self.kp * self.dt
        )
        self.segment = -1

    def step(self, i: int) -> None:
        k = min(bisect.bisect_right(self.ends, i * self.dt), len(self.targets) - 1)
        if k != self.segment:
            self.task.set_target(self.targets[k])
            self.segment = k
        v = self._mink.solve_ik(self.conf, [self.task], self.dt, solver="daqp", limits=self.limits)
        self.conf.integrate_inplace(v, self.dt)

    def after_step(self, i: int) -> None:
        sigma = float(self.probe.phi_svd(self.conf.q[self.probe.qpos_adr])[1][-1])
        self.min_sigma = min(self.min_sigma, sigma)

    def summary(self) -> dict[str, Any]:
        return {"limits": [type(lim).__name__ for lim in self.limits], "min_sigma": self.min_sigma}
