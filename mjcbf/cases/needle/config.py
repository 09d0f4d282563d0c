"""The needle case's sections: ``system`` (rig, needle, drag, plant), the path reference, and
the ``barrier`` keys of ``singular_set``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.control.references import PathReference
from mjcbf.scenario.model import BarrierConfig
from mjcbf.scenario.schema import Section

if TYPE_CHECKING:
    from mjcbf.cases.needle.magnetics import CoilArray
    from mjcbf.scenario.model import Scenario

DYNAMICS = ("mujoco", "first_order")
MAX_SUBSTEPS = 100_000  # physics steps per control step (control_dt / physics_dt)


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
    threshold: float  # sigma_min of the velocity map [m/s per A]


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
    from mjcbf.models import model_path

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
    if np.hypot(*cfg.initial_state[:2]) > radius:
        sec.fail(
            "initial_state", f"position lies outside the workspace disk of radius {radius:g} m"
        )
    _check_representable(sec, cfg)
    return cfg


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
        threshold=ms.number("threshold", 1e-3, min=0, strict_min=True, unit="m/s per A"),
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
        sample_margin=bar.number("sample_margin", 0.0, min=0, unit="unit-cube units"),
    )
    if cfg.activation_distance <= cfg.delta:
        bar.fail("activation_distance", f"must exceed delta ({cfg.delta:g})")
    return cfg
