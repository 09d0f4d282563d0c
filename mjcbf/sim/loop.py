"""The control loop: nominal controller -> (safety filter) -> system step, recorded."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from mjcbf.barriers.base import Barrier
from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import SafetyFilter
from mjcbf.filter.sampled_data import SampledDataTerm
from mjcbf.sim.faults import FaultInjector
from mjcbf.sim.rollout import STATUS_CODES, Rollout
from mjcbf.storage.io import checkpoint, interrupt_handled
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.linalg import all_finite, entries_sum, singular_values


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
    faults: FaultInjector | None = None,
    plant: ControlAffineSystem | None = None,
) -> Rollout:
    """Run a closed loop from the system's current state and record every control step.

    With ``safety_filter`` the applied input is the filtered one; without it the nominal input is
    applied and ``monitor_barriers`` are only evaluated, for comparison. The run stops early
    (``complete=False``, with ``stop_reason``) when the state, reference or input is not finite
    or the QP has no solution; the steps before are kept. Ctrl-C stops it the same way
    (``interrupted=True``).

    ``faults`` come between the filter and the plant (noisy measurements, a delayed command,
    saturated actuators; see :mod:`mjcbf.sim.faults`); ``plant`` is the system that moves when
    it is not the filter's model ``system`` (a model mismatch). Either records the true state,
    the barrier values and sigma_min on the plant, and the filter's command as ``u_command``.

    Args:
        system: The system the controller and the filter reason about (and that moves,
            without ``plant``).
        controller: Anything with ``compute(t, x) -> (u_ref (m,), z_ref (d,))``, e.g. a
            :class:`TaskSpaceController`.
        duration: The run's length [s], a multiple of ``dt``.
        dt: The control step [s].
        safety_filter: The filter applied to the nominal input; default None: the nominal
            input is applied.
        monitor_barriers: Barriers only evaluated and recorded (without a filter); default
            ``()``.
        progress: Called with the fraction done (0 to 1), about 50 times a run; default None.
        faults: The fault injector between the filter and the plant; default None.
        plant: The system that moves, when it is not ``system``; default None: ``system``.

    Returns:
        The record of the run (``complete``, ``stop_reason`` and ``interrupted`` say how it
        ended).
    """
    steps = int(round(duration / dt))
    barriers = list(safety_filter.barriers) if safety_filter else list(monitor_barriers)
    labels = [label for b in barriers for label in b.labels]
    faulty = faults is not None or (plant is not None and plant is not system)
    plant = plant or system
    rec = _Record(plant, len(labels), steps)
    if safety_filter is not None and safety_filter.sampled_data is not None:
        safety_filter.sampled_data.reset()  # a run starts afresh
    every = max(1, steps // 50)
    done, i = steps, 0
    stop_reason, interrupted = "", False
    try:
        # An overflow, 0/0 or x/0 gives inf or NaN, which _step stops at and reports (one
        # line); numpy's RuntimeWarning lines would only repeat it. One errstate for the whole
        # loop: entering one costs microseconds, per step that would show in the timings.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for i in range(steps):
                checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
                if faulty:
                    reason = _faulty_step(
                        rec, i * dt, dt, system, plant, controller, safety_filter, barriers, faults
                    )
                else:
                    reason = _step(rec, i * dt, dt, system, controller, safety_filter, barriers)
                if reason is not None:
                    done, stop_reason = i, reason
                    break
                if progress is not None and i % every == 0:
                    progress((i + 1) / steps)
    except KeyboardInterrupt:
        # Ctrl-C: keep the steps recorded so far; the caller saves them and exits 130.
        interrupt_handled()
        done, stop_reason, interrupted = i, f"interrupted at t = {i * dt:.4f} s", True
    r = rec.rollout(plant, labels, dt, done)
    r.complete, r.stop_reason, r.interrupted = done == steps, stop_reason, interrupted
    if progress is not None:
        progress(1.0)
    return r


class _Record:
    """A run's per-step values written into arrays allocated once for the whole run (nothing
    per step is kept alive but these rows), made a Rollout at the end. sigma_min is computed
    then, for all steps at once from the recorded phi."""

    def __init__(self, system: ControlAffineSystem, k: int, steps: int) -> None:
        """Rows for ``steps`` steps of ``system`` (the plant) with k barrier rows."""
        n, m, d = system.n_state, system.n_input, system.n_task
        self.mujoco = system.data is not None  # qpos recorded, for rendering
        self.i = 0  # the step being recorded
        nq = system.data.qpos.size if self.mujoco else 0
        # the float signals side by side in one array, each signal a view of its columns
        widths = {"x": n, "qpos": nq, "u": m, "u_ref": m, "z": d, "z_ref": d, "phi": d * m,
                  "h": k, "time_us": 1, "slack": 1, "violation": 1}  # fmt: skip
        starts = np.cumsum([0, *widths.values()])
        #: each signal's first column in ``values``
        self.columns = dict(zip(widths, starts[:-1].tolist(), strict=True))
        self.values = np.zeros((steps, int(starts[-1])))
        view = {s: self.values[:, c : c + widths[s]] for s, c in self.columns.items()}
        self.x, self.qpos, self.u, self.u_ref = view["x"], view["qpos"], view["u"], view["u_ref"]
        self.z, self.z_ref, self.h = view["z"], view["z_ref"], view["h"]
        self.phi = view["phi"].reshape(steps, d, m)
        self.time_us, self.slack = view["time_us"][:, 0], view["slack"][:, 0]
        self.violation = view["violation"][:, 0]
        self.time_us[:] = np.nan  # (no filter: no time)
        self.active = np.zeros((steps, k), dtype=bool)
        self.status = np.zeros(steps, dtype=np.int8)
        self.sub_h: list = []  # per step: each row's least value over its substeps
        self.sub_sigma: list = []  # per step: the least sigma_min over its substeps
        self.u_command: list = []  # with faults: the filter's command (u is what was applied)

    def rollout(self, system: ControlAffineSystem, labels: list[str], dt: float, steps: int):
        """The first ``steps`` steps as a Rollout (a step stopped half-way is not kept)."""
        m, k = system.n_input, len(labels)

        def stack(values: list, shape: tuple) -> np.ndarray:
            out = np.empty((steps, *shape))
            if steps:
                out[...] = values[:steps]
            return out

        def rows(a: np.ndarray) -> np.ndarray:  # the first rows of a signal, contiguous
            return np.ascontiguousarray(a[:steps])

        sigma = _smallest_singular_values(self.phi[:steps])
        h = rows(self.h)
        sub_h, sub_sigma = h.copy(), sigma.copy()
        if self.sub_h:  # the plant has substeps: their least values, the samples included
            np.minimum(sub_h, stack(self.sub_h, (k,)), out=sub_h)
            np.fmin(sub_sigma, stack(self.sub_sigma, ()), out=sub_sigma)
        r = Rollout(
            t=np.arange(steps) * dt,
            x=rows(self.x),
            u=rows(self.u),
            u_ref=rows(self.u_ref),
            z=rows(self.z),
            z_ref=rows(self.z_ref),
            h=h,
            sigma_min=sigma,
            qpos=rows(self.qpos),
            filter_status=self.status[:steps],
            filter_time_us=rows(self.time_us),
            active=self.active[:steps],
            slack=rows(self.slack),
            max_violation=rows(self.violation),
            substep_min_h=sub_h,
            substep_min_sigma=sub_sigma,
            u_command=stack(self.u_command, (m,)) if self.u_command else np.zeros((0, m)),
            dt=dt,
            barrier_labels=list(labels),
        )
        return r


def _smallest_singular_values(phis: np.ndarray) -> np.ndarray:
    """sigma_min of every (d, m) matrix in ``phis`` (N, d, m); NaN where one is not finite."""
    out = np.full(len(phis), np.nan)
    if phis.size:
        finite = np.isfinite(phis).all(axis=(1, 2))
        if finite.any():
            out[finite] = singular_values(phis[finite])[:, -1]
    return out


def _step(
    rec: _Record,
    t: float,
    dt: float,
    system: ControlAffineSystem,
    controller: NominalController,
    safety_filter: SafetyFilter | None,
    barriers: list[Barrier],
) -> str | None:
    """The control step at time t [s], recorded into rec; the stop reason, or None to go on."""
    x = system.state()
    if not all_finite(x):
        return f"non-finite state at t = {t:.4f} s: {x.tolist()}"
    u_ref, z_ref = controller.compute(t, x)
    # one test for both, then which one
    if not math.isfinite(entries_sum(z_ref) + entries_sum(u_ref)):
        if not all_finite(z_ref):
            return f"non-finite reference at t = {t:.4f} s"
        if not all_finite(u_ref):
            return f"non-finite nominal input at t = {t:.4f} s"
    u: Any
    if safety_filter is not None:
        try:
            res = safety_filter.filter(x, u_ref)
        except NoSolutionFound as exc:
            return f"QP failed at t = {t:.4f} s: {exc}"
        u = res.u
        rec.h[rec.i] = res.h
        _record_filter(rec, res)
    else:
        u = u_ref
        if len(barriers) == 1:
            rec.h[rec.i] = barriers[0].evaluate(system, x).h
        elif barriers:
            rec.h[rec.i] = np.concatenate([b.evaluate(system, x).h for b in barriers])
    _record_and_step(rec, system, barriers, x, u_ref, z_ref, u, dt, safety_filter)
    return None


def _record_filter(rec: _Record, res: Any) -> None:
    """The filter's per-step report (its h is recorded by the caller: the truth may differ)."""
    i = rec.i
    rec.active[i] = res.active
    rec.status[i] = STATUS_CODES[res.status]
    rec.time_us[i] = res.time_s * 1e6
    rec.slack[i] = res.slack
    rec.violation[i] = res.max_violation


