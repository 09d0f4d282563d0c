"""Orientations for task rows: rotation vectors, quaternions, roll-pitch-yaw, the SO(3) error.

Conventions (documented in README "Task rows"):

- A task's rotational components ``rx, ry, rz`` are the world-frame rotation vector
  r = axis * angle [rad] of the site's orientation (|r| <= pi), and the task Jacobian's rotational
  rows are MuJoCo's angular-velocity Jacobian ``jacr`` (world frame).
- The orientation error is the rotation vector of R_ref R^T (world frame, geodesic on SO(3)):
  commanding the angular velocity Kp * e turns the site toward R_ref along the shortest rotation.
  It is continuous where the recorded rotation vectors jump (at angle pi).
- With a subset of the three rotational components, the missing entries of both rotation vectors
  are taken as 0 before the error is formed. That is exact for rotation about one fixed axis (a
  planar arm's ``rz``); spatial orientation tasks should use all three.
- Quaternions are (w, x, y, z), MuJoCo's order. Roll-pitch-yaw (r, p, y) means
  R = Rz(y) Ry(p) Rx(r) (rotations about the fixed world x, then y, then z axes; URDF's rpy).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

POSITION_COMPONENTS = {"x": 0, "y": 1, "z": 2}
ROTATION_COMPONENTS = {"rx": 0, "ry": 1, "rz": 2}
TASK_COMPONENTS = (*POSITION_COMPONENTS, *ROTATION_COMPONENTS)


def quat_to_rotvec(quat: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] of a unit quaternion (w, x, y, z); angle in [0, pi]."""
    w, x, y, z = (float(v) for v in quat)
    return np.array(_rotvec_of(w, x, y, z))


def _rotvec_of(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """quat_to_rotvec in plain floats (the control loop's path: no small arrays)."""
    if w < 0.0:  # q and -q are the same rotation: take the one with angle <= pi
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        # angle ~ 2 s: first order, exact to machine precision at this size
        return 2.0 * x, 2.0 * y, 2.0 * z
    angle = 2.0 * math.atan2(s, w)
    k = angle / s
    return k * x, k * y, k * z


def rotvec_to_quat(r: Sequence[float] | np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation vector [rad]."""
    x, y, z = (float(v) for v in r)
    return np.array(_quat_of(x, y, z))


def _quat_of(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """rotvec_to_quat in plain floats."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return 1.0, 0.5 * x, 0.5 * y, 0.5 * z
    k = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), k * x, k * y, k * z


def quat_multiply(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3) or its row-major 9 entries."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).reshape(9))
    return q


def rpy_to_quat(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) [rad]."""
    roll, pitch, yaw = (float(v) for v in rpy)
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    qy = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return quat_multiply(qz, quat_multiply(qy, qx))


def orientation_error(
    r_ref: Sequence[float] | np.ndarray, r: Sequence[float] | np.ndarray
) -> np.ndarray:
    """World-frame rotation vector of R_ref R^T (3,) [rad], from two rotation vectors."""
    return np.array(orientation_error_of(*(float(v) for v in r_ref), *(float(v) for v in r)))


def orientation_error_of(
    rx: float, ry: float, rz: float, x: float, y: float, z: float
) -> tuple[float, float, float]:
    """orientation_error in plain floats: R_ref from (rx, ry, rz), R from (x, y, z).

    The same operations as quat_multiply(q_ref, conj(q)) then quat_to_rotvec, so both give the
    same bits."""
    aw, ax, ay, az = _quat_of(rx, ry, rz)
    bw, bx, by, bz = _quat_of(x, y, z)
    bx, by, bz = -bx, -by, -bz
    return _rotvec_of(
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def split_components(components: Sequence[str]) -> tuple[list[int], list[int], list[int]]:
    """(task indices of position rows, task indices of rotation rows, their 0-5 axis numbers).

    Axis numbers: 0-2 position x, y, z; 3-5 rotation about x, y, z.
    """
    pos = [i for i, c in enumerate(components) if c in POSITION_COMPONENTS]
    rot = [i for i, c in enumerate(components) if c in ROTATION_COMPONENTS]
    axes = [
        POSITION_COMPONENTS[c] if c in POSITION_COMPONENTS else 3 + ROTATION_COMPONENTS[c]
        for c in components
    ]
    return pos, rot, axes
