"""Point-dipole magnetics of a coil array acting on a planar needle magnet.

Each coil is modelled as a point dipole whose moment scales linearly with its current, so the
field, its gradient and the needle's actuation matrix are all linear in the coil currents and
are returned "per ampere" of each coil. The point-dipole model overstates the central field of
a real finite winding (roughly 30 % for the default rig); it is a model for the method, not a
calibration.

Conventions: positions in [m], moments in [A m^2], fields in [T], gradients in [T/m]. Needle
poses are planar, ``(x [m], y [m], theta [rad])``, with the needle in the plane z = 0 and its
moment ``m_n (cos theta, sin theta, 0)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.constants
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MU0",
    "CoilArray",
    "CoilField",
    "DipoleField",
    "coil_moment_from_winding",
    "needle_moment_from_magnet",
    "compute_field",
    "compute_field_gradient",
    "compute_actuation_matrix",
    "compute_actuation_matrix_at",
    "compute_velocity_map",
]

MU0: float = scipy.constants.mu_0
"""Vacuum permeability [T m / A] (CODATA; the one definition used throughout)."""

_K = MU0 / (4.0 * np.pi)  # dipole prefactor mu0 / (4 pi) [T m / A]

# Poses per block in the actuation kernel: large enough to amortise numpy call overhead,
# small enough that the (block, k) temporaries stay in cache-friendly megabytes.
_ACTUATION_CHUNK = 1 << 15


def _readonly(array: ArrayLike, shape_tail: tuple[int, ...], name: str) -> NDArray[np.float64]:
    out = np.array(array, dtype=np.float64, copy=True)
    if out.ndim != 1 + len(shape_tail) or out.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (k, {', '.join(map(str, shape_tail))})")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be finite")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class CoilArray:
    """Coils modelled as point dipoles.

    Both arrays are stored as read-only float64 copies.

    Attributes:
        positions (numpy.ndarray): The coil centres [m], shape (k, 3).
        moments_per_amp (numpy.ndarray): Each coil's dipole moment per ampere [A m^2 / A],
            shape (k, 3): a positive current gives a moment along that row.

    Raises:
        ValueError: The arrays are not (k, 3) of one k >= 1.
    """

    positions: NDArray[np.float64]
    moments_per_amp: NDArray[np.float64]

    def __post_init__(self) -> None:
        positions = _readonly(self.positions, (3,), "positions")
        moments = _readonly(self.moments_per_amp, (3,), "moments_per_amp")
        if positions.shape[0] != moments.shape[0]:
            raise ValueError("positions and moments_per_amp must have the same number of coils")
        if positions.shape[0] == 0:
            raise ValueError("a coil array needs at least one coil")
        # Frozen dataclass: bypass __setattr__ once to store the validated copies.
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "moments_per_amp", moments)

    @property
    def count(self) -> int:
        """Number of coils k."""
        return int(self.positions.shape[0])

    @classmethod
    def planar_ring(
        cls,
        count: int = 4,
        radius: float = 0.08,
        moment_per_amp: float = 4.26,
        angles_deg: Sequence[float] | None = None,
        z: float = 0.0,
    ) -> CoilArray:
        """Coils on a circle about the z axis, each pointing at the workspace centre.

        Coil ``c``'s axis is the unit vector from its centre toward the origin; a positive
        current gives a moment of ``moment_per_amp`` along that axis, so at the centre the
        field of a positive current points away from the coil.

        Args:
            count: The number of coils, evenly spaced from 0 deg when ``angles_deg`` is not
                given; default 4 (0, 90, 180, 270 deg).
            radius: The circle's radius [m]; default 0.08.
            moment_per_amp: Each coil's moment per ampere [A m^2 / A]; default 4.26.
            angles_deg: Each coil's angle about z [deg]; default None: evenly spaced.
            z: The circle's height [m]; default 0.0.

        Returns:
            The coil array.

        Raises:
            ValueError: ``count`` < 1, or a coil at the workspace centre (no axis toward it).
        """
        if angles_deg is None:
            if count < 1:
                raise ValueError("count must be positive")
            angles = np.arange(count) * (2.0 * np.pi / count)
        else:
            angles = np.deg2rad(np.asarray(angles_deg, dtype=np.float64).reshape(-1))
        centres = np.stack(
            [radius * np.cos(angles), radius * np.sin(angles), np.full(angles.shape, float(z))],
            axis=-1,
        )
        # cos(90 deg) is 6e-17, not 0: snap such round-off so a cardinal layout is exactly
        # mirror-symmetric (its singular lines are then exactly singular). "+ 0.0" drops -0.0.
        centres[np.abs(centres) < 1e-15 * max(abs(radius), abs(z))] = 0.0
        centres += 0.0
        norms = np.linalg.norm(centres, axis=-1, keepdims=True)
        if np.any(norms == 0.0):
            raise ValueError("a coil at the workspace centre has no axis toward it")
        axes = -centres / norms + 0.0
        return cls(positions=centres, moments_per_amp=moment_per_amp * axes)


def coil_moment_from_winding(turns: float, mean_radius: float) -> float:
    """Dipole moment per ampere of a flat air-core winding, N pi r^2 [A m^2 / A].

    ``mean_radius`` in [m].
    """
    return float(turns * np.pi * mean_radius**2)


def needle_moment_from_magnet(length: float, radius: float, remanence: float) -> float:
    """Moment of a uniformly magnetised cylinder, Br / mu0 * volume [A m^2].

    ``length`` and ``radius`` in [m], ``remanence`` Br in [T].
    """
    return float(remanence / MU0 * np.pi * radius**2 * length)


def _offsets(coils: CoilArray, points: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Unit offsets e (..., k, 3), distances |d| (..., k) [m] and m . e (..., k)."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError("points must have shape (..., 3)")
    d = p[..., None, :] - coils.positions  # d = r - r_coil: its sign sets the force direction
    dist = np.linalg.norm(d, axis=-1)
    e = d / dist[..., None]
    m_dot_e = np.einsum("...ki,ki->...k", e, coils.moments_per_amp)
    return e, dist, m_dot_e


def compute_field(coils: CoilArray, points: ArrayLike) -> NDArray[np.float64]:
    """Field of every coil per ampere at ``points`` (..., 3) [m] -> (..., k, 3) [T / A]."""
    e, dist, m_dot_e = _offsets(coils, points)
    scale = _K / dist**3
    return scale[..., None] * (3.0 * m_dot_e[..., None] * e - coils.moments_per_amp)


def compute_field_gradient(coils: CoilArray, points: ArrayLike) -> NDArray[np.float64]:
    """Field gradient per ampere, (..., k, 3, 3) with [..., c, i, j] = dB_i/dr_j [T / (m A)].

    Exact for the point dipole: symmetric and traceless away from the coil centres.
    """
    e, dist, m_dot_e = _offsets(coils, points)
    m = coils.moments_per_amp
    scale = 3.0 * _K / dist**4
    me = m_dot_e[..., None, None]
    grad = (
        m[:, :, None] * e[..., None, :]  # m_i e_j
        + e[..., :, None] * m[:, None, :]  # e_i m_j
        + me * np.eye(3)  # (m . e) delta_ij
        - 5.0 * me * e[..., :, None] * e[..., None, :]  # -5 (m . e) e_i e_j
    )
    return scale[..., None, None] * grad


def _actuation_block(
    positions: NDArray[np.float64],
    moments: NDArray[np.float64],
    poses: NDArray[np.float64],
    needle_moment: float,
) -> NDArray[np.float64]:
    """G for a block of planar poses (n, 3) -> (n, 3, k), without forming 3x3 gradients.

    Contracting the gradient with the needle moment n by hand gives
    F_i = 3 K / |d|^4 [m_i (e.n) + (m.n) e_i + (m.e) n_i - 5 (m.e)(e.n) e_i]
    and tau_z = n_x B_y - n_y B_x; only (n, k) temporaries are needed.
    """
    x = poses[:, 0:1]
    y = poses[:, 1:2]
    theta = poses[:, 2:3]
    nx = needle_moment * np.cos(theta)  # (n, 1); the needle lies in z = 0, so n_z = 0
    ny = needle_moment * np.sin(theta)

    dx = x - positions[:, 0]  # (n, k)
    dy = y - positions[:, 1]
    dz = -positions[:, 2]  # (k,): the needle plane is z = 0
    inv_r2 = 1.0 / (dx * dx + dy * dy + dz * dz)
    inv_r = np.sqrt(inv_r2)
    ex = dx * inv_r
    ey = dy * inv_r
    ez = dz * inv_r

    mx, my, mz = moments[:, 0], moments[:, 1], moments[:, 2]
    m_e = mx * ex + my * ey + mz * ez
    e_n = ex * nx + ey * ny
    m_n = mx * nx + my * ny

    force_scale = (3.0 * _K) * inv_r2 * inv_r2
    five_me_en = 5.0 * m_e * e_n
    out = np.empty((poses.shape[0], 3, positions.shape[0]), dtype=np.float64)
    out[:, 0, :] = force_scale * (mx * e_n + m_n * ex + m_e * nx - five_me_en * ex)
    out[:, 1, :] = force_scale * (my * e_n + m_n * ey + m_e * ny - five_me_en * ey)

    field_scale = _K * inv_r2 * inv_r
    bx = field_scale * (3.0 * m_e * ex - mx)
    by = field_scale * (3.0 * m_e * ey - my)
    out[:, 2, :] = nx * by - ny * bx
    return out


def compute_actuation_matrix(
    coils: CoilArray, poses: ArrayLike, needle_moment: float
) -> NDArray[np.float64]:
    """Actuation matrix G (..., 3, k) of planar needle ``poses`` (..., 3) = (x, y, theta).

    Rows are F_x [N / A], F_y [N / A] and tau_z [N m / A] on a needle of moment
    ``needle_moment`` [A m^2] at z = 0; column c is coil c at one ampere. Force is
    (m_n . grad) B, torque m_n x B. Evaluated in fixed-size blocks to bound memory.
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError("poses must have shape (..., 3)")
    lead = p.shape[:-1]
    flat = p.reshape(-1, 3)
    k = coils.count
    out = np.empty((flat.shape[0], 3, k), dtype=np.float64)
    for start in range(0, flat.shape[0], _ACTUATION_CHUNK):
        stop = start + _ACTUATION_CHUNK
        out[start:stop] = _actuation_block(
            coils.positions, coils.moments_per_amp, flat[start:stop], float(needle_moment)
        )
    return out.reshape(*lead, 3, k)


