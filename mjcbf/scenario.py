"""Scenario files: YAML -> validated Scenario, checked in full before the first step."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mjcbf.schema import ScenarioError, Section

SYSTEM_TYPES = ("mujoco_arm",)
BARRIER_TYPES = ("two_link_analytic", "eigenvalue")
CLASS_K_TYPES = ("linear", "odd_quadratic")
QUALITY_PRESETS = ("fast", "high")


@dataclass
class ArmConfig:
    model: Path
    site: str
    joints: list[str] | None
    components: list[str]
    initial_state: np.ndarray


@dataclass
class WaypointConfig:
    target: np.ndarray
    until: float


@dataclass
class ControllerConfig:
    kp: np.ndarray
    waypoints: list[WaypointConfig]


@dataclass
class BarrierConfig:
    type: str
    eps: float
    class_k: str
    gamma: float


@dataclass
class FilterConfig:
    solver: str
    weight: np.ndarray | None  # diagonal of W
    gamma_reg: np.ndarray | None  # diagonal of Gamma
    input_lower: np.ndarray | None
    input_upper: np.ndarray | None
    slack_penalty: float | None
    regularization: float


@dataclass
class VideoConfig:
    fps: float
    width: int
    height: int
    quality: str
    camera: str | None
    duration: float | None  # seconds of simulation to show (default: all)


@dataclass
class Scenario:
    name: str
    description: str
    file: Path
    system_type: str
    system: Any
    duration: float
    control_dt: float
    controller: ControllerConfig
    barrier: BarrierConfig
    filter: FilterConfig
    video: VideoConfig
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.control_dt))


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader: tags that would construct Python objects are refused."""


def read_yaml(path: Path) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: file not found") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: invalid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: must contain a mapping of scenario keys")
    return data


def apply_overrides(data: dict, overrides: list[str], file: Path) -> dict:
    """Apply ``KEY=VALUE`` overrides (dotted keys, YAML values) to the raw scenario."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(
                f"{file}: --set {item!r}: expected KEY=VALUE (e.g. barrier.eps=0.02)"
            )
        key, _, text = item.partition("=")
        try:
            value = yaml.safe_load(text) if text else None
        except yaml.YAMLError:
            raise ScenarioError(f"{file}: --set {key}: cannot parse value {text!r}") from None
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part) if isinstance(node, dict) else None
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ScenarioError(f"{file}: --set {key}: '{part}' is not a mapping")
            node = nxt
        node[parts[-1]] = value
    return data


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file (raises ScenarioError on any mistake)."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides or [], path)
    return parse_scenario(data, path)


def parse_scenario(data: dict, file: Path) -> Scenario:
    top = Section(data, file)
    base = file.resolve().parent
    name = top.string("name")
    description = top.string("description", "")

    sys_sec = top.section("system")
    system_type = sys_sec.choice("type", SYSTEM_TYPES)
    system = _parse_arm(sys_sec, base)
    sys_sec.finish()
    n = len(system.initial_state)
    d = len(system.components)

    sim = top.section("simulation")
    duration = sim.number("duration", min=0, strict_min=True, unit="s")
    control_dt = sim.number("control_dt", min=0, strict_min=True, unit="s")
    ratio = duration / control_dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        sim.fail("duration", f"must be an integer multiple of control_dt ({control_dt:g} s)")
    sim.finish()

    ctl = top.section("controller")
    kp = ctl.vector("kp", d, min=0, strict_min=True, unit="1/s")
    waypoints = []
    for wp in ctl.sections("waypoints"):
        waypoints.append(WaypointConfig(wp.vector("target", d), wp.number("until", unit="s")))
        wp.finish()
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        if b.until <= a.until:
            ctl.fail("waypoints", "'until' times must increase")
    ctl.finish()

    bar = top.section("barrier")
    barrier = BarrierConfig(
        type=bar.choice("type", BARRIER_TYPES),
        eps=bar.number("eps", min=0, strict_min=True),
        class_k=bar.choice("class_k", CLASS_K_TYPES, "linear"),
        gamma=bar.number("gamma", 1.0, min=0, strict_min=True, unit="1/s"),
    )
    bar.finish()

    flt = top.section("filter", None)
    m = n
    filt = FilterConfig(
        solver=flt.string("solver", "proxsuite"),
        weight=flt.vector("weight", d, None, min=0, strict_min=True),
        gamma_reg=flt.vector("gamma_reg", m, None, min=0, strict_min=True),
        input_lower=flt.vector("input_lower", m, None),
        input_upper=flt.vector("input_upper", m, None),
        slack_penalty=flt.number("slack_penalty", None, min=0, strict_min=True),
        regularization=flt.number("regularization", 1e-9, min=0),
    )
    if filt.input_lower is not None and filt.input_upper is not None:
        if np.any(filt.input_lower > filt.input_upper):
            flt.fail("input_lower", "must not exceed input_upper")
    flt.finish()

    vid = top.section("video", None)
    video = VideoConfig(
        fps=vid.number("fps", 30.0, min=1, max=240, unit="frames/s"),
        width=vid.integer("width", 640, min=16, max=3840),
        height=vid.integer("height", 480, min=16, max=2160),
        quality=vid.choice("quality", QUALITY_PRESETS, "fast"),
        camera=vid.string("camera", None),
        duration=vid.number("duration", None, min=0, strict_min=True, unit="s"),
    )
    vid.finish()
    top.finish()

    return Scenario(
        name=name,
        description=description,
        file=file,
        system_type=system_type,
        system=system,
        duration=duration,
        control_dt=control_dt,
        controller=ControllerConfig(kp, waypoints),
        barrier=barrier,
        filter=filt,
        video=video,
        raw=data,
    )


def _parse_arm(sec: Section, base: Path) -> ArmConfig:
    cfg = ArmConfig(
        model=sec.path_to("model", base),
        site=sec.string("site"),
        joints=sec.strings("joints", None),
        components=sec.strings("task_components", ["x", "y"]),
        initial_state=sec.vector("initial_state", unit="rad"),
    )
    if cfg.joints is not None and len(cfg.joints) != len(cfg.initial_state):
        sec.fail("initial_state", f"must have one entry per joint ({len(cfg.joints)})")
    return cfg
