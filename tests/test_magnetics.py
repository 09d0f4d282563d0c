"""Tests of the point-dipole coil model and the needle's actuation matrix."""

from __future__ import annotations

import numpy as np
import pytest

from mjcbf.cases.needle.magnetics import (
    MU0,
    CoilArray,
    coil_moment_from_winding,
    compute_actuation_matrix,
    compute_field,
    compute_field_gradient,
    compute_velocity_map,
    needle_moment_from_magnet,
)

NEEDLE_MOMENT = 0.0383  # [A m^2]
C_T = 0.151  # [N s / m]
C_R = 7.0e-7  # [N m s]


@pytest.fixture
def ring() -> CoilArray:
    return CoilArray.planar_ring()


@pytest.fixture
def skew_coils() -> CoilArray:
    # Off-plane coils with tilted moments exercise every term of the general formulas.
    rng = np.random.default_rng(1)
    positions = rng.uniform(-0.1, 0.1, (3, 3))
    positions[:, 2] += np.array([0.05, -0.06, 0.07])
    return CoilArray(positions=positions, moments_per_amp=rng.normal(0.0, 3.0, (3, 3)))


def _points(rng: np.random.Generator, n: int, planar: bool = False) -> np.ndarray:
    pts = rng.uniform(-0.02, 0.02, (n, 3))
    if planar:
        pts[:, 2] = 0.0
    return pts


def _needle(theta: np.ndarray) -> np.ndarray:
    return NEEDLE_MOMENT * np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], -1)


def test_coil_array_validation_and_readonly() -> None:
    with pytest.raises(ValueError):
        CoilArray(positions=np.zeros((2, 3)), moments_per_amp=np.zeros((3, 3)))
    with pytest.raises(ValueError):
        CoilArray(positions=np.zeros((2, 2)), moments_per_amp=np.zeros((2, 2)))
    coils = CoilArray.planar_ring()
    assert coils.count == 4
    with pytest.raises(ValueError):
        coils.positions[0, 0] = 1.0


def test_planar_ring_geometry(ring: CoilArray) -> None:
    expected = 0.08 * np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    np.testing.assert_allclose(ring.positions, expected, atol=1e-15)
    # Axes point from each coil toward the centre.
    np.testing.assert_allclose(ring.moments_per_amp, -4.26 * expected / 0.08, atol=1e-14)
    custom = CoilArray.planar_ring(count=3, radius=0.1, moment_per_amp=2.0, angles_deg=[0, 45, 200])
    assert custom.count == 3
    np.testing.assert_allclose(np.linalg.norm(custom.moments_per_amp, axis=1), 2.0)


def test_moment_helpers() -> None:
    assert coil_moment_from_winding(648, 45.75e-3) == pytest.approx(4.26, rel=2e-3)
    assert needle_moment_from_magnet(18e-3, 0.8e-3, 1.33) == pytest.approx(0.0383, rel=1e-3)
    assert pytest.approx(4e-7 * np.pi, rel=1e-9) == MU0


def test_single_coil_centre_numbers() -> None:
    one = CoilArray.planar_ring(count=1)
    b = compute_field(one, np.zeros(3))[0]
    grad = compute_field_gradient(one, np.zeros(3))[0]
    assert np.linalg.norm(b) == pytest.approx(1.66e-3, rel=0.02)
    assert abs(grad[0, 0]) == pytest.approx(62e-3, rel=0.02)
    # Positive current: the field at the centre points away from the coil (coil on +x).
    assert b[0] < 0.0


def test_gradient_matches_finite_differences(skew_coils: CoilArray) -> None:
    rng = np.random.default_rng(2)
    pts = _points(rng, 20)
    grad = compute_field_gradient(skew_coils, pts)
    h = 1e-6
    fd = np.empty_like(grad)
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd[..., j] = (
            compute_field(skew_coils, pts + step) - compute_field(skew_coils, pts - step)
        ) / (2 * h)
    scale = np.abs(grad).max(axis=(-2, -1), keepdims=True)
    assert np.max(np.abs(fd - grad) / scale) < 1e-6


def test_gradient_divergence_and_curl_free(skew_coils: CoilArray) -> None:
    grad = compute_field_gradient(skew_coils, _points(np.random.default_rng(3), 50))
    scale = np.abs(grad).max(axis=(-2, -1))
    trace = np.trace(grad, axis1=-2, axis2=-1)
    assert np.max(np.abs(trace) / scale) < 1e-12
    asym = grad - np.swapaxes(grad, -1, -2)
    assert np.max(np.abs(asym).max(axis=(-2, -1)) / scale) < 1e-12


def test_force_is_gradient_of_energy(skew_coils: CoilArray) -> None:
    rng = np.random.default_rng(4)
    poses = _points(rng, 20, planar=True)
    poses[:, 2] = rng.uniform(-np.pi, np.pi, 20)
    G = compute_actuation_matrix(skew_coils, poses, NEEDLE_MOMENT)
    n = _needle(poses[:, 2])

    def energy(xy: np.ndarray) -> np.ndarray:
        # m . B per ampere of each coil at fixed orientation: (poses, k)
        pts = np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=1)
        return np.einsum("nki,ni->nk", compute_field(skew_coils, pts), n)

    h = 1e-6
    xy = poses[:, :2]
    for i in range(2):
        step = np.zeros(2)
        step[i] = h
        fd = (energy(xy + step) - energy(xy - step)) / (2 * h)
        scale = np.abs(G[:, i, :]).max()
        assert np.max(np.abs(fd - G[:, i, :])) / scale < 1e-6