def compute_velocity_map(G: ArrayLike, c_t: float, c_r: float) -> NDArray[np.float64]:
    """Velocity map diag(1/c_t, 1/c_t, 1/c_r) G (..., 3, k).

    ``c_t`` [N s / m] and ``c_r`` [N m s] are the viscous coefficients; the result maps coil
    currents [A] to (xdot [m/s], ydot [m/s], thetadot [rad/s]).
    """
    g = np.asarray(G, dtype=np.float64)
    if g.shape[-2:-1] != (3,):
        raise ValueError("G must have shape (..., 3, k)")
    if c_t <= 0.0 or c_r <= 0.0:
        raise ValueError("viscous coefficients must be positive")
    inv = np.array([1.0 / c_t, 1.0 / c_t, 1.0 / c_r])
    return g * inv[:, None]


def compute_actuation_matrix_at(
    coils: CoilArray, pose: NDArray[np.float64], needle_moment: float
) -> NDArray[np.float64]:
    """G (3, k) at one pose (3,), the control loop's path.

    Same formulas as the vectorised ``_actuation_block``, on Python floats: for one pose and four
    coils that is ~6 us against ~36 us for numpy's per-call overhead (measured), and the
    simulation evaluates it at every physics step.
    """
    x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
    nx, ny = needle_moment * math.cos(theta), needle_moment * math.sin(theta)
    out = np.empty((3, coils.count))
    for c, ((px, py, pz), (mx, my, mz)) in enumerate(_coil_lists(coils)):
        dx, dy, dz = x - px, y - py, -pz
        inv_r = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        inv_r2 = inv_r * inv_r
        ex, ey, ez = dx * inv_r, dy * inv_r, dz * inv_r
        m_e = mx * ex + my * ey + mz * ez
        e_n = ex * nx + ey * ny
        m_n = mx * nx + my * ny
        force_scale = 3.0 * _K * inv_r2 * inv_r2
        five_me_en = 5.0 * m_e * e_n
        out[0, c] = force_scale * (mx * e_n + m_n * ex + m_e * nx - five_me_en * ex)
        out[1, c] = force_scale * (my * e_n + m_n * ey + m_e * ny - five_me_en * ey)
        field_scale = _K * inv_r2 * inv_r
        out[2, c] = field_scale * (nx * (3.0 * m_e * ey - my) - ny * (3.0 * m_e * ex - mx))
    return out


