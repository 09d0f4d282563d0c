"""``mjcbf map SCENARIO``: the needle's singular map and its obstacles, written to a folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mjcbf.app.arguments import add_set_argument

EXIT_OK = 0
COIL_MODEL_CHOICES = ("dipole", "solenoid", "both")


def add_map_parser(subparsers: Any) -> None:
    mp = subparsers.add_parser("map", help="singular map of a magnetic-needle scenario (cached)")
    mp.add_argument(
        "scenario", type=Path, metavar="SCENARIO", help="magnetic-needle scenario file (YAML)"
    )
    mp.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output directory (default runs/<scenario name>-map/)",
    )
    add_set_argument(mp, "barrier.map.nx=41")
    mp.add_argument(
        "--coil-model",
        choices=COIL_MODEL_CHOICES,
        default=None,
        help="the coil model the map is computed for (default: the scenario's "
        "system.filter_coil_model); 'both' writes the dipole's and the solenoid's maps and "
        "singular_points_compare.png with the two side by side",
    )


def cmd_map(args: argparse.Namespace) -> int:
    from mjcbf.app.presenters.needle.figures import plot_singular_map, plot_singular_maps
    from mjcbf.cases.needle.maps import scenario_singular_map
    from mjcbf.exceptions import ScenarioError
    from mjcbf.scenario import load_scenario
    from mjcbf.sim.progress import text_progress

    scn = load_scenario(args.scenario, args.overrides)
    if scn.system_type != "magnetic_needle":
        raise ScenarioError(
            f"{scn.file}: system.type: 'mjcbf map' needs a magnetic_needle scenario, "
            f"got '{scn.system_type}'"
        )
    out = args.out or Path("runs") / f"{scn.name}-map"
    model = args.coil_model
    if model in ("dipole", "solenoid"):
        scn = _with_filter_model(args, model)
    if model != "both":
        smap = scenario_singular_map(scn, progress=text_progress("singular map"))
        smap.save(out / "singular_points.npz")
        plot_singular_map(smap, out / "singular_points.png")
        print(
            f"wrote {out}/singular_points.npz ({len(smap.points)} of {smap.grid_size} grid "
            f"poses with sigma_min < {smap.threshold:g}) and singular_points.png"
        )
        _print_obstacles(scn)
        return EXIT_OK
    maps = []
    for name in ("dipole", "solenoid"):
        scn = _with_filter_model(args, name)
        smap = scenario_singular_map(scn, progress=text_progress(f"singular map, {name} coils"))
        smap.save(out / f"singular_points_{name}.npz")
        print(
            f"wrote {out}/singular_points_{name}.npz ({len(smap.points)} of {smap.grid_size} "
            f"grid poses with sigma_min < {smap.threshold:g}; min {smap.grid_sigma_min:.3g}, "
            f"max {smap.grid_sigma_max:.3g} over the grid)"
        )
        _print_obstacles(scn)
        maps.append((f"{name} coils", smap))
    plot_singular_maps(maps, out / "singular_points_compare.png")
    print(f"wrote {out}/singular_points_compare.png (the two side by side)")
    return EXIT_OK


def _with_filter_model(args: argparse.Namespace, model: str) -> Any:
    """The scenario with the filter (and so the map) on coil model ``model``."""
    from mjcbf.scenario import load_scenario

    return load_scenario(args.scenario, [*args.overrides, f"system.filter_coil_model={model}"])


def _print_obstacles(scn: Any) -> None:
    from mjcbf.cases.needle.maps import scenario_obstacles

    _, geometry = scenario_obstacles(scn, log=sys.stderr)
    kinds = [o.kind for o in geometry.obstacles.obstacles]
    print(
        f"  obstacles: {kinds.count('mesh')} meshes "
        f"({geometry.obstacles.n_triangles} triangles), {kinds.count('point')} points"
    )
