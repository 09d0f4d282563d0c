"""What a MujocoArm reads from its model when it is made: the data it uses, the task point, and
the chosen joints (by name, or the chain from the world to the task point)."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from mjcbf.exceptions import ModelError

_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


def _checked_data(model: mujoco.MjModel, data: mujoco.MjData | None) -> mujoco.MjData:
    if data is None:
        return mujoco.MjData(model)
    if not isinstance(data, mujoco.MjData):
        raise ModelError(f"data must be a mujoco.MjData, got {type(data).__name__}")
    if data.qpos.shape != (model.nq,) or data.qvel.shape != (model.nv,):
        raise ModelError(
            f"data must be an MjData of this model (nq {model.nq}, nv {model.nv}), got nq "
            f"{data.qpos.shape[0]}, nv {data.qvel.shape[0]}"
        )
    return data


#: (model array, object type, what the MJCF calls it) whose entries must be finite
_GEOMETRY = (
    ("body_pos", "body", "pos"),
    ("body_quat", "body", "quat (or euler / axisangle)"),
    ("jnt_pos", "joint", "pos"),
    ("jnt_axis", "joint", "axis"),
    ("site_pos", "site", "pos"),
    ("site_quat", "site", "quat"),
)


def _check_finite_model(model: mujoco.MjModel, joint_ids: Sequence[int]) -> None:
    """Refuse non-finite kinematics before any Jacobian is taken (a NaN pos gives NaN phi, and an
    SVD that does not converge), and a limited joint whose range has a NaN end (it would be
    silently unlimited on that side). ModelError names the body, site or joint."""
    for attr, kind, what in _GEOMETRY:
        values = np.asarray(getattr(model, attr))
        if values.size and not np.isfinite(values).all():
            i = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
            name = getattr(model, kind)(i).name or f"#{i}"
            raise ModelError(
                f"the model's {kind} '{name}' has a non-finite {what}: {values[i].tolist()}"
            )
    for j in joint_ids:
        if model.jnt_limited[j] and not np.isfinite(model.jnt_range[j]).all():
            raise ModelError(
                f"joint '{model.joint(j).name}' is limited but its range "
                f"{model.jnt_range[j].tolist()} is not finite"
            )


def _task_point(
    model: mujoco.MjModel,
    site: str | None,
    body: str | None,
    offset: Sequence[float] | np.ndarray | None,
) -> tuple[int, int, np.ndarray]:
    """(site id or -1, the point's body id, the offset in the body frame [m])."""
    if (site is None) == (body is None):
        raise ModelError(
            "give exactly one task point: site='<name>' or body='<name>' "
            f"(got {'both' if site is not None else 'neither'})"
        )
    off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float).reshape(-1)
    if off.shape != (3,) or not np.isfinite(off).all():
        raise ModelError(f"offset must be 3 finite numbers [m] in the body frame, got {offset!r}")
    if site is not None:
        if offset is not None:
            raise ModelError("offset applies to a body task point; a site has its own position")
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if sid < 0:
            names = [model.site(i).name for i in range(model.nsite)]
            raise ModelError(f"site '{site}' does not exist. Available sites: {names}")
        return sid, int(model.site_bodyid[sid]), off
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 1:  # 0 is the world: it does not move
        names = [model.body(i).name for i in range(1, model.nbody)]
        raise ModelError(f"body '{body}' does not exist. Available bodies: {names}")
    return -1, bid, off


def chain_joints(model: mujoco.MjModel, body: int) -> list[int]:
    """Hinge and slide joints on the chain from the world to ``body``, root first."""
    chain = []
    b = body
    while b > 0:
        chain.append(b)
        b = int(model.body_parentid[b])
    return [
        j
        for b in reversed(chain)
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
        if int(model.jnt_type[j]) in _SCALAR_JOINTS
    ]


def _joint_ids(model: mujoco.MjModel, joints: Sequence[str] | None, body: int) -> list[int]:
    if joints is None:
        ids = chain_joints(model, body)
        if not ids:
            raise ModelError(
                f"no hinge or slide joint moves body '{model.body(body).name}'; name the joints"
            )
        return ids
    all_joints = [model.joint(i).name for i in range(model.njnt)]
    ids = []
    for name in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ModelError(f"joint '{name}' does not exist. Available joints: {all_joints}")
        if int(model.jnt_type[jid]) not in _SCALAR_JOINTS:
            raise ModelError(f"joint '{name}' is not a hinge or slide joint")
        if jid in ids:
            raise ModelError(f"joint '{name}' is given twice")
        ids.append(jid)
    if not ids:
        raise ModelError("joints must name at least one joint")
    return ids
