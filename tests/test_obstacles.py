"""Tests for mjcbf.obstacles: scaling, alpha shapes, exact closest points."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from geometry_reference import closest_point_on_triangles_reference, closest_points_bruteforce

from mjcbf.geometry import (
    NeighborList,
    Obstacle,
    ObstacleSet,
    UnitCubeScaling,
    alpha_shape,
    closest_point_on_triangles,
)

# --------------------------------------------------------------------------- helpers


def _grid_ball(rng, centre, radius, h, jitter=0.2):
    """Jittered grid points (spacing h) inside a ball."""
    g = np.arange(-radius, radius + h / 2, h)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) <= radius]
    return np.asarray(centre) + x + rng.uniform(-jitter * h, jitter * h, x.shape)


def _shell(rng, centre, radius, sigma, n):
    """Noisy points on a sphere."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(centre) + d * (radius + sigma * rng.normal(size=(n, 1)))


def _edges_count(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def _assert_projection_optimal(q, p, tri, tol):
    """Projection onto a convex set: (q - p).(x - p) <= 0 for every vertex x."""
    for x in tri:
        assert np.dot(q - p, x - p) <= tol


# A regular, an obtuse, a right, thin and needle triangles.
TRIANGLES = {
    "regular": np.array([[0.0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]]),
    "obtuse": np.array([[0.0, 0, 0], [1, 0, 0], [1.8, 0.3, 0.1]]),
    "right": np.array([[0.2, 0.1, 0.3], [0.5, 0.1, 0.3], [0.2, 0.5, 0.3]]),
    "thin_1e-3": np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1e-3, 0]]),
    "thin_1e-6": np.array([[0.0, 0, 0], [1, 0, 0], [0.3, 1e-6, 1e-7]]),
    "needle": np.array([[0.0, 0, 0], [1e-6, 0, 0], [0.4, 0.7, 0.2]]),
}


def _region_queries(rng, tri, n_each=25):
    """Queries in every Voronoi region with their analytic closest point."""
    a, b, c = tri
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal)
    out = []
    scale = np.max(np.linalg.norm(tri - tri.mean(0), axis=1))
    for _ in range(n_each):
        # Face interior: a point of the triangle plus a normal offset.
        bary = rng.dirichlet([2, 2, 2])
        p = bary @ tri
        out.append((p + rng.normal() * scale * normal, p))
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            # Edge xy: a point on it plus an in-plane outward offset plus a normal offset.
            t = rng.uniform(0.05, 0.95)
            p = x + t * (y - x)
            e = (y - x) / np.linalg.norm(y - x)
            out_dir = np.cross(e, normal)
            if np.dot(out_dir, z - x) > 0:
                out_dir = -out_dir
            off = rng.uniform(0.01, 1.0) * scale * out_dir + rng.normal() * scale * normal
            out.append((p + off, p))
            # Vertex x: a direction in its normal cone, opposite both incident edges.
            e1 = (y - x) / np.linalg.norm(y - x)
            e2 = (z - x) / np.linalg.norm(z - x)
            d = -(e1 + e2) + rng.uniform(-0.3, 0.3) * np.cross(normal, e1 - e2)
            if np.dot(d, e1) > 0 or np.dot(d, e2) > 0:
                d = -(e1 + e2)
            off = rng.uniform(0.01, 1.0) * scale * d / np.linalg.norm(d)
            out.append((x + off + rng.normal() * scale * normal, x))
    return out


# --------------------------------------------------------------------------- one triangle


@pytest.mark.parametrize("name", ["regular", "obtuse", "right", "thin_1e-3"])
def test_triangle_every_region_matches_analytic_and_reference(name):
    rng = np.random.default_rng(0)
    tri = TRIANGLES[name]
    for q, expected in _region_queries(rng, tri):
        p, d = closest_point_on_triangles(q, *tri[:, None, :])
        pr, dr = closest_point_on_triangles_reference(q, *tri[:, None, :])
        np.testing.assert_allclose(p[0], expected, atol=1e-12, rtol=0)
        np.testing.assert_allclose(pr[0], expected, atol=1e-12, rtol=0)
        assert d[0] == pytest.approx(np.linalg.norm(q - expected), abs=1e-12)
        _assert_projection_optimal(q, p[0], tri, 1e-12)


