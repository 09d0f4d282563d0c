"""The control loop: nominal controller -> (safety filter) -> system step, recorded."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from mjcbf.barriers.base import Barrier
from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import SafetyFilter
from mjcbf.io import checkpoint, interrupt_handled
from mjcbf.linalg import singular_values
from mjcbf.sim.rollout import STATUS_CODES, Rollout
from mjcbf.systems.base import ControlAffineSystem


class NominalController(Protocol):
    """What the loop needs of a controller: (u_ref (m,), z_ref (d,)) at time t [s], state x."""

    def compute(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def simulate(
    system: ControlAffineSystem,
    controller: NominalController,
    duration: float,
    dt: float,
    safety_filter: SafetyFilter | None = None,
    monitor_barriers: Sequence[Barrier] = (),
    progress: Callable[[float], None] | None = None,
) -> Rollout:
    """Run ``duration`` [s] in control steps of ``dt`` [s] from the system's current state.

    With ``safety_filter`` the applied input is the filtered one; without it the nominal input is
    applied and ``monitor_barriers`` are only evaluated, for comparison. The run stops early
    (``complete=False``, with ``stop_reason``) when the state, reference or input is not finite
    or the QP has no solution; the steps before are kept. Ctrl-C stops it the same way
    (``interrupted=True``).
    """
    steps = int(round(duration / dt))
    barriers = list(safety_filter.barriers) if safety_filter else list(monitor_barriers)
    labels = [label for b in barriers for label in b.labels]
    qpos = system.data.qpos if system.data is not None else None
    r = Rollout.allocate(
        steps,
        system.n_state,
        system.n_input,
        system.n_task,
        labels,
        0 if qpos is None else qpos.size,
        dt,
    )
    every = max(1, steps // 50)
    done, i = steps, 0
    try:
        # An overflow, 0/0 or x/0 gives inf or NaN, which _step stops at and reports (one
        # line); numpy's RuntimeWarning lines would only repeat it. One errstate for the whole
        # loop: entering one costs microseconds, per step that would show in the timings.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for i in range(steps):
                checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
                reason = _step(r, i, system, controller, safety_filter, barriers)
                if reason is not None:
                    done, r.stop_reason = i, reason
                    break
                if progress is not None and i % every == 0:
                    progress((i + 1) / steps)
    except KeyboardInterrupt:
        # Ctrl-C: keep the steps recorded so far; the caller saves them and exits 130.
        interrupt_handled()
        done, r.stop_reason, r.interrupted = i, f"interrupted at t = {i * dt:.4f} s", True
    if done < steps:
        r.complete = False
        r.truncate(done)
    if progress is not None:
        progress(1.0)
    return r


def _all_finite(a: np.ndarray) -> bool:
    """No inf or NaN in a: one sum (NaN or inf when any entry is), exact check only when the
    sum itself overflows."""
    return math.isfinite(a.sum()) or bool(np.isfinite(a).all())


def _step(
    r: Rollout,
    i: int,
    system: ControlAffineSystem,
    controller: NominalController,
    safety_filter: SafetyFilter | None,
    barriers: list[Barrier],
) -> str | None:
    """Control step i, recorded into r; the stop reason, or None to go on."""
    t = i * r.dt
    x = system.state()
    r.x[i] = x
    if system.data is not None:
        r.qpos[i] = system.data.qpos
    if not _all_finite(x):
        return f"non-finite state at t = {t:.4f} s: {x.tolist()}"
    u_ref, z_ref = controller.compute(t, x)
    r.u_ref[i], r.z_ref[i] = u_ref, z_ref
    r.z[i] = system.task(x)
    if not _all_finite(z_ref):
        return f"non-finite reference at t = {t:.4f} s"
    if not _all_finite(u_ref):
        return f"non-finite nominal input at t = {t:.4f} s"
    r.sigma_min[i] = singular_values(system.compute_phi(x))[-1]
    u: Any
    if safety_filter is not None:
        try:
            res = safety_filter.filter(x, u_ref)
        except NoSolutionFound as exc:
            r.filter_status[i] = STATUS_CODES["failed"]
            return f"QP failed at t = {t:.4f} s: {exc}"
        u = res.u
        r.h[i], r.active[i] = res.h, res.active
        r.filter_status[i] = STATUS_CODES[res.status]
        r.filter_time_us[i] = res.time_s * 1e6
        r.slack[i], r.max_violation[i] = res.slack, res.max_violation
    else:
        u = u_ref
        if barriers:
            r.h[i] = np.concatenate([b.evaluate(system, x).h for b in barriers])
    r.u[i] = u
    system.step(u, r.dt)
    return None
