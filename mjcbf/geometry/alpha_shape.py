"""Alpha shapes of a 3-D point cloud: one triangle-mesh obstacle per connected component, lone
points as point obstacles (unit-cube coordinates)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError

if TYPE_CHECKING:
    import trimesh


@dataclass(eq=False)  # array fields: identity, not elementwise, comparison
class Obstacle:
    """One obstacle in unit-cube coordinates: a triangle mesh or a single point.

    `vertices` (V, 3) float64, `faces` (F, 3) int indices into `vertices` (outward winding for
    meshes from `alpha_shape`; (0, 3) for a point), `kind` "mesh" or "point" (then V == 1).
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.intp]
    kind: Literal["mesh", "point"]

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.intp).reshape(-1, 3)
        if self.kind == "point":
            if self.vertices.shape[0] != 1 or self.faces.shape[0] != 0:
                raise ValueError("a point obstacle has exactly one vertex and no faces")
        elif self.kind == "mesh":
            if self.faces.shape[0] == 0:
                raise ValueError("a mesh obstacle needs at least one face")
            if self.faces.min() < 0 or self.faces.max() >= self.vertices.shape[0]:
                raise ValueError("face index out of range")
        else:
            raise ValueError(f"kind must be 'mesh' or 'point', got {self.kind!r}")

    @classmethod
    def point(cls, p: ArrayLike) -> Obstacle:
        """A point obstacle at `p` (3,)."""
        no_faces = np.zeros((0, 3), dtype=np.intp)
        return cls(np.asarray(p, dtype=np.float64).reshape(1, 3), no_faces, "point")

    @classmethod
    def mesh(cls, vertices: ArrayLike, faces: ArrayLike) -> Obstacle:
        """A triangle-mesh obstacle."""
        return cls(np.asarray(vertices), np.asarray(faces), "mesh")

    def to_trimesh(self) -> trimesh.Trimesh:
        """The mesh as a `trimesh.Trimesh` (unprocessed: vertices and faces kept as they are)."""
        if self.kind != "mesh":
            raise ValueError("a point obstacle has no triangle mesh")
        import trimesh  # heavy import, only when asked for

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)


# Faces of a tetrahedron (v0, v1, v2, v3): face j is the one opposite vertex j, matching
# the column order of `Delaunay.neighbors`.
_TET_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]], dtype=np.intp)


def _circumradii(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Circumradius of each tetrahedron p (M, 4, 3); inf for flat (near zero volume) ones."""
    u = p[:, 1] - p[:, 0]
    v = p[:, 2] - p[:, 0]
    w = p[:, 3] - p[:, 0]
    vxw = np.cross(v, w)
    det = np.einsum("ij,ij->i", u, vxw)  # 6 * signed volume
    uu = np.einsum("ij,ij->i", u, u)
    vv = np.einsum("ij,ij->i", v, v)
    ww = np.einsum("ij,ij->i", w, w)
    num = uu[:, None] * vxw + vv[:, None] * np.cross(w, u) + ww[:, None] * np.cross(u, v)
    # Flat tetrahedra (slivers Qhull leaves on cospherical input) have an ill-defined centre;
    # compare the volume with the cube of the longest edge from p0, scale-free.
    scale = np.maximum(np.maximum(uu, vv), ww) ** 1.5
    flat = np.abs(det) <= 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(np.einsum("ij,ij->i", num, num)) / (2.0 * np.abs(det))
    r[flat] = np.inf
    return r


def alpha_shape(points: ArrayLike, alpha: float) -> list[Obstacle]:
    """Alpha-shape obstacles of a 3-D cloud `points` (N, 3) in unit-cube coordinates.

    Convention: `alpha` is a radius in unit-cube units (not 1/r, not r^2). A Delaunay
    tetrahedron is kept when its circumradius is <= alpha, so a larger alpha gives a fuller
    shape (alpha -> inf: the convex hull; alpha = 0: only points). A useful value is about 1 to 2
    grid spacings of the cloud. Flat tetrahedra (zero volume) are never kept.

    Kept tetrahedra sharing a face form one component; each component's boundary (faces that
    belong to exactly one kept tetrahedron, wound outward) is one "mesh" obstacle. Each point
    that is a vertex of no kept tetrahedron is a "point" obstacle. Exact duplicate points are
    merged first. Returns meshes (most faces first), then points.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    if not alpha >= 0.0:
        raise ValueError(f"alpha must be >= 0, got {alpha}")
    if pts.shape[0] == 0:
        return []
    pts = np.unique(pts, axis=0)
    if pts.shape[0] < 4 or alpha == 0.0:
        return [Obstacle.point(p) for p in pts]
    try:
        tri = Delaunay(pts)
    except QhullError:
        # Coplanar or collinear cloud: no tetrahedron has volume, everything is a point.
        return [Obstacle.point(p) for p in pts]

    tets = tri.simplices
    kept = _circumradii(pts[tets]) <= alpha
    kept_idx = np.flatnonzero(kept)
    in_shape = np.zeros(pts.shape[0], dtype=bool)
    in_shape[tets[kept_idx].ravel()] = True
    # Qhull leaves out points within its precision of a vertex ("coplanar" points); one whose
    # nearest vertex is in the shape is part of it, not a separate obstacle.
    lone = ~in_shape
    if tri.coplanar.shape[0]:
        cop = tri.coplanar
        lone[cop[in_shape[cop[:, 2]], 0]] = False

    obstacles: list[Obstacle] = []
    if kept_idx.size:
        nb = tri.neighbors[kept_idx]  # (K, 4), -1 on the hull
        shared = (nb >= 0) & kept[np.maximum(nb, 0)]
        # Face adjacency between kept tetrahedra -> connected components.
        rows = np.repeat(kept_idx, 4)[shared.ravel()]
        cols = nb[shared]
        m = tets.shape[0]
        graph = coo_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(m, m))
        _, labels = connected_components(graph, directed=False)

        # Boundary faces: kept tetrahedron, neighbour missing or not kept.
        bt, bj = np.nonzero(~shared)
        owner = kept_idx[bt]
        faces = tets[owner[:, None], _TET_FACES[bj]]  # (B, 3)
        apex = tets[owner, bj]
        a, b, c = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
        inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), pts[apex] - a) > 0
        faces[inward] = faces[inward][:, [0, 2, 1]]  # flip so normals point away from the apex

        face_label = labels[owner]
        order = np.argsort(face_label, kind="stable")
        face_label, faces = face_label[order], faces[order]
        cuts = np.flatnonzero(np.diff(face_label)) + 1
        meshes = []
        for f in np.split(faces, cuts):
            used, local = np.unique(f, return_inverse=True)
            meshes.append(Obstacle(pts[used], local.reshape(-1, 3), "mesh"))
        meshes.sort(key=lambda o: -o.faces.shape[0])
        obstacles.extend(meshes)
    obstacles.extend(Obstacle.point(p) for p in pts[lone])
    return obstacles
