"""Faults with a documented behaviour (README, 'Reliability'), on both case studies.

- a non-finite state, reference or controller output stops the run with one clear line; the steps
  before are saved (rollout.npz and metrics.json: complete false) and the CLI exits 1;
- a QP that the input bounds make infeasible: with filter.slack_penalty the rows are relaxed,
  counted (qp.relaxed) and the largest violation reported; without it the run stops with the QP
  failure; a solver that fails or raises stops the run the same way. Never a silent wrong input;
- a start outside the safe set or exactly singular, and a target out of reach, warn; the filter
  drives the state back (metrics: initial_min_barrier, recovered_at_s);
- no OpenGL: a clear message that names --no-video, the data is still written, exit 1;
- Ctrl-C or a kill, also while the video is written: exit 130, no truncated file under a final
  name, what exists is saved.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from mjcbf.app.cli import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, main
from mjcbf.app.runner import simulate_scenario
from mjcbf.cases.needle.system import MagneticNeedle
from mjcbf.control.controllers import JointSpaceAwareController, TaskSpaceController
from mjcbf.control.references import PathReference, WaypointReference
from mjcbf.scenario import load_scenario
from mjcbf.sim.rollout import STATUS_CODES, Rollout
from mjcbf.storage.io import atomic_path, write_json
from mjcbf.systems.mujoco_arm import MujocoArm

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
NEEDLE = ROOT / "scenarios" / "needle_suture.yaml"
ARM_NAME, NEEDLE_NAME = "two_link_singularity", "needle_suture"
SINGULAR_THEN_REGULAR = (
    "controller.waypoints=[{target: [1.4142135623730951, 1.4142135623730951], until: 1.0}, "
    "{target: [0.6, 1.2], until: 2.0}]"
)
OUTSIDE = "system.initial_state=[0.7, 0.2]"  # h = lambda_1 - 0.05 = -0.042
TIGHT = ["filter.input_lower=[-0.1, -0.1]", "filter.input_upper=[0.1, 0.1]"]  # [rad/s]
# The needle 2.2 mm from the singular line {x = 0, theta = pi/2}: outside the singular set
# (1.8 mm half-width) but within delta of it (h < 0); the path then crosses the line.
NEEDLE_NEAR = [
    "system.initial_state=[0.0022, 0.003, 1.5707963267948966]",
    "controller.path.points=[[0.0022, 0.003], [-0.003, 0.003]]",
    "controller.path.start_time=0.0",
]


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _lines(err: str) -> list[str]:
    assert "Traceback" not in err and "internal error" not in err, err
    # Without the needle's progress lines ('meshing the singular set', then indented).
    return [ln for ln in err.splitlines() if not ln.startswith("meshing") and ln[:2] != "  "]


def _metrics(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def _no_partial_files(root: Path) -> None:
    assert not [p for p in root.rglob("*") if ".partial-" in p.name]


# --- non-finite values -----------------------------------------------------------------------
def _nan_controller_after(monkeypatch, k: int, value: float = np.nan) -> None:
    """Every controller returns a non-finite input from its (k+1)-th call (control step k) on
    (the task-space one, and the arms' joint-space-aware one, which has its own compute)."""
    for cls in (TaskSpaceController, JointSpaceAwareController):
        original = cls.compute

        def compute(self, t, x, original=original):
            u, z = original(self, t, x)
            self.calls = getattr(self, "calls", 0) + 1
            return (np.full_like(u, value) if self.calls > k else u), z

        monkeypatch.setattr(cls, "compute", compute)


def _check_partial(run_dir: Path, steps: int, reason: str) -> None:
    r = Rollout.load(run_dir / "rollout.npz")
    assert r.steps == steps and not r.complete and r.stop_reason == reason
    for name in ("t", "x", "u", "u_ref", "z", "z_ref", "sigma_min"):
        assert len(getattr(r, name)) == steps
        assert np.all(np.isfinite(getattr(r, name))), name  # only the good steps are kept
    m = _metrics(run_dir)
    assert m["complete"] is False and m["stop_reason"] == reason and m["steps"] == steps
    assert m["interrupted"] is False


@pytest.mark.slow
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_controller_output_stops_the_arm_run(tmp_path, monkeypatch, value) -> None:
    _nan_controller_after(monkeypatch, 7, value)
    rc, stdout, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path, "--set", "simulation.duration=0.5"]
    )
    reason = "non-finite nominal input at t = 0.0700 s"
    assert rc == EXIT_INTERNAL
    assert _lines(err) == [f"mjcbf: run stopped early: {reason}"]
    _check_partial(tmp_path / ARM_NAME, 7, reason)
    _check_partial(tmp_path / f"{ARM_NAME}-nocbf", 7, reason)  # the nominal run too
    assert (tmp_path / ARM_NAME / "joints.png").is_file()  # the plots show what exists
    _no_partial_files(tmp_path)


