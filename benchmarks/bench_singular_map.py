"""Time a >= 1e6-pose singular map build with the default rig and print sigma_min statistics.

Run: python benchmarks/bench_singular_map.py
"""

from __future__ import annotations

import time

import numpy as np

from mjcbf.cases.needle.magnetics import CoilArray
from mjcbf.cases.needle.singular_map import MapGrid, build_singular_map, compute_sigma_min

NEEDLE_MOMENT = 0.0383  # [A m^2]
C_T = 0.151  # [N s / m]
C_R = 7.0e-7  # [N m s]
GRID = MapGrid(workspace_radius=0.0175, nx=121, ny=121, ntheta=90)
PERCENTILES = (0.0, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 25.0, 50.0, 75.0, 90.0, 100.0)


def main() -> None:
    coils = CoilArray.planar_ring(count=4, radius=0.08, moment_per_amp=4.26)
    poses = GRID.poses()
    print(f"grid: {GRID}, {poses.shape[0]} poses")

    t0 = time.perf_counter()
    sigma = compute_sigma_min(coils, poses, NEEDLE_MOMENT, C_T, C_R)
    t_sigma = time.perf_counter() - t0
    print(f"G + sigma_min over all poses: {t_sigma:.2f} s")

    print("sigma_min percentiles [velocity-map units, in effect m/s per A]:")
    for q, v in zip(PERCENTILES, np.percentile(sigma, PERCENTILES), strict=True):
        print(f"  p{q:<5g} {v:.4e}")

    for threshold in (1e-4, 2e-4, 5e-4, 1e-3, 2e-3):
        frac = np.count_nonzero(sigma < threshold) / sigma.size
        print(f"  fraction below {threshold:.0e}: {frac:.4%}")

    threshold = 1e-3  # suggested default: about 1 % of the grid, a tube around the lines
    t0 = time.perf_counter()
    smap = build_singular_map(coils, NEEDLE_MOMENT, C_T, C_R, GRID, threshold, cache_dir=None)
    t_build = time.perf_counter() - t0
    print(
        f"build_singular_map (no cache): {t_build:.2f} s, N = {smap.grid_size} poses, "
        f"{smap.points.shape[0]} below threshold {threshold:g}; "
        f"grid sigma_min range [{smap.grid_sigma_min:.3e}, {smap.grid_sigma_max:.3e}]"
    )


if __name__ == "__main__":
    main()
