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
    """x = (x [m], y [m], theta [rad]); u = coil currents [A]; task z = x."""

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
        return self.data.qpos[self.qpos_adr].copy()

    def set_state(self, x: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr] = x
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def velocity(self) -> np.ndarray:
        """Xdot (3,) of the MuJoCo plant [m/s, m/s, rad/s]."""
        return self.data.qvel[self.dof_adr].copy()

    def set_plant_mismatch(self, coil_moment_scale: float = 1.0, drag_scale: float = 1.0) -> None:
        """Make the plant differ from the filter's model: every coil's moment per ampere times
        ``coil_moment_scale`` (so its field, force and torque), the viscous drag c_t, c_r
        times ``drag_scale``. The filter's model (phi, the singular map) stays as built."""
        self._plant_gain = float(coil_moment_scale)
        self._plant_inv_c = self._inv_c / float(drag_scale)
        self.model.dof_damping[self.dof_adr] = [
            self.c_t * drag_scale,
            self.c_t * drag_scale,
            self.c_r * drag_scale,
        ]

    # --- model ------------------------------------------------------------------------------
    def actuation_matrix(self, x: np.ndarray) -> np.ndarray:
        """G(X) (3, k) as the filter's coil model says: rows F_x [N/A], F_y [N/A],
        tau_z [N m/A]."""
        return self._filter_at(x, self.needle_moment)

    def plant_actuation_matrix(self, x: np.ndarray) -> np.ndarray:
        """G(X) (3, k) as the plant's coil model says (what moves the needle)."""
        return self._plant_at(x, self.needle_moment)

    def drift(self, x: np.ndarray) -> np.ndarray:
        return self._zeros

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """Velocity map V(X) = diag(c)^-1 G(X) (3, k), cached per state (read-only)."""
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._cached_key:
            V = self.actuation_matrix(x) * self._inv_c[:, None]
            V.flags.writeable = False
            self._V, self._cached_key = V, key
        return self._V

    def task(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)

    def task_jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._eye

    def compute_phi(self, x: np.ndarray) -> np.ndarray:
        return self.input_matrix(x)

    def task_names(self) -> list[str]:
        return ["x", "y", "theta"]

    def task_split(self) -> tuple[list[int], list[int]]:
        return [0, 1], [2]

    def units(self) -> SignalUnits:
        """Poses in m, m, rad; currents in A; sigma_min of V in m/s per A, the unit of the
        singular map's threshold (the README's numbers)."""
        return SignalUnits(
            state=("m", "m", "rad"),
            input=("A",) * self.n_input,
            task=("m", "m", "rad"),
            phi="(m/s)/A",
        )

    def task_error(self, z_ref: np.ndarray, z: np.ndarray) -> np.ndarray:
        e = z_ref - z
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        return e

    # --- simulation -------------------------------------------------------------------------
    def step(self, u: np.ndarray, dt: float) -> None:
        """Hold currents u [A] for dt [s]: forces recomputed at every physics step."""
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