@pytest.mark.slow
def test_non_finite_reference_stops_the_arm_run(tmp_path, monkeypatch) -> None:
    original = WaypointReference.__call__

    def reference(self, t):
        z, zdot = original(self, t)
        return (np.full_like(z, np.nan) if t >= 0.1 - 1e-9 else z), zdot

    monkeypatch.setattr(WaypointReference, "__call__", reference)
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path, "--no-cbf"]
        + ["--set", "simulation.duration=0.3"]
    )
    reason = "non-finite reference at t = 0.1000 s"
    assert rc == EXIT_INTERNAL
    assert _lines(err) == [f"mjcbf: run stopped early: {reason}"]
    _check_partial(tmp_path / f"{ARM_NAME}-nocbf", 10, reason)


@pytest.mark.slow
def test_non_finite_state_stops_the_arm_run(tmp_path, monkeypatch) -> None:
    original = MujocoArm.step

    def step(self, u, dt):
        original(self, u, dt)
        self.steps_done = getattr(self, "steps_done", 0) + 1
        if self.steps_done == 12:
            self.data.qpos[0] = np.inf

    monkeypatch.setattr(MujocoArm, "step", step)
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path, "--set", "simulation.duration=0.3"]
    )
    assert rc == EXIT_INTERNAL
    [line] = _lines(err)
    assert line.startswith("mjcbf: run stopped early: non-finite state at t = 0.1200 s: [inf, ")
    r = Rollout.load(tmp_path / ARM_NAME / "rollout.npz")
    assert r.steps == 12 and not r.complete and np.all(np.isfinite(r.x))


@pytest.mark.slow
def test_non_finite_state_stops_the_needle_run(tmp_path, monkeypatch) -> None:
    original = MagneticNeedle.step

    def step(self, u, dt):
        original(self, u, dt)
        self.steps_done = getattr(self, "steps_done", 0) + 1
        if self.steps_done == 5:
            self.data.qpos[:] = np.nan

    monkeypatch.setattr(MagneticNeedle, "step", step)
    rc, _, err = _call(
        ["run", NEEDLE, "--no-video", "--out", tmp_path, "--set", "simulation.duration=0.2"]
    )
    assert rc == EXIT_INTERNAL
    [line] = _lines(err)
    reason = "non-finite state at t = 0.0500 s: [nan, nan, nan]"
    assert line == f"mjcbf: run stopped early: {reason}"
    _check_partial(tmp_path / NEEDLE_NAME, 5, reason)
    m = _metrics(tmp_path / NEEDLE_NAME)
    assert np.isfinite(m["rms_position_error_mm"])  # the needle metrics of the good steps


def test_non_finite_needle_reference(monkeypatch) -> None:
    original = PathReference.__call__

    def reference(self, t):
        z, zdot = original(self, t)
        return z, (np.full_like(zdot, np.nan) if t >= 0.03 - 1e-9 else zdot)

    monkeypatch.setattr(PathReference, "__call__", reference)
    scn = load_scenario(NEEDLE, ["simulation.duration=0.1"])
    r, m, _ = simulate_scenario(scn, cbf=True)
    # A NaN reference rate makes the controller output non-finite: stopped before it is used.
    assert r.steps == 3 and not r.complete
    assert m["stop_reason"] == "non-finite nominal input at t = 0.0300 s"


