"""The task components a chain moves its task point in: the default of ``MujocoArm``.

The rule reads the world-frame axes of the chosen joints that move the task point (those on the
chain from the world to the point's body) with the model at ``qpos0``:

- the chain is *planar* when every hinge axis is parallel to one direction ``n`` and every
  slide axis is perpendicular to it (or, with slides only, when their axes span a plane, normal
  ``n``): the point then moves in a plane normal to ``n`` at every configuration, because a
  rotation about ``n`` keeps the later axes parallel (hinges) or perpendicular (slides) to it;
- a planar chain gets the two world position components other than the one along which ``n``
  is largest: ``x, y`` for axes along z, ``x, z`` for axes along y, ``y, z`` for axes along x.
  For a plane tilted against the world axes these two still parametrize it (the dropped axis
  is the one the plane's projection would collapse last), so the task Jacobian keeps rank 2;
- slides only, all parallel (a line): the one component along which that line is largest;
- anything else (a spatial chain, or no joint moving the point): ``x, y, z``.

"Parallel" and "perpendicular" allow ``PARALLEL_TOLERANCE`` in the sine or cosine of the angle,
so axes written with rounded quaternions in MJCF still count. Orientation rows (``rx, ry, rz``)
are never chosen by default: name them in ``components``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

PARALLEL_TOLERANCE = 1e-6
"""Largest sine (parallel axes) or cosine (perpendicular axes) of the angle between two joint
axes that still counts as exact [1]."""

_AXES = ("x", "y", "z")
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)


def default_components(
    model: mujoco.MjModel,
    joint_ids: Sequence[int],
    point_body: int,
    data: mujoco.MjData | None = None,
) -> list[str]:
    """The position components the joints move a task point in (the rule of this module).

    Args:
        model: The MuJoCo model.
        joint_ids: The chosen hinge and slide joints (model joint ids).
        point_body: The body the task point is fixed in (model body id).
        data: Scratch data of ``model`` whose kinematics may be overwritten (its ``qpos`` is
            set to ``qpos0``); default None: a new ``MjData``.

    Returns:
        A list of one, two or three of ``"x"``, ``"y"``, ``"z"``, in that order.
    """
    d = mujoco.MjData(model) if data is None else data
    d.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, d)
    chain = set()
    b = int(point_body)
    while b > 0:
        chain.add(b)
        b = int(model.body_parentid[b])
    moving = [j for j in joint_ids if int(model.jnt_bodyid[j]) in chain]
    hinges = [np.array(d.xaxis[j]) for j in moving if int(model.jnt_type[j]) == _HINGE]
    slides = [np.array(d.xaxis[j]) for j in moving if int(model.jnt_type[j]) == _SLIDE]
    hinges = [a / np.linalg.norm(a) for a in hinges]
    slides = [a / np.linalg.norm(a) for a in slides]
    if hinges:
        n = hinges[0]
        parallel = all(np.linalg.norm(np.cross(a, n)) <= PARALLEL_TOLERANCE for a in hinges)
        in_plane = all(abs(float(s @ n)) <= PARALLEL_TOLERANCE for s in slides)
        return _in_plane(n) if parallel and in_plane else list(_AXES)
    if not slides:
        return list(_AXES)
    _, sv, vt = np.linalg.svd(np.array(slides))
    rank = int(np.sum(sv > PARALLEL_TOLERANCE * sv[0]))
    if rank == 1:
        return [_AXES[int(np.argmax(np.abs(vt[0])))]]
    if rank == 2:
        return _in_plane(vt[2])
    return list(_AXES)


def _in_plane(normal: np.ndarray) -> list[str]:
    """The two world axes that parametrize the plane normal to ``normal``: all but the one
    along which the normal is largest (ties: the later axis is dropped, so z before y)."""
    mag = np.abs(normal)
    drop = 2 - int(np.argmax(mag[::-1]))
    return [c for k, c in enumerate(_AXES) if k != drop]
