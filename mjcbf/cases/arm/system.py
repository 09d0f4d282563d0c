"""A kinematic arm on any MJCF model: qdot = u, task = a site's position and/or orientation.

The paper's arm model is first order (qdot = u, f = 0, g = I). MuJoCo's dynamics are second
order, so we realize the kinematic model exactly: each control step sets ``qvel = u`` and
integrates the joint positions with ``mj_integratePos`` (zero-order hold, exact for hinge and
slide joints), then recomputes kinematics. No forces, no tracking error; the MuJoCo model
supplies geometry, Jacobians (``mj_jacSite``, ``mj_jacDot``) and rendering.

Task rows: ``x, y, z`` (site position [m], rows of ``jacp``) and ``rx, ry, rz`` (site orientation
as a world-frame rotation vector [rad], rows of the angular-velocity Jacobian ``jacr``; the error
is formed on SO(3), see mjcbf.orientation), in any order and combination.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from mjcbf.cases.arm.orientation import (
    POSITION_COMPONENTS,
    TASK_COMPONENTS,
    mat_to_quat,
    orientation_error,
    quat_to_rotvec,
    split_components,
)
from mjcbf.exceptions import ModelError
from mjcbf.systems.base import ControlAffineSystem

_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class MujocoArm(ControlAffineSystem):
    """Joint-velocity-controlled arm; x = q of the actuated joints, u = qdot [rad/s or m/s]."""

    driftless = True
    identity_input = True

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        joints: Sequence[str] | None = None,
        components: Sequence[str] = ("x", "y"),
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)

        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            names = [model.site(i).name for i in range(model.nsite)]
            raise ModelError(f"site '{site}' does not exist. Available sites: {names}")
        self.site_id = site_id
        self.site_body = int(model.site_bodyid[site_id])

        all_joints = [model.joint(i).name for i in range(model.njnt)]
        if joints is None:
            joints = [
                n for i, n in enumerate(all_joints) if int(model.jnt_type[i]) in _SCALAR_JOINTS
            ]
        joint_ids = []
        for name in joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ModelError(f"joint '{name}' does not exist. Available joints: {all_joints}")
            if int(model.jnt_type[jid]) not in _SCALAR_JOINTS:
                raise ModelError(f"joint '{name}' is not a hinge or slide joint")
            joint_ids.append(jid)
        self.joint_names = list(joints)
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in joint_ids], dtype=int)
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in joint_ids], dtype=int)

        for c in components:
            if c not in TASK_COMPONENTS:
                raise ModelError(
                    f"task component '{c}' is not supported; allowed: {list(TASK_COMPONENTS)}"
                )
        if len(set(components)) != len(components):
            raise ModelError(f"task components repeat: {list(components)}")
        self.components = list(components)
        pos, rot, axes = split_components(self.components)
        #: task indices of the position rows and of the rotation rows
        self.position_index, self.rotation_index = pos, rot
        self._has_rotation = bool(rot)
        # world axes (x, y, z) of the position rows, in task order
        self._rows = np.array([POSITION_COMPONENTS[self.components[i]] for i in pos], dtype=int)
        self._axes = np.array(axes, dtype=int)  # 0-2 position, 3-5 rotation, per task row
        self._ix = np.ix_(self._axes, self.dof_adr)  # precomputed: np.ix_ per call is slow
        # rotation-vector entry (0-2) of each rotation row, for the SO(3) error
        self._rot_axes = self._axes[rot] - 3

        self.n_state = self.n_input = len(joint_ids)
        self.n_task = len(self.components)

        # Buffers reused every call: the control loop must not allocate what it can keep.
        # jacp and jacr are contiguous row blocks of one (6, nv) array: J is one fancy index.
        self._jac = np.zeros((6, model.nv))
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._pose = np.zeros(6)  # site position and rotation vector
        self._cached_key = b""
        self._eye = np.eye(self.n_input)
        self._zeros = np.zeros(self.n_state)
        mujoco.mj_forward(model, self.data)

    @classmethod
    def from_xml(cls, path: str | Path, **kwargs) -> MujocoArm:
        return cls(mujoco.MjModel.from_xml_path(str(path)), **kwargs)

    # --- state -----------------------------------------------------------------------------
    def state_names(self) -> list[str]:
        return list(self.joint_names)

    def task_split(self) -> tuple[list[int], list[int]]:
        return list(self.position_index), list(self.rotation_index)

    def state(self) -> np.ndarray:
        return self.data.qpos[self.qpos_adr].copy()

    def set_state(self, x: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr] = x
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def step(self, u: np.ndarray, dt: float) -> None:
        """Exact zero-order-hold integration of qdot = u over dt [s]."""
        d = self.data
        d.qvel[:] = 0.0
        d.qvel[self.dof_adr] = u
        mujoco.mj_integratePos(self.model, d.qpos, d.qvel, dt)
        d.time += dt
        mujoco.mj_kinematics(self.model, d)

    # --- dynamics and task -----------------------------------------------------------------
    def drift(self, x: np.ndarray) -> np.ndarray:
        return self._zeros

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        return self._eye

    def _prepare(self, x: np.ndarray) -> mujoco.MjData:
        """Scratch data, task and Jacobian at state x, recomputed only when x changed.

        The key is the exact bytes of the whole state: cheap (np.array_equal costs ~5 us here)
        and never stale. The controller, the filter and the recorder all ask at the same x.
        """
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._cached_key:
            s = self._scratch
            s.qpos[self.qpos_adr] = x
            mujoco.mj_kinematics(self.model, s)
            mujoco.mj_comPos(self.model, s)
            jacr = self._jacr if self._has_rotation else None
            mujoco.mj_jacSite(self.model, s, self._jacp, jacr, self.site_id)
            self._J = self._jac[self._ix]  # a fresh array: earlier results stay valid
            self._J.flags.writeable = False
            if self._has_rotation:
                self._pose[:3] = s.site_xpos[self.site_id]
                self._pose[3:] = quat_to_rotvec(mat_to_quat(s.site_xmat[self.site_id]))
                self._z = self._pose[self._axes]
            else:
                self._z = s.site_xpos[self.site_id][self._rows]
            self._z.flags.writeable = False
            self._cached_key = key
        return self._scratch

    def task(self, x: np.ndarray) -> np.ndarray:
        self._prepare(x)
        return self._z

    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        """J(x) (d, n), read-only (cached per state).

        Rotational rows are the angular-velocity Jacobian (world frame): they map qdot to the
        site's angular velocity, not to the rate of the recorded rotation vector.
        """
        self._prepare(x)
        return self._J

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        """z_ref - z for position rows; the rotation vector of R_ref R^T for rotation rows."""
        if not self._has_rotation:
            return z_ref - z
        err = np.asarray(z_ref, dtype=float) - z
        rot = self.rotation_index
        r_ref, r = np.zeros(3), np.zeros(3)
        r_ref[self._rot_axes] = np.asarray(z_ref)[rot]
        r[self._rot_axes] = np.asarray(z)[rot]
        err[rot] = orientation_error(r_ref, r)[self._rot_axes]
        return err

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        return self.task_jacobian(x)  # g = I

    def compute_phi_derivatives(self, x: np.ndarray) -> np.ndarray:
        """dJ/dq_k (n, d, n), exact: mj_jacDot with a unit joint velocity along q_k.

        Position rows from its ``jacp`` output, rotation rows from its ``jacr`` output.
        """
        s = self._prepare(x)
        out = np.empty((self.n_state, self.n_task, self.n_input))
        point = s.site_xpos[self.site_id]
        for k, dof in enumerate(self.dof_adr):
            s.qvel[:] = 0.0
            s.qvel[dof] = 1.0
            mujoco.mj_comVel(self.model, s)
            mujoco.mj_jacDot(self.model, s, self._jacp, self._jacr, point, self.site_body)
            out[k] = self._jac[self._ix]
        s.qvel[:] = 0.0
        return out

    def first_joint_anchor(self) -> np.ndarray:
        """The first actuated joint's anchor [m] in the task's position components, in task order
        (fixed for a base joint; empty for an orientation-only task)."""
        s = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, s)
        j = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, self.joint_names[0])
        return s.xanchor[j][self._rows].copy()

    def planar_link_lengths(self) -> tuple[float, ...]:
        """Distances between consecutive joint anchors and the task site [m] (at qpos0)."""
        s = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, s)
        jids = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names
        ]
        anchors = [s.xanchor[j] for j in jids] + [s.site_xpos[self.site_id]]
        return tuple(
            float(np.linalg.norm(b - a)) for a, b in zip(anchors[:-1], anchors[1:], strict=True)
        )