def _coil_lists(coils: CoilArray) -> tuple:
    """Coil positions and moments as tuples of floats, cached on the (immutable) coil array."""
    cached = coils.__dict__.get("_float_lists")
    if cached is None:
        cached = tuple(
            zip(
                map(tuple, coils.positions.tolist()),
                map(tuple, coils.moments_per_amp.tolist()),
                strict=True,
            )
        )
        object.__setattr__(coils, "_float_lists", cached)
    return cached


class CoilField(Protocol):
    """What a coil model gives the needle: its actuation matrix G per ampere of each coil.

    ``name`` is the scenario's value (``system.coil_model``); ``cache_token`` is what a
    singular map of this model adds to its cache key (nothing for the point dipole, so the
    dipole's keys are those of before the solenoid model).
    """

    name: str

    def actuation_matrix(self, poses: ArrayLike, needle_moment: float) -> NDArray[np.float64]:
        """G (..., 3, k) of planar poses (..., 3)."""
        ...

    def actuation_matrix_at(
        self, pose: NDArray[np.float64], needle_moment: float
    ) -> NDArray[np.float64]:
        """G (3, k) at one pose (3,), the control loop's path."""
        ...

    def cache_token(self) -> dict[str, str]: ...


@dataclass(frozen=True)
class DipoleField:
    """The coils as point dipoles (this module's formulas), as a :class:`CoilField`."""

    coils: CoilArray
    name = "dipole"

    def actuation_matrix(self, poses: ArrayLike, needle_moment: float) -> NDArray[np.float64]:
        return compute_actuation_matrix(self.coils, poses, needle_moment)

    def actuation_matrix_at(
        self, pose: NDArray[np.float64], needle_moment: float
    ) -> NDArray[np.float64]:
        return compute_actuation_matrix_at(self.coils, pose, needle_moment)

    def cache_token(self) -> dict[str, str]:
        return {}
