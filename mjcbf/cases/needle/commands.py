"""``mjcbf map SCENARIO``: the needle's singular map and its obstacles, written to a folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

EXIT_OK = 0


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
    mp.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set barrier.map.nx=41 (repeatable)",
    )


def cmd_map(args: argparse.Namespace) -> int:
    from mjcbf.app.progress import text_progress
    from mjcbf.cases.needle.maps import scenario_obstacles, scenario_singular_map
    from mjcbf.cases.needle.singular_map import plot_singular_map
    from mjcbf.exceptions import ScenarioError
    from mjcbf.scenario import load_scenario

    scn = load_scenario(args.scenario, args.overrides)
    if scn.system_type != "magnetic_needle":
        raise ScenarioError(
            f"{scn.file}: system.type: 'mjcbf map' needs a magnetic_needle scenario, "
            f"got '{scn.system_type}'"
        )
    out = args.out or Path("runs") / f"{scn.name}-map"
    smap = scenario_singular_map(scn, progress=text_progress("singular map"))
    smap.save(out / "singular_points.npz")
    plot_singular_map(smap, out / "singular_points.png")
    _, geometry = scenario_obstacles(scn, log=sys.stderr)
    kinds = [o.kind for o in geometry.obstacles.obstacles]
    print(
        f"wrote {out}/singular_points.npz ({len(smap.points)} of {smap.grid_size} grid poses "
        f"with sigma_min < {smap.threshold:g}) and singular_points.png"
    )
    print(
        f"  obstacles: {kinds.count('mesh')} meshes "
        f"({geometry.obstacles.n_triangles} triangles), {kinds.count('point')} points"
    )
    return EXIT_OK
