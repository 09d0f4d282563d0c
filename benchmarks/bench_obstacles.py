"""Benchmark of mjcbf.obstacles on a synthetic singular-set-like cloud.

Run: python benchmarks/bench_obstacles.py [--spacing 0.0125 0.03] [--queries 10000]

The cloud: jittered grid points (spacing h, unit cube) within about one spacing of two curved
sheets and two tubes, the kind of set a thresholded singular-value map gives. Prints
construction times, mesh sizes and per-call query times (microseconds) for random queries near
the surface and for a smooth path, as a control loop would ask.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from mjcbf.geometry import ObstacleSet, alpha_shape

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from geometry_reference import closest_points_bruteforce  # noqa: E402 - the tests' reference


def synthetic_cloud(h: float, seed: int = 0) -> np.ndarray:
    """Points (N, 3) in the unit cube near two sheets z = f(x, y) and two tubes."""
    rng = np.random.default_rng(seed)
    g = np.arange(h / 2, 1.0, h)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    near = np.abs(z - (0.3 + 0.12 * np.sin(2 * np.pi * x) * np.cos(np.pi * y))) < 1.1 * h
    near |= np.abs(z - (0.7 + 0.1 * np.cos(2 * np.pi * (x + 0.5 * y)))) < 1.1 * h
    # Tubes: a helix around the vertical axis and a straight slanted one.
    for cx, cy, r, k in ((0.5, 0.5, 0.25, 1.5), (0.2, 0.8, 0.1, 1.0)):
        phi = 2 * np.pi * k * z
        d2 = (x - cx - r * np.cos(phi)) ** 2 + (y - cy - r * np.sin(phi)) ** 2
        near |= d2 < (2.0 * h) ** 2
    pts = np.stack([x[near], y[near], z[near]], axis=1)
    return pts + rng.uniform(-0.25 * h, 0.25 * h, pts.shape)


def percentiles(t: np.ndarray) -> str:
    return f"median {np.median(t):7.1f} us   p99 {np.percentile(t, 99):7.1f} us"


def time_calls(fn, queries: np.ndarray, passes: int = 3) -> np.ndarray:
    """Per-call wall time (us) of fn(q), the best of `passes` passes per query: the shared
    hosts this runs on vary by about 2x from one second to the next."""
    best = np.full(len(queries), np.inf)
    clock = time.perf_counter
    for _ in range(passes):
        for i, q in enumerate(queries):
            t0 = clock()
            fn(q)
            best[i] = min(best[i], clock() - t0)
    return best * 1e6


def bench(h: float, alpha_factor: float, n_queries: int, with_trimesh: bool) -> None:
    alpha = alpha_factor * h
    cloud = synthetic_cloud(h)
    t0 = time.perf_counter()
    obstacles = alpha_shape(cloud, alpha)
    t1 = time.perf_counter()
    oset = ObstacleSet(obstacles)
    t2 = time.perf_counter()
    kinds = [o.kind for o in obstacles]
    print(f"\n== cloud: {len(cloud)} points, spacing h = {h}, alpha = {alpha:.4f} (radius)")
    print(f"alpha_shape: {t1 - t0:.2f} s   ObstacleSet build: {t2 - t1:.3f} s")
    print(
        f"triangles: {oset.n_triangles}   mesh components: {kinds.count('mesh')}   "
        f"point obstacles: {kinds.count('point')}   max bounding radius: "
        f"{oset.max_bounding_radius:.4f}"
    )
    sizes = sorted((o.faces.shape[0] for o in obstacles if o.kind == "mesh"), reverse=True)
    print(f"largest components (faces): {sizes[:6]}")

    # Random queries near the surface: mesh vertices moved by about two spacings.
    rng = np.random.default_rng(1)
    verts = np.vstack([o.vertices for o in obstacles])
    queries = verts[rng.integers(len(verts), size=n_queries)]
    queries = queries + rng.normal(0.0, 2 * h, queries.shape)
    # A control-loop-like sequence: a smooth closed path skimming the lower sheet.
    s = np.linspace(0.0, 1.0, n_queries)
    px, py = 0.5 + 0.3 * np.cos(2 * np.pi * s), 0.5 + 0.3 * np.sin(2 * np.pi * s)
    pz = 0.3 + 0.12 * np.sin(2 * np.pi * px) * np.cos(np.pi * py) + 2 * h
    path = np.stack([px, py, pz], axis=1)

    for _ in range(200):  # warm caches and the allocator
        oset.closest_points(queries[0], 2 * h)
    for radius in (0.02, 2 * h, 4 * h):
        for name, qs in (("random", queries), ("path", path)):
            t = time_calls(lambda q, r=radius: oset.closest_points(q, r), qs)
            hits = np.mean([len(oset.closest_points(q, radius).obstacle_ids) for q in qs[:1000]])
            print(
                f"closest_points(r={radius:.4f}) {name:6s}: {percentiles(t)}   "
                f"obstacles hit (mean) {hits:.2f}"
            )
    t = time_calls(oset.nearest, queries)
    print(f"nearest()                random: {percentiles(t)}")

    # Spot check against brute force, so the timing is of right answers.
    for q in queries[:50]:
        a, b = oset.closest_points(q, 4 * h), closest_points_bruteforce(oset, q, 4 * h)
        assert np.array_equal(a.obstacle_ids, b.obstacle_ids)
        assert np.allclose(a.points, b.points, atol=1e-12, rtol=0)

    if not with_trimesh:
        return
    # trimesh for comparison: one point against the largest component (needs rtree).
    try:
        import trimesh

        mesh = max((o for o in obstacles if o.kind == "mesh"), key=lambda o: len(o.faces))
        tm = mesh.to_trimesh()
        trimesh.proximity.closest_point(tm, queries[:1])  # builds its r-tree once
        n = min(300, len(queries))
        t = time_calls(lambda q: trimesh.proximity.closest_point(tm, q[None]), queries[:n], 1)
        print(f"trimesh.proximity.closest_point, 1 point, {len(tm.faces)} faces: {percentiles(t)}")
    except ImportError as exc:
        print(f"trimesh.proximity.closest_point: unavailable ({exc})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--spacing", type=float, nargs="+", default=[0.0125, 0.03], help="grid spacings h"
    )
    ap.add_argument("--alpha-factor", type=float, default=1.5, help="alpha = factor * h")
    ap.add_argument("--queries", type=int, default=10_000)
    args = ap.parse_args()
    print("times: per-query best of 3 passes (trimesh: 1 pass), in microseconds")
    for k, h in enumerate(args.spacing):
        bench(h, args.alpha_factor, args.queries, with_trimesh=k == 0)


if __name__ == "__main__":
    main()