# --- QP infeasible, solver failures ----------------------------------------------------------
@pytest.mark.slow
def test_tight_bounds_with_slack_relax_count_and_report(tmp_path) -> None:
    sets = [OUTSIDE, *TIGHT, "filter.slack_penalty=1000", "simulation.duration=1.0"]
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path] + [a for s in sets for a in ("--set", s)]
    )
    assert rc == EXIT_OK, err
    assert _lines(err)[0].startswith("mjcbf: warning: ")  # outside the safe set
    r = Rollout.load(tmp_path / ARM_NAME / "rollout.npz")
    m = _metrics(tmp_path / ARM_NAME)
    relaxed = r.filter_status == STATUS_CODES["relaxed"]
    assert m["complete"] and m["qp"]["relaxed"] == int(relaxed.sum()) > 50
    assert m["qp"]["failed"] == 0
    assert m["qp"]["largest_constraint_violation"] == pytest.approx(r.max_violation.max())
    assert r.max_violation.max() > 0.1  # a real violation, reported as such
    assert np.all(r.slack[relaxed] > 0) and np.all(r.max_violation[~relaxed] <= 1e-7)
    assert np.all(np.abs(r.u) <= 0.1 + 1e-8)  # the bounds always hold
    # The best the bounds allow: full speed on the elbow, the only joint h depends on.
    np.testing.assert_allclose(r.u[relaxed, 1], 0.1, atol=1e-6)
    assert np.all(np.diff(r.h[:, 0]) > 0)  # and h rises every step


def test_tight_bounds_without_slack_stop_with_the_qp_failure(tmp_path) -> None:
    sets = [OUTSIDE, *TIGHT, "simulation.duration=1.0"]
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path] + [a for s in sets for a in ("--set", s)]
    )
    assert rc == EXIT_INTERNAL
    lines = _lines(err)
    assert len(lines) == 2 and lines[0].startswith("mjcbf: warning: ")
    assert lines[1] == (
        "mjcbf: run stopped early: QP failed at t = 0.0000 s: CBF-QP not solved (status "
        "row_unattainable_within_input_bounds); barrier values [-0.042029845748786945]; no input "
        "is applied (set filter.slack_penalty to relax the rows instead)"
    )
    r = Rollout.load(tmp_path / ARM_NAME / "rollout.npz")
    assert r.steps == 0 and len(r.u) == 0 and not r.complete  # no input was applied
    m = _metrics(tmp_path / ARM_NAME)
    assert m["qp"]["failed"] == 1 and m["complete"] is False


@pytest.mark.parametrize("slack", ["null", "1000.0"])
def test_needle_tight_current_bounds(slack, monkeypatch) -> None:
    from mjcbf.qp import ProxsuiteSolver

    bound = "1.0e-4"
    scn = load_scenario(
        NEEDLE,
        [
            *NEEDLE_NEAR,
            "simulation.duration=0.3",
            f"filter.input_lower=[-{bound}, -{bound}, -{bound}, -{bound}]",
            f"filter.input_upper=[{bound}, {bound}, {bound}, {bound}]",
            f"filter.slack_penalty={slack}",
        ],
    )
    solves = []
    original = ProxsuiteSolver.solve
    monkeypatch.setattr(
        ProxsuiteSolver, "solve", lambda self, *a, **k: solves.append(1) or original(self, *a, **k)
    )
    r, m, _ = simulate_scenario(scn, cbf=True)
    if slack == "null":
        assert not r.complete and r.steps == 0
        assert "row_unattainable_within_input_bounds" in r.stop_reason
        assert solves == []  # said at once, from the rows: no solver ran to its limit
    else:
        assert r.complete and m["qp"]["relaxed"] > 0
        assert m["qp"]["largest_constraint_violation"] > 0
        assert np.all(np.abs(r.u) <= 1e-4 + 1e-9)


