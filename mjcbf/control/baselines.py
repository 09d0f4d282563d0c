"""What people use today near singularities, as nominal controllers on the same reference.

Every controller here turns the same desired task velocity v = zdot_ref + Kp (z_ref - z) (the
nominal controller's, :class:`mjcbf.controllers.TaskSpaceController`) into an input u:

=================  ==========================================================================
pinv               u = phi^+ v (the paper's nominal; spikes near a singularity)
dls                u = phi^T (phi phi^T + lambda^2 I)^-1 v, fixed lambda (Wampler; Nakamura)
dls_adaptive       the same with lambda^2 = lambda_max^2 (1 - (w / w0)^2) below w0, else 0,
                   w = sqrt(det M) the manipulability (Nakamura & Hanafusa 1986)
nullspace          u = phi^+ v + k (I - phi^+ phi) g^T grad w: climb the manipulability in the
                   null space (Yoshikawa 1985); grad_k w = w tr(phi^+ dphi/dx_k), exact (dphi/dx
                   from mj_jacDot). Equal to pinv when d >= m: there is no null space
scaling            u = s phi^+ v, s = clip((sigma_min - stop) / (start - stop), 0, 1) while the
                   command decreases sigma_min (d sigma_min / dt < 0, exact gradient), else 1:
                   the singularity slowdown and halt of teleoperation servo stacks (MoveIt Servo
                   scales between its lower and hard-stop thresholds)
cbf                pinv, then the CBF-QP safety filter (mjcbf.safety_filter)
=================  ==========================================================================

The settings come from the scenario's optional ``baselines`` section; unset ones default from
the barrier's threshold sigma_s = sqrt(eps) (see :func:`resolve_settings`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mjcbf.control.controllers import TaskSpaceController
from mjcbf.control.references import Reference
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.singularity import compute_gram

METHODS = ("pinv", "dls", "dls_adaptive", "nullspace", "scaling", "cbf")
METHOD_LABELS = {
    "pinv": "pseudo-inverse (nominal)",
    "dls": "DLS, fixed damping",
    "dls_adaptive": "DLS, manipulability-adaptive",
    "nullspace": "null-space manipulability gradient",
    "scaling": "velocity scaling (servo)",
    "cbf": "CBF filter (pinv + QP)",
}


@dataclass(frozen=True)
class BaselineSettings:
    """The scenario's ``baselines`` section (None: derived, see resolve_settings)."""

    dls_damping: float | None = None  # lambda (units of phi's singular values)
    adaptive_lambda_max: float | None = None
    adaptive_w0: float | None = None  # manipulability below which damping starts
    nullspace_gain: float | None = None  # k
    scaling_start: float | None = None  # sigma_min at which the slowdown starts
    scaling_stop: float | None = None  # sigma_min at which an approaching command halts


def parse_baseline_settings(sec) -> BaselineSettings:
    """Read a scenario's ``baselines`` section (a mjcbf.schema.Section)."""
    kw = dict(min=0, strict_min=True)
    out = BaselineSettings(
        dls_damping=sec.number("dls_damping", None, **kw),
        adaptive_lambda_max=sec.number("adaptive_lambda_max", None, **kw),
        adaptive_w0=sec.number("adaptive_w0", None, **kw),
        nullspace_gain=sec.number("nullspace_gain", None, min=0),
        scaling_start=sec.number("scaling_start", None, **kw),
        scaling_stop=sec.number("scaling_stop", None, min=0),
    )
    if (
        out.scaling_start is not None
        and out.scaling_stop is not None
        and out.scaling_stop >= out.scaling_start
    ):
        sec.fail("scaling_stop", f"must be below scaling_start ({out.scaling_start:g})")
    sec.finish()
    return out


def manipulability(phi: np.ndarray) -> float:
    """w = sqrt(det M), M the smaller Gram matrix of phi (product of its singular values)."""
    return math.sqrt(max(float(np.linalg.det(compute_gram(phi))), 0.0))


