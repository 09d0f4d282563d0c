"""Exact closest-point queries on a fixed set of obstacles (unit-cube coordinates)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from mjcbf.geometry.alpha_shape import Obstacle, alpha_shape
from mjcbf.geometry.projection import (
    PackedTriangles,
    pack_triangles,
    project_packed,
    project_packed_many,
)


class ClosestPoints(NamedTuple):
    """Obstacles within a query radius, sorted by distance (unit-cube units)."""

    obstacle_ids: NDArray[np.intp]  # (K,) index into ObstacleSet.obstacles
    points: NDArray[np.float64]  # (K, 3) closest point on each
    distances: NDArray[np.float64]  # (K,)


class NearestPoint(NamedTuple):
    """The closest obstacle point overall (unit-cube units)."""

    obstacle_id: int
    point: NDArray[np.float64]  # (3,)
    distance: float


_EMPTY = ClosestPoints(np.zeros(0, dtype=np.intp), np.zeros((0, 3)), np.zeros(0))
for _arr in _EMPTY:
    _arr.flags.writeable = False  # one shared empty answer; read-only so it stays empty


class ObstacleSet:
    """Exact closest-point queries on a fixed set of obstacles (unit-cube coordinates).

    Every triangle of every mesh, and every point obstacle (as the triangle (p, p, p)), is a
    "site" with a centroid and a bounding radius (max centroid-to-vertex distance, 0 for a
    point). A site at distance <= r from q has its centroid within r + its radius <= r + max
    radius of q, so a KD-tree ball query over the centroids yields a complete candidate set and
    every answer is exact. Built once: later edits to the obstacles are not seen.
    """

    prefilter_above: int = 64
    """Candidate count above which the per-site bounding-sphere test runs before projecting."""

    def __init__(self, obstacles: Sequence[Obstacle], leafsize: int = 16) -> None:
        self._obstacles = tuple(obstacles)
        tris, ids = [], []
        for i, ob in enumerate(self._obstacles):
            if ob.kind == "mesh":
                tri = ob.vertices[ob.faces]
                # Store each obstacle's triangles in KD-tree leaf order: a ball query then
                # gathers nearby rows of memory, which matters once the set outgrows the cache.
                tri = tri[cKDTree(tri.mean(axis=1)).indices]
            else:
                tri = ob.vertices[[0, 0, 0]][None]
            tris.append(tri)
            ids.append(np.full(tri.shape[0], i, dtype=np.intp))
        tri_all = np.concatenate(tris) if tris else np.zeros((0, 3, 3))
        self._site_obstacle = np.concatenate(ids) if ids else np.zeros(0, dtype=np.intp)
        self._site_obstacle_list = self._site_obstacle.tolist()  # cheap scalar lookups
        self._pk = pack_triangles(tri_all[:, 0], tri_all[:, 1], tri_all[:, 2])
        self._max_radius = float(self._pk.radius.max()) if tris else 0.0
        self._tree = cKDTree(self._pk.centroid, leafsize=leafsize)

    @classmethod
    def from_point_cloud(cls, points_unit: ArrayLike, alpha: float) -> ObstacleSet:
        """`alpha_shape(points_unit, alpha)` as a query set; alpha is a radius, see there."""
        return cls(alpha_shape(points_unit, alpha))

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return self._obstacles

    @property
    def n_sites(self) -> int:
        """Triangles plus point obstacles."""
        return int(self._site_obstacle.shape[0])

    @property
    def n_triangles(self) -> int:
        return sum(ob.faces.shape[0] for ob in self._obstacles)

    @property
    def max_bounding_radius(self) -> float:
        """Largest centroid-to-vertex distance of any triangle (unit-cube units)."""
        return self._max_radius

    @staticmethod
    def _as_query(q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=np.float64)  # no copy for a float64 array
        if q.shape != (3,):
            raise ValueError(f"query must have shape (3,), got {q.shape}")
        if not math.isfinite(np.dot(q, q)):
            # A NaN query would find no candidates: "no obstacle near" must not be the answer.
            raise ValueError(f"query must be finite, got {q}")
        return q

    def closest_points(self, q: ArrayLike, radius: float) -> ClosestPoints:
        """Every obstacle whose exact distance to q (3,) is <= radius, with its closest point.

        Sorted by distance (ties by obstacle id). Units: unit-cube coordinates.
        """
        q = self._as_query(q)
        if not radius >= 0.0:
            raise ValueError(f"radius must be >= 0, got {radius}")
        # Relative slack on the bounds below: they only enlarge the candidate set, and keep a
        # site whose bound is met with equality from being lost to rounding.
        reach = (radius + self._max_radius) * (1.0 + 1e-12)
        cand = self._tree.query_ball_point(q, reach, return_sorted=True)
        if not cand:
            return _EMPTY
        sites = np.array(cand, dtype=np.intp)
        if sites.shape[0] > self.prefilter_above:
            # Per-site bound: drop sites whose own bounding sphere misses the query ball; pays
            # off when a few large triangles inflate the max radius for many small ones.
            dc = self._pk.centroid.take(sites, axis=0) - q
            lim = (radius + self._pk.radius.take(sites)) * (1.0 + 1e-12)
            sites = sites[np.einsum("ij,ij->i", dc, dc) <= lim * lim]
        if sites.shape[0] == 0:
            return _EMPTY
        pts, dist = project_packed(self._pk, sites, q)
        # Sites are numbered obstacle by obstacle and the candidates are sorted, so the first
        # and last candidate share an obstacle only if all do: the usual case near the set.
        first = self._site_obstacle_list[int(sites[0])]
        if first == self._site_obstacle_list[int(sites[-1])]:
            return _within(radius, pts, dist, first, None)
        return _within(radius, pts, dist, None, self._site_obstacle.take(sites))

    def nearest(self, q: ArrayLike) -> NearestPoint:
        """The closest obstacle point to q (3,), exact.

        The nearest centroid gives an upper bound d* on the distance (a centroid is a point of
        its triangle); then every site whose centroid lies within d* + max radius is checked,
        since the nearest centroid need not belong to the nearest triangle. (Projecting on the
        k nearest first tightens d* but measured slower: one more kernel call.)
        """
        q = self._as_query(q)
        if self.n_sites == 0:
            raise ValueError("the obstacle set is empty")
        d_star, _ = self._tree.query(q, k=1)
        # Slack so the site that attains the minimum passes the <= test whatever the rounding;
        # extra candidates only cost time, the minimum is taken anyway.
        res = self.closest_points(q, float(d_star) * (1.0 + 1e-9) + 1e-15)
        return NearestPoint(int(res.obstacle_ids[0]), res.points[0], float(res.distances[0]))


class NeighborList:
    """``ObstacleSet.closest_points`` for a query point that moves a little at a time.

    The KD-tree ball query is made with radius reach + ``skin`` and its sites' packed data are
    gathered once; both are reused while the query point stays within ``skin`` of where the
    query was made: every site within reach of the new point is then among them (triangle
    inequality), so the answers are exactly ``closest_points``'. A Verlet list, as in molecular
    dynamics. Near the singular tubes this halves the query's time: the tree query, the
    conversion of its answer and the gathers were half of it. Units: unit-cube coordinates.
    """

    def __init__(self, obstacles: ObstacleSet, radius: float, skin: float) -> None:
        if not (radius >= 0.0 and skin > 0.0):
            raise ValueError(f"need radius >= 0 and skin > 0, got {radius}, {skin}")
        self.obstacles, self.radius, self.skin = obstacles, float(radius), float(skin)
        self._reach = (self.radius + obstacles.max_bounding_radius) * (1.0 + 1e-12) + self.skin
        self._center = np.full(3, np.inf)
        self._pk: PackedTriangles | None = None  # the stored sites' packed data, None: no site
        self.refreshes = 0  # KD-tree queries made

    def _refresh(self, q: NDArray[np.float64]) -> None:
        obs = self.obstacles
        self._center = q.copy()
        self.refreshes += 1
        sites = np.array(obs._tree.query_ball_point(q, self._reach), dtype=np.intp)
        if sites.shape[0] == 0:
            self._pk = None
            return
        sites.sort()
        pk = obs._pk
        self._pk = PackedTriangles(
            pk.origin,
            np.ascontiguousarray(pk.lin.take(sites, axis=1)),
            np.ascontiguousarray(pk.geom.take(sites, axis=1)),
            pk.centroid.take(sites, axis=0),
            pk.radius.take(sites),
        )
        self._ids = obs._site_obstacle.take(sites)
        # Sites are numbered obstacle by obstacle: one obstacle if the first and last agree.
        self._single = int(self._ids[0]) if self._ids[0] == self._ids[-1] else None

    def closest_points(self, q: ArrayLike) -> ClosestPoints:
        """Every obstacle within ``radius`` of q (3,), as ``ObstacleSet.closest_points``."""
        q = self.obstacles._as_query(q)
        d = q - self._center
        if not float(d @ d) <= self.skin * self.skin:
            self._refresh(q)
        if self._pk is None:
            return _EMPTY
        pts, dist = project_packed(self._pk, None, q)
        return _within(self.radius, pts, dist, self._single, self._ids)

    def obstacle_distances(
        self, qs: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.float64]] | None:
        """Exact distances from each query of ``qs`` (Q, 3) to each obstacle that has a stored
        site: (obstacle ids (U,), distances (Q, U)), every obstacle within ``radius`` of a
        query among them. None when the queries do not all lie within ``skin`` of one centre
        (then ask :meth:`closest_points` one by one). One projection for all the queries: the
        physics substeps of a control period."""
        d = qs - self._center
        if not (np.einsum("ij,ij->i", d, d) <= self.skin * self.skin).all():
            self._refresh(self.obstacles._as_query(qs[0]))
            d = qs - self._center
            if not (np.einsum("ij,ij->i", d, d) <= self.skin * self.skin).all():
                return None
        if self._pk is None:
            return np.zeros(0, dtype=np.intp), np.zeros((len(qs), 0))
        dist = project_packed_many(self._pk, qs)
        ids = self._ids
        # Sites are stored obstacle by obstacle (sorted), so each obstacle's are contiguous.
        starts = np.flatnonzero(np.concatenate(([True], ids[1:] != ids[:-1])))
        return ids[starts], np.minimum.reduceat(dist, starts, axis=1)


def _within(
    radius: float,
    pts: NDArray[np.float64],
    dist: NDArray[np.float64],
    single: int | None,
    site_ids: NDArray[np.intp] | None,
) -> ClosestPoints:
    """The answer of a closest-point query from the projections (pts, dist) on its candidate
    sites: the nearest site if all belong to obstacle ``single``, else the best per obstacle
    (``site_ids``: each candidate's obstacle), those within ``radius`` only."""
    if single is not None:
        j = dist.argmin()
        if dist[j] > radius:
            return _EMPTY
        return ClosestPoints(np.array([single], dtype=np.intp), pts[j : j + 1], dist[j : j + 1])
    hit = dist <= radius
    if not hit.any():
        return _EMPTY
    assert site_ids is not None  # given whenever the candidates span several obstacles
    return _best_per_obstacle(site_ids[hit], pts[hit], dist[hit])


def _best_per_obstacle(
    ids: NDArray[np.intp], pts: NDArray[np.float64], dist: NDArray[np.float64]
) -> ClosestPoints:
    """Closest site per obstacle, sorted by (distance, id)."""
    order = np.lexsort((dist, ids))
    ids_s = ids[order]
    first = np.ones(ids_s.shape[0], dtype=bool)
    np.not_equal(ids_s[1:], ids_s[:-1], out=first[1:])
    sel = order[first]
    sel = sel[np.lexsort((ids[sel], dist[sel]))]
    return ClosestPoints(ids[sel], pts[sel], dist[sel])
