"""Coils as finite windings: the field of a solenoid of rectangular cross-section, by magpylib.

A coil is a winding of ``turns`` turns filling the cross-section ``length`` x
[``inner_radius``, ``outer_radius``] about its axis with a uniform current density: its field is
the integral of current loops over that rectangle, taken by Gauss-Legendre quadrature with
``axial_loops`` x ``radial_loops`` circular loops (``magpylib.current.Circle``), each carrying
turns * I times its quadrature weight. Two radial nodes already make the moment exact,
N pi (a^2 + a b + b^2) / 3, and the field converges fast: on the default rig 6 x 3 loops agree
with 64 x 16 to 1.1e-7 relative over the workspace (6 x 2: 3.6e-5). Each coil sits at its row of
the coil array's positions with its axis along its moment, so a positive current gives a moment
along that row as in the point-dipole model; the dipole's moment magnitude is not used (the
winding has its own, :func:`winding_moment_per_amp`).

magpylib has no gradient: :func:`compute_solenoid_fields` takes it by central differences of
the field (step 10 um; against a 4 um step the gradients agree to 2e-8 relative).

Units: [m], [A], fields [T / A], gradients [T / (m A)] (per ampere of each coil).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjcbf.cases.needle.magnetics import CoilArray

__all__ = [
    "FIELD_NAMES",
    "Winding",
    "compute_solenoid_field",
    "compute_solenoid_fields",
    "magpylib_missing",
    "winding_moment_per_amp",
]

#: The in-plane quantities of :func:`compute_solenoid_fields`, in order: B_x, B_y [T / A] and
#: dB_x/dx, dB_x/dy (= dB_y/dx, curl-free), dB_y/dy [T / (m A)] at z = 0.
FIELD_NAMES = ("Bx", "By", "dBx_dx", "dBx_dy", "dBy_dy")

FD_STEP = 1e-5  # [m] central-difference step of the gradient
_CHUNK = 4096  # observer points per magpylib call: bounds memory, paces the progress line


@dataclass(frozen=True)
class Winding:
    """One coil's winding (all coils alike): ``turns``, ``length`` [m] along the axis,
    ``inner_radius`` / ``outer_radius`` [m], and the quadrature's ``axial_loops`` x
    ``radial_loops`` current loops."""

    turns: float = 648.0
    length: float = 0.045
    inner_radius: float = 0.0375
    outer_radius: float = 0.0535
    axial_loops: int = 6
    radial_loops: int = 3

    def __post_init__(self) -> None:
        if not (self.turns > 0 and self.length > 0 and self.inner_radius > 0):
            raise ValueError("turns, length and inner_radius must be positive")
        if not self.outer_radius > self.inner_radius:
            raise ValueError("outer_radius must exceed inner_radius")
        if self.axial_loops < 1 or self.radial_loops < 1:
            raise ValueError("a winding needs at least one loop each way")

    def loops(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Quadrature loops: axial offsets [m] from the coil centre, radii [m], and turns
        (each loop carries turns * I, the turns summing to ``turns``)."""
        za, wa = np.polynomial.legendre.leggauss(self.axial_loops)
        zr, wr = np.polynomial.legendre.leggauss(self.radial_loops)
        mid, half = 0.5 * (self.inner_radius + self.outer_radius), 0.5 * self.length
        spread = 0.5 * (self.outer_radius - self.inner_radius)
        z = np.repeat(half * za, self.radial_loops)
        r = np.tile(mid + spread * zr, self.axial_loops)
        turns = self.turns * 0.25 * np.outer(wa, wr).ravel()  # Gauss weights sum to 2 each
        return z, r, turns

    def as_dict(self) -> dict[str, Any]:
        return {
            "turns": float(self.turns),
            "length": float(self.length),
            "inner_radius": float(self.inner_radius),
            "outer_radius": float(self.outer_radius),
            "axial_loops": int(self.axial_loops),
            "radial_loops": int(self.radial_loops),
        }


def winding_moment_per_amp(winding: Winding) -> float:
    """Dipole moment per ampere of the winding, N pi <r^2> [A m^2 / A]: its far field is that
    of a point dipole of this moment. Uniform current density over [a, b] gives
    <r^2> = (a^2 + a b + b^2) / 3."""
    a, b = winding.inner_radius, winding.outer_radius
    return float(winding.turns * np.pi * (a * a + a * b + b * b) / 3.0)


