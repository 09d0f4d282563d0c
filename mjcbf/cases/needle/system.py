"""A magnetic needle in the plane, driven by coil currents (paper Section IV.B).

Paper model (first order, driftless):  diag(c_t, c_t, c_r) Xdot = G(X) I,  X = (x, y, theta),
so the input map is g(X) = V(X) = diag(c)^-1 G(X) (3 x 4) and the task is the pose itself (J = I).

The plant is MuJoCo's, which is second order: the needle has mass m and inertia I_zz, its slide
and hinge joints carry damping c_t, c_r, and every physics step the coil currents become a world
force (F_x, F_y) and torque tau_z applied at the needle body's centre (``xfrc_applied``). The
first-order model is its limit for m / c_t and I_zz / c_r (about 2 ms and 10 ms here) short
against the control period; ``dynamics: first_order`` integrates the paper's model instead
(RK4 per physics step) so the difference can be measured.

Two coil models: the plant's (``plant_field``: what moves the needle each physics step) and the
one the filter, the nominal controller and the singular map assume (``filter_field``: phi and
the input map). Both default to the coils' point dipoles; a point-dipole filter on a solenoid
plant is the model-mismatch case.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjcbf.cases.needle.magnetics import CoilArray, CoilField, DipoleField
from mjcbf.exceptions import ModelError
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.units import SignalUnits

DYNAMICS = ("mujoco", "first_order")


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class MagneticNeedle(ControlAffineSystem):
    """x = (x [m], y [m], theta [rad]); u = coil currents [A]; task z = x.

    The model needs slide joints ``x``, ``y``, a hinge ``theta``, a body ``needle`` and bodies
    ``coil0`` ... ``coil{k-1}``, which are moved to the coils' positions; the joints' damping
    and the model's timestep are set from the arguments (the model is changed in place).

    Args:
        model: The MuJoCo model of the needle and its coils.
        coils: The coil array (k coils: k inputs).
        needle_moment: The needle's magnetic moment [A m^2].
        c_t: The translational drag [N s/m].
        c_r: The rotational drag [N m s].
        physics_dt: The physics step [s]; default 1e-3.
        dynamics: ``"mujoco"`` (second order, MuJoCo's) or ``"first_order"`` (the paper's
            model, RK4 per physics step); default ``"mujoco"``.
        plant_field: The coil model that moves the needle; default None: point dipoles.
        filter_field: The coil model the filter and the controller assume; default None:
            point dipoles.

    Raises:
        ValueError: An unknown ``dynamics``.
        ModelError: The model lacks a joint or body named above.

    Attributes:
        model (mujoco.MjModel): The model.
        data (mujoco.MjData): Its data.
        coils (CoilArray): The coils.
        plant_field (CoilField): The plant's coil model.
        filter_field (CoilField): The filter's coil model.
        needle_moment (float): [A m^2].
        c_t (float): [N s/m].
        c_r (float): [N m s].
        physics_dt (float): [s].
        dynamics (str): ``"mujoco"`` or ``"first_order"``.
        n_input (int): The number of coils k.
    """

    driftless = True
    n_state = 3
    n_task = 3

    def __init__(
        self,
        model: mujoco.MjModel,
        coils: CoilArray,
        needle_moment: float,
        c_t: float,
        c_r: float,
        physics_dt: float = 1e-3,
        dynamics: str = "mujoco",
        plant_field: CoilField | None = None,
        filter_field: CoilField | None = None,
    ) -> None:
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        self.model, self.coils = model, coils
        self.plant_field = plant_field or DipoleField(coils)
        self.filter_field = filter_field or DipoleField(coils)
        self._plant_at = self.plant_field.actuation_matrix_at
        self._filter_at = self.filter_field.actuation_matrix_at
        self.needle_moment, self.c_t, self.c_r = float(needle_moment), float(c_t), float(c_r)
        self.dynamics = dynamics
        self.n_input = coils.count
        self._inv_c = np.array([1.0 / c_t, 1.0 / c_t, 1.0 / c_r])
        self._plant_inv_c = self._inv_c  # the plant's drag (differs under a model mismatch)
        self._plant_gain = 1.0  # the plant's coil moment over the model's

        def jid(name):
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                names = [model.joint(k).name for k in range(model.njnt)]
                raise ModelError(f"joint '{name}' does not exist. Available joints: {names}")
            return i

        joints = [jid(n) for n in ("x", "y", "theta")]
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in joints])
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in joints])
        self.needle_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "needle")
        if self.needle_body < 0:
            raise ModelError("the model has no body named 'needle'")
        model.dof_damping[self.dof_adr] = [c_t, c_t, c_r]
        model.opt.timestep = physics_dt
        self.physics_dt = physics_dt
        self.coil_geoms = self._place_coils()
        self.data = mujoco.MjData(model)
        self._eye = np.eye(3)
        self._zeros = np.zeros(3)
        self._cached_key = b""
        mujoco.mj_forward(model, self.data)

    def _place_coils(self) -> list[int]:
        """Move coil bodies coil0..coil{k-1} to the configured positions, axes along moments."""
        m = self.model
        geoms = []
        for c in range(self.coils.count):
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"coil{c}")
            if body < 0:
                raise ModelError(
                    f"the model has no body 'coil{c}' for coil {c} of {self.coils.count}"
                )
            axis = self.coils.moments_per_amp[c] / np.linalg.norm(self.coils.moments_per_amp[c])
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, axis)
            m.body_pos[body] = self.coils.positions[c]
            m.body_quat[body] = quat
            geoms.append(int(m.body_geomadr[body]))
        return geoms

    # --- state -----------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """The needle's pose.

        Returns:
            (x [m], y [m], theta [rad]) (a copy).
        """
        return self.data.qpos[self.qpos_adr].copy()

    def set_state(self, x: np.ndarray) -> None:
        """Place the needle at rest.

        Args:
            x: (x [m], y [m], theta [rad]).
        """
        self.data.qpos[self.qpos_adr] = x
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def velocity(self) -> np.ndarray:
        """The MuJoCo plant's velocity.

        Returns:
            Xdot [m/s, m/s, rad/s], shape (3,) (a copy).
        """
        return self.data.qvel[self.dof_adr].copy()

    def set_plant_mismatch(self, coil_moment_scale: float = 1.0, drag_scale: float = 1.0) -> None:
        """Make the plant differ from the filter's model, which (phi, the singular map) stays
        as built.

        Args:
            coil_moment_scale: Every coil's moment per ampere (so its field, force and torque)
                times this [1]; default 1.0.
            drag_scale: The viscous drag c_t, c_r times this [1]; default 1.0.
        """
        self._plant_gain = float(coil_moment_scale)
        self._plant_inv_c = self._inv_c / float(drag_scale)
        self.model.dof_damping[self.dof_adr] = [
            self.c_t * drag_scale,
            self.c_t * drag_scale,
            self.c_r * drag_scale,
        ]

    # --- model ------------------------------------------------------------------------------
    def actuation_matrix(self, x: np.ndarray) -> np.ndarray:
        """G(X) as the filter's coil model says.

        Args:
            x: The pose (x [m], y [m], theta [rad]).

        Returns:
            G, shape (3, k): rows F_x [N/A], F_y [N/A], tau_z [N m/A].
        """
        return self._filter_at(x, self.needle_moment)

    def plant_actuation_matrix(self, x: np.ndarray) -> np.ndarray:
        """G(X) as the plant's coil model says (what moves the needle).

        Args:
            x: The pose (x [m], y [m], theta [rad]).

        Returns:
            G, shape (3, k), as ``actuation_matrix``.
        """
        return self._plant_at(x, self.needle_moment)

    def drift(self, x: np.ndarray) -> np.ndarray:
        """f(X) = 0.

        Args:
            x: The pose.

        Returns:
            Zeros, shape (3,) (shared: do not write to it).
        """
        return self._zeros

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """The velocity map V(X) = diag(c)^-1 G(X).

        Args:
            x: The pose (x [m], y [m], theta [rad]).

        Returns:
            V [(m/s)/A, (m/s)/A, (rad/s)/A], shape (3, k), read-only (cached per
            state).
        """
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._cached_key:
            V = self.actuation_matrix(x) * self._inv_c[:, None]
            V.flags.writeable = False
            self._V, self._cached_key = V, key
        return self._V

    def task(self, x: np.ndarray) -> np.ndarray:
        """z = X.

        Args:
            x: The pose.

        Returns:
            The pose as floats, shape (3,).
        """
        return np.asarray(x, dtype=float)

    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        """J = I.

        Args:
            x: The pose.

        Returns:
            The identity, shape (3, 3) (shared: do not write to it).
        """
        return self._eye

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        """phi = J V = V.

        Args:
            x: The pose.

        Returns:
            V, shape (3, k), as ``input_matrix``.
        """
        return self.input_matrix(x)

    def compute_phi_batch(self, xs: np.ndarray) -> np.ndarray:
        """V at many poses ``xs`` (N, 3) in one vectorized evaluation of the coil model.

        Args:
            xs: The poses, shape (N, 3).

        Returns:
            V, shape (N, 3, k), as ``input_matrix`` pose by pose.
        """
        G = self.filter_field.actuation_matrix(np.asarray(xs, dtype=float), self.needle_moment)
        return G * self._inv_c[:, None]

    def task_names(self) -> list[str]:
        """The task rows' names.

        Returns:
            ``["x", "y", "theta"]``.
        """
        return ["x", "y", "theta"]

    def task_split(self) -> tuple[list[int], list[int]]:
        """Position rows and orientation rows.

        Returns:
            ``([0, 1], [2])``.
        """
        return [0, 1], [2]

    def units(self) -> SignalUnits:
        """The units of the signals, for figures.

        Returns:
            Poses in m, m, rad; currents in A; sigma_min of V in (m/s)/A, the unit of the
            singular map's threshold (the README's numbers).
        """
        return SignalUnits(
            state=("m", "m", "rad"),
            input=("A",) * self.n_input,
            task=("m", "m", "rad"),
            phi="(m/s)/A",
        )

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        """z_ref - z with the angle wrapped to [-pi, pi).

        Args:
            z_ref: The reference pose.
            z: The pose.

        Returns:
            The error [m, m, rad], shape (3,).
        """
        e = z_ref - z
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        return e

    # --- simulation -------------------------------------------------------------------------
    def step(self, u: np.ndarray, dt: float) -> None:
        """Hold the currents for one control step, the forces recomputed at every physics
        step (substep states kept in ``substep_states``).

        Args:
            u: The coil currents [A], shape (k,).
            dt: The control step [s].
        """
        n_sub = max(1, int(round(dt / self.physics_dt)))
        if self.dynamics == "first_order":
            self._step_first_order(u, n_sub)
            return
        d = self.data
        frc = d.xfrc_applied[self.needle_body]
        subs = self._substeps(n_sub)
        plant_at, moment = self._plant_at, self.needle_moment
        if self._plant_gain != 1.0:
            u = u * self._plant_gain
        for k in range(n_sub):
            wrench = plant_at(d.qpos[self.qpos_adr], moment) @ u
            frc[0], frc[1], frc[5] = wrench  # world force at the body's centre, torque about z
            mujoco.mj_step(self.model, d)
            subs[k] = d.qpos[self.qpos_adr]
        frc[:] = 0.0

    def _substeps(self, n_sub: int) -> np.ndarray:
        """The (n_sub, 3) buffer of the states after each physics substep, reused."""
        if self.substep_states is None or self.substep_states.shape[0] != n_sub:
            self.substep_states = np.zeros((n_sub, 3))
        return self.substep_states

    def _step_first_order(self, u: np.ndarray, n_sub: int) -> None:
        d, h = self.data, self.physics_dt
        x = d.qpos[self.qpos_adr].copy()

        if self._plant_gain != 1.0:
            u = u * self._plant_gain
        inv_c = self._plant_inv_c

        def rate(p):
            return self.plant_actuation_matrix(p) @ u * inv_c

        subs = self._substeps(n_sub)
        for k in range(n_sub):
            k1 = rate(x)
            k2 = rate(x + 0.5 * h * k1)
            k3 = rate(x + 0.5 * h * k2)
            k4 = rate(x + h * k3)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            subs[k] = x
        d.qpos[self.qpos_adr] = x
        d.qvel[self.dof_adr] = rate(x)
        d.time += n_sub * h
        mujoco.mj_kinematics(self.model, d)
