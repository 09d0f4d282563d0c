"""Numerical map of the needle's singular configurations over a pose grid.

The smallest singular value sigma_min of the velocity map diag(1/c_t, 1/c_t, 1/c_r) G(X) is
evaluated on a grid of planar poses; the poses where it falls below a threshold form the
point cloud of (near-)singular configurations. Maps are cached on disk under a key that hashes
every input, so a changed parameter can never reuse a stale map.

A cache entry heals itself: one that cannot be read or does not hold what it should (a
truncated or foreign file, missing keys, wrong shapes or dtypes, another key, a failed SHA-256
check of its arrays) is rebuilt and overwritten, with one warning line through ``warn``. Each
writer writes a temp file of its own and renames it over the entry, so processes filling the
same entry at once all succeed and a reader never sees a partial file.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjcbf.cases.needle.magnetics import CoilArray, CoilField, compute_actuation_matrix
from mjcbf.cases.needle.npz_cache import (
    BadMapFile,
    cached,
    check_layout,
    load_entry,
    verify_checksum,
    write_npz,
)
from mjcbf.cases.needle.npz_cache import checksum as _checksum  # noqa: F401 (kept name)

__all__ = [
    "MAP_FORMAT_VERSION",
    "BadMapFile",
    "MapGrid",
    "SingularMap",
    "compute_sigma_min",
    "map_cache_key",
    "build_singular_map",
]

MAP_FORMAT_VERSION = 2
"""Bumped whenever the map's computation or file layout changes (invalidates caches).
2: the file holds a ``checksum`` of its arrays."""

ProgressCallback = Callable[[float], None]

_DEFAULT_CHUNK = 1 << 16  # poses per block: about 6 MB of G, cheap to hold twice


@dataclass(frozen=True)
class MapGrid:
    """Pose grid: an ``nx`` x ``ny`` lattice over [-R, R]^2 clipped to the disk |(x, y)| <= R.

    ``workspace_radius`` R in [m]. theta takes ``ntheta`` values in [0, pi) [rad], end point
    excluded: reversing the needle's dipole (theta + pi) negates every column of G, so the
    singular values, and hence the map, are pi-periodic in theta.
    """

    workspace_radius: float
    nx: int
    ny: int
    ntheta: int

    def __post_init__(self) -> None:
        if not self.workspace_radius > 0.0:
            raise ValueError("workspace_radius must be positive")
        for name in ("nx", "ny", "ntheta"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1")

    @property
    def theta_values(self) -> NDArray[np.float64]:
        """The ``ntheta`` orientations [rad], evenly spaced over [0, pi)."""
        return np.arange(self.ntheta, dtype=np.float64) * (np.pi / self.ntheta)

    def positions(self) -> NDArray[np.float64]:
        """Lattice points inside the disk, (P, 2) [m]."""
        r = float(self.workspace_radius)
        xs = np.linspace(-r, r, self.nx) if self.nx > 1 else np.zeros(1)
        ys = np.linspace(-r, r, self.ny) if self.ny > 1 else np.zeros(1)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        xy = np.stack([gx.ravel(), gy.ravel()], axis=-1)
        # A small relative slack keeps lattice points that sit exactly on the rim.
        inside = np.einsum("ni,ni->n", xy, xy) <= r * r * (1.0 + 1e-12)
        return xy[inside]

    def poses(self) -> NDArray[np.float64]:
        """All grid poses (N, 3) = (x [m], y [m], theta [rad]), theta varying fastest."""
        xy = self.positions()
        th = self.theta_values
        out = np.empty((xy.shape[0], th.shape[0], 3), dtype=np.float64)
        out[:, :, :2] = xy[:, None, :]
        out[:, :, 2] = th[None, :]
        return out.reshape(-1, 3)

    @property
    def size(self) -> int:
        """Number of grid poses N."""
        return int(self.positions().shape[0] * self.ntheta)


def compute_sigma_min(
    coils: CoilArray,
    poses: ArrayLike,
    needle_moment: float,
    c_t: float,
    c_r: float,
    chunk: int = _DEFAULT_CHUNK,
    progress: ProgressCallback | None = None,
    field: CoilField | None = None,
) -> NDArray[np.float64]:
    """Smallest singular value of the velocity map at each pose (..., 3) -> (...).

    V maps currents [A] to (xdot [m/s], ydot [m/s], thetadot [rad/s]); with the default rig
    its smallest direction is translational, so sigma_min is in effect [m/s / A].
    sigma_min^2 is the smallest eigenvalue of M = V V^T.
    ``progress``, if given, receives the fraction of poses done after each block. ``field`` is
    the coils' model (default: the point dipoles of ``coils``).
    """
    if c_t <= 0.0 or c_r <= 0.0:
        raise ValueError("viscous coefficients must be positive")
    if chunk < 1:
        raise ValueError("chunk must be positive")
    p = np.asarray(poses, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError("poses must have shape (..., 3)")
    lead = p.shape[:-1]
    flat = p.reshape(-1, 3)
    n = flat.shape[0]
    out = np.empty(n, dtype=np.float64)
    inv = np.array([1.0 / c_t, 1.0 / c_t, 1.0 / c_r])[:, None]
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)
        if field is None:
            v = compute_actuation_matrix(coils, flat[start:stop], needle_moment)
        else:
            v = field.actuation_matrix(flat[start:stop], needle_moment)
        v *= inv
        # SVD of V itself rather than eigvalsh of V V^T: the theta row is ~1e4 larger than
        # the x, y rows per ampere, and forming M squares that spread, costing digits exactly
        # where sigma_min is small.
        out[start:stop] = np.linalg.svd(v, compute_uv=False)[:, -1]
        if progress is not None:
            progress(stop / n)
    if n == 0 and progress is not None:
        progress(1.0)
    return out.reshape(lead)


def _float_repr(value: float) -> str:
    # repr of a Python float round-trips exactly, so equal keys mean bit-equal inputs.
    return repr(float(value))


def map_cache_key(
    coils: CoilArray,
    needle_moment: float,
    c_t: float,
    c_r: float,
    grid: MapGrid,
    threshold: float,
    field_token: Mapping[str, str] | None = None,
) -> str:
    """SHA-256 hex digest of a canonical JSON of every input to :func:`build_singular_map`;
    ``field_token`` is the coil model's ``cache_token()`` (the point dipole's is empty)."""
    payload = {
        "format": MAP_FORMAT_VERSION,
        "coil_positions": [[_float_repr(v) for v in row] for row in coils.positions],
        "coil_moments_per_amp": [[_float_repr(v) for v in row] for row in coils.moments_per_amp],
        "needle_moment": _float_repr(needle_moment),
        "c_t": _float_repr(c_t),
        "c_r": _float_repr(c_r),
        "workspace_radius": _float_repr(grid.workspace_radius),
        "nx": int(grid.nx),
        "ny": int(grid.ny),
        "ntheta": int(grid.ntheta),
        "threshold": _float_repr(threshold),
    }
    if field_token:
        payload.update(field_token)
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass
class SingularMap:
    """Near-singular poses of the needle.

    ``points`` (N, 3) = (x [m], y [m], theta [rad] in [0, pi)) with sigma_min < ``threshold``;
    ``sigma`` (N,) their sigma_min (velocity-map units, see :func:`compute_sigma_min`).
    ``grid_sigma_min`` / ``grid_sigma_max`` are the extremes over the whole grid and
    ``grid_size`` its pose count. ``parameters`` records the physical inputs; ``key`` is the
    cache key (empty if unknown).
    """

    points: NDArray[np.float64]
    sigma: NDArray[np.float64]
    threshold: float
    grid: MapGrid
    grid_sigma_min: float
    grid_sigma_max: float
    grid_size: int
    parameters: dict[str, Any] = field(default_factory=dict)
    key: str = ""

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays an .npz of the map holds (without its checksum)."""
        return {
            "points": np.asarray(self.points, dtype=np.float64),
            "sigma": np.asarray(self.sigma, dtype=np.float64),
            "threshold": np.array(self.threshold, dtype=np.float64),
            "workspace_radius": np.array(self.grid.workspace_radius, dtype=np.float64),
            "nx": np.array(self.grid.nx, dtype=np.int64),
            "ny": np.array(self.grid.ny, dtype=np.int64),
            "ntheta": np.array(self.grid.ntheta, dtype=np.int64),
            "grid_sigma_min": np.array(self.grid_sigma_min, dtype=np.float64),
            "grid_sigma_max": np.array(self.grid_sigma_max, dtype=np.float64),
            "grid_size": np.array(self.grid_size, dtype=np.int64),
            "parameters": np.array(json.dumps(self.parameters, sort_keys=True)),
            "key": np.array(self.key),
            "format_version": np.array(MAP_FORMAT_VERSION, dtype=np.int64),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write an .npz atomically (a temp file of this writer's own in the same directory,
        then os.replace), with a SHA-256 ``checksum`` of the arrays."""
        return write_npz(path, self.arrays())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SingularMap:
        """Read a map written by :meth:`save`; :class:`BadMapFile` (a ValueError) says why a
        file is not one."""
        return load_entry(path, cls._from_arrays)

    @classmethod
    def _from_arrays(cls, a: dict[str, np.ndarray]) -> SingularMap:
        check_layout(a, _LAYOUT)
        if int(a["format_version"]) != MAP_FORMAT_VERSION:
            raise BadMapFile(f"has format {int(a['format_version'])}, not {MAP_FORMAT_VERSION}")
        verify_checksum(a)
        points, sigma = a["points"], a["sigma"]
        if points.shape[1:] != (3,) or sigma.shape != points.shape[:1]:
            raise BadMapFile(f"points {points.shape} and sigma {sigma.shape} do not match")
        grid = MapGrid(
            workspace_radius=float(a["workspace_radius"]),
            nx=int(a["nx"]),
            ny=int(a["ny"]),
            ntheta=int(a["ntheta"]),
        )
        return cls(
            points=np.array(points, dtype=np.float64),
            sigma=np.array(sigma, dtype=np.float64),
            threshold=float(a["threshold"]),
            grid=grid,
            grid_sigma_min=float(a["grid_sigma_min"]),
            grid_sigma_max=float(a["grid_sigma_max"]),
            grid_size=int(a["grid_size"]),
            parameters=json.loads(str(a["parameters"])),
            key=str(a["key"]),
        )


# name -> (dtype kind, ndim) of every array of a map file
_LAYOUT = {
    "points": ("f", 2),
    "sigma": ("f", 1),
    "threshold": ("f", 0),
    "workspace_radius": ("f", 0),
    "nx": ("i", 0),
    "ny": ("i", 0),
    "ntheta": ("i", 0),
    "grid_sigma_min": ("f", 0),
    "grid_sigma_max": ("f", 0),
    "grid_size": ("i", 0),
    "parameters": ("U", 0),
    "key": ("U", 0),
    "format_version": ("i", 0),
    "checksum": ("U", 0),
}


def _cache_path(cache_dir: str | os.PathLike[str], key: str) -> Path:
    return Path(cache_dir) / f"singular_map-{key[:16]}.npz"


def build_singular_map(
    coils: CoilArray,
    needle_moment: float,
    c_t: float,
    c_r: float,
    grid: MapGrid,
    threshold: float,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: ProgressCallback | None = None,
    warn: Callable[[str], None] | None = None,
    field: CoilField | None = None,
) -> SingularMap:
    """Grid poses whose sigma_min is below ``threshold`` (velocity-map units).

    ``needle_moment`` [A m^2], ``c_t`` [N s / m], ``c_r`` [N m s]. With ``cache_dir`` the map
    is read from ``singular_map-<key[:16]>.npz`` there when its full key matches, otherwise
    computed and written; ``warn`` receives one line when a bad entry is rebuilt or the entry
    cannot be written (module docstring). ``field`` is the coils' model (default: their point
    dipoles); the map is that of what this model says.
    """
    token = field.cache_token() if field is not None else {}
    key = map_cache_key(coils, needle_moment, c_t, c_r, grid, threshold, token)

    def compute() -> SingularMap:
        poses = grid.poses()
        sigma = compute_sigma_min(
            coils, poses, needle_moment, c_t, c_r, progress=progress, field=field
        )
        below = sigma < threshold
        parameters = {
            "coil_positions": coils.positions.tolist(),
            "coil_moments_per_amp": coils.moments_per_amp.tolist(),
            "needle_moment": float(needle_moment),
            "c_t": float(c_t),
            "c_r": float(c_r),
            **token,
        }
        return SingularMap(
            points=poses[below],
            sigma=sigma[below],
            threshold=float(threshold),
            grid=grid,
            grid_sigma_min=float(sigma.min()) if sigma.size else float("nan"),
            grid_sigma_max=float(sigma.max()) if sigma.size else float("nan"),
            grid_size=int(sigma.size),
            parameters=parameters,
            key=key,
        )

    cache_file = _cache_path(cache_dir, key) if cache_dir is not None else None
    smap, from_cache = cached(cache_file, key, SingularMap.load, compute, warn)
    if from_cache and progress is not None:
        progress(1.0)
    return smap
