"""``mjcbf view``: the live loop and the replay without a window, the one-line errors (no
display: exit 1; bad arguments: exit 2), and the viewer itself under Xvfb with a screenshot."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjcbf.app.cli import EXIT_INTERNAL, EXIT_OK, EXIT_USAGE, main
from mjcbf.app.view import KEY_BARRIER, KEY_PAUSE, LiveSession, ReplaySession, Status
from mjcbf.scenario import load_scenario
from mjcbf.scenario.build import build
from mjcbf.sim.loop import simulate
from mjcbf.sim.rollout import Rollout

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = ROOT / "scenarios" / "two_link_singularity.yaml"
THREE_LINK = ROOT / "scenarios" / "three_link_singularity.yaml"
NO_DISPLAY = (
    "mjcbf: error: mjcbf view needs a display (DISPLAY is not set); on a headless machine use "
    "mjcbf run, which writes a video\n"
)


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """runs/two_link_singularity/ as ``mjcbf run --no-video`` writes it."""
    out = tmp_path_factory.mktemp("runs")
    rc, _, err = _call(["run", TWO_LINK, "--no-video", "--out", out])
    assert rc == EXIT_OK, err
    return out / "two_link_singularity"


@pytest.fixture
def headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


# --- the live loop and the replay, without a window --------------------------------------------
def test_the_live_loop_is_the_simulated_one():
    """With the barrier on throughout, the live steps reach the states simulate() records;
    with it off, those of the nominal run."""
    scn = load_scenario(TWO_LINK)
    for cbf in (True, False):
        reference = build(scn, cbf=cbf)
        r = simulate(
            reference.system,
            reference.controller,
            2.0,
            scn.control_dt,
            safety_filter=reference.safety_filter,
            monitor_barriers=reference.barriers,
        )
        live = LiveSession(build(scn, cbf=True), duration=2.0, barrier_on=cbf)
        states = []
        for _ in range(r.steps):
            states.append(live.setup.system.state())
            live.step()
        # the same steps to rounding (states in rad; a tolerance, not bit equality)
        np.testing.assert_allclose(np.array(states), r.x, rtol=0, atol=1e-12)
        assert live.finished and not live.stop_reason and live.t == pytest.approx(2.0)
        status = live.status()
        assert status.barrier_on is cbf and status.labels == ["lambda_1"]
        # the status is that of the state reached: sigma_min of phi there, the closed form's h
        x = live.setup.system.state()
        sigma = np.linalg.svd(live.setup.system.compute_phi(x), compute_uv=False)[-1]
        assert status.sigma_min == pytest.approx(sigma, rel=1e-12)


def test_keys_switch_the_barrier_and_pause():
    live = LiveSession(build(load_scenario(TWO_LINK)), duration=10.0)
    assert live.barrier_on
    live.tick(0.5)  # half a second of wall time: 50 control steps
    assert live.steps == 50
    assert live.key(KEY_BARRIER) == "barrier off at t = 0.50 s" and not live.barrier_on
    assert live.key(KEY_PAUSE) == "paused at t = 0.50 s"
    live.tick(0.5)
    assert live.steps == 50  # paused: no step
    assert live.key(KEY_PAUSE) == "resumed at t = 0.50 s"
    live.tick(0.25)
    assert live.steps == 75 and live.status().barrier_on is False
    assert live.key(KEY_BARRIER) == "barrier on at t = 0.75 s" and live.barrier_on
    assert live.key(ord("Q")) is None  # MuJoCo's own keys are left to the viewer
    live.playhead = 5.0  # far behind, and no wall time left to catch up: the lag is dropped
    live.catch_up(budget_s=0.0)
    assert live.steps == 76 and live.playhead == pytest.approx(0.76 + 0.1)


def test_a_live_run_stops_where_the_simulation_cannot_go_on():
    live = LiveSession(build(load_scenario(TWO_LINK)), duration=1.0)
    live.setup.system.set_state(np.array([np.nan, 0.0]))
    live.tick(0.1)
    assert live.finished and live.steps == 0
    assert live.stop_reason == "non-finite state at t = 0.0000 s: [nan, 0.0]"


def test_the_replay_shows_each_recorded_step_at_its_time(run_dir):
    import mujoco

    r = Rollout.load(run_dir / "rollout.npz")
    scn = load_scenario(TWO_LINK)
    system = scn.case.build_system(scn)
    replay = ReplaySession(r, system.data, system.model, duration=None)
    assert replay.index == 0 and replay.end == pytest.approx(r.t[-1]) and replay.filtered
    replay.tick(1.234)
    assert replay.index == 123
    np.testing.assert_array_equal(system.data.qpos, r.qpos[123])
    site = mujoco.mj_name2id(system.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    np.testing.assert_allclose(system.data.site_xpos[site][:2], r.z[123], atol=1e-12)
    s = replay.status()
    assert (s.t, s.sigma_min, s.h.tolist()) == (r.t[123], r.sigma_min[123], r.h[123].tolist())
    replay.tick(100.0)
    assert replay.finished and replay.index == r.steps - 1
    assert replay.key(KEY_PAUSE) == "replaying from the start" and replay.index == 0


def test_the_status_names_the_least_barrier():
    s = Status(1.5, True, 0.25, np.array([0.3, np.inf, -0.01]), ["a", "b", "c"])
    assert s.least_barrier() == (-0.01, "c")
    assert s.line() == "time 1.50 s  barrier on  sigma_min 0.25  least h -0.01 (c)"
    none = Status(0.0, False, 0.1, np.array([np.inf]), ["far"])
    assert none.least_barrier() is None and "least h none in reach" in none.line()


# --- errors, without a display -----------------------------------------------------------------
def test_no_display_is_one_line_and_exit_1(headless, run_dir):
    assert _call(["view", TWO_LINK])[::2] == (EXIT_INTERNAL, NO_DISPLAY)
    assert _call(["view", run_dir])[::2] == (EXIT_INTERNAL, NO_DISPLAY)


def test_a_display_without_a_server_is_one_line_and_exit_1(monkeypatch):
    free = next(n for n in range(150, 250) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    monkeypatch.setenv("DISPLAY", f":{free}")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rc, _, err = _call(["view", TWO_LINK])
    assert rc == EXIT_INTERNAL and err.count("\n") == 1
    assert err.startswith("mjcbf: error: mjcbf view needs a display (GLFW cannot initialize")
    assert err.endswith("); on a headless machine use mjcbf run, which writes a video\n")


def test_bad_arguments_are_one_line_and_exit_2(headless, run_dir, tmp_path):
    """Checked before the display, so these hold on a headless machine too."""
    missing = tmp_path / "nope.yaml"
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = {
        (missing,): f"{missing}: no such file or directory; mjcbf view takes a scenario file or "
        "a run directory (with rollout.npz)",
        (empty,): f"{empty}: not a run directory (no rollout.npz); mjcbf view takes a scenario "
        "file or a run directory written by mjcbf run",
        (TWO_LINK, "--scenario", TWO_LINK): "--scenario is for replaying a run directory; "
        f"{TWO_LINK} is a file",
        (run_dir, "--scenario", THREE_LINK): f"{run_dir / 'rollout.npz'}: qpos has 2 columns, "
        f"the model of {THREE_LINK} has nq = 3; pass --scenario with the scenario this run "
        "was made from",
    }
    cases[(run_dir, "--no-cbf")] = f"--no-cbf is for a live view; {run_dir} is replayed as recorded"
    no_metrics = tmp_path / "no_metrics"
    no_metrics.mkdir()
    shutil.copy(run_dir / "rollout.npz", no_metrics)
    cases[(no_metrics,)] = (
        f"{no_metrics / 'metrics.json'}: file not found; pass --scenario SCENARIO"
    )
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.copy(run_dir / "rollout.npz", moved)
    (moved / "metrics.json").write_text(json.dumps({"scenario_file": "gone/scenario.yaml"}))
    cases[(moved,)] = (
        f"{moved / 'metrics.json'}: scenario_file 'gone/scenario.yaml' is not a file here "
        "(relative names are read from the folder mjcbf run ran in); pass --scenario SCENARIO"
    )
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "rollout.npz").write_bytes(b"PK\x03\x04 not a zip")
    cases[(broken, "--scenario", TWO_LINK)] = f"{broken / 'rollout.npz'}: cannot be read ("
    for argv, message in cases.items():
        rc, out, err = _call(["view", *argv])
        assert rc == EXIT_USAGE, (argv, err)
        assert err.startswith(f"mjcbf: error: {message}") and err.count("\n") == 1, err
    err_buf = io.StringIO()
    with pytest.raises(SystemExit) as exited, contextlib.redirect_stderr(err_buf):
        main(["view", str(TWO_LINK), "--duration", "0"])
    assert exited.value.code == EXIT_USAGE
    assert err_buf.getvalue().endswith(
        "mjcbf view: error: argument --duration: must be a finite number of seconds > 0, got 0\n"
    )


# --- the viewer under Xvfb ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def xvfb():
    """A private X server (Xvfb picks a free display number); skipped where Xvfb is missing."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb binary (apt-get install xvfb): the viewer needs an X display")
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as fh:
        number = fh.readline().strip()
    if not number:
        server.kill()
        pytest.skip("Xvfb did not start")
    yield f":{number}"
    server.terminate()
    server.wait(timeout=10)


