"""Needle case study benchmark: singular map (>= 1e6 poses), obstacle construction, filter step.

    python benchmarks/bench_needle.py

Prints wall times; nothing here is a pass/fail test. The map is built without the cache.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from mjcbf.app.runner import simulate_scenario
from mjcbf.cases.needle.singular_map import MapGrid, build_singular_map
from mjcbf.cases.needle.singular_set import SingularObstacles
from mjcbf.scenario import load_scenario
from mjcbf.scenario.build import build

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "needle_suture.yaml"


def main() -> None:
    fine = ["barrier.map.nx=121", "barrier.map.ny=121", "barrier.map.ntheta=90"]
    scn = load_scenario(SCENARIO, fine)
    cfg, mc = scn.system, scn.barrier.map
    grid = MapGrid(cfg.workspace_radius, mc.nx, mc.ny, mc.ntheta)
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        smap = build_singular_map(
            cfg.coils, cfg.needle_moment, cfg.c_t, cfg.c_r, grid, mc.threshold, cache_dir=cache
        )
        t_map = time.perf_counter() - t0
    print(f"singular map: {grid.size} poses, {len(smap.points)} singular, {t_map:.2f} s")
    t0 = time.perf_counter()
    geo = SingularObstacles.from_map(smap, scn.barrier.alpha)
    t_obs = time.perf_counter() - t0
    kinds = [o.kind for o in geo.obstacles.obstacles]
    print(
        f"obstacles from it: {kinds.count('mesh')} meshes, {kinds.count('point')} points, "
        f"{geo.obstacles.n_triangles} triangles, {t_obs:.2f} s"
    )

    shipped = load_scenario(SCENARIO)
    build(shipped)  # map and obstacles of the shipped (coarser) grid, cached
    for _ in range(2):
        rollout, metrics, _ = simulate_scenario(shipped, cbf=True)
    ft = metrics["filter_time_us"]
    print(
        f"filter step (shipped scenario): median {ft['median']:.1f} us, p99 {ft['p99']:.1f} us, "
        f"median when solving {ft['median_when_solving']:.1f} us"
    )
    print(
        f"real-time factor without video: {metrics['real_time_factor']:.1f}x "
        f"({rollout.steps * rollout.dt:.0f} s simulated)"
    )


if __name__ == "__main__":
    main()
