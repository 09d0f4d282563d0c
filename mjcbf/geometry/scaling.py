"""Affine maps of a box onto the unit cube, the coordinates obstacles are built and queried in."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
