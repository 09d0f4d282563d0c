"""A Gymnasium wrapper that keeps a MuJoCo environment's arm away from singular configurations.

``SingularityFilter(gym.make("Reacher-v5"))`` filters each torque action through the
torque-level CBF-QP (:class:`~mjcbf.filter.torque_filter.TorqueSafetyFilter`) on the
environment's own model and data (``env.unwrapped.model``, ``.data``): the motors' gear and
``ctrlrange``, the joints' ranges and damping, the task point's body or site, all read from the
environment, nothing copied. Reacher-v5 (fingertip, planar x-y task) and Pusher-v5 (``tips_arm``,
3-D position task) work without arguments; any other ``MujocoEnv`` needs ``body=`` or ``site=``.

The filter runs once per ``env.step`` and holds its action over the environment's
``frame_skip`` physics substeps. The barrier is kept at ``eps * (1 + sample_margin)^2`` at the
samples, so that the held torque cannot take sigma_min below ``sqrt(eps)`` between them;
``check_substeps=True`` replays each step's substeps on a copy first and reports the least
sigma_min among them (``info["sigma_min_substeps"]``), as the acceptance measurements do.

``info`` gains ``sigma_min`` (at the state the action was chosen in), ``h`` (the singularity
rows, ``lambda_i - eps``, ascending), ``filter_acted``, ``filter_status`` and ``filter_slack``.
Under ``gymnasium.vector.SyncVectorEnv`` wrap each environment (``lambda:
SingularityFilter(gym.make(...))``): the keys become arrays over the environments.

Needs gymnasium with MuJoCo: ``pip install 'mjcbf[gymnasium]'``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

try:
    import gymnasium as gym
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        "mjcbf.integrations.gymnasium needs gymnasium: pip install 'mjcbf[gymnasium]'"
    ) from exc

from mjcbf.barriers.second_order import (
    JointRangeBarrier,
    JointSpeedBarrier,
    SecondOrderEigenvalueBarrier,
)
from mjcbf.exceptions import ModelError
from mjcbf.filter.torque_filter import TorqueFilterResult, TorqueSafetyFilter
from mjcbf.systems.arm_dynamics import ArmDynamics
from mjcbf.systems.mujoco_arm import MujocoArm

#: Defaults per environment class: the task point and rows, eps and the gains. Reacher's
#: fingertip reaches 0.21 m (sigma_min <= ~0.07 m/rad), Pusher's tip ~0.7 m.
KNOWN_ENVS: dict[str, dict[str, Any]] = {
    "ReacherEnv": {
        "body": "fingertip",
        "components": ("x", "y"),
        "eps": 4e-4,  # sigma_min >= 0.02 m/rad
        "alpha1": 4.0,
        "alpha2": 4.0,
        "sample_margin": 0.25,
    },
    "PusherEnv": {
        "body": "tips_arm",
        "components": ("x", "y", "z"),
        "eps": 4e-4,
        "alpha1": 2.0,
        "alpha2": 2.0,
        "sample_margin": 0.25,
    },
}


class SingularityFilter(gym.Wrapper):
    """Filters a MuJoCo environment's torque actions with torque-level barriers.

    Args:
        env: A Gymnasium environment whose ``unwrapped`` is a ``MujocoEnv`` (its ``model``,
            ``data``, ``frame_skip``); its actions are the controls of every actuator.
        body: The task point's body (keyword only); default None: the known environment's, or
            give ``site``.
        site: The task point's site (keyword only); default None.
        offset: The point in ``body``'s frame [m] (keyword only); default None: its origin.
        components: The task rows (``x y z rx ry rz``, as for :class:`~mjcbf.MujocoArm`)
            (keyword only); default None: the known environment's, else the model's.
        joints: The arm's joints (keyword only); default None: the chain to the task point.
        eps: The least eigenvalue guaranteed at every substep, sigma_min >= sqrt(eps) [task per
            joint unit, squared] (keyword only); default None: the known environment's.
        alpha1: psi's gain on h [1/s] (keyword only); default None: the known environment's
            (else 2.0).
        alpha2: The gain on psi [1/s] (keyword only); default None: as ``alpha1``.
        sample_margin: The samples keep sigma_min >= (1 + sample_margin) sqrt(eps), >= 0
            (keyword only); default None: the known environment's (else 0.25).
        joint_margin: Joint ranges rows this far inside the ranges [rad or m], or None for no
            range rows (keyword only); default 0.05.
        speed_limit: Joint speed rows [rad/s], or None for none (keyword only); default None.
        check_substeps: Replay each step's substeps on a copy and report their least
            sigma_min (keyword only); default False.
        safe_reset: After ``reset``, move an arm that starts outside the safe set to the
            nearest safe joint positions at rest (the guarantee needs a safe start) (keyword
            only); default True.

    Raises:
        ModelError: No task point for an unknown environment, or the model's arm cannot be
            filtered (see :class:`~mjcbf.systems.arm_dynamics.ArmDynamics`).
        TypeError: ``env`` is not a MuJoCo environment.

    Attributes:
        arm (MujocoArm): The arm on the environment's model and data.
        dynamics (ArmDynamics): Its second-order model.
        torque_filter (TorqueSafetyFilter): The filter.
        eps (float): The guaranteed threshold.
        last_result: The last step's :class:`~mjcbf.filter.torque_filter.TorqueFilterResult`.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        body: str | None = None,
        site: str | None = None,
        offset: Sequence[float] | None = None,
        components: Sequence[str] | None = None,
        joints: Sequence[str] | None = None,
        eps: float | None = None,
        alpha1: float | None = None,
        alpha2: float | None = None,
        sample_margin: float | None = None,
        joint_margin: float | None = 0.05,
        speed_limit: float | Sequence[float] | None = None,
        check_substeps: bool = False,
        safe_reset: bool = True,
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not (hasattr(base, "model") and hasattr(base, "data") and hasattr(base, "frame_skip")):
            raise TypeError(f"{type(base).__name__} is not a MuJoCo environment (MujocoEnv)")
        known = KNOWN_ENVS.get(type(base).__name__, {}) if body is None and site is None else {}
        if body is None and site is None:
            body = known.get("body")
            if body is None:
                raise ModelError(
                    f"{type(base).__name__}: give the task point, body= or site=; known "
                    f"environments: {sorted(KNOWN_ENVS)}"
                )
        if components is None:
            components = known.get("components")
        self.model: mujoco.MjModel = base.model
        self.data: mujoco.MjData = base.data
        self.frame_skip = int(base.frame_skip)
        if eps is None:
            eps = known.get("eps")
            if eps is None:
                raise ModelError("give eps, the least eigenvalue kept (sigma_min >= sqrt(eps))")
        self.eps = float(eps)
        a1 = float(alpha1 if alpha1 is not None else known.get("alpha1", 2.0))
        a2 = float(alpha2 if alpha2 is not None else known.get("alpha2", a1))
        margin = float(
            sample_margin if sample_margin is not None else known.get("sample_margin", 0.25)
        )
        if margin < 0:
            raise ModelError(f"sample_margin must be >= 0, got {margin}")
        self.arm = MujocoArm(
            self.model, site, joints, components, body=body, offset=offset, data=self.data
        )
        self.dynamics = ArmDynamics(self.arm)
        barrier_eps = self.eps * (1.0 + margin) ** 2
        barriers: list[Any] = [SecondOrderEigenvalueBarrier(barrier_eps, alpha1=a1, alpha2=a2)]
        if joint_margin is not None:
            ranges = JointRangeBarrier.for_arm(
                self.dynamics, margin=float(joint_margin), alpha1=a1, alpha2=a2
            )
            if ranges is not None:
                barriers.append(ranges)
        if speed_limit is not None:
            barriers.append(JointSpeedBarrier(speed_limit, self.dynamics.n_joint, alpha=4 * a1))
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (self.model.nu,):
            raise ModelError(
                f"the actions must be a Box of the {self.model.nu} actuators' controls"
            )
        self._low = np.asarray(space.low, dtype=float)
        self._high = np.asarray(space.high, dtype=float)
        ids = self.dynamics.actuator_ids
        lo = np.maximum(self.dynamics.input_lower, self._low[ids])
        hi = np.minimum(self.dynamics.input_upper, self._high[ids])
        self.torque_filter = TorqueSafetyFilter(
            self.dynamics, barriers, input_lower=lo, input_upper=hi
        )
        self._ids = ids
        self.check_substeps = bool(check_substeps)
        self.safe_reset = bool(safe_reset)
        self._replay = mujoco.MjData(self.model)
        self._dtype = space.dtype
        self.last_result: TorqueFilterResult | None = None
        self._barrier = barriers[0]

    def filter_action(self, action: np.ndarray) -> np.ndarray:
        """The safe action nearest ``action`` at the environment's current state.

        Args:
            action: The policy's action (nu,) [ctrl units].

        Returns:
            The action to step with, inside the action space, of its dtype (a new array).
        """
        nominal = np.clip(np.asarray(action, dtype=float), self._low, self._high)
        res = self.torque_filter.filter(nominal[self._ids], self.data, ctrl=nominal)
        self.last_result = res
        out = nominal.copy()
        out[self._ids] = res.u
        out = out.astype(self._dtype)
        # the cast may round past a bound: clip in the action's own dtype
        return np.clip(out, self._low, self._high).astype(self._dtype)

    def substep_sigma(self, action: np.ndarray) -> np.ndarray:
        """sigma_min after each of the next step's physics substeps, replayed on a copy.

        Args:
            action: The action the step will be taken with (nu,).

        Returns:
            sigma_min [task per joint unit] per substep (frame_skip,).
        """
        m, r = self.model, self._replay
        mujoco.mj_copyData(r, m, self.data)
        r.ctrl[:] = action
        out = np.empty(self.frame_skip)
        for k in range(self.frame_skip):
            mujoco.mj_step(m, r)
            out[k] = sigma_min_at(self.arm, r.qpos[self.arm.qpos_adr])
        self._replayed_qpos = r.qpos.copy()
        return out

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment; with ``safe_reset``, move an arm that starts outside the safe
        set (Reacher-v5 starts within 0.1 rad of full stretch) to the nearest safe joint
        positions at rest, and observe again.

        Returns:
            (observation, info); info gains ``sigma_min`` and ``reset_moved`` (whether the
            joints were moved).
        """
        obs, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        moved = False
        if self.safe_reset:
            moved = self._into_safe_set()
            if moved:
                get_obs = getattr(self.env.unwrapped, "_get_obs", None)
                if get_obs is None:
                    raise ModelError(
                        "safe_reset moved the arm but the environment has no _get_obs() to "
                        "observe it again; pass safe_reset=False"
                    )
                obs = get_obs()
        info["reset_moved"] = moved
        info["sigma_min"] = sigma_min_at(self.arm, self.data.qpos[self.arm.qpos_adr])
        return obs, info

    def _into_safe_set(self) -> bool:
        """Newton steps on lambda_min in q (within the joint ranges) until lambda_min exceeds
        the sampled threshold by a tenth; the arm's joints then start at rest."""
        arm, d = self.arm, self.data
        target = 1.1 * self._barrier.eps
        lo, hi = arm.joint_limits()
        q = d.qpos[arm.qpos_adr].copy()
        if sigma_min_at(arm, q) ** 2 >= target:
            return False
        for _ in range(50):
            u, s, vt = np.linalg.svd(arm.task_jacobian(q), full_matrices=False)
            lam = s[-1] ** 2
            if lam >= target:
                break
            dJ = arm.compute_phi_derivatives(q)
            grad = 2.0 * s[-1] * np.einsum("d,kdn,n->k", u[:, -1], dJ, vt[-1])
            step = grad * (1.2 * target - lam) / max(float(grad @ grad), 1e-12)
            q = np.clip(q + np.clip(step, -0.2, 0.2), lo + 0.06, hi - 0.06)
        else:
            raise ModelError("safe_reset: no safe joint positions found near the reset state")
        d.qpos[arm.qpos_adr] = q
        d.qvel[arm.dof_adr] = 0.0
        mujoco.mj_forward(self.model, d)
        return True

    def step(self, action: np.ndarray) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Filter ``action``, step the environment with it, add the filter's keys to info."""
        safe = self.filter_action(action)
        substeps = self.substep_sigma(safe) if self.check_substeps else None
        obs, reward, terminated, truncated, info = self.env.step(safe)
        res = self.last_result
        assert res is not None
        info = dict(info)
        k = self._barrier.n_rows
        info["sigma_min"] = res.sigma_min
        info["h"] = res.h[:k] + (self._barrier.eps - self.eps)
        info["filter_acted"] = res.acted
        info["filter_status"] = str(res.status)
        info["filter_slack"] = res.slack
        info["filtered_action"] = safe
        if substeps is not None:
            info["sigma_min_substeps"] = float(substeps.min())
        return obs, reward, terminated, truncated, info


def sigma_min_at(arm: MujocoArm, q: np.ndarray) -> float:
    """The least singular value of the arm's task Jacobian at joint positions q."""
    return float(np.linalg.svd(arm.task_jacobian(np.array(q, dtype=float)), compute_uv=False)[-1])
