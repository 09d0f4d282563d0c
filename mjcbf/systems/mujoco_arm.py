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

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjcbf import accel
from mjcbf.exceptions import ModelError
from mjcbf.systems.arm_model import (
    _check_finite_model,
    _checked_data,
    _joint_ids,
    _task_point,
    chain_joints,
)
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.jacobian_derivatives import JacobianDerivatives
from mjcbf.systems.linalg import svd_thin
from mjcbf.systems.motor_plant import MotorPlant
from mjcbf.systems.orientation import (
    POSITION_COMPONENTS,
    TASK_COMPONENTS,
    _rotvec_of,
    orientation_error_of,
    split_components,
)
from mjcbf.systems.planar import default_components
from mjcbf.systems.servo_plant import PLANTS, ServoPlant
from mjcbf.systems.units import SignalUnits, joined, ratio


class MujocoArm(ControlAffineSystem):
    """Joint-velocity-controlled arm; x = q of the chosen joints [rad or m], u = qdot.

    The task point is a site (``site=``) or a point fixed in a body (``body=``, ``offset=`` [m] in
    the body's frame; default its origin): exactly one of the two. ``joints`` defaults to the
    hinge and slide joints on the chain from the world to the task point (a gripper's fingers
    are not on it). With ``data``, the arm reads and writes that MjData (a user's own
    simulation); otherwise it makes its own. Jacobians are computed on a private scratch copy,
    so asking for them at any state never disturbs ``data``.

    The task follows the model unless ``components`` names it: ``x, y, z`` for a spatial arm;
    for a planar one (every hinge axis parallel, every slide perpendicular to them, read at
    ``qpos0``) the two world components that span its plane, ``x, y`` for axes along z (the
    rule in full: :mod:`mjcbf.systems.planar`). Orientation rows are chosen only by name.

    Args:
        model: The MuJoCo model.
        site: The task point's site name; default None (then give ``body``).
        joints: The controlled hinge and slide joints, by name, in state order; default None:
            those on the chain from the world to the task point, root first.
        components: The task rows, any of ``x, y, z`` (the point's world position [m]) and
            ``rx, ry, rz`` (its orientation as a world-frame rotation vector [rad]), in any
            order; default None: the position components the joints move the point in, from
            the model (see above).
        body: The body the task point is fixed in (keyword only); default None (then give
            ``site``).
        offset: The task point in ``body``'s frame [m], 3 numbers (keyword only, with ``body``
            only); default None: the body's origin.
        data: The ``MjData`` of ``model`` to read and write (keyword only); default None: the
            arm makes its own and runs ``mj_forward`` on it.
        plant: ``"kinematic"`` (qdot = u, exact zero-order hold), ``"actuated"`` (the
            model's position servos and dynamics; every chosen joint needs one) or
            ``"torque"`` (u the controls of a motor on every chosen joint, the model's
            dynamics; ``drift`` and ``input_matrix`` stay the kinematic ones: a torque filter
            reads :class:`~mjcbf.systems.arm_dynamics.ArmDynamics`) (keyword only); default
            ``"kinematic"``.

    Raises:
        ModelError: ``model`` or ``data`` is not a MuJoCo model or data of it; not exactly one
            of ``site`` and ``body``; a site, body, joint or component that does not exist,
            repeats or is not a hinge or slide; a bad ``offset``; an unknown ``plant``, or an
            actuated plant with a joint that has no servo.

    Attributes:
        model (mujoco.MjModel): The model.
        data (mujoco.MjData): The data the arm reads and writes (``state``, ``step``).
        components (list[str]): The task rows, in task order (given or the model's default).
        components_given (bool): Whether ``components`` was given (False: the model's).
        joint_ids (list[int]): The chosen joints' ids, in state order.
        joint_names (list[str]): Their names.
        qpos_adr (numpy.ndarray): Their addresses in ``qpos`` (n,).
        dof_adr (numpy.ndarray): Their addresses in ``qvel`` (n,).
        site_id (int): The task site's id, -1 for a body task point.
        point_body (int): The id of the body the task point is fixed in.
        site_body (int): The same as ``point_body`` (for a site, the site's body).
        position_index (list[int]): Task rows that are positions [m].
        rotation_index (list[int]): Task rows that are orientations [rad].
        n_state (int): The number of chosen joints n (= ``n_input``).
        n_input (int): The input dimension m = n.
        n_task (int): The number of task rows d.
        plant (str): ``"kinematic"``, ``"actuated"`` or ``"torque"``.
        servos (ServoPlant | None): The actuated plant's servos (None for the kinematic plant).
    """

    driftless = True
    identity_input = True

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str | None = None,
        joints: Sequence[str] | None = None,
        components: Sequence[str] | None = None,
        *,
        body: str | None = None,
        offset: Sequence[float] | np.ndarray | None = None,
        data: mujoco.MjData | None = None,
        plant: str = "kinematic",
    ) -> None:
        if not isinstance(model, mujoco.MjModel):
            raise ModelError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        self.model = model
        self.data = _checked_data(model, data)
        self._scratch = mujoco.MjData(model)
        self.site_id, self.point_body, self._offset = _task_point(model, site, body, offset)
        self.site_body = self.point_body
        self.joint_ids = _joint_ids(model, joints, self.point_body)
        self.joint_names = [model.joint(j).name for j in self.joint_ids]
        _check_finite_model(model, self.joint_ids)
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in self.joint_ids], dtype=int)
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in self.joint_ids], dtype=int)

        self.components_given = components is not None
        if components is None:
            components = default_components(model, self.joint_ids, self.point_body, self._scratch)
        for c in components:
            if c not in TASK_COMPONENTS:
                raise ModelError(
                    f"task component '{c}' is not supported; allowed: {list(TASK_COMPONENTS)}"
                )
        if len(set(components)) != len(components):
            raise ModelError(f"task components repeat: {list(components)}")
        self.components = list(components)
        pos, rot, axes = split_components(self.components)
        self.position_index, self.rotation_index = pos, rot
        self._has_rotation = bool(rot)
        # world axes (x, y, z) of the position rows, in task order
        self._rows = np.array([POSITION_COMPONENTS[self.components[i]] for i in pos], dtype=int)
        self._axes = np.array(axes, dtype=int)  # 0-2 position, 3-5 rotation, per task row
        self._ix = np.ix_(self._axes, self.dof_adr)  # precomputed: np.ix_ per call is slow
        # J as a plain slice of the (6, nv) Jacobian where the task rows and the dofs are leading
        # ranges (the planar arm: x, y of the first two dofs; a 6-D task on the first n dofs)
        rows_first = np.array_equal(self._axes, np.arange(len(self._axes)))
        dofs_first = np.array_equal(self.dof_adr, np.arange(len(self.dof_adr)))
        self._J_slice = (
            (slice(0, len(self._axes)), slice(0, len(self.dof_adr)))
            if rows_first and dofs_first
            else None
        )
        # the joints' qpos as a leading slice of qpos, where they are
        self._q_slice = (
            slice(0, len(self.qpos_adr))
            if np.array_equal(self.qpos_adr, np.arange(len(self.qpos_adr)))
            else self.qpos_adr
        )
        # rotation-vector entry (0-2) of each rotation row, for the SO(3) error
        self._rot_axes = self._axes[rot] - 3
        self._rot_index_i64 = np.array(rot, dtype=np.int64)
        self._rot_axes_i64 = self._rot_axes.astype(np.int64)

        self.n_state = self.n_input = len(self.joint_ids)
        self.n_task = len(self.components)

        # Buffers reused every call: the control loop must not allocate what it can keep.
        # jacp and jacr are contiguous row blocks of one (6, nv) array: J is one fancy index.
        self._jac = np.zeros((6, model.nv))
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._pose = np.zeros(6)  # task point position and rotation vector
        self._point = np.zeros(3)  # task point position [m], world frame
        self._quat = np.zeros(4)  # task frame orientation (w, x, y, z)
        self._cached_key = b""
        self._svd: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._dphi: np.ndarray | None = None
        self._eye = np.eye(self.n_input)
        self._zeros = np.zeros(self.n_state)
        # qvel = u in one assignment when the chosen joints are all the model's dofs, in order
        self._all_dofs = bool(np.array_equal(self.dof_adr, np.arange(model.nv)))
        self._derivatives = JacobianDerivatives(model, self.dof_adr, self._axes)
        fast = accel.wanted(self.n_task, self.n_input)  # the Jacobi kernels (3x3 and up)
        # the SVD's implementation, chosen on first use (an arm only probed for its sizes and
        # limits never loads the compiled code)
        self._svd_of: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None
        self._svd_of = None
        self._pose_error = accel.compiled().pose_error if rot and fast else None
        if plant not in PLANTS:
            raise ModelError(f"plant must be one of {list(PLANTS)}, got {plant!r}")
        self.plant = plant
        self.servos: ServoPlant | None = None
        self._servos: ServoPlant | MotorPlant | None = None
        if plant == "actuated":
            self._servos = self.servos = ServoPlant(model, self.data, self.joint_ids, self.qpos_adr)
        elif plant == "torque":
            self._servos = MotorPlant(model, self.data, self.joint_ids, self.qpos_adr)
        if data is None:
            mujoco.mj_forward(model, self.data)

    @classmethod
    def from_xml(cls, path: str | Path, **kwargs: Any) -> MujocoArm:
        """An arm of the MJCF file ``path``.

        Args:
            path: The MJCF (XML) file.
            **kwargs: The other arguments of :class:`MujocoArm` (``site``, ``components``...).

        Returns:
            The arm, with its own model and data.

        Raises:
            ValueError: MuJoCo cannot load the file.
            ModelError: As for :class:`MujocoArm`.
        """
        return cls(mujoco.MjModel.from_xml_path(str(path)), **kwargs)

    @property
    def task_point(self) -> str:
        """What the task rows follow, in words (for messages and figures)."""
        if self.site_id >= 0:
            return f"site '{self.model.site(self.site_id).name}'"
        name = self.model.body(self.point_body).name
        return f"body '{name}'" + (
            "" if not self._offset.any() else f" + {self._offset.tolist()} m"
        )

    def point_position(self, data: mujoco.MjData) -> np.ndarray:
        """The task point in world coordinates, from ``data``'s kinematics.

        Args:
            data: An ``MjData`` of the arm's model, its kinematics computed.

        Returns:
            The point's position [m], shape (3,) (a new array).
        """
        if self.site_id >= 0:
            return np.array(data.site_xpos[self.site_id])
        b = self.point_body
        return data.xpos[b] + data.xmat[b].reshape(3, 3) @ self._offset

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The chosen joints' ranges from the model.

        Returns:
            (lower, upper) [rad or m], shape (n,) each; -inf / +inf where a joint is unlimited.
        """
        m = self.model
        lo = np.full(self.n_state, -np.inf)
        hi = np.full(self.n_state, np.inf)
        for k, j in enumerate(self.joint_ids):
            if m.jnt_limited[j]:
                lo[k], hi[k] = m.jnt_range[j]
        return lo, hi

    def state_limits(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The joint ranges as state bounds.

        Returns:
            (lower, upper) [rad or m] as ``joint_limits``, or None when no chosen joint is
            limited.
        """
        lo, hi = self.joint_limits()
        return (lo, hi) if np.isfinite(lo).any() or np.isfinite(hi).any() else None

    def keyframe_state(self, name: str) -> np.ndarray:
        """The chosen joints' values in a keyframe of the model.

        Args:
            name: The keyframe's name.

        Returns:
            The joints' ``qpos`` entries [rad or m], shape (n,).

        Raises:
            ModelError: The model has no keyframe of that name (the message lists them).
        """
        m = self.model
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, name)
        if key < 0:
            names = [m.key(i).name for i in range(m.nkey)]
            raise ModelError(f"keyframe '{name}' does not exist. Available keyframes: {names}")
        return np.array(m.key_qpos[key][self.qpos_adr], dtype=float)

    # --- state -----------------------------------------------------------------------------
    def state_names(self) -> list[str]:
        """The chosen joints' names, in state order.

        Returns:
            A new list of n names.
        """
        return list(self.joint_names)

    def task_split(self) -> tuple[list[int], list[int]]:
        """The task rows that are positions and those that are orientations.

        Returns:
            (position rows, rotation rows), task indices each.
        """
        return list(self.position_index), list(self.rotation_index)

    def task_names(self) -> list[str]:
        """The task components, in task order.

        Returns:
            A new list of d names (``x`` ... ``rz``).
        """
        return list(self.components)

    def units(self) -> SignalUnits:
        """The units of the signals, for figures.

        Returns:
            Hinges in rad, slides in m, qdot = u per second; position rows in m, rotation rows
            in rad; phi = J in task units per joint unit.
        """
        hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
        state = tuple(
            "rad" if int(self.model.jnt_type[j]) == hinge else "m" for j in self.joint_ids
        )
        task = tuple("rad" if i in self.rotation_index else "m" for i in range(self.n_task))
        torque = {"rad": "N m", "m": "N"}
        return SignalUnits(
            state=state,
            input=tuple(torque[u] if self.plant == "torque" else f"{u}/s" for u in state),
            task=task,
            phi=joined(ratio(t, q) for t in dict.fromkeys(task) for q in dict.fromkeys(state)),
        )

    def state(self) -> np.ndarray:
        """The chosen joints' positions in ``data``.

        Returns:
            q [rad or m], shape (n,) (a copy).
        """
        return self.data.qpos[self._q_slice].copy()

    def set_state(self, x: np.ndarray) -> None:
        """Write the chosen joints' positions into ``data``.

        Their velocities are set to zero and ``mj_forward`` recomputes ``data``; an actuated
        plant's servos restart at ``x``.

        Args:
            x: q [rad or m], shape (n,).
        """
        self.data.qpos[self.qpos_adr] = x
        self.data.qvel[self.dof_adr] = 0.0
        mujoco.mj_forward(self.model, self.data)
        if self._servos is not None:
            self._servos.reset(np.asarray(x, dtype=float))

    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance ``data`` by one control step with the command held.

        Kinematic plant: exact zero-order-hold integration of qdot = u (``mj_integratePos``).
        Actuated plant: the model's dynamics through its servos, whose substep states are
        kept in ``substep_states``; torque plant: the same through its motors.

        Args:
            u: The joint velocities qdot [rad/s or m/s], shape (n,); for the torque plant the
                motors' controls [N m per unit gear].
            dt: The step [s].
        """
        if self._servos is not None:
            self._servos.step(np.asarray(u, dtype=float), dt)
            self.substep_states = self._servos.substep_states
            return
        d = self.data
        if self._all_dofs:
            d.qvel[:] = u
        else:
            d.qvel[:] = 0.0
            d.qvel[self.dof_adr] = u
        mujoco.mj_integratePos(self.model, d.qpos, d.qvel, dt)
        d.time += dt
        mujoco.mj_kinematics(self.model, d)

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The torque plant's motor limits (``ctrlrange``) [N m per unit gear]; else None."""
        if not isinstance(self._servos, MotorPlant):
            return None
        r = self.model.actuator_ctrlrange[self._servos.actuator_ids]
        return r[:, 0].copy(), r[:, 1].copy()

    def pending_motion(self) -> np.ndarray | None:
        """Actuated plant: the servos' tracking lag q_ref - q [rad or m] (n,), the motion
        they still make toward the positions commanded so far; kinematic: None."""
        return None if self._servos is None else self._servos.tracking_lag()

    # --- dynamics and task -----------------------------------------------------------------
    def drift(self, x: np.ndarray) -> np.ndarray:
        """f(x) = 0 (qdot = u).

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            Zeros, shape (n,) (shared: do not write to it).
        """
        return self._zeros

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """g(x) = I.

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            The identity, shape (n, n) (shared: do not write to it).
        """
        return self._eye

    def _prepare(self, x: np.ndarray) -> mujoco.MjData:
        """Scratch data, task and Jacobian at state x, recomputed only when x changed.

        The key is the exact bytes of the whole state: cheap (np.array_equal costs ~5 us here)
        and never stale. The controller, the filter and the recorder all ask at the same x.
        What is derived from the Jacobian (its SVD, its derivatives) is made on first use.
        """
        # (a float64 array's own bytes without asarray: this runs ~5 times per control step)
        plain = type(x) is np.ndarray and x.dtype is _FLOAT64
        key = x.tobytes() if plain else np.asarray(x, dtype=float).tobytes()
        if key != self._cached_key:
            self._state_from_mujoco(x)
            # fresh arrays: earlier results stay valid
            self._J.flags.writeable = self._z.flags.writeable = False
            self._svd = self._dphi = None
            self._cached_key = key
        return self._scratch

    def _state_from_mujoco(self, x: np.ndarray) -> None:
        """J and z at state x through MuJoCo's Python functions, on the scratch data."""
        s = self._scratch
        s.qpos[self._q_slice] = x
        mujoco.mj_kinematics(self.model, s)
        mujoco.mj_comPos(self.model, s)
        # jacr always: the Jacobian's derivatives need the angular rows
        if self.site_id >= 0:
            mujoco.mj_jacSite(self.model, s, self._jacp, self._jacr, self.site_id)
            point = s.site_xpos[self.site_id]  # a view of the scratch data
            frame = s.site_xmat[self.site_id]
        else:
            b = self.point_body
            frame = s.xmat[b]
            point = self._point
            point[:] = s.xpos[b] + frame.reshape(3, 3) @ self._offset
            mujoco.mj_jac(self.model, s, self._jacp, self._jacr, point, b)
        self._J = self._jac[self._J_slice].copy() if self._J_slice else self._jac[self._ix]
        if self._has_rotation:
            self._pose[:3] = point
            mujoco.mju_mat2Quat(self._quat, frame)
            self._pose[3:] = _rotvec_of(*self._quat.tolist())
            self._z = self._pose[self._axes]
        else:
            self._z = point[self._rows]

    def task(self, x: np.ndarray) -> np.ndarray:
        """The task output z at a state (the scratch data's kinematics; ``data`` untouched).

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            z, shape (d,): position rows [m], rotation-vector rows [rad] (cached per state).
        """
        self._prepare(x)
        return self._z

    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        """The task Jacobian J(x).

        Rotational rows are the angular-velocity Jacobian (world frame): they map qdot to the
        site's angular velocity, not to the rate of the recorded rotation vector.

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            J, shape (d, n), read-only (cached per state).
        """
        self._prepare(x)
        return self._J

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The task error, on SO(3) for the orientation rows.

        Args:
            z_ref: The reference, shape (d,).
            z: The task output, shape (d,).

        Returns:
            z_ref - z for position rows [m]; the rotation vector of R_ref R^T for rotation
            rows [rad]; shape (d,).
        """
        if not self._has_rotation:
            return z_ref - z
        if self._pose_error is not None:  # the same in one compiled call
            err = np.empty(self.n_task)
            self._pose_error(
                np.asarray(z_ref, dtype=float),
                np.asarray(z, dtype=float),
                self._rot_index_i64,
                self._rot_axes_i64,
                err,
            )
            return err
        err = np.asarray(z_ref, dtype=float) - z
        rot = self.rotation_index
        r_ref, r = [0.0] * 3, [0.0] * 3
        for a, i in zip(self._rot_axes.tolist(), rot, strict=True):
            r_ref[a], r[a] = float(z_ref[i]), float(z[i])
        e = orientation_error_of(*r_ref, *r)
        for a, i in zip(self._rot_axes.tolist(), rot, strict=True):
            err[i] = e[a]
        return err

    @property
    def task_error_is_difference(self) -> bool:
        """Whether ``task_error`` is exactly z_ref - z (True without rotation rows)."""
        return not self._has_rotation

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        """phi(x) = J(x) g(x) = J(x).

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            phi, shape (d, n), read-only (cached per state).
        """
        return self.task_jacobian(x)  # g = I

    def phi_svd(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The thin SVD of phi(x) = J(x).

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            (U (d, k), s (k,) descending, Vt (k, n)), k = min(d, n), read-only (cached per
            state).
        """
        self._prepare(x)
        if self._svd is None:
            if self._svd_of is None:
                self._svd_of = _svd_function(self.n_task, self.n_input)
            self._svd = self._svd_of(self._J)
            for a in self._svd:
                a.flags.writeable = False
        return self._svd

    def compute_phi_derivatives(self, x: np.ndarray) -> np.ndarray:
        """The exact derivatives of J along each joint (see ``JacobianDerivatives``).

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            dJ/dq_k stacked as (n, d, n), read-only (cached per state).
        """
        self._prepare(x)
        if self._dphi is None:
            self._dphi = self._derivatives(self._jac)
            self._dphi.flags.writeable = False
        return self._dphi

    def compute_phi_derivatives_jacdot(self, x: np.ndarray) -> np.ndarray:
        """dJ/dq_k from MuJoCo's ``mj_jacDot`` with a unit joint velocity along each q_k.

        Slower: the reference ``compute_phi_derivatives`` is tested against.

        Args:
            x: q [rad or m], shape (n,).

        Returns:
            dJ/dq_k stacked as (n, d, n) (a new array).
        """
        s = self._prepare(x)
        out = np.empty((self.n_state, self.n_task, self.n_input))
        jac = np.zeros((6, self.model.nv))
        for k, dof in enumerate(self.dof_adr):
            s.qvel[:] = 0.0
            s.qvel[dof] = 1.0
            mujoco.mj_comVel(self.model, s)
            point = s.site_xpos[self.site_id] if self.site_id >= 0 else self._point
            mujoco.mj_jacDot(self.model, s, jac[:3], jac[3:], point, self.site_body)
            out[k] = jac[self._ix]
        s.qvel[:] = 0.0
        return out

    def _at_qpos0(self) -> mujoco.MjData:
        """The scratch data with its kinematics at the model's qpos0, to read the arm's
        geometry from at once (the state cache is reset: a new MjData per arm would cost
        ~0.5 ms, a sixth of building a scenario)."""
        s = self._scratch
        s.qpos[:] = self.model.qpos0
        mujoco.mj_kinematics(self.model, s)
        self._cached_key = b""
        return s

    def first_joint_anchor(self) -> np.ndarray:
        """The first chosen joint's anchor at ``qpos0``, in the task's position components.

        Returns:
            The anchor [m] in task order, shape (number of position rows,) (fixed for a base
            joint; empty for an orientation-only task).
        """
        return self._at_qpos0().xanchor[self.joint_ids[0]][self._rows].copy()

    def planar_link_lengths(self) -> tuple[float, ...]:
        """Distances between consecutive joint anchors and the task point, at ``qpos0``.

        Returns:
            n distances [m], the last one from the last joint to the task point.
        """
        s = self._at_qpos0()
        if self.site_id >= 0:
            tip = s.site_xpos[self.site_id]
        else:
            tip = s.xpos[self.point_body] + s.xmat[self.point_body].reshape(3, 3) @ self._offset
        anchors = [s.xanchor[j] for j in self.joint_ids] + [tip]
        return tuple(
            float(np.linalg.norm(b - a)) for a, b in zip(anchors[:-1], anchors[1:], strict=True)
        )


