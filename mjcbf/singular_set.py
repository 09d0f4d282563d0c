"""The numerically found singular set as obstacles, and the distance barrier that avoids them.

As in the paper (Sec. IV.B): the map's point cloud of poses with sigma_min < threshold is scaled
to the unit cube, reconstructed with alpha shapes (one obstacle per connected component, lone
points as point obstacles), and each obstacle O near the state gives a barrier

    h_O = 0.5 (||s - p_O||^2 - delta^2),   s = S(X) the scaled pose, p_O its closest point on O.

The chain rule through the scaling: dh/dX = (s - p_O)^T diag(1 / extent). The QP row is then
dh/dX V(X) u >= -alpha(h): the gradient times the input map (the paper writes dh/dx alone).

Periodicity: reversing the dipole flips every column of G, so the singular set is pi-periodic in
theta, while theta itself wraps at 2 pi. The map covers theta in [0, pi); the cloud is tiled by
one period to [-pi/2, 3 pi/2) before meshing, and each query's theta is reduced into [0, pi). A
query then sees, within half a period, exactly the obstacles of the periodic set, so the barrier
is continuous across the seam (theta = 0 = pi, where one of the singular lines lies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjcbf.barriers import Barrier, BarrierValues
from mjcbf.obstacles import ObstacleSet, UnitCubeScaling
from mjcbf.singular_map import SingularMap
from mjcbf.systems.base import ControlAffineSystem

THETA_PERIOD = math.pi


def workspace_scaling(workspace_radius: float) -> UnitCubeScaling:
    """x, y in [-R, R] and theta in [0, pi) map to the unit cube."""
    R = workspace_radius
    return UnitCubeScaling(np.array([-R, -R, 0.0]), np.array([R, R, THETA_PERIOD]))


def tile_theta(points: np.ndarray) -> np.ndarray:
    """Copies of the cloud shifted by -pi and +pi, kept for theta in [-pi/2, 3 pi/2)."""
    shifted = [points + np.array([0.0, 0.0, k * THETA_PERIOD]) for k in (-1, 0, 1)]
    tiled = np.concatenate(shifted)
    keep = (tiled[:, 2] >= -THETA_PERIOD / 2) & (tiled[:, 2] < 1.5 * THETA_PERIOD)
    return tiled[keep]


@dataclass
class SingularObstacles:
    """Meshed singular set in unit-cube coordinates, with the scaling that defines them."""

    scaling: UnitCubeScaling
    obstacles: ObstacleSet
    alpha: float
    n_points: int

    @classmethod
    def from_map(cls, smap: SingularMap, alpha: float) -> SingularObstacles:
        scaling = workspace_scaling(smap.grid.workspace_radius)
        unit = scaling.to_unit(tile_theta(smap.points))
        return cls(scaling, ObstacleSet.from_point_cloud(unit, alpha), alpha, len(unit))

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Scaled pose of state x, theta reduced into [0, pi)."""
        s = np.empty(3)
        lo, ext = self.scaling.lower, self._extent
        s[0] = (x[0] - lo[0]) / ext[0]
        s[1] = (x[1] - lo[1]) / ext[1]
        s[2] = (x[2] % THETA_PERIOD - lo[2]) / ext[2]
        return s

    def __post_init__(self) -> None:
        self._extent = self.scaling.upper - self.scaling.lower


class SingularSetBarrier(Barrier):
    """Distance barriers to the ``max_rows`` nearest singular obstacles within reach.

    Which obstacles matter: those whose exact distance from the scaled state is at most
    ``activation_distance`` (unit-cube units), nearest first, at most ``max_rows``. Farther
    ones cannot become active within a step (the distance changes by far less than the margin per
    control period at the rig's speeds), so leaving them out changes no solution. Unused rows
    report h = +inf and a zero gradient (always satisfied).
    """

    def __init__(
        self,
        geometry: SingularObstacles,
        delta: float,
        activation_distance: float,
        max_rows: int = 4,
    ) -> None:
        if delta < 0 or activation_distance <= delta:
            raise ValueError("need 0 <= delta < activation_distance")
        self.geometry, self.delta = geometry, float(delta)
        self.activation_distance = float(activation_distance)
        self.n_rows = int(max_rows)
        self.labels = [f"obstacle_{i + 1}" for i in range(self.n_rows)]
        self._inv_extent = 1.0 / (geometry.scaling.upper - geometry.scaling.lower)
        self.last_obstacle_ids = np.zeros(0, dtype=int)

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        s = self.geometry.to_unit(x)
        near = self.geometry.obstacles.closest_points(s, self.activation_distance)
        k = min(len(near.obstacle_ids), self.n_rows)
        h = np.full(self.n_rows, np.inf)
        grad = np.zeros((self.n_rows, 3))
        if k:
            diff = s - near.points[:k]  # (k, 3) in unit coordinates
            h[:k] = 0.5 * (np.einsum("ij,ij->i", diff, diff) - self.delta**2)
            grad[:k] = diff * self._inv_extent  # chain rule: ds/dX = diag(1 / extent)
        self.last_obstacle_ids = near.obstacle_ids[:k]
        return BarrierValues(h=h, grad=grad)

    def distance(self, x: np.ndarray) -> float:
        """Exact distance (unit-cube units) from state x to the nearest singular obstacle."""
        return float(self.geometry.obstacles.nearest(self.geometry.to_unit(x)).distance)
