"""Exact closest points on many triangles at once: Ericson's region tests as small matrix
products over precomputed per-triangle constants."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
class PackedTriangles:
    """Per-triangle constants, coordinates relative to `origin` (keeps cancellation small).

    Laid out so that gathering candidate triangles and evaluating all their quantities is one
    `take` and one dot product with (q - origin, 1).
    """

    origin: NDArray[np.float64]  # (3,)
    lin: NDArray[np.float64]  # (4, T, _NROW): quantity_k = lin[:3, t, k] . (q - origin) + lin[3]
    geom: NDArray[np.float64]  # (9, T): a - origin, ab, ac
    centroid: NDArray[np.float64]  # (T, 3), absolute
    radius: NDArray[np.float64]  # (T,) max centroid-to-vertex distance


def pack_triangles(
    a: ArrayLike, b: ArrayLike, c: ArrayLike, origin: ArrayLike | None = None
) -> PackedTriangles:
    """Constants of triangles (a, b, c) (each (T, 3)) for `project_packed`.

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
    return PackedTriangles(origin, np.ascontiguousarray(lin), geom, cen, rad)


def project_packed(
    pk: PackedTriangles, sites: NDArray[np.intp] | None, q: NDArray[np.float64]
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


def project_packed_many(pk: PackedTriangles, qs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact distances (Q, n) from each of the queries ``qs`` (Q, 3) to every packed triangle:
    :func:`project_packed` for many queries in one pass (the substeps of a control period)."""
    n, count = pk.geom.shape[1], qs.shape[0]
    q0 = qs - pk.origin
    x = np.dot(np.column_stack((q0, np.ones(count))), pk.lin.reshape(4, -1))
    x = np.ascontiguousarray(x.reshape(count * n, _NROW).T)  # (rows, Q n), query-major
    region = np.dot((x[_NZ:] >= 0.0).T, _SCORE_T).argmax(axis=1)
    vw = (_COEF @ x[:_NZ] + _OFF).reshape(2, -1)
    vw = vw.take(region * (count * n) + np.arange(count * n), axis=1)
    geom = np.tile(pk.geom, (1, count))
    p0 = geom[0:3] + vw[0] * geom[3:6] + vw[1] * geom[6:9]
    diff = np.repeat(q0, n, axis=0).T - p0
    return np.sqrt(np.einsum("ij,ij->j", diff, diff)).reshape(count, n)


def closest_point_on_triangles(
    q: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact closest point on each triangle (a, b, c) (each (T, 3)) to q (3,).

    Returns points (T, 3) and distances (T,), in the input's units. Same kernel as
    `ObstacleSet` (Ericson's region tests).
    """
    pk = pack_triangles(a, b, c)
    return project_packed(pk, None, np.asarray(q, dtype=np.float64).reshape(3))
