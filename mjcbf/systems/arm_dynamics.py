"""An arm's second-order model at its current state, from MuJoCo: x = (q, qdot), u = controls.

For torque-level barriers (:mod:`mjcbf.barriers.second_order`) the joint acceleration is affine
in the controls of the arm's motors::

    qddot = a0(q, qdot) + A(q) u,   a0 = [M^-1 (qfrc_passive + qfrc_applied + qfrc_other
                                           - qfrc_bias)]_arm,   A = [M^-1 B]_arm,

with M from ``mj_crb`` (solved with ``mj_solveM``), the bias forces from ``mj_rne``, and
``B[dof, a] = gear_a * gain_a`` for a motor ``a`` on a joint (force = gain * ctrl, no bias, no
activation). Constraint forces (joint limits, contacts) are left out: they are what the
barriers keep the arm away from. The task kinematics come with two time derivatives at fixed
qdot (exact, from the Jacobian's own columns: ``JacobianDerivatives.pair``)::

    Jdot = sum_k qdot_k dJ/dq_k,     Jddot_0 = sum_k qdot_k d/dt(dJ/dq_k)|_{qddot = 0},

so that the task Jacobian's second derivative is ``Jddot = Jddot_0 + sum_k qddot_k dJ/dq_k``.
Everything is computed on a private copy of the data: the user's ``MjData`` is only read.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from mjcbf.exceptions import ModelError
from mjcbf.systems.jacobian_derivatives import JacobianDerivatives
from mjcbf.systems.mujoco_arm import MujocoArm
from mjcbf.systems.orientation import split_components


class ArmDynamics:
    """The second-order model of a :class:`~mjcbf.MujocoArm`'s joints, driven by motors.

    Args:
        arm: The arm: its model, chosen joints, task point and task rows. Its ``data`` is the
            state :meth:`update` reads by default.
        actuators: The actuators whose controls are u, by name, in input order; default None:
            every actuator whose transmission is one of the arm's joints, in model order. Each
            must be a motor (fixed gain > 0, no bias, no activation dynamics, a hinge or slide
            joint transmission).

    Raises:
        ModelError: An unknown actuator, or one that is not a motor on one of the arm's joints;
            no actuator at all.

    Attributes:
        arm (MujocoArm): The arm.
        model (mujoco.MjModel): Its model.
        actuator_ids (numpy.ndarray): The actuators of u (n_u,).
        dofs (numpy.ndarray): The arm's joints' addresses in ``qvel`` (n,).
        n_joint (int): n, the arm's joints.
        n_input (int): n_u, the controls.
        n_task (int): d, the task rows.
        input_lower (numpy.ndarray): The controls' lower bounds (n_u,) from ``ctrlrange``,
            ``forcerange`` and the joints' ``actuatorfrcrange`` [ctrl units]; -inf where none.
        input_upper (numpy.ndarray): The upper bounds, as ``input_lower``; +inf where none.
        B (numpy.ndarray): Generalized force per unit control (nv, n_u) [N m or N per ctrl].
        q, qdot (numpy.ndarray): The state of the last :meth:`update` (n,) [rad, rad/s].
        J, Jdot, Jddot0 (numpy.ndarray): The task Jacobian and its derivatives (d, n) there.
        dJ (numpy.ndarray): dJ/dq_k of the task rows (n, d, n) there.
        a0 (numpy.ndarray): The joint acceleration at u = 0 (n,) [rad/s^2].
        A (numpy.ndarray): d qddot / d u (n, n_u) [rad/s^2 per ctrl unit].
        qacc_full_a0 (numpy.ndarray): The drift acceleration of every dof (nv,).
    """

    def __init__(self, arm: MujocoArm, actuators: Sequence[str] | None = None) -> None:
        m = arm.model
        self.arm, self.model = arm, m
        self._scratch = mujoco.MjData(m)
        dofs = np.asarray(arm.dof_adr, dtype=int)
        self._dofs = dofs
        self.dofs = dofs
        self.n_joint = len(dofs)
        self.n_task = arm.n_task
        _, _, axes = split_components(arm.components)
        self._axes = np.asarray(axes, dtype=int)
        self._derivatives = JacobianDerivatives(m, dofs, np.arange(6))
        if actuators is None:
            ids = [
                a
                for a in range(m.nu)
                if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and int(m.actuator_trnid[a, 0]) in arm.joint_ids
            ]
        else:
            ids = []
            for name in actuators:
                a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
                if a < 0:
                    names = [m.actuator(i).name for i in range(m.nu)]
                    raise ModelError(f"actuator '{name}' does not exist. Available: {names}")
                ids.append(a)
        if not ids:
            raise ModelError(
                f"no actuator drives the arm's joints {arm.joint_names}: a torque filter needs "
                "motors on them"
            )
        self.actuator_ids = np.array(ids, dtype=int)
        self.n_input = len(ids)
        self.B = np.zeros((m.nv, self.n_input))
        lo, hi = np.full(self.n_input, -np.inf), np.full(self.n_input, np.inf)
        for i, a in enumerate(ids):
            joint = _motor_joint(m, a, arm.joint_ids)
            dof = int(m.jnt_dofadr[joint])
            gain = float(m.actuator_gainprm[a, 0])
            per_ctrl = float(m.actuator_gear[a, 0]) * gain  # generalized force per unit ctrl
            self.B[dof, i] = per_ctrl
            if m.actuator_ctrllimited[a]:
                lo[i], hi[i] = (
                    max(lo[i], m.actuator_ctrlrange[a, 0]),
                    min(hi[i], m.actuator_ctrlrange[a, 1]),
                )
            if m.actuator_forcelimited[a]:
                f = np.sort(np.asarray(m.actuator_forcerange[a]) / gain)
                lo[i], hi[i] = max(lo[i], f[0]), min(hi[i], f[1])
            if m.jnt_actfrclimited[joint] and per_ctrl != 0.0:
                f = np.sort(np.asarray(m.jnt_actfrcrange[joint]) / per_ctrl)
                lo[i], hi[i] = max(lo[i], f[0]), min(hi[i], f[1])
        self.input_lower, self.input_upper = lo, hi
        self._bt = np.ascontiguousarray(self.B.T)  # (n_u, nv) rows for mj_solveM
        self._minv_bt = np.zeros_like(self._bt)
        self._jac = np.zeros((6, m.nv))
        n, d = self.n_joint, self.n_task
        self.q, self.qdot = np.zeros(n), np.zeros(n)
        self.J, self.Jdot, self.Jddot0 = np.zeros((d, n)), np.zeros((d, n)), np.zeros((d, n))
        self.dJ = np.zeros((n, d, n))
        self.a0, self.A = np.zeros(n), np.zeros((n, self.n_input))
        self.qacc_full_a0 = np.zeros(m.nv)

    def update(self, data: mujoco.MjData | None = None, ctrl: np.ndarray | None = None) -> None:
        """Compute the model at the state in ``data`` (default the arm's ``data``).

        Every dof's position and velocity, the controls of the actuators that are not u, and
        applied forces are copied from ``data``; u's controls count as 0 (the drift).

        Args:
            data: An ``MjData`` of the arm's model; default None: ``arm.data``. Only read.
            ctrl: The controls of every actuator (nu,) to use instead of ``data.ctrl`` (those
                of the actuators that are not u are held during the step); default None.
        """
        m, s = self.model, self._scratch
        d = self.arm.data if data is None else data
        s.qpos[:] = d.qpos
        s.qvel[:] = d.qvel
        s.ctrl[:] = d.ctrl if ctrl is None else ctrl
        s.ctrl[self.actuator_ids] = 0.0
        if m.na:
            s.act[:] = d.act
        s.qfrc_applied[:] = d.qfrc_applied
        s.xfrc_applied[:] = d.xfrc_applied
        s.time = d.time
        mujoco.mj_kinematics(m, s)
        mujoco.mj_comPos(m, s)
        mujoco.mj_tendon(m, s)
        mujoco.mj_transmission(m, s)
        mujoco.mj_crb(m, s)
        mujoco.mj_factorM(m, s)
        mujoco.mj_comVel(m, s)
        mujoco.mj_passive(m, s)
        mujoco.mj_rne(m, s, 0, s.qfrc_bias)
        mujoco.mj_fwdActuation(m, s)
        mujoco.mj_fwdAcceleration(m, s)  # qacc_smooth = M^-1 (all forces but constraints)
        self.qacc_full_a0[:] = s.qacc_smooth
        dofs = self._dofs
        self.a0[:] = s.qacc_smooth[dofs]
        mujoco.mj_solveM(m, s, self._minv_bt, self._bt)
        self.A[:] = self._minv_bt[:, dofs].T
        self.q[:] = d.qpos[self.arm.qpos_adr]
        self.qdot[:] = d.qvel[dofs]
        self._kinematics(s)

    def _kinematics(self, s: mujoco.MjData) -> None:
        """J, Jdot, Jddot_0 and dJ/dq of the task rows at the scratch data's state."""
        arm = self.arm
        point = arm.point_position(s)
        mujoco.mj_jac(self.model, s, self._jac[:3], self._jac[3:], point, arm.point_body)
        n = self.n_joint
        c = self._jac[:, self._dofs]  # (6, n) twist columns
        pair = self._derivatives.pair
        d_all = pair(c, c)  # dJ/dq_k, all six rows (n, 6, n)
        qd = self.qdot
        cdot = (qd @ d_all.reshape(n, 6 * n)).reshape(6, n)  # Jdot, six rows
        dd = pair(cdot, c)
        dd += pair(c, cdot)
        axes = self._axes
        self.J[:] = c[axes]
        self.Jdot[:] = cdot[axes]
        self.Jddot0[:] = (qd @ dd.reshape(n, 6 * n)).reshape(6, n)[axes]
        self.dJ[:] = d_all[:, axes, :]

    def joint_acceleration(self, u: np.ndarray) -> np.ndarray:
        """qddot = a0 + A u at the last :meth:`update`'s state [rad/s^2] (n,)."""
        return self.a0 + self.A @ np.asarray(u, dtype=float)

    def mass_matrix(self) -> np.ndarray:
        """The arm's joint-space inertia M at the last :meth:`update`'s state (n, n) (new)."""
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self._scratch, full)
        return full[np.ix_(self._dofs, self._dofs)]

    def gravity_and_bias(self) -> np.ndarray:
        """qfrc_bias - qfrc_passive of the arm's dofs at the last state (n,) [N m]: what a
        controller cancels to compensate gravity, Coriolis and damping (a new array)."""
        s = self._scratch
        return (s.qfrc_bias - s.qfrc_passive)[self._dofs]


def _motor_joint(model: mujoco.MjModel, a: int, joint_ids: Sequence[int]) -> int:
    """The arm joint that motor ``a`` drives (or a ModelError that says why not)."""
    name = model.actuator(a).name or f"#{a}"
    if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
        raise ModelError(f"actuator '{name}' does not act on a joint (transmission type)")
    joint = int(model.actuator_trnid[a, 0])
    if joint not in joint_ids:
        raise ModelError(
            f"actuator '{name}' drives joint '{model.joint(joint).name}', not one of the arm's"
        )
    motor = (
        model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_gainprm[a, 0] > 0
        and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
        and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
    )
    if not motor:
        raise ModelError(
            f"actuator '{name}' is not a motor (fixed gain > 0, no bias, no activation); "
            "replace position servos by motors (mujoco.MjSpec) for torque control"
        )
    return joint
