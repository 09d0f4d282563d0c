"""The arm case (``system.type: mujoco_arm``): any MJCF arm driven as qdot = u."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from mjcbf.barriers.types import BarrierType
from mjcbf.case import BenchSettings, Case
from mjcbf.cases.arm.two_link import TwoLinkAnalyticType
from mjcbf.exceptions import ModelError, ScenarioError

if TYPE_CHECKING:
    from mjcbf.app.build import Setup
    from mjcbf.barriers.base import Barrier
    from mjcbf.cases.arm.config import ArmConfig
    from mjcbf.cases.arm.system import MujocoArm
    from mjcbf.scenario.model import Scenario, WaypointsConfig
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem


class ArmCase(Case):
    """Registered as ``mujoco_arm``. Heavy modules (mujoco) load when a scenario is read, not
    when the case registers."""

    name = "mujoco_arm"
    description = "a MuJoCo arm's joints as the inputs (qdot = u), a site's pose as the task"
    barrier_types = ("two_link_analytic", "eigenvalue")
    bench = BenchSettings(
        quick_overrides=("simulation.duration=2.0", "video.duration=0.5"),
        rollout_repeats=5,
        filter_target_us=30.0,
        run_with_video_target_s=10.0,
        render_benchmark=True,
    )

    def own_barrier_types(self) -> list[BarrierType]:
        return [TwoLinkAnalyticType()]

    # --- the scenario ---------------------------------------------------------------------
    def parse_system(self, sec: Section, base: Path) -> ArmConfig:
        from mjcbf.cases.arm.config import parse_arm

        return parse_arm(sec, base)

    def input_count(self, cfg: ArmConfig) -> int:
        return len(cfg.initial_state)

    def parse_reference(self, ctl: Section, cfg: ArmConfig) -> WaypointsConfig:
        from mjcbf.cases.arm.config import waypoint_target
        from mjcbf.scenario.loader import parse_waypoints

        # quat / rpy for rotation rows
        return parse_waypoints(ctl, lambda wp: waypoint_target(wp, cfg.components))

    # --- building -------------------------------------------------------------------------
    def build_system(self, scn: Scenario) -> MujocoArm:
        from mjcbf.cases.arm.system import MujocoArm
        from mjcbf.models import load_model

        cfg = scn.system
        model = load_model(scn, cfg.model)
        try:
            system = MujocoArm(model, site=cfg.site, joints=cfg.joints, components=cfg.components)
        except ModelError as exc:
            text = str(exc)
            key = "site" if "site" in text else "joints" if "joint" in text else "task_components"
            raise ScenarioError(f"{scn.file}: system.{key}: {exc}") from None
        if len(cfg.initial_state) != system.n_state:
            raise ScenarioError(
                f"{scn.file}: system.initial_state: must have {system.n_state} entries "
                f"(one per joint {system.joint_names}), got {len(cfg.initial_state)}"
            )
        system.set_state(cfg.initial_state)
        return system

    def setup_warnings(
        self, scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
    ) -> list[str]:
        """A waypoint beyond the arm's reach: the arm will stretch into the singularity."""
        from mjcbf.cases.arm.system import MujocoArm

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

    # --- outputs --------------------------------------------------------------------------
    def render_video(
        self,
        scn: Scenario,
        setup: Setup,
        rollout: Rollout,
        path: Path,
        log: TextIO,
        render_times_ns: list[int] | None = None,
    ) -> int:
        from mjcbf.cases.arm.system import MujocoArm
        from mjcbf.cases.arm.video import render_arm_video

        system = setup.system
        assert isinstance(system, MujocoArm)
        return render_arm_video(
            scn, system, rollout, path, log=log, render_times_ns=render_times_ns
        )
