"""Obstacles from a point cloud: unit-cube scaling, alpha shapes and exact closest points.

Geometry only. A cloud of singular poses X = (x, y, theta) is mapped to the unit cube
(`UnitCubeScaling`), reconstructed into triangle meshes and lone points (`alpha_shape`), and
queried for the exact closest point on every nearby obstacle (`ObstacleSet`).

All obstacles are plain Euclidean sets in unit-cube coordinates (dimensionless). Nothing here
knows that theta is periodic: the caller tiles the cloud across the seam before meshing and
wraps its queries, so that a query near theta = 0 sees the copies near theta = 2 pi (or pi).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError, cKDTree

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "ClosestPoints",
    "NearestPoint",
    "Obstacle",
    "ObstacleSet",
    "UnitCubeScaling",
    "alpha_shape",
    "closest_point_on_triangles",
    "closest_point_on_triangles_reference",
]


# --------------------------------------------------------------------------- scaling


@dataclass(frozen=True, eq=False)
class UnitCubeScaling:
    """Affine map of a box [lower, upper] (original units, e.g. m, m, rad) onto [0, 1]^n.

    `s = (X - lower) / (upper - lower)`; `jacobian` is ds/dX, so a barrier gradient in unit
    coordinates maps back by the chain rule `dh/dX = dh/ds @ jacobian`.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    _extent: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Private read-only copies: "frozen" should also hold for the array contents.
        lower = np.array(self.lower, dtype=np.float64).reshape(-1)
        upper = np.array(self.upper, dtype=np.float64).reshape(-1)
        if lower.shape != upper.shape:
            raise ValueError(f"lower {lower.shape} and upper {upper.shape} differ in shape")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError("bounds must be finite")
        if not np.all(upper > lower):
            raise ValueError("every upper bound must exceed its lower bound")
        extent = upper - lower
        for arr in (lower, upper, extent):
            arr.flags.writeable = False
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "_extent", extent)

    @classmethod
    def from_points(cls, points: ArrayLike, margin: float = 0.0) -> UnitCubeScaling:
        """Bounding box of `points` (N, n), widened by `margin` (fraction of each extent).

        An axis on which all points agree has no extent to divide by; it gets the largest
        extent of the other axes (1.0 if every axis is flat), centred on the data.
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[0] == 0:
            raise ValueError(f"points must be a non-empty (N, n) array, got {pts.shape}")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ext = hi - lo
        flat = ext <= 1e-12 * np.maximum(1.0, np.abs(hi))
        if np.any(flat):
            fill = ext[~flat].max() if np.any(~flat) else 1.0
            mid = 0.5 * (lo + hi)
            lo = np.where(flat, mid - 0.5 * fill, lo)
            hi = np.where(flat, mid + 0.5 * fill, hi)
            ext = hi - lo
        return cls(lo - margin * ext, hi + margin * ext)

    @property
    def extent(self) -> NDArray[np.float64]:
        """upper - lower (original units)."""
        return self._extent

    @property
    def jacobian(self) -> NDArray[np.float64]:
        """ds/dX = diag(1 / (upper - lower)), (n, n), units 1/original."""
        return np.diag(1.0 / self._extent)

    def to_unit(self, X: ArrayLike) -> NDArray[np.float64]:
        """Original coordinates (..., n) -> unit-cube coordinates (..., n)."""
        return (np.asarray(X, dtype=np.float64) - self.lower) / self._extent

    def from_unit(self, s: ArrayLike) -> NDArray[np.float64]:
        """Unit-cube coordinates (..., n) -> original coordinates (..., n)."""
        return self.lower + np.asarray(s, dtype=np.float64) * self._extent


# --------------------------------------------------------------------------- obstacles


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
        return cls(np.asarray(p, dtype=np.float64).reshape(1, 3), np.zeros((0, 3)), "point")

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


# --------------------------------------------------------------------------- projection

# Ericson's closest point on a triangle (Real-Time Collision Detection, 5.1.5) tests which
# Voronoi region (vertex a, b, edge ab, vertex c, edge ac, edge bc, face) holds q, in that
# order. Here every quantity his tests need is a linear function of q, R_k . q - K_k, with R, K
# precomputed per triangle, so one matrix-vector product gives all of them for all candidate
# triangles. Per-call numpy overhead, not arithmetic, is what costs at a few dozen triangles.
#
# Base quantities (his d1..d6 and va, vb, vc divided by positive constants, so every sign test
# is kept):
#   t_ab = d1/|ab|^2 (d3 >= 0 <=> t_ab >= 1),  t_ac = d2/|ac|^2 (d6 >= 0 <=> t_ac >= 1),
#   t_bc = (d4 - d3)/|bc|^2 (d5 - d6 >= 0 <=> t_bc <= 1),
#   v = vb/(va+vb+vc), w = vc/(...), u = va/(...) = 1 - v - w.
_T_AB, _T_AC, _T_BC, _V, _W, _U = range(6)
# His tests as s * (base - c) >= 0, with (base, s, c):
_TESTS = [
    (_T_AB, -1, 0.0),  # 0  d1 <= 0
    (_T_AB, +1, 0.0),  # 1  d1 >= 0
    (_T_AC, -1, 0.0),  # 2  d2 <= 0
    (_T_AC, +1, 0.0),  # 3  d2 >= 0
    (_T_AB, +1, 1.0),  # 4  d3 >= 0
    (_T_AB, -1, 1.0),  # 5  d3 <= 0
    (_T_AC, +1, 1.0),  # 6  d6 >= 0
    (_T_AC, -1, 1.0),  # 7  d6 <= 0
    (_T_BC, -1, 0.0),  # 8  d4 <= d3
    (_T_BC, +1, 0.0),  # 9  d4 - d3 >= 0
    (_T_BC, +1, 1.0),  # 10 d5 <= d6
    (_T_BC, -1, 1.0),  # 11 d5 - d6 >= 0
    (_V, -1, 0.0),  # 12 vb <= 0
    (_W, -1, 0.0),  # 13 vc <= 0
    (_U, -1, 0.0),  # 14 va <= 0
]
# Regions in his order, as the tests that must all pass; the face region needs none.
_REGIONS = [
    [0, 2],  # vertex a
    [4, 8],  # vertex b
    [13, 1, 5],  # edge ab
    [6, 10],  # vertex c
    [12, 3, 7],  # edge ac
    [14, 9, 11],  # edge bc
    [],  # face
]
_NZ = 5  # rows 0..4 of the per-triangle matrix: t_ab, t_ac, t_bc, v, w
_NT = len(_TESTS) + 1  # then the tests and one always-true row (value 1)
_NROW = _NZ + _NT
# score = _SCORE @ pass is 0 for a region whose tests all pass and negative otherwise; argmax
# returns the first such region, as his if-chain does (the face region scores 0 always).
_SCORE = np.zeros((len(_REGIONS), _NT))
for _k, _tests in enumerate(_REGIONS):
    _SCORE[_k, _tests] = 1.0
    _SCORE[_k, -1] = -len(_tests)
# Barycentric (vv, ww) of the closest point a + vv ab + ww ac for each region k, linear in
# z = (t_ab, t_ac, t_bc, v, w): vv_k = _COEF[k] @ z + _OFF[k], ww_k = _COEF[7 + k] @ z + ...
_NREG = len(_REGIONS)
_COEF = np.zeros((2 * _NREG, _NZ))
_OFF = np.zeros(2 * _NREG)
_OFF[1] = 1.0  # vertex b: (1, 0)
_COEF[2, _T_AB] = 1.0  # edge ab: (t_ab, 0)
_OFF[_NREG + 3] = 1.0  # vertex c: (0, 1)
_COEF[_NREG + 4, _T_AC] = 1.0  # edge ac: (0, t_ac)
_COEF[5, _T_BC], _OFF[5], _COEF[_NREG + 5, _T_BC] = -1.0, 1.0, 1.0  # edge bc: (1 - t, t)
_COEF[6, _V] = _COEF[_NREG + 6, _W] = 1.0  # face: (v, w)
_OFF = _OFF[:, None]
_SCORE_T = np.ascontiguousarray(_SCORE.T)  # (tests, regions): argmax along rows is faster
_ARANGE = np.arange(1024)
_ONE = np.ones(1)


@dataclass(frozen=True, eq=False)
class _Packed:
    """Per-triangle constants, coordinates relative to `origin` (keeps cancellation small).

    Laid out so that gathering candidate triangles and evaluating all their quantities is one
    `take` and one dot product with (q - origin, 1).
    """

    origin: NDArray[np.float64]  # (3,)
    lin: NDArray[np.float64]  # (4, T, _NROW): quantity_k = lin[:3, t, k] . (q - origin) + lin[3]
    geom: NDArray[np.float64]  # (9, T): a - origin, ab, ac
    centroid: NDArray[np.float64]  # (T, 3), absolute
    radius: NDArray[np.float64]  # (T,) max centroid-to-vertex distance


def _pack_triangles(
    a: ArrayLike, b: ArrayLike, c: ArrayLike, origin: ArrayLike | None = None
) -> _Packed:
    """Constants of triangles (a, b, c) (each (T, 3)) for `_project_packed`.

    Degenerate triangles (sine of the angle at a below 1e-10, repeated vertices included) are
    replaced by their longest edge as (p, q, q), for which the region tests stay exact; a point
    obstacle is the triangle (p, p, p).
    """
    a, b, c = (np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in (a, b, c))
    t = a.shape[0]
    if origin is None:
        origin = a.mean(axis=0) if t else np.zeros(3)
    origin = np.asarray(origin, dtype=np.float64).reshape(3)

    def sq(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.einsum("ij,ij->i", x, x)

    def inv(x: NDArray[np.float64], ok: NDArray[np.bool_] | bool = True) -> NDArray[np.float64]:
        return np.divide(1.0, x, out=np.zeros_like(x), where=(x > 0) & ok)

    cen = (a + b + c) / 3.0
    rad = np.sqrt(np.maximum(np.maximum(sq(a - cen), sq(b - cen)), sq(c - cen)))
    lab, lac, lbc = sq(b - a), sq(c - a), sq(c - b)
    degen = sq(np.cross(b - a, c - a)) <= 1e-20 * lab * lac
    if np.any(degen):
        longest = np.argmax(np.stack([lab, lac, lbc], axis=1), axis=1)
        p = np.where((longest == 2)[:, None], b, a)
        q = np.where((longest == 0)[:, None], b, c)
        a, b, c = a.copy(), b.copy(), c.copy()
        a[degen], b[degen], c[degen] = p[degen], q[degen], q[degen]
    a0, b0 = a - origin, b - origin
    ab, ac, bc = b - a, c - a, c - b
    n = np.cross(ab, ac)
    inv_nn = inv(sq(n), ~degen)
    # Dual basis: v = (q - a).(ac x n)/|n|^2, w = (q - a).(n x ab)/|n|^2. By Lagrange's identity
    # these equal vb, vc over va+vb+vc, without the cancellation of aa*cc - (ab.ac)^2 that
    # ruins thin triangles.
    dv = np.cross(ac, n) * inv_nn[:, None]
    dw = np.cross(n, ab) * inv_nn[:, None]
    base_r = np.stack(
        [
            ab * inv(sq(ab))[:, None],
            ac * inv(sq(ac))[:, None],
            bc * inv(sq(bc))[:, None],
            dv,
            dw,
            -(dv + dw),
        ]
    )  # (6, T, 3)
    base_k = np.einsum("ktj,tj->kt", base_r, a0)
    base_k[_T_BC] += np.einsum("ij,ij->i", base_r[_T_BC], b0 - a0)  # t_bc is measured from b
    base_k[_U] -= 1.0  # u = 1 - v - w

    rows = np.zeros((_NROW, t, 3))
    offs = np.zeros((_NROW, t))
    rows[:_NZ], offs[:_NZ] = base_r[:_NZ], base_k[:_NZ]
    for k, (j, s, cst) in enumerate(_TESTS):
        rows[_NZ + k] = s * base_r[j]
        offs[_NZ + k] = s * (base_k[j] + cst)
    offs[-1] = -1.0  # always-true row: value 1
    lin = np.concatenate([rows.transpose(2, 1, 0), -offs.T[None]], axis=0)
    geom = np.ascontiguousarray(np.concatenate([a0, ab, ac], axis=1).T)
    return _Packed(origin, np.ascontiguousarray(lin), geom, cen, rad)


def _project_packed(
    pk: _Packed, sites: NDArray[np.intp] | None, q: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact closest points (n, 3) and distances (n,) from q (3,) to triangles `sites` (None:
    all). Ericson's region tests, evaluated as a few small matrix products."""
    if sites is None:
        lin, geom = pk.lin, pk.geom
    else:
        lin, geom = pk.lin.take(sites, axis=1), pk.geom.take(sites, axis=1)
    n = geom.shape[1]
    q0 = q - pk.origin
    x = np.dot(np.concatenate((q0, _ONE)), lin.reshape(4, -1)).reshape(n, _NROW)
    x = np.ascontiguousarray(x.T)  # quantity-major: numpy is much slower on strided slices
    region = np.dot((x[_NZ:] >= 0.0).T, _SCORE_T).argmax(axis=1)
    # All regions' (vv, ww) as (2, 7n); pick each triangle's region by flat index.
    vw = (_COEF @ x[:_NZ] + _OFF).reshape(2, -1)
    ar = _ARANGE[:n] if n <= _ARANGE.shape[0] else np.arange(n)
    vw = vw.take(region * n + ar, axis=1)
    p0 = geom[0:3] + vw[0] * geom[3:6] + vw[1] * geom[6:9]
    diff = q0[:, None] - p0
    return p0.T + pk.origin, np.sqrt(np.einsum("ij,ij->j", diff, diff))