_FLOAT64 = np.dtype(np.float64)


def _svd_function(d: int, m: int) -> Callable[[np.ndarray], tuple]:
    """The thin SVD for (d, m) Jacobians: the numba backend's Jacobi kernel for 3x3 and up
    where that backend is selected (mjcbf.accel), else numpy's."""
    if accel.wanted(d, m):
        return accel.SmallSvd(d, m)
    return svd_thin


def scaled_links(arm: MujocoArm, scale: float) -> mujoco.MjModel:
    """A copy of the arm's model with every link ``scale`` times as long: each body's position
    in its parent below the first chosen joint's body, and the task site's position in its body
    (a body's task point offset is scaled by the caller). Geometry keeps its size, so pictures
    of the copy show the model's links."""
    import copy

    model = copy.deepcopy(arm.model)
    root = int(model.jnt_bodyid[arm.joint_ids[0]])
    for b in range(1, model.nbody):
        a = int(model.body_parentid[b])
        while a not in (0, root):
            a = int(model.body_parentid[a])
        if a == root:  # b lies below the first chosen joint's body
            model.body_pos[b] *= scale
    if arm.site_id >= 0:
        model.site_pos[arm.site_id] *= scale
    return model


__all__ = ["JacobianDerivatives", "MujocoArm", "chain_joints", "scaled_links"]