def resolve_settings(
    settings: BaselineSettings, eps: float, system: ControlAffineSystem, x0: np.ndarray
) -> dict:
    """Every setting as a number. With sigma_s = sqrt(eps), the barrier's singular threshold:

    dls_damping = sigma_s; adaptive_lambda_max = 2 sigma_s; adaptive_w0 = the manipulability at
    x0 with its smallest singular value replaced by 2 sigma_s; nullspace_gain = 1;
    scaling_start = 2 sigma_s; scaling_stop = sigma_s.
    """
    s = math.sqrt(eps)
    sv = np.linalg.svd(system.compute_phi(x0), compute_uv=False)
    w0 = 2.0 * s * float(np.prod(sv[:-1]))
    out = asdict(settings)
    defaults = {
        "dls_damping": s,
        "adaptive_lambda_max": 2.0 * s,
        "adaptive_w0": w0,
        "nullspace_gain": 1.0,
        "scaling_start": 2.0 * s,
        "scaling_stop": s,
    }
    for key, value in defaults.items():
        if out[key] is None:
            out[key] = value
    if out["scaling_stop"] >= out["scaling_start"]:
        out["scaling_stop"] = 0.5 * out["scaling_start"]
    return out


def damped_solve(phi: np.ndarray, v: np.ndarray, lam2: float) -> np.ndarray:
    """phi^T (phi phi^T + lam2 I)^-1 v, through the smaller of the two Gram systems."""
    d, m = phi.shape
    if lam2 <= 0.0:
        return np.linalg.pinv(phi) @ v
    if d <= m:
        return phi.T @ np.linalg.solve(phi @ phi.T + lam2 * np.eye(d), v)
    return np.linalg.solve(phi.T @ phi + lam2 * np.eye(m), phi.T @ v)