def test_actuation_matches_gradient_contraction(skew_coils: CoilArray) -> None:
    rng = np.random.default_rng(5)
    poses = _points(rng, 30, planar=True)
    poses[:, 2] = rng.uniform(0, 2 * np.pi, 30)
    G = compute_actuation_matrix(skew_coils, poses, NEEDLE_MOMENT)
    pts = poses * np.array([1.0, 1.0, 0.0])
    n = _needle(poses[:, 2])
    force = np.einsum("nkij,nj->nik", compute_field_gradient(skew_coils, pts), n)
    torque = np.cross(n[:, None, :], compute_field(skew_coils, pts))[..., 2]
    np.testing.assert_allclose(G[:, :2, :], force[:, :2, :], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(G[:, 2, :], torque, rtol=1e-12, atol=1e-20)


def test_aligned_needle_pulled_toward_coil() -> None:
    one = CoilArray.planar_ring(count=1)  # coil on +x, axis toward -x
    pose = np.array([0.02, 0.0, 0.0])
    b = compute_field(one, pose * np.array([1, 1, 0]))[0]
    pose[2] = np.arctan2(b[1], b[0])  # moment along the local field (theta = pi here)
    G = compute_actuation_matrix(one, pose, NEEDLE_MOMENT)[:, 0]
    assert G[0] > 0.0  # toward the coil at x = 0.08
    assert abs(G[1]) < 1e-12 * abs(G[0])
    assert abs(G[2]) < 1e-12 * NEEDLE_MOMENT * np.linalg.norm(b)
    # The anti-aligned needle is pushed away, with the same magnitude.
    anti = compute_actuation_matrix(one, pose - np.array([0, 0, np.pi]), NEEDLE_MOMENT)[:, 0]
    assert anti[0] == pytest.approx(-G[0], rel=1e-12)


def test_cardinal_layout_rotation_symmetry(ring: CoilArray) -> None:
    rng = np.random.default_rng(6)
    poses = _points(rng, 25, planar=True)
    poses[:, 2] = rng.uniform(0, 2 * np.pi, 25)
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])  # +90 deg about z
    rotated = poses.copy()
    rotated[:, :2] = poses[:, :2] @ rot.T
    rotated[:, 2] += np.pi / 2
    G = compute_actuation_matrix(ring, poses, NEEDLE_MOMENT)
    Gr = compute_actuation_matrix(ring, rotated, NEEDLE_MOMENT)
    # Coil c moves onto coil c + 1; forces rotate with the frame, the z torque is invariant.
    expected = np.empty_like(G)
    expected[:, :2, :] = np.einsum("ij,njk->nik", rot, G[:, :2, :])
    expected[:, 2, :] = G[:, 2, :]
    expected = np.roll(expected, 1, axis=-1)
    scale = np.abs(G).max(axis=-1, keepdims=True)
    assert np.max(np.abs(Gr - expected) / scale) < 1e-10


def test_pi_periodicity(ring: CoilArray) -> None:
    rng = np.random.default_rng(7)
    poses = _points(rng, 40, planar=True)
    poses[:, 2] = rng.uniform(0, np.pi, 40)
    G = compute_actuation_matrix(ring, poses, NEEDLE_MOMENT)
    flipped = compute_actuation_matrix(ring, poses + np.array([0, 0, np.pi]), NEEDLE_MOMENT)
    np.testing.assert_allclose(flipped, -G, rtol=1e-12, atol=1e-12 * np.abs(G).max())


def test_actuation_shapes_and_chunking(ring: CoilArray) -> None:
    rng = np.random.default_rng(8)
    poses = _points(rng, 2 * 6 * 5, planar=True).reshape(2, 6, 5, 3)
    G = compute_actuation_matrix(ring, poses, NEEDLE_MOMENT)
    assert G.shape == (2, 6, 5, 3, 4)
    single = compute_actuation_matrix(ring, poses[1, 2, 3], NEEDLE_MOMENT)
    assert single.shape == (3, 4)
    # one pose alone and in a chunked batch: the same to rounding (the batch may vectorize)
    np.testing.assert_allclose(single, G[1, 2, 3], rtol=1e-12, atol=1e-12 * np.abs(G).max())
    assert compute_field(ring, poses).shape == (2, 6, 5, 4, 3)
    assert compute_field_gradient(ring, poses).shape == (2, 6, 5, 4, 3, 3)


def test_velocity_map(ring: CoilArray) -> None:
    poses = _points(np.random.default_rng(9), 10, planar=True)
    G = compute_actuation_matrix(ring, poses, NEEDLE_MOMENT)
    V = compute_velocity_map(G, C_T, C_R)
    expected = np.einsum("ij,njk->nik", np.diag([1 / C_T, 1 / C_T, 1 / C_R]), G)
    np.testing.assert_allclose(V, expected, rtol=1e-15)
    with pytest.raises(ValueError):
        compute_velocity_map(G, 0.0, C_R)
