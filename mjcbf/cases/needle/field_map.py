"""The solenoid coils' field sampled once over the workspace and interpolated every step.

The needle lies in the plane z = 0 with an in-plane moment, so what acts on it depends on
(x, y) only: B_x, B_y and the in-plane gradient dB_x/dx, dB_x/dy (= dB_y/dx), dB_y/dy of each
coil per ampere (:data:`~mjcbf.cases.needle.solenoid.FIELD_NAMES`); theta enters through the
needle's moment. These 5 k fields are computed with magpylib on a square lattice over
[-E, E]^2, E = :data:`MAP_MARGIN` times the workspace radius, and interpolated by the
tensor-product cubic spline through the nodes (not-a-knot ends), stored as one bicubic
polynomial per cell: an evaluation is two small matrix products. A point outside the lattice
(a plant that left the map) is computed directly with magpylib (about a millisecond).

Maps are cached on disk like the singular map (:mod:`mjcbf.cases.needle.npz_cache`): under a
key that hashes every input, written atomically, and a bad entry is rebuilt with one warning.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjcbf.cases.needle.magnetics import CoilArray
from mjcbf.cases.needle.npz_cache import (
    BadMapFile,
    cached,
    check_layout,
    load_entry,
    verify_checksum,
    write_npz,
)
from mjcbf.cases.needle.solenoid import FIELD_NAMES, Winding, compute_solenoid_fields

__all__ = [
    "FIELD_MAP_FORMAT_VERSION",
    "MAP_MARGIN",
    "FieldGrid",
    "FieldMap",
    "build_field_map",
    "field_map_key",
    "winding_clearance",
]

FIELD_MAP_FORMAT_VERSION = 1
"""Bumped whenever the map's computation or file layout changes (invalidates caches)."""

#: The lattice covers [-E, E]^2 with E = MAP_MARGIN * workspace radius: the disk and a margin
#: for a plant that overshoots it.
MAP_MARGIN = 1.25
MAX_NODES = 1001  # lattice nodes per axis (about 1 GB of coefficients for four coils)
_CHUNK = 4096  # poses per block of the batched evaluation (~10 MB of gathered coefficients)
_N_FIELDS = len(FIELD_NAMES)

# Hermite basis: [p(0), p(1), p'(0), p'(1)] -> monomial coefficients of p(u), u in [0, 1].
_HERMITE = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [-3.0, 3.0, -2.0, -1.0], [2.0, -2.0, 1.0, 1.0]]
)


@dataclass(frozen=True)
class FieldGrid:
    """``nodes`` x ``nodes`` lattice over [-half_width, half_width]^2 [m] at z = 0."""

    half_width: float
    nodes: int

    def __post_init__(self) -> None:
        if not self.half_width > 0.0:
            raise ValueError("half_width must be positive")
        if not 4 <= int(self.nodes) <= MAX_NODES:
            raise ValueError(f"nodes must be in [4, {MAX_NODES}]")

    @classmethod
    def for_workspace(cls, workspace_radius: float, max_spacing: float) -> FieldGrid:
        """The lattice over the workspace disk and its margin, nodes at most ``max_spacing``
        [m] apart (:class:`ValueError` if that needs more than :data:`MAX_NODES` a side)."""
        half = MAP_MARGIN * workspace_radius
        nodes = max(4, math.ceil(2.0 * half / max_spacing - 1e-9) + 1)
        return cls(half, nodes)

    @property
    def spacing(self) -> float:
        """Node spacing [m]."""
        return 2.0 * self.half_width / (self.nodes - 1)

    def axis(self) -> NDArray[np.float64]:
        """Node coordinates along x (and y) [m]."""
        return np.linspace(-self.half_width, self.half_width, self.nodes)

    def node_points(self) -> NDArray[np.float64]:
        """All nodes (nodes^2, 2) [m], y varying fastest."""
        a = self.axis()
        gx, gy = np.meshgrid(a, a, indexing="ij")
        return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def winding_clearance(coils: CoilArray, winding: Winding, grid: FieldGrid) -> float:
    """Smallest distance [m] from the lattice's square to any coil's winding (0 if they meet).

    Sampled on a lattice 4x finer than the map's, so exact to a small fraction of a spacing.
    """
    a = np.linspace(-grid.half_width, grid.half_width, 4 * (grid.nodes - 1) + 1)
    gx, gy = np.meshgrid(a, a, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=-1)
    best = math.inf
    for centre, moment in zip(coils.positions, coils.moments_per_amp, strict=True):
        axis = moment / np.linalg.norm(moment)
        d = pts - centre
        along = d @ axis
        radial = np.linalg.norm(d - along[:, None] * axis, axis=1)
        # Distance in the (axial, radial) half-plane to the rectangle of the cross-section.
        da = np.maximum(np.abs(along) - 0.5 * winding.length, 0.0)
        dr = np.maximum(
            np.maximum(winding.inner_radius - radial, radial - winding.outer_radius), 0.0
        )
        best = min(best, float(np.hypot(da, dr).min()))
    return best