def _fail_fifth_solve(monkeypatch, n: int) -> None:
    """ProxSuite reports PROXQP_MAX_ITER_REACHED on the 5th solve of a problem of n variables."""
    from mjcbf.qp import ProxsuiteSolver, QpSolution

    original = ProxsuiteSolver.solve
    calls = []

    def solve(self, *args, **kwargs):
        if self.n == n:
            calls.append(1)
            if len(calls) == 5:
                return QpSolution(np.full(n, np.nan), False, "PROXQP_MAX_ITER_REACHED", 10, 0.0)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ProxsuiteSolver, "solve", solve)


@pytest.mark.parametrize("slack", [False, True])
def test_solver_failure_falls_back_and_counts(monkeypatch, slack) -> None:
    # One solve fails (ProxSuite's iteration limit): the fallback (least violation by an LP,
    # then the QP without the slack) answers that step; the rows hold; the step is counted.
    _fail_fifth_solve(monkeypatch, 3 if slack else 2)
    sets = [
        OUTSIDE,
        "simulation.duration=1.0",
        "filter.single_row_closed_form=false",
        "filter.active_set_guess=false",
    ]
    sets += ["filter.slack_penalty=1000"] if slack else []
    r, m, _ = simulate_scenario(load_scenario(ARM, sets), cbf=True)
    assert r.complete and m["filter"]["fallback_steps"] == 1
    assert m["qp"]["failed"] == 0 and m["qp"]["largest_constraint_violation"] <= 1e-7
    assert r.filter_status[4] == STATUS_CODES["solved"]


@pytest.mark.slow
def test_solver_that_raises_falls_back(monkeypatch) -> None:
    import qpsolvers

    def broken(*args, **kwargs):
        raise ArithmeticError("backend crashed")

    monkeypatch.setattr(qpsolvers, "solve_problem", broken)
    scn = load_scenario(
        ARM,
        [
            OUTSIDE,
            "filter.solver=qpsolvers:quadprog",
            "filter.single_row_closed_form=false",
            "filter.active_set_guess=false",
        ],
    )
    r, m, _ = simulate_scenario(scn, cbf=True)
    # Every solve raises: the LP's least-violation input answers each step, within the rows.
    assert r.complete and m["filter"]["fallback_steps"] == m["qp"]["solved"] > 0
    assert m["qp"]["largest_constraint_violation"] <= 1e-6


def test_solver_and_fallback_failing_stop_the_run(monkeypatch) -> None:
    import scipy.optimize

    from mjcbf.qp import ProxsuiteSolver, QpSolution

    def failing(self, *args, **kwargs):
        return QpSolution(np.full(self.n, np.nan), False, "PROXQP_MAX_ITER_REACHED", 1000, 0.0)

    class NoLp:
        status, x = 4, None

    monkeypatch.setattr(ProxsuiteSolver, "solve", failing)
    monkeypatch.setattr(scipy.optimize, "linprog", lambda *a, **k: NoLp())
    r, m, _ = simulate_scenario(
        load_scenario(
            ARM, [OUTSIDE, "filter.single_row_closed_form=false", "filter.active_set_guess=false"]
        ),
        cbf=True,
    )
    assert not r.complete and r.steps == 0 and m["qp"]["failed"] == 1
    assert r.stop_reason.startswith(
        "QP failed at t = 0.0000 s: CBF-QP not solved (status PROXQP_MAX_ITER_REACHED)"
    )