def _record_and_step(
    rec: _Record,
    plant: ControlAffineSystem,
    barriers: list[Barrier],
    x: np.ndarray,
    u_ref: np.ndarray,
    z_ref: np.ndarray,
    u: np.ndarray,
    dt: float,
    safety_filter: SafetyFilter | None = None,
) -> None:
    """Record the step's state, references, task point, phi and applied input u on the
    plant, then step the plant (and record its substeps; the filter's sampled-data term
    learns from them)."""
    i = rec.i
    rec.x[i] = x
    if rec.mujoco:
        rec.qpos[i] = plant.data.qpos
    rec.u_ref[i] = u_ref
    rec.z_ref[i] = z_ref
    rec.z[i] = plant.task(x)
    rec.phi[i] = plant.compute_phi(x)
    rec.u[i] = u
    rec.i = i + 1
    plant.step(u, dt)
    subs = plant.substep_states
    if subs is not None:
        term = safety_filter.sampled_data if safety_filter is not None else None
        _record_substeps(rec, plant, barriers, subs, term)


def _faulty_step(
    rec: _Record,
    t: float,
    dt: float,
    model: ControlAffineSystem,
    plant: ControlAffineSystem,
    controller: NominalController,
    safety_filter: SafetyFilter | None,
    barriers: list[Barrier],
    faults: FaultInjector | None,
) -> str | None:
    """:func:`_step` with faults: the controller and the filter act on the measured state with
    the model; the plant applies the faulty command; the record holds the plant's truth."""
    x = plant.state()
    if not all_finite(x):
        return f"non-finite state at t = {t:.4f} s: {x.tolist()}"
    seen = faults.measure(x) if faults is not None else x
    u_ref, z_ref = controller.compute(t, seen)
    if not (all_finite(z_ref) and all_finite(u_ref)):
        what = "reference" if not all_finite(z_ref) else "nominal input"
        return f"non-finite {what} at t = {t:.4f} s"
    if safety_filter is not None:
        try:
            res = safety_filter.filter(seen, u_ref)
        except NoSolutionFound as exc:
            return f"QP failed at t = {t:.4f} s: {exc}"
        command = res.u
        _record_filter(rec, res)
    else:
        command = u_ref
    u = faults.actuate(command) if faults is not None else command
    if barriers:  # the truth: the barriers at the plant's state, on the plant
        rec.h[rec.i] = np.concatenate([b.values(plant, x) for b in barriers])
    rec.u_command.append(np.array(command, dtype=float))
    _record_and_step(rec, plant, barriers, x, u_ref, z_ref, u, dt, safety_filter)
    return None


def _record_substeps(
    rec: _Record,
    system: ControlAffineSystem,
    barriers: list[Barrier],
    subs: np.ndarray,
    term: SampledDataTerm | None = None,
) -> None:
    """Each barrier row's least value and the least sigma_min over the physics substeps of the
    step just taken (states ``subs`` (n_sub, n)): what happened between control samples; the
    filter's sampled-data term ``term`` learns from the same values."""
    if barriers:
        hs = np.concatenate([b.values_batch(system, subs) for b in barriers], axis=1)
        rec.sub_h.append(hs.min(axis=0))
        if term is not None:
            n = len(subs)
            x_model = term.model_end()  # the model's own hold: its second-order term
            if x_model is not None:
                term.learn_from_model(np.concatenate([b.values(system, x_model) for b in barriers]))
            term.over_period(subs[-1], hs, np.arange(1, n + 1) / n)
    else:
        rec.sub_h.append(np.zeros(0))
    phis = system.compute_phi_batch(subs)
    rec.sub_sigma.append(float(_smallest_singular_values(phis).min()))
