"""Tests of the singular-configuration map: grid, sigma_min, caching, I/O and plotting."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import mjcbf.cases.needle.singular_map as sm
from mjcbf.app.presenters.needle.figures import plot_singular_map
from mjcbf.cases.needle.magnetics import CoilArray, compute_actuation_matrix, compute_velocity_map
from mjcbf.cases.needle.singular_map import (
    MapGrid,
    SingularMap,
    build_singular_map,
    compute_sigma_min,
    map_cache_key,
)

NEEDLE_MOMENT = 0.0383  # [A m^2]
C_T = 0.151  # [N s / m]
C_R = 7.0e-7  # [N m s]
GRID = MapGrid(workspace_radius=0.0175, nx=21, ny=21, ntheta=12)
THRESHOLD = 1e-3


@pytest.fixture
def coils() -> CoilArray:
    return CoilArray.planar_ring()


def _build(coils: CoilArray, **overrides):
    args = dict(
        coils=coils,
        needle_moment=NEEDLE_MOMENT,
        c_t=C_T,
        c_r=C_R,
        grid=GRID,
        threshold=THRESHOLD,
    )
    args.update(overrides)
    return build_singular_map(**args)


def test_grid_poses() -> None:
    poses = GRID.poses()
    assert poses.shape == (GRID.size, 3)
    assert np.all(np.hypot(poses[:, 0], poses[:, 1]) <= GRID.workspace_radius * (1 + 1e-12))
    assert np.all((poses[:, 2] >= 0.0) & (poses[:, 2] < np.pi))
    assert np.unique(poses[:, 2]).size == GRID.ntheta
    # Rim points of the square lattice are kept, corners dropped.
    assert GRID.positions().shape[0] < GRID.nx * GRID.ny
    assert np.any(np.isclose(np.abs(poses[:, 0]), GRID.workspace_radius))


def test_sigma_min_matches_svd(coils: CoilArray) -> None:
    poses = GRID.poses()[::7]
    V = compute_velocity_map(compute_actuation_matrix(coils, poses, NEEDLE_MOMENT), C_T, C_R)
    expected = np.array([np.linalg.svd(v, compute_uv=False)[-1] for v in V])
    fractions: list[float] = []
    sigma = compute_sigma_min(
        coils, poses, NEEDLE_MOMENT, C_T, C_R, chunk=50, progress=fractions.append
    )
    np.testing.assert_allclose(sigma, expected, rtol=1e-10, atol=1e-18)
    # sigma_min^2 is the smallest eigenvalue of M = V V^T (away from exact singularity).
    lam = np.linalg.eigvalsh(V @ np.swapaxes(V, -1, -2))[:, 0]
    ok = sigma > 1e-3
    np.testing.assert_allclose(sigma[ok] ** 2, lam[ok], rtol=1e-4)
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert compute_sigma_min(coils, poses.reshape(-1, 1, 3), NEEDLE_MOMENT, C_T, C_R).shape == (
        poses.shape[0],
        1,
    )


def test_sigma_min_pi_periodic(coils: CoilArray) -> None:
    poses = GRID.poses()[::5]
    a = compute_sigma_min(coils, poses, NEEDLE_MOMENT, C_T, C_R)
    b = compute_sigma_min(coils, poses + np.array([0, 0, np.pi]), NEEDLE_MOMENT, C_T, C_R)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-15)


def test_map_points_under_threshold_inside_disk(coils: CoilArray) -> None:
    smap = _build(coils)
    assert smap.points.shape[0] > 0
    assert smap.points.shape == (smap.sigma.shape[0], 3)
    assert np.all(smap.sigma < THRESHOLD)
    assert np.all(np.hypot(smap.points[:, 0], smap.points[:, 1]) <= GRID.workspace_radius + 1e-15)
    assert smap.grid_size == GRID.size
    assert smap.grid_sigma_min <= smap.sigma.min() <= THRESHOLD <= smap.grid_sigma_max
    # The exact singular line y = 0, theta = 0 (mirror symmetry about the x axis) is captured.
    on_line = (np.abs(smap.points[:, 1]) < 1e-12) & (smap.points[:, 2] == 0.0)
    assert np.count_nonzero(on_line) == GRID.nx


def test_cache_hit_skips_computation(
    coils: CoilArray, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    real = sm.compute_sigma_min

    def counting(*args, **kwargs):
        calls["n"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(sm, "compute_sigma_min", counting)
    first = _build(coils, cache_dir=tmp_path)
    assert calls["n"] == 1
    files = list(tmp_path.glob("singular_map-*.npz"))
    assert [f.name for f in files] == [f"singular_map-{first.key[:16]}.npz"]
    second = _build(coils, cache_dir=tmp_path)
    assert calls["n"] == 1
    np.testing.assert_array_equal(second.points, first.points)
    np.testing.assert_array_equal(second.sigma, first.sigma)
    assert second.key == first.key
    assert second.grid == first.grid
    # No temp files are left behind.
    assert len(list(tmp_path.iterdir())) == 1


def test_corrupt_cache_is_recomputed(coils: CoilArray, tmp_path: Path) -> None:
    key = map_cache_key(coils, NEEDLE_MOMENT, C_T, C_R, GRID, THRESHOLD)
    (tmp_path / f"singular_map-{key[:16]}.npz").write_bytes(b"not an npz")
    smap = _build(coils, cache_dir=tmp_path)
    assert smap.points.shape[0] > 0
    assert SingularMap.load(tmp_path / f"singular_map-{key[:16]}.npz").key == key


def _variants(coils: CoilArray) -> dict[str, dict]:
    moved = coils.positions.copy()
    moved[0, 0] = np.nextafter(moved[0, 0], 1.0)  # one ulp is a different rig
    stronger = coils.moments_per_amp.copy()
    stronger[2, 0] *= 1.001
    return {
        "coil_position": dict(coils=CoilArray(moved, coils.moments_per_amp)),
        "coil_moment": dict(coils=CoilArray(coils.positions, stronger)),
        "needle_moment": dict(needle_moment=NEEDLE_MOMENT * 1.01),
        "c_t": dict(c_t=C_T * 1.01),
        "c_r": dict(c_r=C_R * 1.01),
        "nx": dict(grid=dataclasses.replace(GRID, nx=GRID.nx + 2)),
        "ny": dict(grid=dataclasses.replace(GRID, ny=GRID.ny + 2)),
        "ntheta": dict(grid=dataclasses.replace(GRID, ntheta=GRID.ntheta + 1)),
        "radius": dict(grid=dataclasses.replace(GRID, workspace_radius=0.017)),
        "threshold": dict(threshold=THRESHOLD * 1.5),
    }


def test_cache_key_changes_with_every_input(coils: CoilArray) -> None:
    base = dict(
        coils=coils, needle_moment=NEEDLE_MOMENT, c_t=C_T, c_r=C_R, grid=GRID, threshold=THRESHOLD
    )
    key = map_cache_key(**base)
    assert key == map_cache_key(**base)
    assert len(key) == 64
    keys = {key}
    for name, change in _variants(coils).items():
        other = map_cache_key(**{**base, **change})
        assert other not in keys, name
        keys.add(other)


def test_cache_file_changes_with_inputs(coils: CoilArray, tmp_path: Path) -> None:
    small = MapGrid(workspace_radius=0.0175, nx=7, ny=7, ntheta=4)
    _build(coils, grid=small, cache_dir=tmp_path)
    variants = _variants(coils)
    for name in ("coil_position", "c_r", "threshold"):
        change = {"grid": small, **variants[name]}
        _build(change.pop("coils", coils), cache_dir=tmp_path, **change)
    _build(coils, grid=dataclasses.replace(small, ntheta=5), cache_dir=tmp_path)
    assert len(list(tmp_path.glob("singular_map-*.npz"))) == 5


def test_save_load_round_trip(coils: CoilArray, tmp_path: Path) -> None:
    smap = _build(coils)
    path = smap.save(tmp_path / "sub" / "map.npz")
    with np.load(path) as data:
        assert {"points", "sigma", "threshold", "nx", "ny", "ntheta", "key"} <= set(data.files)
    back = SingularMap.load(path)
    np.testing.assert_array_equal(back.points, smap.points)
    np.testing.assert_array_equal(back.sigma, smap.sigma)
    assert back.threshold == smap.threshold
    assert back.grid == smap.grid
    assert back.key == smap.key
    assert back.grid_sigma_min == smap.grid_sigma_min
    assert back.grid_sigma_max == smap.grid_sigma_max
    assert back.grid_size == smap.grid_size
    assert back.parameters == smap.parameters


def test_plot_writes_png(coils: CoilArray, tmp_path: Path) -> None:
    smap = _build(coils)
    t = np.linspace(0.0, 1.0, 50)
    trajectory = np.stack([0.01 * np.cos(t), 0.01 * np.sin(t), 4.0 * t], axis=-1)
    out = plot_singular_map(smap, tmp_path / "map.png", trajectory=trajectory)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["map.png"]


def test_plot_subsamples_large_maps(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    n = 30_000
    points = np.column_stack([rng.uniform(-0.01, 0.01, (n, 2)), rng.uniform(0.0, np.pi, n)])
    smap = SingularMap(
        points=points,
        sigma=rng.uniform(0.0, 1e-3, n),
        threshold=1e-3,
        grid=GRID,
        grid_sigma_min=0.0,
        grid_sigma_max=1e-2,
        grid_size=n,
    )
    out = plot_singular_map(smap, tmp_path / "big.png")
    assert out.stat().st_size > 1000