# --- starts outside the safe set, singular starts, targets out of reach -----------------------
@pytest.mark.slow
def test_arm_start_outside_safe_set_warns_and_recovers(tmp_path) -> None:
    sets = [
        OUTSIDE,
        "barrier.class_k=odd_quadratic",
        "barrier.gamma=20",
        "simulation.duration=2.0",
        SINGULAR_THEN_REGULAR,
    ]
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path] + [a for s in sets for a in ("--set", s)]
    )
    assert rc == EXIT_OK, err
    assert _lines(err) == [
        f"mjcbf: warning: {ARM}: system.initial_state: the initial state is outside the safe "
        "set (min h = -0.042); the filter drives it back (metrics: recovered_at_s)"
    ]
    m = _metrics(tmp_path / ARM_NAME)
    r = Rollout.load(tmp_path / ARM_NAME / "rollout.npz")
    h = r.h[:, 0]
    assert m["initial_min_barrier"] == pytest.approx(-0.042029845748786945)
    rec = m["recovered_at_s"]
    assert isinstance(rec, float) and 1.0 < rec <= 2.0
    before = r.t < rec - 1e-9
    assert np.all(h[before] < 0) and np.all(h[~before] >= -1e-9)  # back in, and stays in
    assert np.all(np.diff(h[before]) >= 0)  # driven back while the nominal pushes out
    bound = h[0] / (1 + 20 * abs(h[0]) * r.t)  # hdot = -gamma h |h| solved from h0
    assert np.all(h[before] >= bound[before] - 1e-6)
    assert m["warnings"] and m["qp"]["failed"] == 0


@pytest.mark.parametrize(
    ("class_k", "bound"),
    [
        ("linear", lambda h0, g, t: h0 * np.exp(-g * t)),
        ("odd_quadratic", lambda h0, g, t: h0 / (1 + g * abs(h0) * t)),
    ],
)
def test_arm_recovery_against_the_nominal_is_asymptotic(class_k, bound) -> None:
    # The nominal controller pushes into the singularity the whole time: the rows alone drive
    # h back, at the class-K rate, so h approaches 0 but need not reach it (recovered_at_s null).
    scn = load_scenario(
        ARM, [OUTSIDE, f"barrier.class_k={class_k}", "barrier.gamma=5", "simulation.duration=1.0"]
    )
    r, m, setup = simulate_scenario(scn, cbf=True)
    h = r.h[:, 0]
    assert setup.warnings and r.complete and m["recovered_at_s"] is None
    assert np.all(np.diff(h) > 0) and h[-1] < 0
    assert np.all(h >= bound(h[0], 5.0, r.t) - 1e-6)


def test_arm_singular_start(tmp_path) -> None:
    sets = ["system.initial_state=[0.7, 0.0]", "simulation.duration=1.0"]
    flags = [a for s in sets for a in ("--set", s)]
    warning = (
        f"mjcbf: warning: {ARM}: system.initial_state: the initial state is singular (sigma_min "
        "< 1e-12): no input can move the barrier there at first order; without "
        "filter.slack_penalty the filtered run stops at the first QP"
    )
    rc, _, err = _call(["run", ARM, "--no-video", "--out", tmp_path / "a", *flags])
    assert rc == EXIT_INTERNAL
    lines = _lines(err)
    assert lines[0] == warning and len(lines) == 2
    assert "status row_without_input_gradient" in lines[1]
    # With a slack the first step is relaxed; the nominal input leaves the singular point and
    # the filter drives the arm into the safe set.
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path / "b", *flags]
        + ["--set", "filter.slack_penalty=1000"]
    )
    assert rc == EXIT_OK, err
    assert _lines(err) == [warning]
    m = _metrics(tmp_path / "b" / ARM_NAME)
    r = Rollout.load(tmp_path / "b" / ARM_NAME / "rollout.npz")
    assert m["qp"]["relaxed"] >= 1 and r.filter_status[0] == STATUS_CODES["relaxed"]
    assert m["initial_min_barrier"] == pytest.approx(-0.05)
    assert isinstance(m["recovered_at_s"], float)
    assert np.all(r.h[r.t >= m["recovered_at_s"]] >= -1e-9)


