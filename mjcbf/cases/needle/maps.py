"""A needle scenario's maps: the coil model's field map (solenoid) and the singular map, both
cached on disk, and the meshed obstacles (kept in memory)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from mjcbf.cases.needle.config import NeedleConfig, singular_set_config
from mjcbf.cases.needle.magnetics import CoilField, DipoleField
from mjcbf.cases.needle.singular_map import MapGrid, SingularMap, build_singular_map, map_cache_key
from mjcbf.cases.needle.singular_set import SingularObstacles
from mjcbf.storage.cache import default_cache_dir

if TYPE_CHECKING:
    from mjcbf.cases.needle.field_map import FieldMap
    from mjcbf.scenario.model import Scenario

# Obstacles built from one map and alpha, shared by the runs of one process (immutable).
_OBSTACLES: dict[tuple, SingularObstacles] = {}
# Field maps by key, shared by the runs of one process (read-only samples; see FieldMap).
_FIELD_MAPS: dict[str, FieldMap] = {}


def field_map_key_of(cfg: NeedleConfig) -> str:
    """The cache key of the rig's solenoid field map (whether or not a model uses it)."""
    from mjcbf.cases.needle.field_map import field_map_key

    return field_map_key(cfg.coils, cfg.solenoid.winding, cfg.solenoid.grid(cfg.workspace_radius))


def solenoid_field_map(cfg: NeedleConfig, cache_dir: Path | None = None) -> FieldMap:
    """The rig's solenoid field map: from this process's memory, the disk cache, or built
    (magpylib, with a progress line on stderr)."""
    from mjcbf.cases.needle.field_map import build_field_map
    from mjcbf.sim.progress import text_progress

    key = field_map_key_of(cfg)
    if key not in _FIELD_MAPS:
        _FIELD_MAPS[key] = build_field_map(
            cfg.coils,
            cfg.solenoid.winding,
            cfg.solenoid.grid(cfg.workspace_radius),
            cache_dir=cache_dir or default_cache_dir(),
            progress=text_progress("solenoid field map"),
            warn=_warn_once,
        )
    return _FIELD_MAPS[key]


def coil_field(cfg: NeedleConfig, model: str) -> CoilField:
    """The coils as ``model`` ('dipole' or 'solenoid') says."""
    if model == "solenoid":
        return solenoid_field_map(cfg)
    return DipoleField(cfg.coils)


def filter_field(scn: Scenario) -> CoilField:
    """The coil model the filter, the nominal controller and the singular map assume."""
    return coil_field(scn.system, scn.system.filter_coil_model)


def _filter_token(cfg: NeedleConfig) -> dict[str, str]:
    """The filter model's singular-map key token, without building a field map."""
    if cfg.filter_coil_model == "solenoid":
        return {"coil_model": "solenoid", "field_map": field_map_key_of(cfg)}
    return {}


def map_grid(scn: Scenario) -> MapGrid:
    mc = singular_set_config(scn).map
    assert mc is not None  # parse_singular_set always sets it
    return MapGrid(scn.system.workspace_radius, mc.nx, mc.ny, mc.ntheta)


def map_threshold(scn: Scenario) -> float:
    """sigma_min under which a pose is singular [(m/s)/A]."""
    mc = singular_set_config(scn).map
    assert mc is not None
    return mc.threshold


def scenario_map_key(scn: Scenario) -> str:
    """The cache key of the scenario's map (equal keys: the same map)."""
    cfg = scn.system
    return map_cache_key(
        cfg.coils,
        cfg.needle_moment,
        cfg.c_t,
        cfg.c_r,
        map_grid(scn),
        map_threshold(scn),
        _filter_token(cfg),
    )


def scenario_singular_map(
    scn: Scenario,
    cache_dir: Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> SingularMap:
    """The scenario's singular map for the filter's coil model (cached on disk, keyed by every
    parameter)."""
    cfg = scn.system
    field = filter_field(scn) if cfg.filter_coil_model != "dipole" else None
    return build_singular_map(
        cfg.coils,
        cfg.needle_moment,
        cfg.c_t,
        cfg.c_r,
        map_grid(scn),
        map_threshold(scn),
        cache_dir=cache_dir or default_cache_dir(),
        progress=progress,
        warn=_warn_once,
        field=field,
    )


_WARNED: set[str] = set()


def _warn_once(message: str) -> None:
    """A cache warning, as the CLI prints warnings: one line, once per process (the map is
    read again for the plots and the nominal run; an unwritable cache would say it each time)."""
    if message not in _WARNED:
        _WARNED.add(message)
        print(f"mjcbf: warning: {message}", file=sys.stderr)


def scenario_obstacles(
    scn: Scenario, log: TextIO | None = None
) -> tuple[SingularMap, SingularObstacles]:
    """The map and its meshed obstacles (meshed once per process for each map and alpha)."""
    smap = scenario_singular_map(scn)
    alpha = singular_set_config(scn).alpha
    key = (smap.key, alpha)
    if key not in _OBSTACLES:
        if log is not None:
            print(
                f"meshing the singular set: {len(smap.points)} map points over one theta "
                f"period (pi), tiled to three periods (alpha {alpha:g})",
                file=log,
            )
        t0 = time.perf_counter()
        geometry = SingularObstacles.from_map(smap, alpha)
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