@pytest.mark.parametrize("name", list(TRIANGLES))
def test_triangle_random_queries_match_reference(name):
    rng = np.random.default_rng(1)
    tri = TRIANGLES[name]
    centre = tri.mean(0)
    for scale in (1e-3, 0.1, 1.0, 10.0):
        for q in centre + scale * rng.normal(size=(100, 3)):
            p, d = closest_point_on_triangles(q, *tri[:, None, :])
            pr, dr = closest_point_on_triangles_reference(q, *tri[:, None, :])
            # Ericson and the reference agree to rounding; the optimality certificate is
            # independent of both.
            np.testing.assert_allclose(p[0], pr[0], atol=1e-12 * max(1.0, scale), rtol=0)
            assert d[0] == pytest.approx(dr[0], abs=1e-12 * max(1.0, scale))
            _assert_projection_optimal(q, p[0], tri, 1e-12 * max(1.0, scale) ** 2)


def test_degenerate_triangles_collinear_repeated_and_point():
    rng = np.random.default_rng(2)
    cases = [
        np.array([[0.0, 0, 0], [1, 0, 0], [0.4, 0, 0]]),  # collinear, c between a and b
        np.array([[0.4, 0, 0], [0.0, 0, 0], [1, 0, 0]]),  # collinear, a in the middle
        np.array([[0.0, 0, 0], [0, 0, 0], [0.3, 0.2, 0.1]]),  # repeated vertex
        np.array([[0.5, 0.5, 0.5]] * 3),  # a point
    ]
    for tri in cases:
        for q in rng.normal(size=(200, 3)):
            p, d = closest_point_on_triangles(q, *tri[:, None, :])
            pr, dr = closest_point_on_triangles_reference(q, *tri[:, None, :])
            np.testing.assert_allclose(p[0], pr[0], atol=1e-12, rtol=0)
            assert d[0] == pytest.approx(dr[0], abs=1e-12)


def test_many_random_triangles_vectorised():
    rng = np.random.default_rng(3)
    a, b, c = rng.random((3, 2000, 3))
    for q in rng.uniform(-0.5, 1.5, size=(50, 3)):
        p, d = closest_point_on_triangles(q, a, b, c)
        pr, dr = closest_point_on_triangles_reference(q, a, b, c)
        np.testing.assert_allclose(p, pr, atol=1e-12, rtol=0)
        np.testing.assert_allclose(d, dr, atol=1e-12, rtol=0)
        np.testing.assert_allclose(d, np.linalg.norm(q - p, axis=1), atol=1e-15)


# --------------------------------------------------------------------------- obstacle set


@pytest.fixture(scope="module")
def blob_cloud():
    rng = np.random.default_rng(4)
    return np.vstack(
        [
            _shell(rng, [0.3, 0.5, 0.5], 0.15, 0.01, 1500),
            _shell(rng, [0.72, 0.45, 0.55], 0.12, 0.01, 1000),
            [[0.05, 0.05, 0.95], [0.95, 0.9, 0.05], [0.5, 0.95, 0.1]],
        ]
    )


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.02, 0.04])
def test_closest_points_equals_bruteforce(blob_cloud, alpha):
    s = ObstacleSet.from_point_cloud(blob_cloud, alpha)
    kinds = [o.kind for o in s.obstacles]
    assert kinds.count("mesh") >= 2 and kinds.count("point") >= 3
    rng = np.random.default_rng(5)
    verts = np.vstack([o.vertices for o in s.obstacles])
    near = verts[rng.integers(len(verts), size=100)] + rng.normal(0, 0.02, (100, 3))
    queries = np.vstack([near, rng.uniform(-0.1, 1.1, (30, 3)), verts[:5]])
    n_multi = 0
    for q in queries:
        # the brute force projects on every triangle whatever the radius: once per query, with
        # every obstacle, then each radius keeps the (sorted) entries within it
        every = closest_points_bruteforce(s, q, np.inf)
        for radius in (0.005, 0.03, 0.15, 2.0):
            fast = s.closest_points(q, radius)
            within = every.distances <= radius
            np.testing.assert_array_equal(fast.obstacle_ids, every.obstacle_ids[within])
            np.testing.assert_allclose(fast.points, every.points[within], atol=1e-12, rtol=0)
            np.testing.assert_allclose(fast.distances, every.distances[within], atol=1e-12, rtol=0)
            assert np.all(np.diff(fast.distances) >= 0)
            assert np.all(fast.distances <= radius)
            n_multi += len(fast.obstacle_ids) > 1
    assert n_multi > 0  # the multi-obstacle path was exercised