class _Nominal(TaskSpaceController):
    """The nominal's task velocity, turned into u by ``command`` (drift-compensated)."""

    def command(self, x: np.ndarray, phi: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z_ref, zdot_des = self.task_velocity(t, x)
        sys = self.system
        v = zdot_des if sys.driftless else zdot_des - sys.task_jacobian(x) @ sys.drift(x)
        return self.command(x, sys.compute_phi(x), v), z_ref


class DampedLeastSquaresController(_Nominal):
    """u = phi^T (phi phi^T + lambda^2 I)^-1 v with a fixed lambda."""

    def __init__(self, system, reference: Reference, kp, damping: float) -> None:
        super().__init__(system, reference, kp)
        self.lam2 = float(damping) ** 2

    def command(self, x, phi, v):
        return damped_solve(phi, v, self.lam2) if self.lam2 > 0.0 else self.pinv_times(x, v)


class AdaptiveDampedLeastSquaresController(_Nominal):
    """DLS with lambda^2 = lambda_max^2 (1 - (w / w0)^2) for w < w0, else 0 (plain pinv)."""

    def __init__(self, system, reference: Reference, kp, lambda_max: float, w0: float) -> None:
        super().__init__(system, reference, kp)
        self.lambda_max2, self.w0 = float(lambda_max) ** 2, float(w0)

    def damping2(self, phi: np.ndarray) -> float:
        w = manipulability(phi)
        return self.lambda_max2 * (1.0 - (w / self.w0) ** 2) if w < self.w0 else 0.0

    def command(self, x, phi, v):
        lam2 = self.damping2(phi)
        return damped_solve(phi, v, lam2) if lam2 > 0.0 else self.pinv_times(x, v)


def manipulability_gradient(system: ControlAffineSystem, x: np.ndarray) -> tuple[float, np.ndarray]:
    """(w, dw/dx (n,)) with dw/dx_k = w tr(phi^+ dphi/dx_k) (exact; phi of full rank)."""
    phi = system.compute_phi(x)
    dphi = system.compute_phi_derivatives(x)  # (n, d, m)
    w = manipulability(phi)
    pinv = np.linalg.pinv(phi)  # (m, d)
    return w, w * np.einsum("md,ndm->n", pinv, dphi)


class NullSpaceManipulabilityController(_Nominal):
    """u = phi^+ v + k (I - phi^+ phi) g^T grad w."""

    def __init__(self, system, reference: Reference, kp, gain: float) -> None:
        super().__init__(system, reference, kp)
        self.gain = float(gain)
        self._eye = np.eye(system.n_input)

    def command(self, x, phi, v):
        u = self.pinv_times(x, v)
        if self.gain > 0.0 and phi.shape[0] < phi.shape[1]:
            pinv = np.linalg.pinv(phi)
            _, grad = manipulability_gradient(self.system, x)
            u = u + self.gain * (self._eye - pinv @ phi) @ (self.system.input_matrix(x).T @ grad)
        return u


def sigma_min_gradient(system: ControlAffineSystem, x: np.ndarray) -> tuple[float, np.ndarray]:
    """(sigma_min, d sigma_min / dx (n,)) = u_min^T (dphi/dx_k) v_min (exact where simple)."""
    phi = system.compute_phi(x)
    U, S, Vt = np.linalg.svd(phi, full_matrices=False)
    dphi = system.compute_phi_derivatives(x)
    return float(S[-1]), np.einsum("d,ndm,m->n", U[:, -1], dphi, Vt[-1])


class VelocityScalingController(_Nominal):
    """pinv, slowed down linearly from sigma_min = start to a halt at stop while approaching."""

    def __init__(self, system, reference: Reference, kp, start: float, stop: float) -> None:
        super().__init__(system, reference, kp)
        if not 0.0 <= stop < start:
            raise ValueError(f"need 0 <= stop < start, got stop {stop:g}, start {start:g}")
        self.start, self.stop = float(start), float(stop)

    def scale(self, x: np.ndarray, u: np.ndarray) -> float:
        sigma, grad = sigma_min_gradient(self.system, x)
        if sigma >= self.start:
            return 1.0
        sys = self.system
        xdot = sys.input_matrix(x) @ u + (0.0 if sys.driftless else sys.drift(x))
        if float(grad @ xdot) >= 0.0:  # moving away from the singularity: full speed
            return 1.0
        return min(max((sigma - self.stop) / (self.start - self.stop), 0.0), 1.0)

    def command(self, x, phi, v):
        u = self.pinv_times(x, v)
        return self.scale(x, u) * u


class TimedController:
    """Wraps a controller and records the wall time of each ``compute`` call [s]."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.times: list[float] = []

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        out = self.controller.compute(t, x)
        self.times.append(time.perf_counter() - t0)
        return out


class SaturatedController:
    """Wraps a controller and clips its input into [lower, upper] (m,) each: what a robot's
    velocity limits do to a command that exceeds them."""

    def __init__(self, controller: Any, lower: np.ndarray, upper: np.ndarray) -> None:
        self.controller, self.lower, self.upper = controller, lower, upper

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, z_ref = self.controller.compute(t, x)
        return np.clip(u, self.lower, self.upper), z_ref


def make_controller(
    method: str, system: ControlAffineSystem, reference: Reference, kp, settings: dict
) -> TaskSpaceController:
    """The nominal controller of ``method`` (``cbf`` and ``pinv``: the plain pseudo-inverse)."""
    if method in ("pinv", "cbf"):
        return TaskSpaceController(system, reference, kp)
    if method == "dls":
        return DampedLeastSquaresController(system, reference, kp, settings["dls_damping"])
    if method == "dls_adaptive":
        return AdaptiveDampedLeastSquaresController(
            system, reference, kp, settings["adaptive_lambda_max"], settings["adaptive_w0"]
        )
    if method == "nullspace":
        return NullSpaceManipulabilityController(system, reference, kp, settings["nullspace_gain"])
    if method == "scaling":
        return VelocityScalingController(
            system, reference, kp, settings["scaling_start"], settings["scaling_stop"]
        )
    raise ValueError(f"unknown method '{method}'; known: {list(METHODS)}")
