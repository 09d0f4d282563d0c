"""simulate()'s loop for a kinematic MuJoCo arm tracking waypoints: the work around the safety
filter in one compiled call per step (mjcbf.exact_kernels), the same calls and arithmetic as the
Python loop, so the same rollout bit for bit.

A step of the Python loop on the planar arm was ~30 us, the filter ~6 us of it: the rest was
Python around a few library calls (the state read, MuJoCo's kinematics and Jacobian, the SVD,
the pseudo-inverse, ~10 record writes, the arm's integration). Here one call finishes step
i - 1 (records its input and the filter's report, moves the arm) and begins step i (x_i, J, z,
the SVD, z_ref, u_ref, its record row); the filter itself is called as always, on the arm's
cached J and SVD at x_i, which the call leaves in buffers the arm's cache points to.

It applies where every piece is one the compiled call reproduces: a ``MujocoArm`` with the
kinematic plant, site position rows and the compiled state and SVD of mjcbf.exact_kernels; a
``TaskSpaceController`` (tracking, plain task error) on a ``WaypointReference``; mjcbf's own
``SafetyFilter`` (or none) and mjcbf's own barriers, which keep none of the arm's arrays
between calls (the arm's cached arrays are rewritten in place each step). Any step the
compiled call cannot take (a value not finite, LAPACK failing) goes through the Python loop's
step, which also gives its messages.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from mjcbf import exact_kernels
from mjcbf.barriers.base import Barrier
from mjcbf.cases.arm.system import MujocoArm
from mjcbf.control.controllers import TaskSpaceController
from mjcbf.control.references import WaypointReference
from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import SafetyFilter
from mjcbf.io import checkpoint, pending_signals
from mjcbf.sim.rollout import STATUS_CODES


class CompiledArmLoop:
    """One run's loop for ``arm`` (see the module): made by :meth:`of`, driven by :meth:`run`."""

    def __init__(
        self,
        arm: MujocoArm,
        controller: TaskSpaceController,
        safety_filter: SafetyFilter | None,
        barriers: Sequence[Barrier],
        record: Any,
        dt: float,
    ) -> None:
        self.arm, self.safety_filter, self.barriers, self.dt = arm, safety_filter, barriers, dt
        self.rows = record.active.shape[1]  # barrier rows
        n, m, d = arm.n_state, arm.n_input, arm.n_task
        k, svd = min(d, m), arm._svd_of
        reference = controller.reference
        assert isinstance(reference, WaypointReference) and isinstance(
            svd, exact_kernels.ExactSvd
        )  # (of() checks)
        targets = np.asarray(reference.targets, dtype=float)
        ends = np.array([float(w.until) for w in reference.waypoints])
        # the float buffers, one after another in ws
        sizes = {"w_x": n, "w_u_ref": m, "w_j": d * m, "w_z": d, "w_u": d * k, "w_s": k,
                 "w_vt": k * m, "w_values": k, "w_kp": d, "w_targets": targets.size,
                 "w_ends": ends.size, "w_zero": d, "w_scratch": svd._scratch.size,
                 "w_work": 2 * d + k * (d + m) + m * d, "w_dt": 1}  # fmt: skip
        w = _starts(sizes)
        self.ws = np.zeros(sum(sizes.values()))

        def buffer(name: str, shape: tuple[int, ...]) -> np.ndarray:
            return self.ws[w[name] : w[name] + sizes[name]].reshape(shape)

        buffer("w_kp", (d,))[:] = controller.kp
        buffer("w_targets", targets.shape)[:] = targets
        buffer("w_ends", ends.shape)[:] = ends
        self.ws[w["w_dt"]] = dt
        # x and u_ref for the filter (writable, as the Python loop's fresh arrays are, so the
        # filter's compiled code sees the types it was compiled for), and the arm's cache
        # (read-only, as its own)
        self.x, self.u_ref = buffer("w_x", (n,)), buffer("w_u_ref", (m,))
        self.J, self.z = _read_only(buffer("w_j", (d, m))), _read_only(buffer("w_z", (d,)))
        self.svd = (
            _read_only(buffer("w_u", (d, k))),
            _read_only(buffer("w_s", (k,))),
            _read_only(buffer("w_vt", (k, m))),
        )
        # the ints: header, then the arm's state block, the SVD's ints and its int workspace
        header = len(exact_kernels.LOOP_INTS)
        blocks = {"site": arm._site_state_ints, "svd": svd._ints, "iwork": svd._iwork}
        at = _starts({name: b.size for name, b in blocks.items()}, first=header)
        self.ints = np.zeros(header + sum(b.size for b in blocks.values()), dtype=np.int64)
        for name, b in blocks.items():
            self.ints[at[name] : at[name] + b.size] = b
        columns = {f"c_{name}": c for name, c in record.columns.items()}
        # the arrays the call reaches by address: kept alive by this object and the record
        scratch_qpos, jac, site_xpos = arm._site_state_args
        arrays = {"values": record.values, "active": record.active, "status": record.status,
                  "ws": self.ws, "qpos": arm.data.qpos, "qvel": arm.data.qvel,
                  "scratch_qpos": scratch_qpos, "jac": jac, "site_xpos": site_xpos}  # fmt: skip
        for a in arrays.values():
            assert a.flags.c_contiguous and a.flags.writeable
        self._arrays = arrays
        p = {f"p_{name}": a.ctypes.data for name, a in arrays.items()}
        entries = {
            "model": arm.model._address, "n": n, "m": m, "d": d,
            "k": self.rows, "waypoints": ends.size, "done": 0, **p,
            "rows": record.values.shape[0], "width": record.values.shape[1],
            "ws_size": self.ws.size, "nq": arm.model.nq, "nv": arm.model.nv,
            "nsite": arm.model.nsite, **at, "iwork_len": svd._iwork.size, **columns, **w,
            "w_scratch_len": sizes["w_scratch"],
        }  # fmt: skip
        for i, name in enumerate(exact_kernels.LOOP_INTS):
            self.ints[i] = entries[name]
        self._done = exact_kernels.LOOP_INTS.index("done")

    @classmethod
    def of(
        cls,
        arm: MujocoArm,
        controller: Any,
        safety_filter: SafetyFilter | None,
        barriers: Sequence[Barrier],
        record: Any,
        dt: float,
    ) -> CompiledArmLoop | None:
        """The compiled loop for this run, or None where a piece is not one it reproduces."""
        if type(arm) is not MujocoArm or arm.servos is not None or not record.mujoco:
            return None
        if not arm._may_compile or not exact_kernels.available():
            return None  # (a short run's arm: numba is not loaded for it)
        ours = type(controller) is TaskSpaceController and controller.system is arm
        if not ours or controller._tracking is None:
            return None
        reference = controller.reference
        if type(reference) is not WaypointReference or reference.targets.shape != (
            len(reference.waypoints),
            arm.n_task,
        ):
            return None  # (a target of another size: the Python loop's error)
        if safety_filter is not None and (
            type(safety_filter) is not SafetyFilter or safety_filter.system is not arm
        ):
            return None
        if not all(type(b).__module__.startswith("mjcbf.") for b in barriers):
            return None  # a barrier of the user's might keep the arm's arrays
        if not all(
            _as_defined(obj, _REPRODUCED[type(obj).__name__])
            for obj in (arm, controller, reference)
        ):
            return None  # a method replaced (a patch, a test's fault): its Python code runs
        arm.phi_svd(arm.state())  # makes the arm choose its compiled state and SVD now
        if not arm._site_state or not isinstance(arm._svd_of, exact_kernels.ExactSvd):
            return None
        return cls(arm, controller, safety_filter, barriers, record, dt)

    @property
    def done(self) -> int:
        """The steps finished: recorded and the arm moved."""
        return int(self.ints[self._done])

    def run(
        self,
        steps: int,
        python_step: Callable[[int], str | None],
        progress: Callable[[float], None] | None,
        every: int,
    ) -> tuple[int, str]:
        """The loop over ``steps`` steps; ``python_step(i)`` is the Python loop's step i (its stop
        reason or None), used where the compiled call cannot take a step. Returns (steps
        finished, stop reason or "")."""
        step_call = exact_kernels.compiled().arm_loop_step
        arm, ints, dt = self.arm, self.ints, self.dt
        x, u_ref, svd = self.x, self.u_ref, self.svd
        filter_call = self.safety_filter.filter if self.safety_filter is not None else None
        barriers, codes = self.barriers, STATUS_CODES
        begun, no_rows = exact_kernels.BEGUN, np.zeros(self.rows, dtype=bool)
        # the report of the step the next call finishes (the values without a filter)
        u, h, active = u_ref, np.zeros(0), no_rows
        status, time_us, slack, violation = 0, np.nan, 0.0, 0.0
        pending, timed = False, 0  # a step to finish; the steps already in data.time
        signals = pending_signals()
        try:
            for i in range(steps):
                code = step_call(i, pending, u, h, active, status, time_us, slack, violation, ints)
                pending = False
                # (after the call, which finished step i - 1: a Ctrl-C here keeps i steps, as
                # in the Python loop; checkpoint() only called when a signal is pending)
                if signals:
                    checkpoint()
                if code != begun:  # the Python loop's step, from the arm's own state
                    timed = self._sync_data(timed)
                    arm._cached_key = b""
                    reason = python_step(i)
                    if reason is not None:
                        return i, reason
                    ints[self._done] = timed = i + 1
                else:
                    if arm._svd is not svd:  # the cache went to another state: point it back
                        arm._J, arm._z, arm._svd = self.J, self.z, svd
                    arm._cached_key, arm._dphi = x.tobytes(), None
                    if filter_call is not None:
                        try:
                            res = filter_call(x, u_ref)
                        except NoSolutionFound as exc:
                            return i, f"QP failed at t = {i * dt:.4f} s: {exc}"
                        u, h, active, status = res.u, res.h, res.active, codes[res.status]
                        time_us, slack, violation = res.time_s * 1e6, res.slack, res.max_violation
                    elif len(barriers) == 1:
                        h = barriers[0].evaluate(arm, x).h
                    elif barriers:
                        h = np.concatenate([b.evaluate(arm, x).h for b in barriers])
                    pending = True
                if progress is not None and i % every == 0:
                    progress((i + 1) / steps)
            if pending:  # the last step's record and move
                step_call(steps, True, u, h, active, status, time_us, slack, violation, ints)
            return steps, ""
        finally:
            self._sync_data(timed)
            arm._cached_key = b""  # the buffers stay this run's: the next ask computes afresh

    def _sync_data(self, timed: int) -> int:
        """The plant data as MujocoArm.step leaves it: data.time advanced by dt for each step
        finished since ``timed`` (one addition each), the kinematics at its qpos (the compiled
        call moves qpos only). Returns the steps now in data.time."""
        done = self.done
        if done > timed:
            data, dt = self.arm.data, self.dt
            t = data.time
            for _ in range(done - timed):
                t += dt
            data.time = t
            mujoco.mj_kinematics(self.arm.model, data)
        return done


#: the methods whose work the compiled call does, by class: where one is replaced on the class
#: or the object (a patch, a fault injected in a test), the Python loop runs them
_REPRODUCED = {
    "MujocoArm": ("state", "step", "task", "task_jacobian", "compute_phi", "phi_svd", "_prepare"),
    "TaskSpaceController": ("compute",),
    "WaypointReference": ("__call__", "segment"),
}


def _as_defined(obj: object, names: Sequence[str]) -> bool:
    """Whether each method ``names`` of obj is its class's own, as its module defines it."""
    cls = type(obj)
    for name in names:
        f = getattr(cls, name, None)
        if name in vars(obj) or getattr(f, "__module__", None) != cls.__module__:
            return False
        if getattr(f, "__qualname__", None) != f"{cls.__name__}.{name}":
            return False
    return True


def _starts(sizes: dict[str, int], first: int = 0) -> dict[str, int]:
    """Where each of blocks of these sizes starts when they lie one after another."""
    ends = np.cumsum([first, *sizes.values()])
    return dict(zip(sizes, ends[:-1].tolist(), strict=True))


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view