@pytest.mark.parametrize("radius", [0.02, 0.1])
def test_neighbor_list_answers_exactly_as_closest_points(blob_cloud, radius):
    # A walk that mostly creeps (reusing the stored sites) and sometimes jumps (refreshing them).
    s = ObstacleSet.from_point_cloud(blob_cloud, 0.03)
    nl = NeighborList(s, radius, skin=0.01)
    rng = np.random.default_rng(8)
    q = np.array([0.52, 0.47, 0.52])  # between the two blobs
    n_multi = 0
    for i in range(600):
        q = q + rng.normal(0, 0.002, 3) if i % 50 else rng.uniform(0.35, 0.65, 3)
        got, want = nl.closest_points(q), s.closest_points(q, radius)
        np.testing.assert_array_equal(got.obstacle_ids, want.obstacle_ids)
        np.testing.assert_allclose(got.points, want.points, atol=1e-15, rtol=0)
        np.testing.assert_allclose(got.distances, want.distances, atol=1e-15, rtol=0)
        n_multi += len(got.obstacle_ids) > 1
    assert 12 <= nl.refreshes < 300  # the stored sites were reused, and refreshed on the jumps
    assert n_multi > 0 or radius < 0.05  # with the larger radius, both blobs were in reach
    with pytest.raises(ValueError):
        NeighborList(s, radius, skin=0.0)
    assert len(NeighborList(ObstacleSet([]), 0.1, 0.01).closest_points(q).obstacle_ids) == 0


@pytest.mark.slow
def test_nearest_equals_bruteforce(blob_cloud):
    s = ObstacleSet.from_point_cloud(blob_cloud, 0.02)
    rng = np.random.default_rng(6)
    for q in np.vstack([rng.uniform(-0.2, 1.2, (60, 3)), blob_cloud[:20]]):  # 80 vs brute force
        got = s.nearest(q)
        want = closest_points_bruteforce(s, q, np.inf)
        assert got.obstacle_id == want.obstacle_ids[0]
        np.testing.assert_allclose(got.point, want.points[0], atol=1e-12, rtol=0)
        assert got.distance == pytest.approx(want.distances[0], abs=1e-12)


def test_nearest_when_nearest_centroid_is_not_on_nearest_triangle():
    # A large triangle whose centroid is far from q, and small triangles whose centroids are
    # closer to q than the large one's but which are farther away than the large triangle.
    big = Obstacle.mesh([[0.0, 0, 0], [10, 0, 0], [0, 10, 0]], [[0, 1, 2]])
    rng = np.random.default_rng(7)
    small = []
    for centre in rng.uniform([0.5, 0.5, 0.3], [1.5, 1.5, 0.6], (20, 3)):
        v = centre + 0.02 * rng.normal(size=(3, 3))
        small.append(Obstacle.mesh(v, [[0, 1, 2]]))
    s = ObstacleSet([big, *small])
    for q in rng.uniform([0.8, 0.8, 0.05], [1.2, 1.2, 0.15], (50, 3)):
        centroids = np.array([o.vertices.mean(0) for o in s.obstacles])
        assert np.argmin(np.linalg.norm(centroids - q, axis=1)) != 0  # premise of the test
        got = s.nearest(q)
        want = closest_points_bruteforce(s, q, np.inf)
        assert got.obstacle_id == 0 == want.obstacle_ids[0]
        np.testing.assert_allclose(got.point, [q[0], q[1], 0.0], atol=1e-12)
        assert got.distance == pytest.approx(q[2], abs=1e-12)
        # The radius query must see the big triangle too, though its centroid is far.
        assert 0 in s.closest_points(q, q[2] + 1e-9).obstacle_ids


