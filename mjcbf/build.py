"""Scenario -> plain objects: system, nominal controller, barriers, safety filter."""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjcbf.barriers import Barrier, EigenvalueBarrier, TwoLinkAnalyticBarrier
from mjcbf.class_k import CLASS_K_TYPES
from mjcbf.controllers import TaskSpaceController
from mjcbf.qp import QpError
from mjcbf.references import PathReference, Waypoint, WaypointReference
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
    warnings: list[str]


def default_cache_dir() -> Path:
    """Where singular maps are cached: $MJCBF_CACHE_DIR, else ~/.cache/mjcbf."""
    env = os.environ.get("MJCBF_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjcbf"


def build_system(scn: Scenario) -> ControlAffineSystem:
    cfg = scn.system
    try:
        model = mujoco.MjModel.from_xml_path(str(cfg.model))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "cannot load"
        raise ScenarioError(f"{scn.file}: system.model: {cfg.model}: {first}") from None
    camera = scn.video.camera
    if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ScenarioError(
            f"{scn.file}: video.camera: camera '{camera}' does not exist in {cfg.model.name}; "
            f"available cameras: {names}"
        )
    if scn.system_type == "magnetic_needle":
        return _build_needle(scn, model)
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


def _build_needle(scn: Scenario, model: mujoco.MjModel) -> ControlAffineSystem:
    from mjcbf.systems.magnetic_needle import MagneticNeedle

    cfg = scn.system
    try:
        system = MagneticNeedle(
            model,
            coils_of(scn),
            cfg.needle_moment,
            cfg.c_t,
            cfg.c_r,
            physics_dt=cfg.physics_dt,
            dynamics=cfg.dynamics,
        )
    except ModelError as exc:
        raise ScenarioError(f"{scn.file}: system.model: {exc}") from None
    system.set_state(cfg.initial_state)
    return system


def coils_of(scn: Scenario):
    from mjcbf.magnetics import CoilArray

    return CoilArray(scn.system.coil_positions, scn.system.coil_moments)


# Obstacles built from one map and alpha, shared by the runs of one process (immutable).
_OBSTACLES: dict[tuple, object] = {}


def build_singular_map(scn: Scenario, cache_dir: Path | None = None, progress=None):
    """The scenario's singular map (cached on disk, keyed by every parameter)."""
    from mjcbf.singular_map import MapGrid
    from mjcbf.singular_map import build_singular_map as _build

    cfg, mc = scn.system, scn.barrier.map
    grid = MapGrid(cfg.workspace_radius, mc.nx, mc.ny, mc.ntheta)
    return _build(
        coils_of(scn),
        cfg.needle_moment,
        cfg.c_t,
        cfg.c_r,
        grid,
        mc.threshold,
        cache_dir=cache_dir or default_cache_dir(),
        progress=progress,
    )


def build_singular_obstacles(scn: Scenario, log=None):
    from mjcbf.singular_set import SingularObstacles

    smap = build_singular_map(scn)
    key = (smap.key, scn.barrier.alpha)
    if key not in _OBSTACLES:
        if log is not None:
            print(
                f"meshing the singular set: {len(smap.points)} map points, tiled over one "
                f"theta period (alpha {scn.barrier.alpha:g})",
                file=log,
            )
        t0 = time.perf_counter()
        geometry = SingularObstacles.from_map(smap, scn.barrier.alpha)
        if log is not None:
            n_mesh = sum(o.kind == "mesh" for o in geometry.obstacles.obstacles)
            print(
                f"  {n_mesh} mesh obstacles, "
                f"{len(geometry.obstacles.obstacles) - n_mesh} point obstacles, "
                f"{geometry.obstacles.n_triangles} triangles in "
                f"{time.perf_counter() - t0:.2f} s",
                file=log,
            )
        _OBSTACLES[key] = geometry
    return smap, _OBSTACLES[key]


def build_barriers(scn: Scenario, system: ControlAffineSystem) -> list[Barrier]:
    cfg = scn.barrier
    if cfg.type == "singular_set":
        from mjcbf.singular_set import SingularSetBarrier

        _, geometry = build_singular_obstacles(scn, log=sys.stderr)
        return [SingularSetBarrier(geometry, cfg.delta, cfg.activation_distance, cfg.max_rows)]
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
            single_row_closed_form=f.single_row_closed_form,
            active_set_guess=f.active_set_guess,
        )
    except QpError as exc:
        raise ScenarioError(f"{scn.file}: filter.solver: {exc}") from None


def build_reference(scn: Scenario):
    c = scn.controller
    if c.path is not None:
        p = c.path
        return PathReference(p.points, p.speed, p.orientation, p.start_time)
    return WaypointReference([Waypoint(w.target, w.until) for w in c.waypoints])