@pytest.mark.slow
def test_arm_target_out_of_reach(tmp_path) -> None:
    rc, _, err = _call(
        ["run", ARM, "--no-video", "--no-cbf", "--out", tmp_path]
        + ["--set", "simulation.duration=1.0"]
        + ["--set", "controller.waypoints=[{target: [3.0, 0.0], until: 1.0}]"]
    )
    assert rc == EXIT_OK, err
    assert _lines(err) == [
        f"mjcbf: warning: {ARM}: controller.waypoints[0].target: 3 m from the first joint, "
        "beyond the arm's reach (2 m); the arm will stretch toward it, into the singularity"
    ]
    assert _metrics(tmp_path / f"{ARM_NAME}-nocbf")["warnings"]
    # With the barrier the arm stretches toward it but never into the singularity.
    scn = load_scenario(
        ARM, ["simulation.duration=3.0", "controller.waypoints=[{target: [3.0, 0.0], until: 3.0}]"]
    )
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert r.complete and m["min_barrier"] >= -1e-6 and m["qp"]["solved"] > 0


def test_eigenvalue_barrier_never_satisfiable(tmp_path) -> None:
    rc, out, err = _call(
        ["run", ARM, "--no-video", "--out", tmp_path]
        + ["--set", "barrier.type=eigenvalue", "--set", "barrier.eps=3.0"]
    )
    assert rc == EXIT_USAGE and out == ""
    [line] = _lines(err)
    assert line.startswith(f"mjcbf: error: {ARM}: barrier.eps: 3 can never be satisfied: ")
    assert "choose eps below it" in line
    assert list(tmp_path.iterdir()) == []


def test_needle_start_in_the_singular_set_warns() -> None:
    scn = load_scenario(
        NEEDLE,
        [
            "system.initial_state=[0.0, 0.003, 1.5707963267948966]",
            "controller.path.points=[[0.0, 0.003], [0.0, 0.006]]",
            "simulation.duration=0.1",
        ],
    )
    _, m, setup = simulate_scenario(scn, cbf=True)
    assert setup.warnings == [
        f"{NEEDLE}: system.initial_state: the initial state lies in the singular set (sigma_min "
        "< 1e-12 < barrier.map.threshold 0.001 (m/s)/A): the distance barrier keeps the "
        "needle off the set's surface but cannot drive it out from inside; start outside the "
        "set (metrics: min_sigma)"
    ]
    assert m["warnings"] == setup.warnings


def test_needle_start_near_the_singular_set_recovers() -> None:
    # First-order dynamics (the paper's model, which the QP rows are written for).
    scn = load_scenario(
        NEEDLE, [*NEEDLE_NEAR, "simulation.duration=2.0", "system.dynamics=first_order"]
    )
    r, m, setup = simulate_scenario(scn, cbf=True)
    assert len(setup.warnings) == 1 and "outside the safe set" in setup.warnings[0]
    assert m["initial_min_barrier"] < 0
    rec = m["recovered_at_s"]
    assert isinstance(rec, float) and 0 < rec < 2.0
    assert r.h[r.t >= rec].min() >= -1e-6
    assert m["qp"]["failed"] == 0 and m["qp"]["relaxed"] == 0


