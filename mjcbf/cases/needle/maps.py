"""A needle scenario's singular map (cached on disk) and its meshed obstacles (kept in memory)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from mjcbf.cache import default_cache_dir
from mjcbf.cases.needle.config import singular_set_config
from mjcbf.cases.needle.singular_map import MapGrid, SingularMap, build_singular_map, map_cache_key
from mjcbf.cases.needle.singular_set import SingularObstacles

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

# Obstacles built from one map and alpha, shared by the runs of one process (immutable).
_OBSTACLES: dict[tuple, SingularObstacles] = {}


def map_grid(scn: Scenario) -> MapGrid:
    mc = singular_set_config(scn).map
    assert mc is not None  # parse_singular_set always sets it
    return MapGrid(scn.system.workspace_radius, mc.nx, mc.ny, mc.ntheta)


def map_threshold(scn: Scenario) -> float:
    """sigma_min under which a pose is singular [m/s per A]."""
    mc = singular_set_config(scn).map
    assert mc is not None
    return mc.threshold


def scenario_map_key(scn: Scenario) -> str:
    """The cache key of the scenario's map (equal keys: the same map)."""
    cfg = scn.system
    return map_cache_key(
        cfg.coils, cfg.needle_moment, cfg.c_t, cfg.c_r, map_grid(scn), map_threshold(scn)
    )


def scenario_singular_map(
    scn: Scenario,
    cache_dir: Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> SingularMap:
    """The scenario's singular map (cached on disk, keyed by every parameter)."""
    cfg = scn.system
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
                f"meshing the singular set: {len(smap.points)} map points, tiled over one "
                f"theta period (alpha {alpha:g})",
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