def test_point_obstacles_and_empty_set():
    s = ObstacleSet([Obstacle.point([0.1, 0.2, 0.3]), Obstacle.point([0.9, 0.9, 0.9])])
    res = s.closest_points(np.array([0.1, 0.2, 0.4]), 0.2)
    np.testing.assert_array_equal(res.obstacle_ids, [0])
    np.testing.assert_allclose(res.points, [[0.1, 0.2, 0.3]])
    assert res.distances[0] == pytest.approx(0.1)
    assert s.nearest([1.0, 1.0, 1.0]).obstacle_id == 1
    empty = ObstacleSet([])
    assert len(empty.closest_points(np.zeros(3), 1.0).obstacle_ids) == 0
    with pytest.raises(ValueError):
        empty.nearest(np.zeros(3))
    with pytest.raises(ValueError):
        s.closest_points(np.zeros(2), 0.1)
    with pytest.raises(ValueError):
        s.closest_points(np.zeros(3), -1.0)


# --------------------------------------------------------------------------- alpha shapes


@pytest.fixture(scope="module")
def two_balls_and_a_point():
    rng = np.random.default_rng(8)
    h = 0.03
    cloud = np.vstack(
        [
            _grid_ball(rng, [0.25, 0.5, 0.5], 0.15, h),
            _grid_ball(rng, [0.75, 0.5, 0.5], 0.15, h),
            [[0.5, 0.95, 0.95]],
        ]
    )
    return cloud, h


def test_alpha_shape_two_blobs_and_a_lone_point(two_balls_and_a_point):
    cloud, h = two_balls_and_a_point
    obs = alpha_shape(cloud, 1.5 * h)
    meshes = [o for o in obs if o.kind == "mesh"]
    points = [o for o in obs if o.kind == "point"]
    assert len(meshes) == 2
    assert len(points) == 1
    np.testing.assert_array_equal(points[0].vertices, [[0.5, 0.95, 0.95]])
    assert points[0].faces.shape == (0, 3)
    centres = sorted(m.vertices.mean(0)[0] for m in meshes)
    assert centres == pytest.approx([0.25, 0.75], abs=0.02)
    for m in meshes:
        assert np.all(_edges_count(m.faces) == 2)


def test_alpha_shape_more_alpha_never_more_obstacles(two_balls_and_a_point):
    # Kept tetrahedra grow with alpha, so components merge and lone points join them. (Face
    # connectivity could in principle split off a tetrahedron that only touches a vertex; it
    # does not happen on clouds like these.)
    cloud, h = two_balls_and_a_point
    counts = [len(alpha_shape(cloud, f * h)) for f in (0.6, 0.8, 1.0, 1.5, 2.0, 4.0, 100.0)]
    assert counts == sorted(counts, reverse=True)
    assert counts[0] > counts[-1]
    assert counts[-1] == 1  # convex hull of everything


def test_alpha_shape_of_solid_cube_is_closed_and_outward():
    rng = np.random.default_rng(9)
    h = 0.1
    g = np.arange(0.0, 1.0 + h / 2, h)
    cloud = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    cloud = cloud + rng.uniform(-0.1 * h, 0.1 * h, cloud.shape)
    for alpha in (1.5 * h, 10.0):
        obs = alpha_shape(cloud, alpha)
        assert [o.kind for o in obs] == ["mesh"]
        m = obs[0]
        assert np.all(_edges_count(m.faces) == 2)
        tm = pytest.importorskip("trimesh")
        mesh = m.to_trimesh()
        assert isinstance(mesh, tm.Trimesh)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.volume == pytest.approx(1.0, abs=0.1)  # positive: normals point outward


