"""Scenario files: YAML -> validated Scenario, checked in full before the first step.

The sections every scenario has are read here; the case named by ``system.type`` reads its own
keys (``system``, the controller's reference, timing checks), and the barrier type named by
``barrier.type`` its keys of ``barrier`` (``mjcbf.scenario.registry``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from mjcbf.barriers.class_k import CLASS_K_TYPES
from mjcbf.control.baselines import parse_baseline_settings
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.model import (
    BarrierConfig,
    ControllerConfig,
    FaultsConfig,
    FilterConfig,
    Scenario,
    VideoConfig,
    WaypointConfig,
    WaypointsConfig,
)
from mjcbf.scenario.schema import Section, short_number, short_repr, short_text
from mjcbf.scenario.shipped import resolve_scenario
from mjcbf.scenario.yaml_reader import parse_yaml_value, read_yaml, yaml_problem
from mjcbf.systems.arguments import MAX_REGULARIZATION

if TYPE_CHECKING:
    from mjcbf.scenario.case import Case

QUALITY_PRESETS = ("fast", "high")
MAX_STEPS = 10_000_000  # control steps of one run (duration / control_dt)
CLASS_K_NAMES = tuple(CLASS_K_TYPES)


def apply_overrides(data: dict, overrides: list[str], file: Path) -> dict:
    """Apply ``KEY=VALUE`` overrides (dotted keys, YAML values) to the raw scenario."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(
                f"{file}: --set {short_repr(item)}: expected KEY=VALUE (e.g. barrier.eps=0.02)"
            )
        key, _, text = item.partition("=")
        try:
            value = parse_yaml_value(text) if text else None
        except yaml.YAMLError as exc:
            raise ScenarioError(
                f"{file}: --set {short_text(key)}: cannot parse value {short_repr(text)}: "
                f"{yaml_problem(exc)}"
            ) from None
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part) if isinstance(node, dict) else None
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ScenarioError(
                    f"{file}: --set {short_text(key)}: {short_repr(part)} is not a mapping"
                )
            node = nxt
        node[parts[-1]] = value
    return data


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file (raises ScenarioError on any mistake).
    ``path`` may be the bare name of a shipped scenario (``two_link_singularity``)."""
    path = resolve_scenario(path)
    data = apply_overrides(read_yaml(path), overrides or [], path)
    return parse_scenario(data, path)


def parse_scenario(data: dict, file: Path) -> Scenario:
    """A raw scenario mapping -> Scenario; ``file`` names it in errors and anchors its paths."""
    if isinstance(data, dict) and "base" in data and "system" not in data:
        raise ScenarioError(
            f"{file}: this is a sweep file (it has 'base:', no 'system:'), not a scenario: run it "
            "with 'mjcbf sweep'"
        )
    top = Section(data, file)
    name = top.string("name")
    description = top.string("description", "")
    case, sys_sec, system = _system(top, file.resolve().parent)
    d, m = len(system.components), case.input_count(system)
    duration, control_dt = _simulation(top, case, sys_sec, system)
    controller = _controller(top, case, system, d)
    barrier = _barrier(top, case, control_dt)
    flt = _filter(top, d, m)
    video = _video(top)
    baselines = parse_baseline_settings(top.section("baselines", None))
    faults = _faults(top, case, system, m)
    top.finish()
    return Scenario(
        name=name,
        description=description,
        file=file,
        system_type=case.name,
        system=system,
        duration=duration,
        control_dt=control_dt,
        controller=controller,
        barrier=barrier,
        filter=flt,
        video=video,
        raw=data,
        baselines=baselines,
        faults=faults,
    )


def _faults(top: Section, case: Case, system: Any, m: int) -> FaultsConfig | None:
    """The optional ``faults`` section (see mjcbf.sim.faults); None when absent."""
    top.raw("faults", None)  # asked for in every scenario: listed among the allowed keys
    if not top.has("faults"):
        return None
    sec = top.section("faults")
    n = case.state_count(system)
    noise = sec.vector("measurement_noise", n, None, min=0, unit="state units")
    limit = sec.vector("actuator_limit", m, None, min=0, strict_min=True, unit="input units")
    mismatch_sec = sec.section("model_mismatch", None)
    cfg = FaultsConfig(
        seed=sec.integer("seed", 0, min=0, max=2**63 - 1),
        measurement_noise=noise if noise is not None and np.any(noise > 0) else None,
        control_delay=sec.integer("control_delay", 0, min=0, max=MAX_STEPS),
        actuator_limit=limit,
        model_mismatch=case.parse_mismatch(mismatch_sec, system),
    )
    mismatch_sec.finish()
    sec.finish()
    return cfg


def _system(top: Section, base: Path) -> tuple[Case, Section, Any]:
    from mjcbf.scenario import registry

    sec = top.section("system")
    case = registry.get_case(sec.choice("type", registry.case_names()))
    system = case.parse_system(sec, base)
    sec.finish()
    return case, sec, system


def _simulation(top: Section, case: Case, sys_sec: Section, system: Any) -> tuple[float, float]:
    sim = top.section("simulation")
    duration = sim.number("duration", min=0, strict_min=True, unit="s")
    control_dt = sim.number("control_dt", min=0, strict_min=True, unit="s")
    ratio = duration / control_dt
    if not ratio <= MAX_STEPS:  # also inf: the arrays of a run are allocated up front
        sim.fail(
            "duration",
            f"gives {short_number(ratio)} control steps of control_dt ({control_dt:g} s); at most "
            f"{MAX_STEPS:,} are allowed",
        )
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        sim.fail("duration", f"must be an integer multiple of control_dt ({control_dt:g} s)")
    case.check_timing(sim, sys_sec, system, control_dt)
    sim.finish()
    return duration, control_dt


def _controller(top: Section, case: Case, system: Any, d: int) -> ControllerConfig:
    ctl = top.section("controller")
    kp = ctl.vector("kp", d, min=0, strict_min=True, unit="1/s")
    reference = case.parse_reference(ctl, system)
    ctl.finish()
    return ControllerConfig(kp, reference)


def parse_waypoints(ctl: Section, target: Callable[[Section], np.ndarray]) -> WaypointsConfig:
    """``controller.waypoints``: each one's ``target`` read by ``target(section)`` and its
    ``until`` [s]; the times must increase."""
    waypoints = []
    for wp in ctl.sections("waypoints"):
        waypoints.append(WaypointConfig(target(wp), wp.number("until", unit="s")))
        wp.finish()
    for k in range(1, len(waypoints)):
        if waypoints[k].until <= waypoints[k - 1].until:
            ctl.fail(
                f"waypoints[{k}].until",
                f"must be later than waypoints[{k - 1}].until "
                f"({waypoints[k - 1].until:g} s): 'until' times must increase",
            )
    return WaypointsConfig(waypoints)


def _barrier(top: Section, case: Case, control_dt: float) -> BarrierConfig:
    from mjcbf.scenario import registry

    bar = top.section("barrier")
    name = bar.choice("type", registry.barrier_type_names())
    allowed = registry.barrier_types_for(case)
    if name not in allowed:
        bar.fail("type", f"must be one of {allowed} for system type '{case.name}'")
    cfg = registry.get_barrier_type(name).parse(bar)
    bar.finish()
    _check_one_step(bar, cfg, control_dt)
    return cfg


def _check_one_step(bar: Section, cfg: BarrierConfig, control_dt: float) -> None:
    """The linear class-K function holds h >= 0 across one control step (h_next >= (1 - gamma
    dt) h, held at the samples) only while gamma * control_dt <= 1; beyond, the rows let h
    change sign within one step (gamma 1e12: min h -0.022 at 6.8e10 rad/s)."""
    gamma = getattr(cfg, "gamma", None)
    if gamma is None or getattr(cfg, "class_k", "linear") != "linear":
        return
    if gamma * control_dt > 1.0:
        bar.fail(
            "gamma",
            f"gamma * simulation.control_dt = {gamma * control_dt:.3g} exceeds 1: the "
            "linear class-K function then lets h cross zero within one control step; use "
            f"gamma <= 1 / control_dt = {1.0 / control_dt:.4g} 1/s",
        )


def _filter(top: Section, d: int, m: int) -> FilterConfig:
    flt = top.section("filter", None)
    cfg = FilterConfig(
        solver=flt.string("solver", "proxsuite"),
        weight=flt.vector("weight", d, None, min=0, strict_min=True),
        gamma_reg=flt.vector("gamma_reg", m, None, min=0, strict_min=True),
        input_lower=flt.vector("input_lower", m, None),
        input_upper=flt.vector("input_upper", m, None),
        slack_penalty=flt.number("slack_penalty", None, min=0, strict_min=True),
        # relative to the normalized cost (trace m); far above it the task-space metric no
        # longer counts, and from ~1e200 ProxSuite's arithmetic overflows and never returns
        regularization=flt.number("regularization", 1e-9, min=0, max=MAX_REGULARIZATION),
        single_row_closed_form=flt.boolean("single_row_closed_form", True),
        active_set_guess=flt.boolean("active_set_guess", True),
        velocity_limit=flt.vector(
            "velocity_limit", m, None, min=0, strict_min=True, unit="input units, e.g. rad/s"
        ),
    )
    if cfg.input_lower is not None and cfg.input_upper is not None:
        if np.any(cfg.input_lower > cfg.input_upper):
            flt.fail("input_lower", "must not exceed input_upper")
    flt.finish()
    return cfg


#: ``video.layout``: both runs side by side in one MP4, or the run alone
VIDEO_LAYOUTS = ("side_by_side", "single")


def _video(top: Section) -> VideoConfig:
    vid = top.section("video", None)
    cfg = VideoConfig(
        fps=vid.number("fps", 30.0, min=1, max=240, unit="frames/s"),
        width=vid.integer("width", 640, min=16, max=3840),
        height=vid.integer("height", 480, min=16, max=2160),
        quality=vid.choice("quality", QUALITY_PRESETS, "fast"),
        camera=vid.string("camera", None),
        duration=vid.number("duration", None, min=0, strict_min=True, unit="s"),
        layout=vid.choice("layout", VIDEO_LAYOUTS, "side_by_side"),
        speed=vid.number("speed", 1.0, min=0.05, max=100, strict_min=True, unit="s/s"),
    )
    vid.finish()
    return cfg


__all__ = [
    "apply_overrides",
    "load_scenario",
    "parse_scenario",
    "parse_waypoints",
    "read_yaml",
]