def closest_point_on_triangles(
    q: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact closest point on each triangle (a, b, c) (each (T, 3)) to q (3,).

    Returns points (T, 3) and distances (T,), in the input's units. Same kernel as
    `ObstacleSet` (Ericson's region tests).
    """
    pk = _pack_triangles(a, b, c)
    return _project_packed(pk, None, np.asarray(q, dtype=np.float64).reshape(3))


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
    """Independent reference for tests: the best of the plane projection (when it falls inside
    the triangle) and the clamped projections on the three edges. Plainly correct: the
    minimiser is either interior (then it is the plane projection) or on an edge.
    """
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


# --------------------------------------------------------------------------- queries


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
        # Kept for the brute-force reference, which must not see the packed form.
        self._abc = np.ascontiguousarray(tri_all)
        self._site_obstacle = np.concatenate(ids) if ids else np.zeros(0, dtype=np.intp)
        self._site_obstacle_list = self._site_obstacle.tolist()  # cheap scalar lookups
        self._pk = _pack_triangles(tri_all[:, 0], tri_all[:, 1], tri_all[:, 2])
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
        pts, dist = _project_packed(self._pk, sites, q)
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

    def closest_points_bruteforce(self, q: ArrayLike, radius: float) -> ClosestPoints:
        """Same contract as `closest_points`, projecting on every site with the independent
        `closest_point_on_triangles_reference`. For tests (slow)."""
        q = self._as_query(q)
        if self.n_sites == 0:
            return _EMPTY
        abc = self._abc
        pts, dist = closest_point_on_triangles_reference(q, abc[:, 0], abc[:, 1], abc[:, 2])
        found = []
        for i in range(len(self._obstacles)):  # plain loop on purpose: no shared fast path
            own = np.flatnonzero(self._site_obstacle == i)
            j = own[np.argmin(dist[own])]
            if dist[j] <= radius:
                found.append((float(dist[j]), i, pts[j]))
        if not found:
            return _EMPTY
        found.sort(key=lambda f: (f[0], f[1]))
        return ClosestPoints(
            np.array([f[1] for f in found], dtype=np.intp),
            np.array([f[2] for f in found]).reshape(-1, 3),
            np.array([f[0] for f in found]),
        )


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
        self._pk: _Packed | None = None  # the stored sites' packed data, None: no site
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
        self._pk = _Packed(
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
        pts, dist = _project_packed(self._pk, None, q)
        return _within(self.radius, pts, dist, self._single, self._ids)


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