def test_alpha_shape_edge_cases():
    rng = np.random.default_rng(10)
    pts = rng.random((50, 3))
    assert all(o.kind == "point" for o in alpha_shape(pts, 0.0))
    assert len(alpha_shape(pts, 0.0)) == 50
    flat = np.c_[rng.random((30, 2)), np.zeros(30)]  # coplanar: no tetrahedron
    assert [o.kind for o in alpha_shape(flat, 1.0)] == ["point"] * 30
    dup = np.vstack([pts[:3], pts[:3]])
    assert len(alpha_shape(dup, 1.0)) == 3  # duplicates merged
    assert alpha_shape(np.zeros((0, 3)), 1.0) == []
    with pytest.raises(ValueError):
        alpha_shape(pts[:, :2], 1.0)
    with pytest.raises(ValueError):
        alpha_shape(pts, -1.0)


def test_obstacle_validation():
    with pytest.raises(ValueError):
        Obstacle(np.zeros((2, 3)), np.zeros((0, 3)), "point")
    with pytest.raises(ValueError):
        Obstacle.mesh(np.zeros((3, 3)), [[0, 1, 3]])
    with pytest.raises(ValueError):
        Obstacle(np.zeros((3, 3)), [[0, 1, 2]], "blob")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        Obstacle.point([0.0, 0, 0]).to_trimesh()


# --------------------------------------------------------------------------- scaling


def test_unit_cube_scaling_round_trip_and_jacobian():
    rng = np.random.default_rng(11)
    lower, upper = np.array([-0.0175, -0.0175, 0.0]), np.array([0.0175, 0.0175, 2 * np.pi])
    sc = UnitCubeScaling(lower, upper)
    X = rng.uniform(lower, upper, (100, 3))
    s = sc.to_unit(X)
    assert np.all((s >= 0) & (s <= 1))
    np.testing.assert_allclose(sc.from_unit(s), X, atol=1e-15)
    np.testing.assert_allclose(sc.to_unit(lower), 0.0, atol=1e-15)
    np.testing.assert_allclose(sc.to_unit(upper), 1.0, atol=1e-15)
    # ds/dX by finite differences (the map is affine, so exact up to rounding).
    x0, eps = X[0], 1e-6
    fd = np.column_stack([(sc.to_unit(x0 + eps * e) - sc.to_unit(x0)) / eps for e in np.eye(3)])
    np.testing.assert_allclose(sc.jacobian, fd, rtol=1e-6)
    np.testing.assert_allclose(sc.jacobian @ np.diag(upper - lower), np.eye(3), atol=1e-12)


def test_unit_cube_scaling_from_points_and_guards():
    rng = np.random.default_rng(12)
    pts = rng.uniform([1, 2, 3], [2, 5, 4], (200, 3))
    sc = UnitCubeScaling.from_points(pts)
    s = sc.to_unit(pts)
    np.testing.assert_allclose(s.min(0), 0.0, atol=1e-15)
    np.testing.assert_allclose(s.max(0), 1.0, atol=1e-15)
    wide = UnitCubeScaling.from_points(pts, margin=0.1).to_unit(pts)
    assert wide.min() > 0 and wide.max() < 1
    flat = pts.copy()
    flat[:, 2] = 7.0  # zero extent along theta must not divide by zero
    sf = UnitCubeScaling.from_points(flat)
    assert np.all(np.isfinite(sf.jacobian)) and sf.to_unit(flat)[0, 2] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        UnitCubeScaling([0, 0, 0], [1, 0, 1])
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.lower = np.zeros(3)  # type: ignore[misc]
    with pytest.raises(ValueError):
        sc.lower[0] = 1.0  # read-only arrays


def test_non_finite_query_is_an_error_not_an_empty_answer():
    s = ObstacleSet([Obstacle.point([0.5, 0.5, 0.5])])
    with pytest.raises(ValueError):
        s.closest_points(np.array([np.nan, 0.5, 0.5]), 0.1)
    with pytest.raises(ValueError):
        s.nearest(np.array([0.5, np.inf, 0.5]))
