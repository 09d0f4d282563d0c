"""simulate()'s compiled loop for kinematic MuJoCo arms (mjcbf.cases.arm.compiled_loop) against
the Python loop: the same rollout bit for bit, the same stops, and the arm left as the Python
loop leaves it."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")
if os.environ.get("MJCBF_KERNELS", "").strip().lower() == "numpy":
    pytest.skip("MJCBF_KERNELS=numpy: the kernels are off", allow_module_level=True)

from mjcbf import exact_kernels  # noqa: E402
from mjcbf.barriers.base import BarrierValues  # noqa: E402
from mjcbf.barriers.eigenvalue import EigenvalueBarrier  # noqa: E402
from mjcbf.cases.arm import compiled_loop  # noqa: E402
from mjcbf.cases.arm.system import MujocoArm  # noqa: E402
from mjcbf.control.controllers import TaskSpaceController  # noqa: E402
from mjcbf.control.references import Waypoint, WaypointReference  # noqa: E402
from mjcbf.exceptions import NoSolutionFound  # noqa: E402
from mjcbf.filter.safety_filter import SafetyFilter  # noqa: E402
from mjcbf.sim.loop import simulate  # noqa: E402

if not exact_kernels.preload():
    pytest.skip("the compiled library calls are not available here", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
SIGNALS = (
    "t", "x", "u", "u_ref", "z", "z_ref", "h", "sigma_min", "qpos", "filter_status",
    "filter_time_us", "active", "slack", "max_violation", "substep_min_h", "substep_min_sigma",
)  # fmt: skip


def _arm_run(path, arm_kwargs, targets, q0, cbf=True, eps=0.05):
    """(arm, controller, filter or None, barriers) for a waypoint run of a model's site."""
    arm = MujocoArm.from_xml(ROOT / path, **arm_kwargs)
    arm.set_state(np.asarray(q0, dtype=float))
    waypoints = [
        Waypoint(np.asarray(t, dtype=float), float(2 * (k + 1))) for k, t in enumerate(targets)
    ]
    controller = TaskSpaceController(arm, WaypointReference(waypoints), kp=2.0)
    barriers = [EigenvalueBarrier(arm, eps=eps)]
    flt = SafetyFilter(arm, barriers) if cbf else None
    return arm, controller, flt, barriers


def _simulate(setup, compiled: bool, monkeypatch, steps=400, **kwargs):
    arm, controller, flt, barriers = setup
    used = []
    run = compiled_loop.CompiledArmLoop.run

    def spy(self, *args):
        used.append(True)
        return run(self, *args)

    with monkeypatch.context() as m:
        m.setattr(compiled_loop.CompiledArmLoop, "run", spy)
        if not compiled:
            m.setattr(MujocoArm, "compiled_loop", lambda self, *a: None)
        r = simulate(
            arm, controller, steps * 0.01, 0.01, safety_filter=flt,
            monitor_barriers=barriers, **kwargs,
        )  # fmt: skip
    assert bool(used) == compiled  # the compiled loop ran where it was asked to
    return r


def _same_runs(a, b):
    for name in SIGNALS:
        x, y = getattr(a, name), getattr(b, name)
        if name == "filter_time_us":  # measured: only whether the filter ran
            x, y = np.isnan(x), np.isnan(y)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), name
    assert (a.complete, a.stop_reason, a.interrupted) == (b.complete, b.stop_reason, b.interrupted)


CASES = [
    # the paper's planar arm: through the stretched singularity and out
    ("assets/two_link.xml", {"site": "end_effector"}, [[1.4142, 1.4142], [0.6, 1.2]], [0.285, 1.0]),
    # three joints, two rows: phi 2 x 3; rows and joints in another order than the model's
    ("assets/three_link.xml", {"site": "end_effector"}, [[2.9, 0.2], [1.0, 1.5]], [0.3, 0.4, 0.2]),
    ("assets/three_link.xml", {"site": "end_effector", "components": ["y", "x"],
     "joints": ["j3", "j1"]}, [[0.3, 1.9], [1.2, 0.4]], [0.2, 0.5]),
    # a spatial arm, three rows on two of its joints: phi 3 x 2, qpos longer than the state
    ("assets/ur_arm.xml", {"site": "tool", "components": ["x", "y", "z"],
     "joints": ["shoulder_lift", "elbow"]}, [[0.5, 0.1, 0.6], [0.3, 0.1, 0.3]], [-0.5, 0.8]),
]  # fmt: skip


@pytest.mark.parametrize("cbf", [True, False])
@pytest.mark.parametrize("path, kwargs, targets, q0", CASES)
def test_the_compiled_loop_records_the_python_loops_run(
    path, kwargs, targets, q0, cbf, monkeypatch
):
    """Every recorded signal equal, and the arm's data (time, kinematics) and cache left as the
    Python loop leaves them."""
    runs, arms = [], []
    for compiled in (False, True):
        setup = _arm_run(path, kwargs, targets, q0, cbf=cbf)
        runs.append(_simulate(setup, compiled, monkeypatch))
        arms.append(setup[0])
    _same_runs(*runs)
    assert runs[0].complete and runs[0].steps == 400
    if cbf:
        assert (runs[0].filter_status >= 2).any()  # the barrier acted
    ref, ours = arms
    assert ref.data.time == ours.data.time
    for name in ("qpos", "xpos", "site_xpos", "xmat"):
        assert np.array_equal(getattr(ref.data, name), getattr(ours.data, name)), name
    q = np.array(q0, dtype=float) + 0.1
    for a, b in zip(ref.phi_svd(q), ours.phi_svd(q), strict=True):  # the cache answers afresh
        assert np.array_equal(a, b) and not b.flags.writeable
    assert np.array_equal(ref.task(q), ours.task(q))