def magpylib_missing() -> str | None:
    """None if magpylib imports, else why not (the install hint)."""
    try:
        import magpylib  # noqa: F401
    except ImportError:
        return "needs magpylib, which is not installed: pip install 'mjcbf[solenoid]'"
    return None


def _sources(coils: CoilArray, winding: Winding) -> list[Any]:
    """One magpylib Collection of loops per coil, in coil order."""
    import magpylib as magpy
    from scipy.spatial.transform import Rotation

    z, r, turns = winding.loops()
    out = []
    for centre, moment in zip(coils.positions, coils.moments_per_amp, strict=True):
        axis = moment / np.linalg.norm(moment)
        # The rotation that takes a loop's own axis (z) to the coil's axis; its sign convention
        # (right-hand rule) makes a positive current's moment point along the axis.
        rot, _ = Rotation.align_vectors([axis], [[0.0, 0.0, 1.0]])
        loops = [
            magpy.current.Circle(
                current=float(t),
                diameter=2.0 * float(rr),
                position=centre + zz * axis,
                orientation=rot,
            )
            for zz, rr, t in zip(z, r, turns, strict=True)
        ]
        out.append(magpy.Collection(*loops))
    return out


def compute_solenoid_field(
    coils: CoilArray, winding: Winding, points: ArrayLike
) -> NDArray[np.float64]:
    """Field of every coil per ampere at ``points`` (..., 3) [m] -> (..., k, 3) [T / A]."""
    import magpylib as magpy

    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError("points must have shape (..., 3)")
    flat = p.reshape(-1, 3)
    sources = _sources(coils, winding)
    out = np.empty((flat.shape[0], coils.count, 3))
    for start in range(0, flat.shape[0], _CHUNK):
        block = flat[start : start + _CHUNK]
        b = np.asarray(magpy.getB(sources, block)).reshape(coils.count, len(block), 3)
        out[start : start + _CHUNK] = b.transpose(1, 0, 2)
    return out.reshape(*p.shape[:-1], coils.count, 3)


def compute_solenoid_fields(
    coils: CoilArray,
    winding: Winding,
    xy: ArrayLike,
    progress: Callable[[float], None] | None = None,
) -> NDArray[np.float64]:
    """The in-plane field and gradient of every coil per ampere at planar points ``xy``
    (n, 2) [m], z = 0 -> (n, 5, k) in the order of :data:`FIELD_NAMES`.

    The gradient is the central difference of the field over +-:data:`FD_STEP`; dB_x/dy is
    the mean of dB_x/dy and dB_y/dx (equal where the field is current-free). ``progress``
    receives the fraction done after each block of points.
    """
    import magpylib as magpy

    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n, k, h = pts.shape[0], coils.count, FD_STEP
    sources = _sources(coils, winding)
    offsets = np.array([[0, 0], [h, 0], [-h, 0], [0, h], [0, -h]], dtype=np.float64)
    out = np.empty((n, 5, k))
    block_size = max(1, _CHUNK // len(offsets))
    for start in range(0, n, block_size):
        block = pts[start : start + block_size]
        m = len(block)
        obs = np.zeros((len(offsets), m, 3))
        obs[:, :, :2] = block[None, :, :] + offsets[:, None, :]
        b = np.asarray(magpy.getB(sources, obs.reshape(-1, 3))).reshape(k, len(offsets), m, 3)
        b = b.transpose(1, 2, 3, 0)  # (stencil, point, component, coil)
        inv = 0.5 / h
        out[start : start + m, 0] = b[0, :, 0]
        out[start : start + m, 1] = b[0, :, 1]
        out[start : start + m, 2] = (b[1, :, 0] - b[2, :, 0]) * inv
        dbx_dy = (b[3, :, 0] - b[4, :, 0]) * inv
        dby_dx = (b[1, :, 1] - b[2, :, 1]) * inv
        out[start : start + m, 3] = 0.5 * (dbx_dy + dby_dx)
        out[start : start + m, 4] = (b[3, :, 1] - b[4, :, 1]) * inv
        if progress is not None:
            progress(min(start + m, n) / n)
    if n == 0 and progress is not None:
        progress(1.0)
    return out
