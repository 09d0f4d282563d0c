"""The control loop: nominal controller -> (safety filter) -> system step, recorded."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from mjcbf.barriers import Barrier
from mjcbf.controllers import TaskSpaceController
from mjcbf.io import checkpoint, interrupt_handled
from mjcbf.rollout import STATUS_CODES, Rollout
from mjcbf.safety_filter import NoSolutionFound, SafetyFilter
from mjcbf.systems.base import ControlAffineSystem


def simulate(
    system: ControlAffineSystem,
    controller: TaskSpaceController,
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
    or the QP has no solution; the steps before are kept.
    """
    steps = int(round(duration / dt))
    n, m, d = system.n_state, system.n_input, system.n_task
    barriers = list(safety_filter.barriers) if safety_filter else list(monitor_barriers)
    labels = [label for b in barriers for label in b.labels]
    k = len(labels)
    has_qpos = hasattr(system, "data")
    nq = system.data.qpos.size if has_qpos else 0

    r = Rollout(
        t=np.arange(steps) * dt,
        x=np.zeros((steps, n)),
        u=np.zeros((steps, m)),
        u_ref=np.zeros((steps, m)),
        z=np.zeros((steps, d)),
        z_ref=np.zeros((steps, d)),
        h=np.zeros((steps, k)),
        sigma_min=np.zeros(steps),
        qpos=np.zeros((steps, nq)),
        filter_status=np.zeros(steps, dtype=np.int8),
        filter_time_us=np.full(steps, np.nan),
        active=np.zeros((steps, k), dtype=bool),
        slack=np.zeros(steps),
        max_violation=np.zeros(steps),
        dt=dt,
        barrier_labels=labels,
    )
    done = steps
    every = max(1, steps // 50)
    i = 0
    try:
        for i in range(steps):
            checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
            t = i * dt
            x = system.state()
            r.x[i] = x
            if has_qpos:
                r.qpos[i] = system.data.qpos
            if not np.all(np.isfinite(x)):
                done, r.stop_reason = i, f"non-finite state at t = {t:.4f} s: {x.tolist()}"
                break
            u_ref, z_ref = controller.compute(t, x)
            r.u_ref[i], r.z_ref[i] = u_ref, z_ref
            r.z[i] = system.task(x)
            if not np.all(np.isfinite(z_ref)):
                done, r.stop_reason = i, f"non-finite reference at t = {t:.4f} s"
                break
            if not np.all(np.isfinite(u_ref)):
                done, r.stop_reason = i, f"non-finite nominal input at t = {t:.4f} s"
                break
            r.sigma_min[i] = np.linalg.svd(system.compute_phi(x), compute_uv=False)[-1]
            if safety_filter is not None:
                try:
                    res = safety_filter.filter(x, u_ref)
                except NoSolutionFound as exc:
                    r.filter_status[i] = STATUS_CODES["failed"]
                    done, r.stop_reason = i, f"QP failed at t = {t:.4f} s: {exc}"
                    break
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
            system.step(u, dt)
            if progress is not None and i % every == 0:
                progress((i + 1) / steps)
    except KeyboardInterrupt:
        # Ctrl-C: keep the steps recorded so far; the caller saves them and exits 130.
        interrupt_handled()
        done, r.stop_reason, r.interrupted = i, f"interrupted at t = {i * dt:.4f} s", True
    if done < steps:
        r.complete = False
        for name in (
            "t",
            "x",
            "u",
            "u_ref",
            "z",
            "z_ref",
            "h",
            "sigma_min",
            "qpos",
            "filter_status",
            "filter_time_us",
            "active",
            "slack",
            "max_violation",
        ):
            setattr(r, name, getattr(r, name)[:done])
    if progress is not None:
        progress(1.0)
    return r