def test_steps_left_to_python_go_on_compiled_after(monkeypatch):
    """A step the compiled call leaves to Python (here forced on three steps) is the Python
    loop's step; the run goes on compiled after it, with the same records."""
    case = CASES[0]
    ref = _simulate(_arm_run(*case), False, monkeypatch)
    real = exact_kernels.compiled()
    calls = []

    class Forced:
        def __getattr__(self, name):
            return getattr(real, name)

        @staticmethod
        def arm_loop_step(i, *args):
            code = real.arm_loop_step(i, *args)
            calls.append(i)
            return exact_kernels.PYTHON_STEP if i in (0, 150, 151) and code == 0 else code

    monkeypatch.setattr(exact_kernels, "compiled", lambda: Forced())
    ours = _simulate(_arm_run(*case), True, monkeypatch)
    _same_runs(ref, ours)
    assert len(calls) > 390  # the rest went through the compiled call


def test_a_non_finite_target_stops_both_loops_alike(monkeypatch):
    path, kwargs, targets, q0 = CASES[0]
    bad = [targets[0], [np.nan, 1.0]]
    runs = [_simulate(_arm_run(path, kwargs, bad, q0), c, monkeypatch) for c in (False, True)]
    _same_runs(*runs)
    assert not runs[0].complete and "non-finite reference at t = 2.0000 s" in runs[0].stop_reason
    assert runs[0].steps == 200


class _Failed(NoSolutionFound):
    def __init__(self) -> None:
        RuntimeError.__init__(self, "no solution here (a test's)")


def test_a_failed_filter_step_stops_both_loops_alike(monkeypatch):
    runs = []
    for compiled in (False, True):
        setup = _arm_run(*CASES[0])
        flt, calls = setup[2], []
        real = flt.filter

        def failing(x, v, real=real, calls=calls):
            calls.append(1)
            if len(calls) == 137:
                raise _Failed
            return real(x, v)

        flt.filter = failing
        runs.append(_simulate(setup, compiled, monkeypatch))
    _same_runs(*runs)
    assert runs[0].steps == 136 and runs[0].stop_reason.startswith("QP failed at t = 1.3600 s")


def test_ctrl_c_keeps_the_same_steps(monkeypatch):
    """A KeyboardInterrupt (here from the progress callback) keeps the steps finished before
    it, in both loops."""
    runs = []
    for compiled in (False, True):

        def progress(f, raised=[]):  # noqa: B006 - once per run
            if 0.5 < f < 1.0 and not raised:
                raised.append(f)
                raise KeyboardInterrupt

        runs.append(_simulate(_arm_run(*CASES[0]), compiled, monkeypatch, progress=progress))
    _same_runs(*runs)
    assert runs[0].interrupted and 190 < runs[0].steps < 220


class _UsersBarrier:
    """A barrier of the user's: it may keep the arm's arrays, so the compiled loop stays off."""

    n_rows, labels = 1, ["q2"]

    def evaluate(self, system, x):
        return BarrierValues(h=np.array([x[1] + 3.0]), grad=np.array([[0.0, 1.0]]))


def test_only_pieces_it_reproduces_run_compiled(monkeypatch):
    arm, controller, flt, barriers = _arm_run(*CASES[0])
    assert arm.compiled_loop(controller, flt, barriers, _record(arm, 1), 0.01) is not None
    users = [_UsersBarrier()]
    assert arm.compiled_loop(controller, None, users, _record(arm, 1), 0.01) is None
    actuated = MujocoArm.from_xml(ROOT / "assets/two_link.xml", site="end_effector",
                                  plant="actuated")  # fmt: skip
    ctl = TaskSpaceController(actuated, controller.reference, kp=2.0)
    assert actuated.compiled_loop(ctl, None, [], _record(actuated, 0), 0.01) is None
    with_rotation = MujocoArm.from_xml(ROOT / "assets/ur_arm.xml", site="tool",
                                       components=["x", "y", "z", "rx", "ry", "rz"])  # fmt: skip
    targets = WaypointReference([Waypoint(np.zeros(6), 1.0)])
    ctl = TaskSpaceController(with_rotation, targets, kp=1.0)
    assert with_rotation.compiled_loop(ctl, None, [], _record(with_rotation, 0), 0.01) is None
    other_size = WaypointReference([Waypoint(np.zeros(3), 1.0)])
    ctl = TaskSpaceController(arm, other_size, kp=1.0)
    assert arm.compiled_loop(ctl, None, [], _record(arm, 0), 0.01) is None


def test_a_replaced_method_keeps_the_python_loop(monkeypatch):
    """A patched method (a fault a test injects, a user's change) is one the compiled call
    would skip: the Python loop runs it."""
    arm, controller, flt, barriers = _arm_run(*CASES[0])
    original = TaskSpaceController.compute
    monkeypatch.setattr(TaskSpaceController, "compute", lambda self, t, x: original(self, t, x))
    assert arm.compiled_loop(controller, flt, barriers, _record(arm, 1), 0.01) is None
    monkeypatch.undo()
    arm.step = lambda u, dt: MujocoArm.step(arm, u, dt)
    assert arm.compiled_loop(controller, flt, barriers, _record(arm, 1), 0.01) is None
    del arm.step
    assert arm.compiled_loop(controller, flt, barriers, _record(arm, 1), 0.01) is not None


def _record(arm, k):
    from mjcbf.sim.loop import _Record

    return _Record(arm, k, 10)
