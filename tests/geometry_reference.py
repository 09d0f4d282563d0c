"""Independent references for the geometry tests (slow and plainly correct; not in the package)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjcbf.geometry import ClosestPoints, ObstacleSet


def _closest_on_segments(
    q: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64]
) -> NDArray[np.float64]:
    d = y - x
    dd = np.einsum("ij,ij->i", d, d)
    t = np.divide(np.einsum("ij,ij->i", q - x, d), dd, out=np.zeros_like(dd), where=dd > 0)
    return x + np.clip(t, 0.0, 1.0)[:, None] * d


def closest_point_on_triangles_reference(
    q: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The best of the plane projection (when it falls inside the triangle) and the clamped
    projections on the three edges: the minimiser is either interior (then it is the plane
    projection) or on an edge."""
    q = np.asarray(q, dtype=np.float64).reshape(3)
    a, b, c = (np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in (a, b, c))
    n = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)
    h = np.divide(np.einsum("ij,ij->i", q - a, n), nn, out=np.zeros_like(nn), where=nn > 0)
    p0 = q - h[:, None] * n
    inside = nn > 0
    for x, y in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(y - x, p0 - x), n) >= 0
    cands = [p0, _closest_on_segments(q, a, b), _closest_on_segments(q, b, c)]
    cands.append(_closest_on_segments(q, c, a))
    stack = np.stack(cands, axis=1)  # (T, 4, 3)
    dist = np.linalg.norm(q - stack, axis=2)
    dist[~inside, 0] = np.inf
    best = np.argmin(dist, axis=1)
    rows = np.arange(a.shape[0])
    return stack[rows, best], dist[rows, best]


def closest_points_bruteforce(oset: ObstacleSet, q: ArrayLike, radius: float) -> ClosestPoints:
    """``ObstacleSet.closest_points``'s contract, projecting on every triangle of every obstacle
    with the reference above (a point obstacle is its one vertex)."""
    q = np.asarray(q, dtype=np.float64).reshape(3)
    found = []
    for i, ob in enumerate(oset.obstacles):  # a plain loop on purpose: no shared fast path
        tri = ob.vertices[ob.faces] if ob.kind == "mesh" else ob.vertices[[0, 0, 0]][None]
        pts, dist = closest_point_on_triangles_reference(q, tri[:, 0], tri[:, 1], tri[:, 2])
        j = int(np.argmin(dist))
        if dist[j] <= radius:
            found.append((float(dist[j]), i, pts[j]))
    if not found:
        return ClosestPoints(np.zeros(0, dtype=np.intp), np.zeros((0, 3)), np.zeros(0))
    found.sort(key=lambda f: (f[0], f[1]))
    return ClosestPoints(
        np.array([f[1] for f in found], dtype=np.intp),
        np.array([f[2] for f in found]).reshape(-1, 3),
        np.array([f[0] for f in found]),
    )