def build_controller(scn: Scenario, system: ControlAffineSystem) -> TaskSpaceController:
    return TaskSpaceController(system, build_reference(scn), scn.controller.kp)


def check_setup(scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]) -> list[str]:
    """Warnings about a scenario that runs but may not do what the user expects."""
    warnings = []
    x0 = system.state()
    h0 = np.concatenate([b.evaluate(system, x0).h for b in barriers]) if barriers else []
    sigma0 = float(np.linalg.svd(system.compute_phi(x0), compute_uv=False)[-1])
    threshold = scn.barrier.map.threshold if scn.barrier.type == "singular_set" else None
    if threshold is not None and sigma0 < threshold:
        # The distance barrier measures the distance to the set's surface, unsigned: from
        # inside, its gradient points deeper in, so the filter cannot drive the needle out.
        warnings.append(
            f"{scn.file}: system.initial_state: the initial state lies in the singular set "
            f"(sigma_min = {sigma0:.2g} < barrier.map.threshold {threshold:g} m/s per A): the "
            "distance barrier keeps the needle off the set's surface but cannot drive it out "
            "from inside; start outside the set (metrics: min_sigma)"
        )
    elif sigma0 < 1e-9:
        # Only a violated row with no input gradient (the eigenvalue barriers at their
        # singularity) makes the QP infeasible; a distance barrier still has one.
        stuck = False
        for b in barriers:
            bv = b.evaluate(system, x0)
            lgh = np.linalg.norm(bv.grad @ system.input_matrix(x0), axis=1)
            stuck |= bool(np.any((bv.h < 0) & (lgh < 1e-12)))
        then = (
            "no input can move the barrier there at first order; without filter.slack_penalty "
            "the filtered run stops at the first QP"
            if stuck
            else "the filter drives it out (metrics: recovered_at_s)"
        )
        warnings.append(
            f"{scn.file}: system.initial_state: the initial state is singular "
            f"(sigma_min = {sigma0:.2g}): {then}"
        )
    elif len(h0) and np.min(h0) < 0:
        warnings.append(
            f"{scn.file}: system.initial_state: the initial state is outside the safe set "
            f"(min h = {np.min(h0):.3g}); the filter drives it back (metrics: recovered_at_s)"
        )
    if isinstance(system, MujocoArm) and scn.controller.waypoints:
        reach = sum(system.planar_link_lengths())
        anchor = system.first_joint_anchor()
        for k, w in enumerate(scn.controller.waypoints):
            dist = float(np.linalg.norm(w.target[system.position_index] - anchor))
            if dist > reach + 1e-9:
                warnings.append(
                    f"{scn.file}: controller.waypoints[{k}].target: {dist:.3g} m from the first "
                    f"joint, beyond the arm's reach ({reach:.3g} m); the arm will stretch toward "
                    "it, into the singularity"
                )
    return warnings


def check_barrier_satisfiable(scn: Scenario, system: ControlAffineSystem) -> None:
    """Refuse an eps no state can meet (lambda_i >= eps nowhere): the run could only fail."""
    cfg = scn.barrier
    if cfg.type not in ("two_link_analytic", "eigenvalue"):
        return
    if cfg.type == "two_link_analytic":
        from mjcbf.barriers import two_link_eigenvalues

        l1, l2 = system.planar_link_lengths()
        best = float(np.max(two_link_eigenvalues(np.linspace(-np.pi, np.pi, 20001), l1, l2)[0]))
        how = "its largest value over q2"
    else:
        rng = np.random.default_rng(0)
        samples = rng.uniform(-np.pi, np.pi, (2000, system.n_state))
        best = max(float(np.linalg.eigvalsh(_gram(system.compute_phi(q)))[0]) for q in samples)
        how = "the largest over 2000 sampled states"
    if cfg.eps >= best:
        raise ScenarioError(
            f"{scn.file}: barrier.eps: {cfg.eps:g} can never be satisfied: lambda_1 of this "
            f"model is at most {best:.4g} ({how}); choose eps below it"
        )


def _gram(phi: np.ndarray) -> np.ndarray:
    from mjcbf.singularity import compute_gram

    return compute_gram(phi)


def build(scn: Scenario, cbf: bool = True) -> Setup:
    system = build_system(scn)
    check_barrier_satisfiable(scn, system)
    barriers = build_barriers(scn, system)
    flt = build_filter(scn, system, barriers) if cbf else None
    warnings = check_setup(scn, system, barriers)
    system.set_state(scn.system.initial_state)  # the checks must leave no trace
    return Setup(scn, system, build_controller(scn, system), barriers, flt, warnings)