# --- no OpenGL -------------------------------------------------------------------------------
def _no_gl_envs() -> list:
    cases = [pytest.param("glx", id="glx-without-display")]
    if ctypes.util.find_library("OSMesa") is None:
        cases.append(pytest.param("osmesa", id="osmesa-missing"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("backend", _no_gl_envs())
def test_no_opengl_writes_the_data_and_says_how_to_skip_video(tmp_path, backend) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = backend
    video = tmp_path / "v.mp4"
    cmd = [sys.executable, "-m", "mjcbf", "run", str(ARM), "--out", str(tmp_path / "runs")]
    cmd += ["--video", str(video), "--set", "simulation.duration=0.2"]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == EXIT_INTERNAL, p.stderr
    assert "Traceback" not in p.stderr and "internal error" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines[-2].startswith("mjcbf: error: offscreen rendering is unavailable (MUJOCO_GL=")
    assert "--no-video" in lines[-2] and "--no-video" in lines[-1]
    run_dir = tmp_path / "runs" / ARM_NAME
    for name in ("rollout.npz", "metrics.json", "joints.png", "barriers.png", "task_path.png"):
        assert (run_dir / name).is_file(), name
    m = _metrics(run_dir)
    assert m["complete"] and "offscreen rendering is unavailable" in m["video"]["unavailable"]
    assert Rollout.load(run_dir / "rollout.npz").steps == 20
    assert not video.exists()
    _no_partial_files(tmp_path)
    if backend == "glx":  # the advice works in the same environment
        p = subprocess.run(
            cmd[:-4] + ["--no-video", "--set", "simulation.duration=0.2"],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == EXIT_OK, p.stderr


# --- interrupts and atomic outputs -----------------------------------------------------------
HOOKS = Path(__file__).resolve().parent / "interrupt_hooks.py"


#: the interrupted runs' video: 2 s of the 10 s run at the scenario's 30 fps, 60 frames (frame:30
#: lands in its middle; the whole run's 300 frames would only make the test slower)
VIDEO_SECONDS, VIDEO_FRAMES = 2.0, 60


def _run_interrupted(tmp_path: Path, where: str, how: str = "SIGINT") -> tuple[int, str]:
    """``mjcbf run`` of the arm with a signal sent at ``where`` (tests/interrupt_hooks.py)."""
    cmd = [sys.executable, str(HOOKS), where, how, "--", "run", str(ARM)]
    cmd += ["--out", str(tmp_path / "runs"), "--video", str(tmp_path / "v.mp4")]
    cmd += ["--set", "video.width=320", "--set", "video.height=240"]
    cmd += ["--set", f"video.duration={VIDEO_SECONDS}"]
    p = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        timeout=180,
        # The child must see SIGINT (a shell's background job inherits it ignored), and a
        # signal to its process group must not reach pytest.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        start_new_session=True,
    )
    return p.returncode, p.stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    "how", ["SIGINT", "SIGTERM", "SIGINT-group"], ids=["ctrl-c", "kill", "ctrl-c-terminal"]
)
def test_interrupt_while_writing_the_video(tmp_path, how) -> None:
    # "SIGINT-group" is what a terminal's Ctrl-C does: ffmpeg gets the signal too.
    # Also the "frame:30" phase of test_interrupt_in_each_phase_leaves_only_whole_files (with
    # SIGINT, "ctrl-c" here), checked here for every signal rather than run twice.
    rc, err = _run_interrupted(tmp_path, "frame:30", how)
    _check_interrupted_in_phase(tmp_path, "frame:30", rc, err)
    assert "interrupted while writing the video" in err
    video, run_dir = tmp_path / "v.mp4", tmp_path / "runs" / ARM_NAME
    assert not video.exists()
    m = _metrics(run_dir)
    assert m["interrupted"] is True and m["video"] == {"path": str(video), "interrupted": True}
    assert m["complete"] is True  # the simulation had finished; only the video did not
    assert Rollout.load(run_dir / "rollout.npz").steps == 1000


@pytest.mark.slow
def test_interrupt_during_simulation_saves_the_steps_so_far(tmp_path, monkeypatch) -> None:
    original = JointSpaceAwareController.compute  # the arm's nominal controller

    def compute(self, t, x):
        if t >= 0.25 - 1e-9:
            raise KeyboardInterrupt
        return original(self, t, x)

    monkeypatch.setattr(JointSpaceAwareController, "compute", compute)
    rc, _, err = _call(["run", ARM, "--out", tmp_path, "--video", tmp_path / "v.mp4"])
    assert rc == EXIT_INTERRUPTED
    run_dir = tmp_path / ARM_NAME
    assert _lines(err) == [
        f"mjcbf: interrupted at t = 0.2500 s; the steps so far are saved in {run_dir}/ "
        "(metrics.json: complete false, interrupted true)"
    ]
    r = Rollout.load(run_dir / "rollout.npz")
    assert r.steps == 25 and r.interrupted and not r.complete
    m = _metrics(run_dir)
    assert m["interrupted"] is True and m["complete"] is False and m["steps"] == 25
    assert m["video"] == {"skipped": "run interrupted"}
    assert not (tmp_path / "v.mp4").exists() and not (tmp_path / f"{ARM_NAME}-nocbf").exists()
    _no_partial_files(tmp_path)


def test_atomic_writes_never_leave_a_truncated_final_file(tmp_path, monkeypatch) -> None:
    target = tmp_path / "metrics.json"
    write_json(target, {"old": True})
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text('{"new": tr')  # half written when the interrupt comes
            raise KeyboardInterrupt
    assert json.loads(target.read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]

    # rollout.npz: interrupted inside numpy's writer
    r = Rollout.load(_saved_rollout(tmp_path))
    path = tmp_path / "rollout.npz"

    def interrupted(fh, **arrays):
        fh.write(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        r.save(tmp_path / "new.npz")
    assert not (tmp_path / "new.npz").exists()
    assert Rollout.load(path).steps == r.steps  # the earlier file is untouched
    _no_partial_files(tmp_path)


def _saved_rollout(tmp_path: Path) -> Path:
    scn = load_scenario(ARM, ["simulation.duration=0.05"])
    r, _, _ = simulate_scenario(scn, cbf=True)
    r.save(tmp_path / "rollout.npz")
    return tmp_path / "rollout.npz"


def _check_complete_file(path: Path) -> None:
    """A file under its final name must be whole: it loads."""
    if path.suffix == ".npz":
        Rollout.load(path)
    elif path.suffix == ".json":
        json.loads(path.read_text())
    elif path.suffix == ".png":
        assert imageio.imread(path).size > 0
    elif path.suffix == ".mp4":
        reader = imageio.get_reader(str(path))
        assert sum(1 for _ in reader) == VIDEO_FRAMES
        reader.close()
    else:
        raise AssertionError(f"unexpected output {path}")


#: where the signal lands -> (the files that exist, what metrics.json of the filtered run says)
PHASES = {
    "startup": (set(), None),
    "step:250": ({"rollout", "plots"}, {"complete": False, "steps": 250}),
    "nominal:250": (
        {"rollout", "nominal"},
        {
            "interrupted_during": "running the nominal comparison",
            "plots": "skipped: run interrupted",
        },
    ),
    "save": ({"rollout", "nominal"}, {"interrupted_during": "writing rollout.npz"}),
    "plots": ({"rollout", "nominal"}, {"plots": "interrupted"}),
    "frame:30": ({"rollout", "nominal", "plots"}, {"interrupted_during": "writing the video"}),
    "metrics": (
        {"rollout", "nominal", "plots", "video"},
        {"interrupted_during": "writing metrics.json", "complete": True},
    ),
}


def _check_interrupted_in_phase(tmp_path: Path, where: str, rc: int, err: str) -> None:
    """Wherever the signal lands, the run exits 130 with one line, every file under a final
    name is complete, no temporary file is left, and once a rollout is saved its
    metrics.json is too, saying what was interrupted (PHASES[where])."""
    assert rc == EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert err.strip().splitlines()[-1].startswith("mjcbf: interrupted")
    _no_partial_files(tmp_path)
    for path in tmp_path.rglob("*"):
        if path.is_file():
            _check_complete_file(path)
    files, expected = PHASES[where]
    run_dir, nominal_dir = tmp_path / "runs" / ARM_NAME, tmp_path / "runs" / f"{ARM_NAME}-nocbf"
    exists = {
        "rollout": (run_dir / "rollout.npz").is_file(),
        "nominal": (nominal_dir / "metrics.json").is_file(),
        "plots": (run_dir / "task_path.png").is_file(),  # the last figure: all of them
        "video": (tmp_path / "v.mp4").is_file(),
    }
    assert {k for k, v in exists.items() if v} == files
    if expected is None:
        assert not (tmp_path / "runs").exists()
        return
    m = _metrics(run_dir)
    assert m["interrupted"] is True
    assert {k: m.get(k) for k in expected} == expected


@pytest.mark.slow
@pytest.mark.parametrize("where", [w for w in PHASES if w != "frame:30"])  # frame:30: above
def test_interrupt_in_each_phase_leaves_only_whole_files(tmp_path, where) -> None:
    rc, err = _run_interrupted(tmp_path, where)
    _check_interrupted_in_phase(tmp_path, where, rc, err)
