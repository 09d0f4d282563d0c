"""The singularity barrier as a mink ``Limit``: ``solve_ik(..., limits=[SingularityLimit(...)])``.

mink solves for a displacement dq = v dt under rows ``G dq <= h``. The barrier's rows
``d lambda_i/dq . v >= -gamma (lambda_i - eps)`` (paper eq. 8, linear class-K) become

    G = -d lambda/dq  (k, nv),   h = gamma (lambda - eps) dt,

with lambda_i the eigenvalues of J^T J (or J J^T) of the frame's Jacobian rows, exactly as
mjcbf's :class:`~mjcbf.EigenvalueBarrier` computes them (one SVD, dJ/dq from the Jacobian's own
columns). The Jacobian's rows are world-frame (x, y, z linear; rx, ry, rz angular); the
eigenvalues of the full six rows do not depend on the frame they are written in, so they are
those of mink's local-frame ``FrameTask`` Jacobian too.

Needs mink: ``pip install 'mjcbf[mink]'``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

try:
    import mink
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("mjcbf.integrations.mink needs mink: pip install 'mjcbf[mink]'") from exc

from mjcbf.barriers.eigenvalue import EigenvalueBarrier
from mjcbf.exceptions import ModelError
from mjcbf.systems.mujoco_arm import MujocoArm

FRAME_TYPES = ("site", "body", "geom")
_SCALAR = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class SingularityLimit(mink.Limit):
    """Keeps every eigenvalue of J^T J of a frame above ``eps`` inside ``mink.solve_ik``.

    The joints are the hinge and slide joints on the chain from the world to the frame; a
    ball or free joint on that chain is refused. Joints off the chain get zero columns in G.

    Args:
        model: The MuJoCo model mink's ``Configuration`` holds.
        frame_name: The frame's name, as mink's ``FrameTask`` names it.
        frame_type: ``"site"``, ``"body"`` (its origin) or ``"geom"`` (its centre); default
            ``"site"``.
        eps: The least eigenvalue kept, > 0 [task units^2 per rad^2, e.g. m^2/rad^2], i.e.
            sigma_min >= sqrt(eps). Required, keyword only, as for
            :class:`~mjcbf.barriers.eigenvalue.EigenvalueBarrier`: no default decides it.
        gamma: The class-K gain, how fast the margin may shrink [1/s], > 0 (keyword only);
            default 1.0.
        components: The Jacobian rows (world frame), as for :class:`MujocoArm` (keyword
            only); default all six, ``("x", "y", "z", "rx", "ry", "rz")``, the rows a
            ``FrameTask`` uses.

    Raises:
        TypeError: ``eps`` is missing.
        ModelError: ``eps`` or ``gamma`` not > 0, an unknown frame or frame type, or a ball or
            free joint on the chain to the frame.

    Attributes:
        model (mujoco.MjModel): The model.
        arm (MujocoArm): The arm of the frame's chain and the chosen rows.
        barrier (EigenvalueBarrier): The barrier on its Jacobian.
        eps (float): The threshold [task units^2 per rad^2].
        gamma (float): The class-K gain [1/s].
        frame_name (str): The frame's name.
        frame_type (str): Its type.
        h (numpy.ndarray): The barrier values h_i = lambda_i - eps at the last configuration
            asked for (NaN before the first).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frame_name: str,
        frame_type: str = "site",
        *,
        eps: float,
        gamma: float = 1.0,
        components: Sequence[str] = ("x", "y", "z", "rx", "ry", "rz"),
    ) -> None:
        if not eps > 0:
            raise ModelError(
                f"SingularityLimit: eps must be > 0 (the least eigenvalue of J^T J to keep, "
                f"sigma_min >= sqrt(eps)), got {eps}"
            )
        if not gamma > 0:
            raise ModelError(f"SingularityLimit: gamma must be > 0 [1/s], got {gamma}")
        point = _task_point(model, frame_name, frame_type)
        _refuse_non_scalar_chain(model, point["body"] if "body" in point else None, point)
        self.model = model
        self.arm = MujocoArm(model, components=components, **point)
        self.barrier = EigenvalueBarrier(self.arm, eps=float(eps))
        self.eps, self.gamma = float(eps), float(gamma)
        self.frame_name, self.frame_type = frame_name, frame_type
        self._columns = self.arm.dof_adr
        self._G = np.zeros((self.barrier.n_rows, model.nv))
        self.h = np.full(self.barrier.n_rows, np.nan)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        """The rows G dq <= h for mink's displacement dq (= velocity times dt).

        Args:
            configuration: mink's configuration (its ``q`` is read).
            dt: The integration step [s].

        Returns:
            ``mink.Constraint`` with G (k, nv) and h (k,).
        """
        x = configuration.q[self.arm.qpos_adr]
        values = self.barrier.evaluate(self.arm, x)
        self.h = values.h
        G = self._G.copy()
        G[:, self._columns] = -values.grad
        return mink.Constraint(G=G, h=(self.gamma * dt) * values.h)

    def sigma_min(self, configuration: mink.Configuration) -> float:
        """The frame Jacobian's smallest singular value.

        Args:
            configuration: mink's configuration (its ``q`` is read).

        Returns:
            sigma_min [task units per rad].
        """
        return float(self.arm.phi_svd(configuration.q[self.arm.qpos_adr])[1][-1])


def _task_point(model: mujoco.MjModel, name: str, frame_type: str) -> dict:
    """MujocoArm's task-point arguments for a mink frame."""
    if frame_type == "site":
        return {"site": name}
    if frame_type == "body":
        return {"body": name}
    if frame_type == "geom":
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            names = [model.geom(i).name for i in range(model.ngeom) if model.geom(i).name]
            raise ModelError(f"geom '{name}' does not exist. Available geoms: {names}")
        body = model.body(int(model.geom_bodyid[gid])).name
        if not body:
            raise ModelError(f"geom '{name}': its body has no name; name it, or use a site")
        return {"body": body, "offset": np.array(model.geom_pos[gid])}
    raise ModelError(f"frame_type must be one of {list(FRAME_TYPES)}, got {frame_type!r}")


def _refuse_non_scalar_chain(model: mujoco.MjModel, body_name: str | None, point: dict) -> None:
    """Refuse a ball or free joint on the chain from the world to the frame."""
    if "site" in point:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, point["site"])
        if sid < 0:
            return  # MujocoArm names the missing site
        body = int(model.site_bodyid[sid])
    else:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
    while body > 0:
        for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
            if int(model.jnt_type[j]) not in _SCALAR:
                kind = mujoco.mjtJoint(int(model.jnt_type[j])).name
                raise ModelError(
                    f"SingularityLimit: joint '{model.joint(j).name}' ({kind}) is on the chain to "
                    "the frame; only hinge and slide joints are supported"
                )
        body = int(model.body_parentid[body])
