"""The needle case's sections: ``system`` (rig, needle, drag, plant), the path reference, and
the ``barrier`` keys of ``singular_set``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.control.references import PathReference
from mjcbf.scenario.model import BarrierConfig
from mjcbf.scenario.schema import Section

if TYPE_CHECKING:
    from mjcbf.cases.needle.field_map import FieldGrid
    from mjcbf.cases.needle.magnetics import CoilArray
    from mjcbf.cases.needle.solenoid import Winding
    from mjcbf.scenario.model import Scenario

DYNAMICS = ("mujoco", "first_order")
COIL_MODELS = ("dipole", "solenoid")
MAX_SUBSTEPS = 100_000  # physics steps per control step (control_dt / physics_dt)
#: physics steps of one run (duration / physics_dt): each costs ~40 us (the field of every coil
#: and the magnet's dynamics), so 2e7 is ~15 min per run
MAX_TOTAL_SUBSTEPS = 20_000_000
#: The solenoid field map must keep this many map spacings away from any winding (the cubic
#: interpolation of a wire's field at distance d errs by about (spacing / d)^4).
MIN_CLEARANCE_SPACINGS = 4


@dataclass
class SolenoidConfig:
    """``system.solenoid``: each coil's winding and the field map's resolution."""

    turns: float = 648.0
    length: float = 0.045  # [m] along the coil axis
    inner_radius: float = 0.0375  # [m]
    outer_radius: float = 0.0535  # [m]
    axial_loops: int = 6  # quadrature loops along the length
    radial_loops: int = 3  # quadrature loops across the winding's depth
    map_spacing: float = 0.002  # [m] largest spacing of the field map's nodes

    @property
    def winding(self) -> Winding:
        from mjcbf.cases.needle.solenoid import Winding

        return Winding(
            self.turns,
            self.length,
            self.inner_radius,
            self.outer_radius,
            self.axial_loops,
            self.radial_loops,
        )

    def grid(self, workspace_radius: float) -> FieldGrid:
        from mjcbf.cases.needle.field_map import FieldGrid

        return FieldGrid.for_workspace(workspace_radius, self.map_spacing)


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
    coil_model: str = "dipole"  # the plant's coil model
    filter_coil_model: str = "dipole"  # the model the filter, the controller and the map assume
    solenoid: SolenoidConfig = field(default_factory=SolenoidConfig)

    @property
    def components(self) -> list[str]:
        return ["x", "y", "theta"]

    @property
    def coils(self) -> CoilArray:
        from mjcbf.cases.needle.magnetics import CoilArray

        return CoilArray(self.coil_positions, self.coil_moments)


@dataclass
class PathConfig:
    """``controller.path``: a polyline followed at constant speed, fixed orientation."""

    points: np.ndarray  # (P, 2) [m]
    speed: float  # [m/s]
    orientation: float  # [rad]
    start_time: float  # [s]

    @property
    def segment_ends(self) -> list[float]:
        return []

    def build(self) -> PathReference:
        return PathReference(self.points, self.speed, self.orientation, self.start_time)


@dataclass
class MapConfig:
    nx: int
    ny: int
    ntheta: int
    threshold: float  # sigma_min of the velocity map [(m/s)/A]


@dataclass
class SingularSetConfig(BarrierConfig):
    map: MapConfig | None = None
    alpha: float = 0.03  # alpha-shape radius [unit-cube units]
    delta: float = 0.02  # minimum distance to an obstacle [unit-cube units]
    activation_distance: float = 0.15  # [unit-cube units]
    max_rows: int = 4


def singular_set_config(scn: Scenario) -> SingularSetConfig:
    """The scenario's ``barrier`` section, as the singular-set barrier reads it."""
    cfg = scn.barrier
    if not isinstance(cfg, SingularSetConfig):
        raise TypeError(f"barrier.type is '{cfg.type}', not 'singular_set'")
    return cfg


