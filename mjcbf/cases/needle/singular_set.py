"""The numerically found singular set as obstacles, and the distance barrier that avoids them.

As in the paper (Sec. IV.B): the map's point cloud of poses with sigma_min < threshold is scaled
to the unit cube, reconstructed with alpha shapes (one obstacle per connected component, lone
points as point obstacles), and each obstacle O near the state gives a barrier

    h_O = 0.5 (||s - p_O||^2 - delta^2),   s = S(X) the scaled pose, p_O its closest point on O.

The chain rule through the scaling: dh/dX = (s - p_O)^T diag(1 / extent). The QP row is then
dh/dX V(X) u >= -alpha(h): the gradient times the input map (the paper writes dh/dx alone).

Periodicity: reversing the dipole flips every column of G, so the singular set is pi-periodic in
theta, while theta itself wraps at 2 pi. The map covers theta in [0, pi); the cloud is tiled to
three whole periods, [-pi, 2 pi), before meshing, and each query's theta is reduced into [0, pi).
A query then sees, within a full period, exactly the obstacles of the periodic set (the only
artificial cuts are a period away), so the barrier is continuous across the seam (theta = 0 = pi,
where one of the singular lines of the cardinal rig lies).

Grid points are exactly co-spherical in many ways, which makes Delaunay tetrahedra flat; the
alpha shape discards flat tetrahedra and the set falls apart into slivers. A deterministic jitter
of 1e-4 unit-cube units (3.5 um in x, y; 0.02 deg in theta, far below the grid spacing) breaks
the ties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierDisplay, BarrierValues
from mjcbf.cases.needle.singular_map import SingularMap
from mjcbf.geometry import NeighborList, ObstacleSet, UnitCubeScaling, alpha_shape
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits

THETA_PERIOD = math.pi
#: Skin of the barrier's neighbor list [unit-cube units]: the KD-tree query is redone after the
#: scaled state moved this far (every ~15 control steps near the shipped needle's singular tubes).
NEIGHBOR_SKIN = 0.01


def workspace_scaling(workspace_radius: float) -> UnitCubeScaling:
    """x, y in [-R, R] and theta in [0, pi) map to the unit cube."""
    R = workspace_radius
    return UnitCubeScaling(np.array([-R, -R, 0.0]), np.array([R, R, THETA_PERIOD]))


JITTER = 1e-4  # [unit-cube units], see the module docstring


def tile_periods(unit_points: np.ndarray) -> np.ndarray:
    """Scaled cloud (theta in [0, 1) = [0, pi)) and its exact translates by -1 and +1 period."""
    return np.concatenate([unit_points + np.array([0.0, 0.0, k]) for k in (-1.0, 0.0, 1.0)])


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
        # Jitter once, then tile: the copies must be exact translates, or the barrier would
        # differ across the seam.
        base = scaling.to_unit(smap.points)
        base = base + np.random.default_rng(0).normal(0.0, JITTER, base.shape)
        unit = tile_periods(base)
        # Keep what can come near a query (theta in [0, 1) unit): the cut copies at the far
        # ends of the tiling, a period away, are dropped.
        kept = [
            o
            for o in alpha_shape(unit, alpha)
            if o.vertices[:, 2].max() >= -0.5 and o.vertices[:, 2].min() <= 1.5
        ]
        return cls(scaling, ObstacleSet(kept), alpha, len(unit))

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Scaled pose of state x, theta reduced into [0, pi)."""
        s = np.empty(3)
        lo, ext = self.scaling.lower, self._extent
        s[0] = (x[0] - lo[0]) / ext[0]
        s[1] = (x[1] - lo[1]) / ext[1]
        s[2] = (x[2] % THETA_PERIOD - lo[2]) / ext[2]
        return s

    def to_unit_many(self, xs: np.ndarray) -> np.ndarray:
        """:meth:`to_unit` of each row of ``xs`` (N, 3)."""
        lo, ext = self.scaling.lower, self._extent
        s = np.empty((len(xs), 3))
        s[:, :2] = (xs[:, :2] - lo[:2]) / ext[:2]
        s[:, 2] = (xs[:, 2] % THETA_PERIOD - lo[2]) / ext[2]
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

    rows_reassigned = True  # each row is the nearest obstacles' slot at that step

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
        #: the closest-point queries, reusing their candidate sites while the state moves less
        #: than NEIGHBOR_SKIN (exact answers; see NeighborList)
        self.neighbors = NeighborList(geometry.obstacles, self.activation_distance, NEIGHBOR_SKIN)
        #: evaluations that found more obstacles in reach than rows (the farthest were left out)
        self.truncations = 0

    def evaluate(self, system: ControlAffineSystem, x: np.ndarray) -> BarrierValues:
        s = self.geometry.to_unit(x)
        near = self.neighbors.closest_points(s)
        k = min(len(near.obstacle_ids), self.n_rows)
        if len(near.obstacle_ids) > self.n_rows:
            self.truncations += 1
        h = np.full(self.n_rows, np.inf)
        grad = np.zeros((self.n_rows, 3))
        if k:
            diff = s - near.points[:k]  # (k, 3) in unit coordinates
            h[:k] = 0.5 * (np.einsum("ij,ij->i", diff, diff) - self.delta**2)
            grad[:k] = diff * self._inv_extent  # chain rule: ds/dX = diag(1 / extent)
        self.last_obstacle_ids = near.obstacle_ids[:k]
        return BarrierValues(h=h, grad=grad)

    def values_batch(self, system: ControlAffineSystem, xs: np.ndarray) -> np.ndarray:
        """h (N, n_rows) at the states ``xs`` (N, 3), as :meth:`evaluate` row by row (the
        distances agree to roundoff), from one projection of every state when they lie close
        together (a control period's substeps)."""
        xs = np.asarray(xs, dtype=float)
        s = self.geometry.to_unit_many(xs)
        found = self.neighbors.obstacle_distances(s) if len(xs) else None
        if found is None:
            return super().values_batch(system, xs)
        _, dist = found
        dist = np.where(dist <= self.activation_distance, dist, np.inf)
        dist.sort(axis=1)
        self.truncations += int((np.isfinite(dist).sum(axis=1) > self.n_rows).sum())
        h = np.full((len(xs), self.n_rows), np.inf)
        k = min(self.n_rows, dist.shape[1])
        h[:, :k] = 0.5 * (dist[:, :k] ** 2 - self.delta**2)
        return h

    def display(self, units: SignalUnits | None) -> BarrierDisplay:
        """h in unit-cube coordinates (dimensionless), of the nearest obstacle in reach."""
        return BarrierDisplay(title="distance to the singular set (unit cube)", unit="1")

    def distance(self, x: np.ndarray) -> float:
        """Exact distance (unit-cube units) from state x to the nearest singular obstacle."""
        return float(self.geometry.obstacles.nearest(self.geometry.to_unit(x)).distance)
