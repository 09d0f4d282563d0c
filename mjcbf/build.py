"""Scenario -> plain objects: system, nominal controller, barriers, safety filter."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjcbf.barriers import Barrier, EigenvalueBarrier, TwoLinkAnalyticBarrier
from mjcbf.class_k import CLASS_K_TYPES
from mjcbf.controllers import TaskSpaceController
from mjcbf.qp import QpError
from mjcbf.references import Waypoint, WaypointReference
from mjcbf.safety_filter import SafetyFilter
from mjcbf.scenario import Scenario
from mjcbf.schema import ScenarioError
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.mujoco_arm import ModelError, MujocoArm


@dataclass
class Setup:
    """Everything one run needs, freshly built (runs never share state)."""

    scenario: Scenario
    system: ControlAffineSystem
    controller: TaskSpaceController
    barriers: list[Barrier]
    safety_filter: SafetyFilter | None


def build_system(scn: Scenario) -> ControlAffineSystem:
    cfg = scn.system
    try:
        model = mujoco.MjModel.from_xml_path(str(cfg.model))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "cannot load"
        raise ScenarioError(f"{scn.file}: system.model: {cfg.model}: {first}") from None
    try:
        system = MujocoArm(model, site=cfg.site, joints=cfg.joints, components=cfg.components)
    except ModelError as exc:
        key = (
            "site" if "site" in str(exc) else "joints" if "joint" in str(exc) else "task_components"
        )
        raise ScenarioError(f"{scn.file}: system.{key}: {exc}") from None
    if len(cfg.initial_state) != system.n_state:
        raise ScenarioError(
            f"{scn.file}: system.initial_state: must have {system.n_state} entries "
            f"(one per joint {system.joint_names}), got {len(cfg.initial_state)}"
        )
    system.set_state(cfg.initial_state)
    return system


def build_barriers(scn: Scenario, system: ControlAffineSystem) -> list[Barrier]:
    cfg = scn.barrier
    if cfg.type == "two_link_analytic":
        lengths = system.planar_link_lengths() if isinstance(system, MujocoArm) else ()
        if len(lengths) != 2 or system.n_task != 2:
            raise ScenarioError(
                f"{scn.file}: barrier.type: 'two_link_analytic' needs a planar arm with 2 joints "
                f"and a 2-D task; use 'eigenvalue' for this model"
            )
        return [TwoLinkAnalyticBarrier(cfg.eps, *lengths)]
    return [EigenvalueBarrier(system.n_task, system.n_input, cfg.eps)]


def build_filter(
    scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
) -> SafetyFilter:
    f = scn.filter
    gamma_reg = None if f.gamma_reg is None else np.diag(f.gamma_reg)
    if gamma_reg is None and system.n_task < system.n_input:
        raise ScenarioError(
            f"{scn.file}: filter.gamma_reg: required when the task has fewer dimensions "
            f"({system.n_task}) than inputs ({system.n_input}): Q = phi^T W phi is singular"
        )
    try:
        return SafetyFilter(
            system,
            barriers,
            class_k=CLASS_K_TYPES[scn.barrier.class_k](scn.barrier.gamma),
            weight=None if f.weight is None else np.diag(f.weight),
            gamma_reg=gamma_reg,
            input_lower=f.input_lower,
            input_upper=f.input_upper,
            solver=f.solver,
            slack_penalty=f.slack_penalty,
            regularization=f.regularization,
        )
    except QpError as exc:
        raise ScenarioError(f"{scn.file}: filter.solver: {exc}") from None


def build_controller(scn: Scenario, system: ControlAffineSystem) -> TaskSpaceController:
    ref = WaypointReference([Waypoint(w.target, w.until) for w in scn.controller.waypoints])
    return TaskSpaceController(system, ref, scn.controller.kp)


def build(scn: Scenario, cbf: bool = True) -> Setup:
    system = build_system(scn)
    barriers = build_barriers(scn, system)
    flt = build_filter(scn, system, barriers) if cbf else None
    return Setup(scn, system, build_controller(scn, system), barriers, flt)