def _float_repr(value: float) -> str:
    return repr(float(value))  # round-trips exactly: equal keys mean bit-equal inputs


def field_map_key(coils: CoilArray, winding: Winding, grid: FieldGrid) -> str:
    """SHA-256 hex digest of a canonical JSON of every input of :func:`build_field_map`."""
    payload = {
        "format": FIELD_MAP_FORMAT_VERSION,
        "coil_positions": [[_float_repr(v) for v in row] for row in coils.positions],
        "coil_axes": [
            [_float_repr(v) for v in row / np.linalg.norm(row)] for row in coils.moments_per_amp
        ],
        "winding": {
            k: (_float_repr(v) if isinstance(v, float) else v) for k, v in winding.as_dict().items()
        },
        "half_width": _float_repr(grid.half_width),
        "nodes": int(grid.nodes),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _cell_coefficients(axis: NDArray[np.float64], values: NDArray[np.float64]) -> np.ndarray:
    """Bicubic coefficients (n-1, n-1, 4, 4 F) of the not-a-knot tensor spline through
    ``values`` (n, n, F): cell (i, j), [a, b * F + f] multiplies u^a v^b of field f."""
    from scipy.interpolate import CubicSpline

    h = float(axis[1] - axis[0])
    fx = CubicSpline(axis, values, axis=0)(axis, 1) * h  # derivatives in cell units
    fy = CubicSpline(axis, values, axis=1)(axis, 1) * h
    fxy = CubicSpline(axis, fx, axis=1)(axis, 1) * h
    n, f = values.shape[0], values.shape[2]
    corner = np.empty((n - 1, n - 1, 4, 4, f))
    # F[p, q]: p over (value at u=0, u=1, d/du at 0, 1), q likewise in v.
    for p, (du, src_u) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        for q, (dv, src_v) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            src = (values, fy, fx, fxy)[src_u * 2 + src_v]
            corner[:, :, p, q] = src[du : n - 1 + du, dv : n - 1 + dv]
    coef = np.einsum("ap,ijpqf,bq->ijabf", _HERMITE, corner, _HERMITE, optimize=True)
    return np.ascontiguousarray(coef.reshape(n - 1, n - 1, 4, 4 * f))


class FieldMap:
    """The coils' in-plane fields per ampere on a lattice, interpolated (module docstring).

    ``values`` (nodes, nodes, 5, k): the samples at the nodes of ``grid``, in the order of
    :data:`FIELD_NAMES`. The fast single-pose path reuses buffers of its own: one map serves
    one thread at a time.
    """

    name = "solenoid"

    def __init__(
        self,
        grid: FieldGrid,
        values: NDArray[np.float64],
        coils: CoilArray,
        winding: Winding,
        key: str = "",
    ) -> None:
        values = np.array(values, dtype=np.float64)
        k = coils.count
        if values.shape != (grid.nodes, grid.nodes, _N_FIELDS, k):
            raise ValueError(
                f"values have shape {values.shape}, not {(grid.nodes, grid.nodes, _N_FIELDS, k)}"
            )
        values.setflags(write=False)
        self.grid, self.values, self.coils, self.winding = grid, values, coils, winding
        self.key = key or field_map_key(coils, winding, grid)
        self.count = k
        axis = grid.axis()
        self._coef = _cell_coefficients(axis, values.reshape(grid.nodes, grid.nodes, -1))
        self._lo = -grid.half_width
        self._inv_h = 1.0 / grid.spacing
        self._last_cell = grid.nodes - 2
        self._pu = np.ones(4)
        self._pv = np.ones(4)
        self._tmp = np.empty(4 * _N_FIELDS * k)
        self._out = np.empty(_N_FIELDS * k)
        self._A = np.zeros((3, _N_FIELDS))
        #: evaluations that fell outside the lattice (computed directly with magpylib)
        self.outside_evaluations = 0

    @property
    def nbytes(self) -> int:
        """Memory of the samples and the cell coefficients [bytes]."""
        return int(self.values.nbytes + self._coef.nbytes)

    # --- evaluation ------------------------------------------------------------------------
    def fields_at(self, x: float, y: float) -> NDArray[np.float64]:
        """The fields (5, k) at one point [m], a view of a buffer that the next call reuses."""
        gx = (x - self._lo) * self._inv_h
        gy = (y - self._lo) * self._inv_h
        last = self._last_cell
        if not (0.0 <= gx <= last + 1 and 0.0 <= gy <= last + 1):
            self.outside_evaluations += 1
            direct = compute_solenoid_fields(self.coils, self.winding, [[x, y]])[0]
            self._out[:] = direct.ravel()
            return self._out.reshape(_N_FIELDS, self.count)
        i = min(int(gx), last)
        j = min(int(gy), last)
        u, v = gx - i, gy - j
        pu, pv = self._pu, self._pv
        pu[1], pu[2], pu[3] = u, u * u, u * u * u
        pv[1], pv[2], pv[3] = v, v * v, v * v * v
        np.dot(pu, self._coef[i, j], out=self._tmp)
        np.dot(pv, self._tmp.reshape(4, -1), out=self._out)
        return self._out.reshape(_N_FIELDS, self.count)

    def fields(self, xy: ArrayLike) -> NDArray[np.float64]:
        """The fields at points ``xy`` (..., 2) [m] -> (..., 5, k), evaluated in blocks."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError("xy must have shape (..., 2)")
        flat = p.reshape(-1, 2)
        k, last = self.count, self._last_cell
        out = np.empty((flat.shape[0], _N_FIELDS * k))
        g = (flat - self._lo) * self._inv_h
        inside = np.all((g >= 0.0) & (g <= last + 1), axis=1)
        for start in range(0, flat.shape[0], _CHUNK):
            gb = g[start : start + _CHUNK]
            ij = np.minimum(np.floor(gb), last).astype(np.intp)
            np.maximum(ij, 0, out=ij)
            uv = gb - ij
            powers = uv[:, :, None] ** np.arange(4)  # (m, 2, 4)
            c = self._coef[ij[:, 0], ij[:, 1]]  # (m, 4, 4F)
            t = np.einsum("ma,mab->mb", powers[:, 0], c).reshape(len(gb), 4, -1)
            out[start : start + _CHUNK] = np.einsum("mb,mbf->mf", powers[:, 1], t)
        if not inside.all():
            self.outside_evaluations += int((~inside).sum())
            direct = compute_solenoid_fields(self.coils, self.winding, flat[~inside])
            out[~inside] = direct.reshape(-1, _N_FIELDS * k)
        return out.reshape(*p.shape[:-1], _N_FIELDS, k)

    def actuation_matrix_at(self, pose: NDArray[np.float64], needle_moment: float) -> np.ndarray:
        """G (3, k) at one pose (x [m], y [m], theta [rad]): rows F_x [N/A], F_y [N/A],
        tau_z [N m/A] on a needle of moment ``needle_moment`` [A m^2]."""
        theta = float(pose[2])
        nx, ny = needle_moment * math.cos(theta), needle_moment * math.sin(theta)
        A = self._A
        # F_x = n . dB/dx, F_y = n . dB/dy, tau_z = n_x B_y - n_y B_x
        A[0, 2], A[0, 3] = nx, ny
        A[1, 3], A[1, 4] = nx, ny
        A[2, 0], A[2, 1] = -ny, nx
        return A @ self.fields_at(float(pose[0]), float(pose[1]))

    def actuation_matrix(self, poses: ArrayLike, needle_moment: float) -> NDArray[np.float64]:
        """G (..., 3, k) of poses (..., 3), as :meth:`actuation_matrix_at` for each."""
        p = np.asarray(poses, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError("poses must have shape (..., 3)")
        f = self.fields(p[..., :2])
        nx = needle_moment * np.cos(p[..., 2])[..., None]
        ny = needle_moment * np.sin(p[..., 2])[..., None]
        out = np.empty((*p.shape[:-1], 3, self.count))
        out[..., 0, :] = nx * f[..., 2, :] + ny * f[..., 3, :]
        out[..., 1, :] = nx * f[..., 3, :] + ny * f[..., 4, :]
        out[..., 2, :] = nx * f[..., 1, :] - ny * f[..., 0, :]
        return out

    def cache_token(self) -> dict[str, str]:
        """What a singular map of this model adds to its cache key."""
        return {"coil_model": self.name, "field_map": self.key}

    # --- files -----------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays an .npz of the map holds (without its checksum)."""
        return {
            "values": np.asarray(self.values),
            "half_width": np.array(self.grid.half_width, dtype=np.float64),
            "nodes": np.array(self.grid.nodes, dtype=np.int64),
            "coil_positions": np.asarray(self.coils.positions),
            "coil_moments_per_amp": np.asarray(self.coils.moments_per_amp),
            "winding": np.array(json.dumps(self.winding.as_dict(), sort_keys=True)),
            "key": np.array(self.key),
            "format_version": np.array(FIELD_MAP_FORMAT_VERSION, dtype=np.int64),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write an .npz atomically with a SHA-256 ``checksum`` of its arrays."""
        return write_npz(path, self.arrays())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FieldMap:
        """Read a map written by :meth:`save`; :class:`BadMapFile` says why a file is not one."""
        return load_entry(path, cls._from_arrays)

    @classmethod
    def _from_arrays(cls, a: dict[str, np.ndarray]) -> FieldMap:
        check_layout(a, _LAYOUT)
        if int(a["format_version"]) != FIELD_MAP_FORMAT_VERSION:
            raise BadMapFile(
                f"has format {int(a['format_version'])}, not {FIELD_MAP_FORMAT_VERSION}"
            )
        verify_checksum(a)
        try:
            grid = FieldGrid(float(a["half_width"]), int(a["nodes"]))
            coils = CoilArray(a["coil_positions"], a["coil_moments_per_amp"])
            winding = Winding(**json.loads(str(a["winding"])))
            return cls(grid, a["values"], coils, winding, key=str(a["key"]))
        except ValueError as exc:
            raise BadMapFile(f"holds an inconsistent map ({exc})") from None


# name -> (dtype kind, ndim) of every array of a field-map file
_LAYOUT = {
    "values": ("f", 4),
    "half_width": ("f", 0),
    "nodes": ("i", 0),
    "coil_positions": ("f", 2),
    "coil_moments_per_amp": ("f", 2),
    "winding": ("U", 0),
    "key": ("U", 0),
    "format_version": ("i", 0),
    "checksum": ("U", 0),
}


def _cache_path(cache_dir: str | os.PathLike[str], key: str) -> Path:
    return Path(cache_dir) / f"field_map-{key[:16]}.npz"


def build_field_map(
    coils: CoilArray,
    winding: Winding,
    grid: FieldGrid,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[float], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> FieldMap:
    """The field map of ``coils`` wound as ``winding`` over ``grid``.

    With ``cache_dir`` it is read from ``field_map-<key[:16]>.npz`` there when its full key
    matches, otherwise computed (magpylib; ``progress`` receives the fraction done) and
    written; ``warn`` receives one line when a bad entry is rebuilt or the entry cannot be
    written.
    """
    key = field_map_key(coils, winding, grid)

    def compute() -> FieldMap:
        samples = compute_solenoid_fields(coils, winding, grid.node_points(), progress=progress)
        values = samples.reshape(grid.nodes, grid.nodes, _N_FIELDS, coils.count)
        return FieldMap(grid, values, coils, winding, key=key)

    cache_file = _cache_path(cache_dir, key) if cache_dir is not None else None
    return cached(cache_file, key, FieldMap.load, compute, warn)[0]
