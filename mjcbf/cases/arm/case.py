"""The arm case (``system.type: mujoco_arm``): any MJCF arm driven as qdot = u."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.cases.arm.two_link import TwoLinkAnalyticType
from mjcbf.scenario.barrier_types import BarrierType
from mjcbf.scenario.case import Case
from mjcbf.scenario.schema import short_repr

if TYPE_CHECKING:
    from mjcbf.barriers.base import Barrier
    from mjcbf.cases.arm.config import ArmConfig
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario, WaypointsConfig
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem
    from mjcbf.systems.mujoco_arm import MujocoArm


class ArmCase(Case):
    """Registered as ``mujoco_arm``. Heavy modules (mujoco) load when a scenario is read, not
    when the case registers."""

    name = "mujoco_arm"
    description = "a MuJoCo arm's joints as the inputs (qdot = u), a task point's pose the task"
    presenter = "mjcbf.app.presenters.arm:PRESENTER"
    barrier_types = ("two_link_analytic", "eigenvalue")
    #: [steps], [rad or m]: every run, with or without the filter (0 where no joint is limited)
    metric_keys = ("joint_range_violation_steps", "max_joint_range_violation")

    def own_barrier_types(self) -> list[BarrierType]:
        return [TwoLinkAnalyticType()]

    # --- the scenario ---------------------------------------------------------------------
    def parse_system(self, sec: Section, base: Path) -> ArmConfig:
        from mjcbf.cases.arm.config import parse_arm

        return parse_arm(sec, base)

    def input_count(self, cfg: ArmConfig) -> int:
        return len(cfg.chosen_joints)

    def parse_reference(self, ctl: Section, cfg: ArmConfig) -> WaypointsConfig:
        from mjcbf.cases.arm.config import parse_arm_reference

        return parse_arm_reference(ctl, cfg)

    def build_controller(self, scn: Scenario, system: ControlAffineSystem):
        """The task-space controller with the arm's joint-space objectives: the posture
        (redundant arms), joint paths (``interpolate: joint``) and the escape."""
        from mjcbf.cases.arm.config import ArmWaypointsConfig
        from mjcbf.control.controllers import JointSpaceAwareController
        from mjcbf.control.joint_space import Posture
        from mjcbf.systems.mujoco_arm import MujocoArm

        ref = scn.controller.reference
        assert isinstance(system, MujocoArm) and isinstance(ref, ArmWaypointsConfig)
        if system.plant == "torque":  # operational-space PD on the torques
            from mjcbf.cases.arm.torque import TorqueTaskController

            return TorqueTaskController(system, ref.build(), scn.controller.kp)
        margin = float(getattr(scn.barrier, "joint_limit_margin", 0.0) or 0.0)
        lo, hi = system.joint_limits()
        inner_lo, inner_hi = lo + margin, hi - margin

        def inside(q):  # the reference never asks beyond the ranges (less the margin)
            return None if q is None else np.clip(q, inner_lo, np.maximum(inner_hi, inner_lo))

        joints = [inside(q) for q in ref.joints]
        q0 = system.state()
        # a waypoint whose joints lie beyond the ranges is reached in another configuration:
        # no posture pulls toward its (clipped) joints, which would hold a joint on its row
        feasible = [
            q is not None and bool(np.all((q >= inner_lo) & (q <= inner_hi))) for q in ref.joints
        ]
        posture = None
        if ref.posture is not None:
            target = ref.posture.target
            if isinstance(target, str):
                start = inside(q0)

                def at(t: float, k: int, word: str = target) -> np.ndarray | None:
                    if word != "waypoint" or k >= len(joints) or joints[k] is None:
                        return start
                    return joints[k] if feasible[k] else None

                posture = Posture(at, ref.posture.gain)
            else:
                posture = Posture(inside(np.asarray(target, dtype=float)), ref.posture.gain)
        planner = None
        eps = getattr(scn.barrier, "eps", None)
        if eps:  # a detour planner needs the filter's threshold sqrt(eps)
            from mjcbf.control.detour import DetourPlanner

            planner = DetourPlanner(
                scn.system.arm(),
                inner_lo,
                inner_hi,
                float(np.sqrt(eps)),
                speed_limit=scn.filter.velocity_limit,
            )
        return JointSpaceAwareController(
            system,
            ref.build(),
            scn.controller.kp,
            kinematics=scn.system.arm(),
            joints=joints,
            posture=posture,
            interpolate=ref.interpolate,
            escape=ref.escape,
            speed_limit=scn.filter.velocity_limit,
            dt=scn.control_dt,
            planner=planner,
        )

    def parse_mismatch(self, sec: Section, cfg: ArmConfig) -> dict[str, float | str]:
        """``link_scale``: every link of the plant (each body's offset from its parent below the
        first chosen joint's body, and the task point's offset) this many times the model's."""
        value = sec.number("link_scale", None, min=0, strict_min=True)
        return {"link_scale": value} if value is not None and value != 1.0 else {}

    def build_plant(self, scn: Scenario, system: ControlAffineSystem) -> ControlAffineSystem:
        from mjcbf.systems.mujoco_arm import MujocoArm, scaled_links

        assert isinstance(system, MujocoArm) and scn.faults is not None
        scale = float(scn.faults.model_mismatch.get("link_scale", 1.0))
        cfg = scn.system
        offset = None if cfg.offset is None else np.asarray(cfg.offset) * scale
        plant = MujocoArm(
            scaled_links(system, scale),
            site=cfg.site,
            joints=cfg.chosen_joints,
            components=cfg.components,
            body=cfg.body,
            offset=offset,
            plant=cfg.plant,
        )
        plant.set_state(system.state())
        return plant

    # --- building -------------------------------------------------------------------------
    def build_system(self, scn: Scenario) -> MujocoArm:
        from mjcbf.scenario.models import load_model
        from mjcbf.systems.mujoco_arm import MujocoArm

        cfg = scn.system
        if cfg.plant == "torque":  # the servos on the chosen joints made motors
            from mjcbf.cases.arm.torque import motor_model
            from mjcbf.exceptions import ScenarioError

            if scn.faults is not None:
                raise ScenarioError(
                    f"{scn.file}: faults: not supported with system.plant: torque (the "
                    "torque filter and its nominal read the simulated arm's own state)"
                )

            model = motor_model(cfg.model, cfg.chosen_joints)
        else:
            model = load_model(scn, cfg.model)
        system = MujocoArm(  # the names were checked when the scenario was read
            model,
            site=cfg.site,
            joints=cfg.chosen_joints,
            components=cfg.components,
            body=cfg.body,
            offset=cfg.offset,
            plant=cfg.plant,
        )
        system.set_state(cfg.initial_state)
        return system

    def build_filter(
        self, scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
    ) -> object | None:
        """``plant: torque``: the torque-level filter (mjcbf.cases.arm.torque); else None."""
        from mjcbf.systems.mujoco_arm import MujocoArm

        assert isinstance(system, MujocoArm)
        if system.plant != "torque":
            return None
        from mjcbf.cases.arm.torque import TorqueFilterAdapter

        return TorqueFilterAdapter(scn, system, barriers)

    def setup_warnings(
        self, scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
    ) -> list[str]:
        """A waypoint beyond the arm's reach (the arm will stretch into the singularity)."""
        from mjcbf.systems.mujoco_arm import MujocoArm

        assert isinstance(system, MujocoArm)
        warnings = []
        reach = sum(system.planar_link_lengths())
        anchor = system.first_joint_anchor()
        for k, w in enumerate(scn.controller.waypoints or []):
            dist = float(np.linalg.norm(w.target[system.position_index] - anchor))
            if dist > reach + 1e-9:
                warnings.append(
                    f"{scn.file}: controller.waypoints[{k}].target: {dist:.3g} m from the first "
                    f"joint, beyond the arm's reach ({reach:.3g} m); the arm will stretch toward "
                    "it, into the singularity"
                )
        return warnings

    def setup_notes(self, scn: Scenario, system: ControlAffineSystem) -> list[str]:
        from mjcbf.systems.mujoco_arm import MujocoArm

        assert isinstance(system, MujocoArm)
        notes = []
        if scn.system.joints is None:
            notes.append(
                f"system.joints: {short_repr(system.joint_names)} (not given: the hinge and slide "
                "joints on "
                f"the chain from the world to {system.task_point})"
            )
        if not scn.system.components_given:
            notes.append(
                f"system.task_components: {system.components} (not given: the position "
                "components the chosen joints move the task point in, from the model's joint "
                "axes)"
            )
        m = system.model
        ignored = [
            f"{n} {what}"
            for n, what in (
                (m.nu, "actuators"),
                (m.neq, "equality constraints"),
                (m.ntendon, "tendons"),
            )
            if n
        ]
        if ignored and system.plant == "kinematic" and not scn.system.plant_given:
            notes.append(
                f"system.plant: kinematic: the model's {', '.join(ignored)} are not simulated, "
                "qdot = u on the chosen joints (the others hold still); plant: actuated runs the "
                "model's dynamics through its servos, plant: torque through motors"
            )
        return notes

    # --- outputs --------------------------------------------------------------------------
    def extra_metrics(self, scn: Scenario, setup: Setup, rollout: Rollout) -> dict:
        """How often and how far the joints left their ranges (the model's, without margin)."""
        from mjcbf.systems.mujoco_arm import MujocoArm

        assert isinstance(setup.system, MujocoArm)
        lo, hi = setup.system.joint_limits()
        outside = np.maximum(lo - rollout.x, rollout.x - hi) if rollout.steps else np.zeros((0, 1))
        worst = outside.max(axis=1) if outside.size else np.zeros(0)
        out = {
            "joint_range_violation_steps": int(np.sum(worst > 0.0)),
            "max_joint_range_violation": float(max(worst.max(initial=0.0), 0.0)),
            "plant": setup.system.plant,
        }
        servos = setup.system.servos
        if servos is not None:  # how far the servos lagged behind the commanded motion
            out["max_tracking_lag"] = servos.max_lag
        out.update(self._deadlock(scn, setup, rollout))
        return out

    @staticmethod
    def _deadlock(scn: Scenario, setup: Setup, rollout: Rollout) -> dict:
        """Stuck time, stuck rows, reached waypoints (mjcbf.sim.deadlock), and the escapes."""
        from mjcbf.sim.deadlock import deadlock_metrics

        system = setup.system
        ref = scn.controller.reference
        targets = ref.build()
        goal = np.array([targets(t)[0] for t in rollout.t]).reshape(rollout.z.shape)
        error = np.array(
            [system.task_error(g, z) for g, z in zip(goal, rollout.z, strict=True)]
        ).reshape(rollout.z.shape)
        pos, rot = system.task_split()
        out = deadlock_metrics(rollout, error, ref.segment_ends, pos, rot, scn.controller.kp)
        escapes = getattr(setup.controller, "escapes", [])
        out["escapes"] = [{"t": t, "waypoint": k} for t, k in escapes]
        out["detours"] = list(getattr(setup.controller, "plans", []))  # (planned, or tried)
        return out

    def sweep_metric_keys(self, scn: Scenario) -> tuple[str, ...]:
        """The joint-range columns only where a chosen joint is limited (else they are 0)."""
        return self.metric_keys if scn.system.limited else ()