def parse_needle(sec: Section, base: Path) -> NeedleConfig:
    from mjcbf.scenario.models import model_path

    pos, mom = _coils(sec.section("coils", None))
    needle = sec.section("needle", None)
    moment = needle.number("moment", 0.0383, min=0, strict_min=True, unit="A m^2")
    needle.finish()
    drag = sec.section("drag", None)
    c_t = drag.number("translational", 0.151, min=0, strict_min=True, unit="N s/m")
    c_r = drag.number("rotational", 7.0e-7, min=0, strict_min=True, unit="N m s")
    drag.finish()
    radius = sec.number("workspace_radius", 0.0175, min=0, strict_min=True, unit="m")
    cfg = NeedleConfig(
        model=model_path(sec, "model", base),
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
    cfg.coil_model = sec.choice("coil_model", COIL_MODELS, "dipole")
    cfg.filter_coil_model = sec.choice("filter_coil_model", COIL_MODELS, cfg.coil_model)
    sol_sec = sec.section("solenoid", None)
    cfg.solenoid = _solenoid(sol_sec)
    if np.hypot(*cfg.initial_state[:2]) > radius:
        sec.fail(
            "initial_state", f"position lies outside the workspace disk of radius {radius:g} m"
        )
    _check_representable(sec, cfg)
    if "solenoid" in (cfg.coil_model, cfg.filter_coil_model):
        _check_map_spacing(sol_sec, cfg)
        _check_solenoid(sec, cfg)
    return cfg


def _solenoid(s: Section) -> SolenoidConfig:
    """``system.solenoid`` (read even when no model uses it, so its keys are checked)."""
    d = SolenoidConfig()
    cfg = SolenoidConfig(
        turns=s.number("turns", d.turns, min=0, strict_min=True, max=1e7),
        length=s.number("length", d.length, min=0, strict_min=True, max=10.0, unit="m"),
        inner_radius=s.number(
            "inner_radius", d.inner_radius, min=0, strict_min=True, max=10.0, unit="m"
        ),
        outer_radius=s.number(
            "outer_radius", d.outer_radius, min=0, strict_min=True, max=10.0, unit="m"
        ),
        axial_loops=s.integer("axial_loops", d.axial_loops, min=1, max=64),
        radial_loops=s.integer("radial_loops", d.radial_loops, min=1, max=64),
        map_spacing=s.number("map_spacing", d.map_spacing, min=0, strict_min=True, unit="m"),
    )
    s.finish()
    if cfg.outer_radius <= cfg.inner_radius:
        s.fail(
            "outer_radius",
            f"must exceed inner_radius ({cfg.inner_radius:g} m), got {cfg.outer_radius:g} m",
        )
    return cfg


def _check_map_spacing(s: Section, cfg: NeedleConfig) -> None:
    """The field map's lattice has at most MAX_NODES a side."""
    from mjcbf.cases.needle.field_map import MAP_MARGIN, MAX_NODES

    half = MAP_MARGIN * cfg.workspace_radius
    nodes = 2.0 * half / cfg.solenoid.map_spacing + 1
    if not nodes <= MAX_NODES:
        s.fail(
            "map_spacing",
            f"gives {nodes:.3g} nodes a side over the field map's +-{half:g} m; at most "
            f"{MAX_NODES} are allowed (map_spacing >= {2 * half / (MAX_NODES - 1):.3g} m)",
        )


def _check_solenoid(sec: Section, cfg: NeedleConfig) -> None:
    """Every coil has an axis, the windings keep clear of the field map, magpylib is there,
    and the field is finite in the workspace."""
    from mjcbf.cases.needle.field_map import winding_clearance
    from mjcbf.cases.needle.solenoid import compute_solenoid_fields, magpylib_missing

    norms = np.linalg.norm(cfg.coil_moments, axis=1)
    if not np.all(norms > 0):
        c = int(np.argmin(norms > 0))
        sec.fail(
            f"coils.moments_per_amp[{c}]", "a solenoid's axis is its moment: give a non-zero row"
        )
    sol = cfg.solenoid
    grid = sol.grid(cfg.workspace_radius)
    clearance = winding_clearance(cfg.coils, sol.winding, grid)
    need = MIN_CLEARANCE_SPACINGS * grid.spacing
    if clearance < need:
        square = (
            f"the field map's square (+-{grid.half_width * 1e3:.3g} mm: the workspace and a margin)"
        )
        where = (
            f"reaches into {square}"
            if clearance == 0.0
            else f"comes within {clearance * 1e3:.3g} mm of {square}, less than "
            f"{MIN_CLEARANCE_SPACINGS} map spacings ({need * 1e3:.3g} mm)"
        )
        sec.fail(
            "solenoid",
            f"a coil's winding {where}: move the coils out, change the winding or lower "
            "map_spacing",
        )
    key = "coil_model" if cfg.coil_model == "solenoid" else "filter_coil_model"
    missing = magpylib_missing()
    if missing is not None:
        sec.fail(key, f"'solenoid' {missing}")
    r = cfg.workspace_radius
    probe = np.array([[0.0, 0.0], [r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]])
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            fields = compute_solenoid_fields(cfg.coils, sol.winding, probe)
            finite = bool(
                np.isfinite(fields).all()
                and np.isfinite(fields * cfg.needle_moment / min(cfg.c_t, cfg.c_r)).all()
            )
    except FloatingPointError:
        finite = False
    if not finite:
        sec.fail(
            "solenoid",
            "the winding's numbers overflow its field model: give them in SI units of a "
            "physical rig",
        )


def _check_representable(sec: Section, cfg: NeedleConfig) -> None:
    """The rig's numbers must keep the magnetic model within the float range. The velocity map
    is computed at the disk's centre, rim and the initial state with numpy's floating-point
    errors raised: an overflow (a needle moment of 1e308 A m^2, a drag of 5e-324) is refused
    here, not printed as numpy warnings over a map of inf and NaN."""
    from mjcbf.cases.needle.magnetics import compute_actuation_matrix, compute_velocity_map

    r, half_pi = cfg.workspace_radius, np.pi / 2
    poses = np.array(
        [[0.0, 0.0, 0.0], [r, 0.0, half_pi], [-r, 0.0, 0.0], [0.0, r, 0.0], [0.0, -r, half_pi]]
    )
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            np.linspace(-r, r, 3)  # the map's grid spans the disk
            G = compute_actuation_matrix(
                cfg.coils, np.vstack([poses, cfg.initial_state]), cfg.needle_moment
            )
            finite = bool(np.isfinite(compute_velocity_map(G, cfg.c_t, cfg.c_r)).all())
    except FloatingPointError:
        finite = False
    if not finite:
        sec.fail(
            "",
            "the rig's numbers overflow the magnetic model (coils, needle.moment, drag, "
            "workspace_radius): give them in SI units of a physical rig",
        )


def _coils(coils: Section) -> tuple[np.ndarray, np.ndarray]:
    """Coil centres [m] and moments per ampere [A m^2 per A]: given row by row, or a ring."""
    if coils.has("positions"):
        pos = coils.matrix("positions", 3, "m")
        mom = coils.matrix("moments_per_amp", 3, "A m^2 per A")
        if len(mom) != len(pos):
            coils.fail("moments_per_amp", f"must have one row per coil ({len(pos)})")
    else:
        from mjcbf.cases.needle.magnetics import CoilArray

        count = coils.integer("count", 4, min=3, max=16)
        radius = coils.number("radius", 0.08, min=0, strict_min=True, unit="m")
        moment = coils.number("moment_per_amp", 4.26, min=0, strict_min=True, unit="A m^2 per A")
        angles = coils.vector("angles_deg", count, None, unit="deg")
        try:
            with np.errstate(over="raise", invalid="raise"):
                ring = CoilArray.planar_ring(count, radius, moment, angles_deg=angles)
        except FloatingPointError:  # e.g. a radius of 1e308 m: |centre| overflows
            coils.fail("radius", f"{radius:g} m overflows the coil geometry; give it in metres")
        pos, mom = np.array(ring.positions), np.array(ring.moments_per_amp)
    coils.finish()
    return pos, mom


def check_substeps(sim: Section, sys_sec: Section, cfg: NeedleConfig, control_dt: float) -> None:
    """control_dt must be a whole number of physics steps, and not too many."""
    sub = control_dt / cfg.physics_dt
    if not sub <= MAX_SUBSTEPS:
        sys_sec.fail(
            "physics_dt",
            f"gives {sub:.3g} physics steps per control step (control_dt {control_dt:g} s); "
            f"at most {MAX_SUBSTEPS:,} are allowed",
        )
    if abs(sub - round(sub)) > 1e-9 * max(1.0, sub) or round(sub) < 1:
        sim.fail(
            "control_dt",
            f"must be an integer multiple of system.physics_dt ({cfg.physics_dt:g} s)",
        )
    total = sim.number("duration", min=0, strict_min=True, unit="s") / cfg.physics_dt
    if not total <= MAX_TOTAL_SUBSTEPS:
        sys_sec.fail(
            "physics_dt",
            f"gives {total:.3g} physics steps in all (simulation.duration / physics_dt, "
            f"~40 us each); at most {MAX_TOTAL_SUBSTEPS:,} per run",
        )


def parse_path(ctl: Section, cfg: NeedleConfig) -> PathConfig:
    ps = ctl.section("path")
    pts = ps.data.get("points")
    if not isinstance(pts, list) or len(pts) < 2:
        ps.fail("points", "must be a list of at least two [x, y] points [m]")
    points = ps.matrix("points", 2, "m")
    path = PathConfig(
        points=points,
        speed=ps.number("speed", min=0, strict_min=True, unit="m/s"),
        orientation=ps.number("orientation", unit="rad"),
        start_time=ps.number("start_time", 0.0, min=0, unit="s"),
    )
    ps.finish()
    r = cfg.workspace_radius
    outside = np.linalg.norm(points, axis=1) > r + 1e-12
    if outside.any():
        i = int(np.argmax(outside))
        ps.fail(f"points[{i}]", f"lies outside the workspace disk of radius {r:g} m")
    return path


def parse_singular_set(
    bar: Section, name: str, class_k_names: tuple[str, ...]
) -> SingularSetConfig:
    ms = bar.section("map")
    map_cfg = MapConfig(
        nx=ms.integer("nx", 121, min=3, max=2001),
        ny=ms.integer("ny", 121, min=3, max=2001),
        ntheta=ms.integer("ntheta", 90, min=3, max=2001),
        threshold=ms.number("threshold", 1e-3, min=0, strict_min=True, unit="(m/s)/A"),
    )
    ms.finish()
    cfg = SingularSetConfig(
        type=name,
        eps=None,
        class_k=bar.choice("class_k", class_k_names, "odd_quadratic"),
        gamma=bar.number("gamma", 1.0, min=0, strict_min=True),
        map=map_cfg,
        alpha=bar.number("alpha", 0.03, min=0, strict_min=True),
        delta=bar.number("delta", 0.02, min=0),
        activation_distance=bar.number("activation_distance", 0.15, min=0, strict_min=True),
        max_rows=bar.integer("max_rows", 4, min=1, max=64),
        sample_margin="auto"
        if bar.raw("sample_margin", "auto") == "auto"
        else bar.number("sample_margin", min=0, unit="unit-cube units"),
    )
    if cfg.activation_distance <= cfg.delta:
        bar.fail("activation_distance", f"must exceed delta ({cfg.delta:g})")
    return cfg
