"""Obstacles from a point cloud: unit-cube scaling, alpha shapes and exact closest points.

Geometry only. A cloud of singular poses (e.g. the needle's X = (x, y, theta)) is mapped to the
unit cube (`UnitCubeScaling`), reconstructed into triangle meshes and lone points
(`alpha_shape`), and queried for the exact closest point on every nearby obstacle
(`ObstacleSet`, `NeighborList`).

All obstacles are plain Euclidean sets in unit-cube coordinates (dimensionless). Nothing here
knows that a coordinate may be periodic: the caller tiles the cloud across the seam before
meshing and wraps its queries, so that a query near theta = 0 sees the copies near theta = 2 pi
(or pi).
"""

from mjcbf.geometry.alpha_shape import Obstacle, alpha_shape
from mjcbf.geometry.projection import closest_point_on_triangles
from mjcbf.geometry.query import ClosestPoints, NearestPoint, NeighborList, ObstacleSet
from mjcbf.geometry.scaling import UnitCubeScaling

__all__ = [
    "ClosestPoints",
    "NearestPoint",
    "NeighborList",
    "Obstacle",
    "ObstacleSet",
    "UnitCubeScaling",
    "alpha_shape",
    "closest_point_on_triangles",
]