def _view(display: str, *argv, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    env.update(DISPLAY=display, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "mjcbf", "view", *map(str, argv)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _assert_shows_the_arm(png: Path) -> None:
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB")).astype(float)
    assert image.shape == (768, 1024, 3)
    assert image.std() > 20  # not blank
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    arm = (r > b + 60) & (r > g + 20)  # the links' material, rgba 0.96 0.62 0.22, shaded
    assert arm.sum() > 300, arm.sum()


@pytest.mark.slow
def test_live_view_under_xvfb(xvfb, tmp_path):
    shot = tmp_path / "live.png"
    p = _view(xvfb, TWO_LINK, "--duration", "1.0", "--screenshot", shot)
    assert p.returncode == EXIT_OK, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("mjcbf view: two_link_singularity live, 1 s at real time; keys: B")
    assert lines[1].startswith("  time 0.00 s  barrier on  sigma_min 0.4261  least h 0.1316")
    assert lines[-2].startswith("  time 1.00 s  barrier on")
    assert lines[-1] == f"wrote {shot}"
    _assert_shows_the_arm(shot)


@pytest.mark.slow
def test_a_live_run_that_stops_exits_1_under_xvfb(xvfb, tmp_path):
    """A singular start without slack: the first QP fails, the state is held, exit 1."""
    shot = tmp_path / "stopped.png"
    start = "system.initial_state=[0.3, 0.0]"
    p = _view(xvfb, TWO_LINK, "--set", start, "--duration", "0.5", "--screenshot", shot)
    assert p.returncode == EXIT_INTERNAL, p.stderr
    assert "mjcbf: simulation stopped: QP failed at t = 0.0000 s: CBF-QP not solved" in p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 3 and lines[1].startswith("  time 0.00 s  barrier on  sigma_min ")
    assert lines[2] == f"wrote {shot}"


@pytest.mark.slow
def test_replay_under_xvfb(xvfb, run_dir, tmp_path):
    shot = tmp_path / "replay.png"
    r = Rollout.load(run_dir / "rollout.npz")
    # the run was made from an absolute scenario path: metrics.json's scenario_file finds it
    p = _view(xvfb, run_dir, "--duration", "1.0", "--screenshot", shot)
    assert p.returncode == EXIT_OK, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0] == (
        f"mjcbf view: replaying {run_dir} (1000 steps, 1 s, with the barrier); keys: space "
        "pause (at the end: from the start), Esc free camera, Tab and Shift+Tab MuJoCo's "
        "panels; close the window to quit"
    )
    end = f"  time 1.00 s  barrier on  sigma_min {r.sigma_min[100]:.4g}  least h {r.h[100, 0]:.4g}"
    assert lines[-2] == end + " (lambda_1)" and lines[-1] == f"wrote {shot}"
    _assert_shows_the_arm(shot)


@pytest.mark.slow
def test_the_barrier_key_under_xvfb(xvfb, tmp_path):
    """B pressed in the window switches the barrier off (xdotool types it)."""
    if shutil.which("xdotool") is None:
        pytest.skip("no xdotool binary (apt-get install xdotool) to press a key")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    env.update(DISPLAY=xvfb, PYTHONPATH=str(ROOT))
    argv = ["view", TWO_LINK, "--duration", "3.0", "--screenshot", tmp_path / "key.png"]
    viewer = subprocess.Popen(
        [sys.executable, "-m", "mjcbf", *map(str, argv)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # --sync waits until the window is shown; the loop then runs 3 s at real time. Focus
        # can still fail while the window is being mapped: try again.
        find = ["xdotool", "search", "--sync", "--onlyvisible", "--name", "MuJoCo"]
        for _ in range(20):
            focus = subprocess.run([*find, "windowfocus", "--sync"], env=env, timeout=120)
            if focus.returncode == 0:
                break
        assert focus.returncode == 0
        subprocess.run(["xdotool", "key", "b"], env=env, timeout=30, check=True)
        out, err = viewer.communicate(timeout=240)
    finally:
        viewer.kill()
    assert viewer.returncode == EXIT_OK, err
    assert "mjcbf view: barrier off at t = " in out
    assert out.splitlines()[-2].startswith("  time 3.00 s  barrier off")
