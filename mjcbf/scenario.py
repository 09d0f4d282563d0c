"""Scenario files: YAML -> validated Scenario, checked in full before the first step."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mjcbf.baselines import BaselineSettings, parse_baseline_settings
from mjcbf.orientation import waypoint_target
from mjcbf.schema import ScenarioError, Section

SYSTEM_TYPES = ("mujoco_arm", "magnetic_needle")
BARRIER_TYPES = ("two_link_analytic", "eigenvalue", "singular_set")
DYNAMICS = ("mujoco", "first_order")
CLASS_K_TYPES = ("linear", "odd_quadratic")
QUALITY_PRESETS = ("fast", "high")
MAX_STEPS = 10_000_000  # control steps of one run (duration / control_dt)
MAX_SUBSTEPS = 100_000  # needle physics steps per control step (control_dt / physics_dt)


@dataclass
class ArmConfig:
    model: Path
    site: str
    joints: list[str] | None
    components: list[str]
    initial_state: np.ndarray


@dataclass
class NeedleConfig:
    model: Path
    coil_positions: np.ndarray  # (k, 3) [m]
    coil_moments: np.ndarray  # (k, 3) [A m^2 / A]
    needle_moment: float  # [A m^2]
    c_t: float  # [N s / m]
    c_r: float  # [N m s]
    workspace_radius: float  # [m]
    physics_dt: float  # [s]
    dynamics: str
    initial_state: np.ndarray  # (3,) [m, m, rad]

    @property
    def components(self) -> list[str]:
        return ["x", "y", "theta"]


@dataclass
class PathConfig:
    points: np.ndarray  # (P, 2) [m]
    speed: float  # [m/s]
    orientation: float  # [rad]
    start_time: float  # [s]


@dataclass
class MapConfig:
    nx: int
    ny: int
    ntheta: int
    threshold: float  # sigma_min of the velocity map [m/s per A]


@dataclass
class WaypointConfig:
    target: np.ndarray
    until: float


@dataclass
class ControllerConfig:
    kp: np.ndarray
    waypoints: list[WaypointConfig] | None
    path: PathConfig | None


@dataclass
class BarrierConfig:
    type: str
    eps: float | None  # eigenvalue barriers: lambda_i >= eps
    class_k: str
    gamma: float
    # singular_set barriers
    map: MapConfig | None = None
    alpha: float | None = None  # alpha-shape radius [unit-cube units]
    delta: float | None = None  # minimum distance to an obstacle [unit-cube units]
    activation_distance: float | None = None  # [unit-cube units]
    max_rows: int | None = None


@dataclass
class FilterConfig:
    solver: str
    weight: np.ndarray | None  # diagonal of W
    gamma_reg: np.ndarray | None  # diagonal of Gamma
    input_lower: np.ndarray | None
    input_upper: np.ndarray | None
    slack_penalty: float | None
    regularization: float
    single_row_closed_form: bool  # exact projection instead of the solver for one row
    active_set_guess: bool  # certified active-set guess before the solver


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
    baselines: BaselineSettings = field(default_factory=BaselineSettings)  # mjcbf compare

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.control_dt))


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader (tags that would construct Python objects are refused) that also reads
    1e6 and 1.0e-3 as numbers: YAML 1.1, which PyYAML follows, wants a dot and a signed
    exponent and would silently give the string '1.0e6'. A key given twice is an error (PyYAML
    would silently keep the last)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                    continue
                if key_node.value in seen:
                    raise yaml.constructor.ConstructorError(
                        None,
                        None,
                        f"duplicate key '{key_node.value}' (first given on line "
                        f"{seen[key_node.value]})",
                        key_node.start_mark,
                    )
                seen[key_node.value] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def refuse_tag(self, node):
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"tag '{tag}' is refused: scenario files hold plain YAML values only (tags that "
            "construct Python objects are never run)",
            node.start_mark,
        )


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_SafeLoader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_SafeLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
_SafeLoader.add_constructor(None, _SafeLoader.refuse_tag)  # any tag SafeLoader does not know


def parse_yaml_value(text: str):
    try:
        return yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        raise
    except (ValueError, TypeError, AttributeError, OverflowError, RecursionError) as exc:
        # PyYAML's constructors raise these for e.g. '!!int abc', '!!timestamp x', a
        # 5000-digit integer or a nesting too deep: report them as the YAML errors they are.
        raise yaml.YAMLError(f"cannot read a value ({type(exc).__name__}: {exc})") from None


def read_yaml(path: Path) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: file not found") from None
    except UnicodeDecodeError as exc:
        line = exc.object[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}: not a text file (line {line} is not UTF-8); a scenario is YAML text"
        ) from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = parse_yaml_value(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: invalid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ScenarioError(f"{path}: <top level>: must be a mapping of scenario keys, got {got}")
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
            value = parse_yaml_value(text) if text else None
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
    if system_type == "mujoco_arm":
        system = _parse_arm(sys_sec, base)
        m = len(system.initial_state)
    else:
        system = _parse_needle(sys_sec, base)
        m = len(system.coil_positions)
    sys_sec.finish()
    d = len(system.components)

    sim = top.section("simulation")
    duration = sim.number("duration", min=0, strict_min=True, unit="s")
    control_dt = sim.number("control_dt", min=0, strict_min=True, unit="s")
    ratio = duration / control_dt
    if not ratio <= MAX_STEPS:  # also inf: the arrays of a run are allocated up front
        sim.fail(
            "duration",
            f"gives {ratio:,.0f} control steps of control_dt ({control_dt:g} s); at most "
            f"{MAX_STEPS:,} are allowed",
        )
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        sim.fail("duration", f"must be an integer multiple of control_dt ({control_dt:g} s)")
    if system_type == "magnetic_needle":
        sub = control_dt / system.physics_dt
        if not sub <= MAX_SUBSTEPS:
            sys_sec.fail(
                "physics_dt",
                f"gives {sub:.3g} physics steps per control step (control_dt {control_dt:g} s); "
                f"at most {MAX_SUBSTEPS:,} are allowed",
            )
        if abs(sub - round(sub)) > 1e-9 * max(1.0, sub) or round(sub) < 1:
            sim.fail(
                "control_dt",
                f"must be an integer multiple of system.physics_dt ({system.physics_dt:g} s)",
            )
    sim.finish()

    ctl = top.section("controller")
    kp = ctl.vector("kp", d, min=0, strict_min=True, unit="1/s")
    waypoints = path = None
    if system_type == "mujoco_arm":
        waypoints = []
        for wp in ctl.sections("waypoints"):
            target = waypoint_target(wp, system.components)  # quat / rpy for rotation rows
            waypoints.append(WaypointConfig(target, wp.number("until", unit="s")))
            wp.finish()
        for k in range(1, len(waypoints)):
            if waypoints[k].until <= waypoints[k - 1].until:
                ctl.fail(
                    f"waypoints[{k}].until",
                    f"must be later than waypoints[{k - 1}].until "
                    f"({waypoints[k - 1].until:g} s): 'until' times must increase",
                )
    else:
        ps = ctl.section("path")
        pts = ps.data.get("points")
        if not isinstance(pts, list) or len(pts) < 2:
            ps.fail("points", "must be a list of at least two [x, y] points [m]")
        points = np.array(
            [
                Section({"p": p}, file, ps.key(f"points[{i}]")).vector("p", 2)
                for i, p in enumerate(pts)
            ]
        )
        ps._used.add("points")
        path = PathConfig(
            points=points,
            speed=ps.number("speed", min=0, strict_min=True, unit="m/s"),
            orientation=ps.number("orientation", unit="rad"),
            start_time=ps.number("start_time", 0.0, min=0, unit="s"),
        )
        ps.finish()
        r = system.workspace_radius
        outside = np.linalg.norm(points, axis=1) > r + 1e-12
        if outside.any():
            i = int(np.argmax(outside))
            ps.fail(f"points[{i}]", f"lies outside the workspace disk of radius {r:g} m")
    ctl.finish()

    bar = top.section("barrier")
    btype = bar.choice("type", BARRIER_TYPES)
    allowed = ("singular_set",) if system_type == "magnetic_needle" else BARRIER_TYPES[:2]
    if btype not in allowed:
        bar.fail("type", f"must be one of {list(allowed)} for system type '{system_type}'")
    if btype == "singular_set":
        ms = bar.section("map")
        map_cfg = MapConfig(
            nx=ms.integer("nx", 121, min=3, max=2001),
            ny=ms.integer("ny", 121, min=3, max=2001),
            ntheta=ms.integer("ntheta", 90, min=3, max=2001),
            threshold=ms.number("threshold", 1e-3, min=0, strict_min=True, unit="m/s per A"),
        )
        ms.finish()
        barrier = BarrierConfig(
            type=btype,
            eps=None,
            class_k=bar.choice("class_k", CLASS_K_TYPES, "odd_quadratic"),
            gamma=bar.number("gamma", 1.0, min=0, strict_min=True),
            map=map_cfg,
            alpha=bar.number("alpha", 0.03, min=0, strict_min=True),
            delta=bar.number("delta", 0.02, min=0),
            activation_distance=bar.number("activation_distance", 0.15, min=0, strict_min=True),
            max_rows=bar.integer("max_rows", 4, min=1, max=64),
        )
        if barrier.activation_distance <= barrier.delta:
            bar.fail("activation_distance", f"must exceed delta ({barrier.delta:g})")
    else:
        barrier = BarrierConfig(
            type=btype,
            eps=bar.number("eps", min=0, strict_min=True),
            class_k=bar.choice("class_k", CLASS_K_TYPES, "linear"),
            gamma=bar.number("gamma", 1.0, min=0, strict_min=True, unit="1/s"),
        )
    bar.finish()

    flt = top.section("filter", None)
    filt = FilterConfig(
        solver=flt.string("solver", "proxsuite"),
        weight=flt.vector("weight", d, None, min=0, strict_min=True),
        gamma_reg=flt.vector("gamma_reg", m, None, min=0, strict_min=True),
        input_lower=flt.vector("input_lower", m, None),
        input_upper=flt.vector("input_upper", m, None),
        slack_penalty=flt.number("slack_penalty", None, min=0, strict_min=True),
        regularization=flt.number("regularization", 1e-9, min=0),
        single_row_closed_form=flt.boolean("single_row_closed_form", True),
        active_set_guess=flt.boolean("active_set_guess", True),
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
    baselines = parse_baseline_settings(top.section("baselines", None))
    top.finish()

    return Scenario(
        name=name,
        description=description,
        file=file,
        system_type=system_type,
        system=system,
        duration=duration,
        control_dt=control_dt,
        controller=ControllerConfig(kp, waypoints, path),
        barrier=barrier,
        filter=filt,
        video=video,
        raw=data,
        baselines=baselines,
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


def _parse_needle(sec: Section, base: Path) -> NeedleConfig:
    coils = sec.section("coils", None)
    if coils.has("positions"):
        pos = _matrix(coils, "positions", 3, "m")
        mom = _matrix(coils, "moments_per_amp", 3, "A m^2 per A")
        if len(mom) != len(pos):
            coils.fail("moments_per_amp", f"must have one row per coil ({len(pos)})")
    else:
        from mjcbf.magnetics import CoilArray

        count = coils.integer("count", 4, min=3, max=16)
        ring = CoilArray.planar_ring(
            count=count,
            radius=coils.number("radius", 0.08, min=0, strict_min=True, unit="m"),
            moment_per_amp=coils.number(
                "moment_per_amp", 4.26, min=0, strict_min=True, unit="A m^2 per A"
            ),
            angles_deg=coils.vector("angles_deg", count, None, unit="deg"),
        )
        pos, mom = np.array(ring.positions), np.array(ring.moments_per_amp)
    coils.finish()
    needle = sec.section("needle", None)
    moment = needle.number("moment", 0.0383, min=0, strict_min=True, unit="A m^2")
    needle.finish()
    drag = sec.section("drag", None)
    c_t = drag.number("translational", 0.151, min=0, strict_min=True, unit="N s/m")
    c_r = drag.number("rotational", 7.0e-7, min=0, strict_min=True, unit="N m s")
    drag.finish()
    radius = sec.number("workspace_radius", 0.0175, min=0, strict_min=True, unit="m")
    cfg = NeedleConfig(
        model=sec.path_to("model", base),
        coil_positions=pos,
        coil_moments=mom,
        needle_moment=moment,
        c_t=c_t,
        c_r=c_r,
        workspace_radius=radius,
        physics_dt=sec.number("physics_dt", 1e-3, min=0, strict_min=True, unit="s"),
        dynamics=sec.choice("dynamics", DYNAMICS, "mujoco"),
        initial_state=sec.vector("initial_state", 3, unit="m, m, rad"),
    )
    if np.hypot(*cfg.initial_state[:2]) > radius:
        sec.fail(
            "initial_state", f"position lies outside the workspace disk of radius {radius:g} m"
        )
    return cfg


def _matrix(sec: Section, name: str, cols: int, unit: str) -> np.ndarray:
    rows = sec.data.get(name)
    sec._used.add(name)
    if not isinstance(rows, list) or not rows:
        sec.fail(name, f"must be a list of [{', '.join(['v'] * cols)}] rows [{unit}]")
    return np.array(
        [
            Section({"r": r}, sec.file, sec.key(f"{name}[{i}]")).vector("r", cols)
            for i, r in enumerate(rows)
        ]
    )
