"""``mjcbf view``: MuJoCo's interactive viewer on a scenario (live) or a run directory (replay).

``mjcbf view SCENARIO.yaml`` runs the scenario's control loop (nominal controller -> safety
filter -> system step) at real time in MuJoCo's passive viewer; the key ``B`` switches the
barrier filter off and on. ``mjcbf view RUN_DIR`` replays the run's ``rollout.npz`` (its
``qpos``) on the scenario's model at real time. Space pauses either. Time, whether the barrier
is on, sigma_min and the least barrier value are shown in the viewer and printed once per
simulated second.

The viewer draws through GLFW and needs a display: without one the command fails in one line
(exit 1) before anything opens. Nothing here sets ``MUJOCO_GL``; mujoco.viewer is imported only
when a window is about to open, never by ``mjcbf --help`` or by the other commands.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.app.arguments import add_set_argument
from mjcbf.exceptions import NoSolutionFound, ScenarioError

if TYPE_CHECKING:
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout

#: GLFW key codes: a letter's is its upper-case ASCII code
KEY_BARRIER = ord("B")
KEY_PAUSE = ord(" ")
CAMERA_KEYS = "Esc free camera, Tab and Shift+Tab MuJoCo's panels"

FRAME_S = 1.0 / 60.0  # [s] wall time between viewer syncs
MAX_LAG_S = 0.1  # [s] a slower-than-real-time loop drops lag beyond this (it slows down)
PRINT_EVERY_S = 1.0  # [s] of simulated time between status lines
SCREENSHOT_AFTER_S = 0.5  # [s] the last frame is drawn (asynchronously) before the shot
METRICS_MAX_BYTES = 1 << 20

HEADLESS_HINT = "on a headless machine use mjcbf run, which writes a video"


class DisplayUnavailable(RuntimeError):
    """No viewer window can open here (no display, GLFW or OpenGL failed)."""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``view`` on the CLI's subparsers."""
    v = subparsers.add_parser(
        "view",
        help="show a scenario live (B toggles the barrier) or replay a run directory in "
        "MuJoCo's viewer (needs a display)",
    )
    v.add_argument(
        "target",
        type=Path,
        metavar="SCENARIO|RUN_DIR",
        help="a scenario YAML (simulated live) or a run directory written by mjcbf run "
        "(its rollout.npz is replayed)",
    )
    v.add_argument(
        "--scenario",
        type=Path,
        default=None,
        help="replay: the scenario whose model is shown (default: metrics.json's scenario_file)",
    )
    v.add_argument(
        "--duration",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="simulated time to show [s] (default: the scenario's duration, or the whole "
        "recording); then the last state is held until the window is closed",
    )
    v.add_argument("--no-cbf", action="store_true", help="live: start with the barrier off")
    v.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="PNG",
        help="at the end, save the screen as a PNG and close the viewer (for tests and docs)",
    )
    add_set_argument(v)
    return v


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text}")
    return value


# --- what is shown ------------------------------------------------------------------------------
@dataclass
class Status:
    """One moment of a live run or a replay, as the overlay and the status lines show it."""

    t: float  # [s]
    barrier_on: bool
    sigma_min: float
    h: np.ndarray  # barrier values (k,); +inf where a row is unused
    labels: list[str]

    def least_barrier(self) -> tuple[float, str] | None:
        finite = np.isfinite(self.h)
        if not finite.any():
            return None
        i = int(np.argmin(np.where(finite, self.h, np.inf)))
        return float(self.h[i]), self.labels[i] if i < len(self.labels) else f"h[{i}]"

    def rows(self) -> list[tuple[str, str]]:
        least = self.least_barrier()
        return [
            ("time", f"{self.t:.2f} s"),
            ("barrier", "on" if self.barrier_on else "off"),
            ("sigma_min", f"{self.sigma_min:.4g}"),
            ("least h", "none in reach" if least is None else f"{least[0]:.4g} ({least[1]})"),
        ]

    def line(self) -> str:
        return "  ".join(f"{k} {v}" for k, v in self.rows())


class Session:
    """A playhead on simulated time that follows the wall clock (``tick``), pausable; the
    subclasses bring the shown state up to it."""

    def __init__(self, end: float) -> None:
        self.end = end  # [s]
        self.playhead = 0.0  # [s] the simulated time that should be shown now
        self.paused = False
        self.stop_reason = ""  # set when the simulation cannot go on

    @property
    def t(self) -> float:  # [s] the simulated time shown
        raise NotImplementedError

    @property
    def finished(self) -> bool:
        return bool(self.stop_reason) or self.t >= self.end - 1e-9

    def tick(self, wall_dt: float) -> None:
        """Advance by ``wall_dt`` [s] of wall time (nothing while paused)."""
        if not self.paused:
            self.playhead = min(self.playhead + wall_dt, self.end)
        self.catch_up(budget_s=0.8 * max(wall_dt, FRAME_S))

    def catch_up(self, budget_s: float = np.inf) -> None:
        """Bring the shown state up to the playhead, within ``budget_s`` [s] of wall time."""
        raise NotImplementedError

    def key(self, key: int) -> str | None:
        """A key pressed in the viewer; a line to print, or None."""
        if key == KEY_PAUSE:
            self.paused = not self.paused
            return f"{'paused' if self.paused else 'resumed'} at t = {self.t:.2f} s"
        return None

    def status(self) -> Status:
        raise NotImplementedError


class LiveSession(Session):
    """The scenario's control loop, one control step at a time, the barrier switchable.

    A step is ``mjcbf.sim.loop``'s (nominal input, filtered when the barrier is on, then
    ``system.step``), without the recording: with the barrier on throughout, the states are
    the ones ``simulate`` records.
    """

    def __init__(self, setup: Setup, duration: float, barrier_on: bool = True) -> None:
        dt = setup.scenario.control_dt
        super().__init__(end=round(duration / dt) * dt)
        self.setup, self.dt = setup, dt
        self.barrier_on = barrier_on and setup.safety_filter is not None
        self.labels = [label for b in setup.barriers for label in b.labels]
        self.steps = 0
        from mjcbf.sim.faults import FaultInjector

        # the scenario's faults, as mjcbf run applies them (the viewer shows setup.system)
        self.faults = FaultInjector.of(setup.scenario.faults, setup.system.n_input)
        self.plant = setup.plant or setup.system

    @property
    def t(self) -> float:
        return self.steps * self.dt

    def key(self, key: int) -> str | None:
        if key != KEY_BARRIER:
            return super().key(key)
        if self.setup.safety_filter is None:
            return "this scenario has no barrier filter to switch"
        self.barrier_on = not self.barrier_on
        return f"barrier {'on' if self.barrier_on else 'off'} at t = {self.t:.2f} s"

    def catch_up(self, budget_s: float = np.inf) -> None:
        start = time.perf_counter()
        while not self.finished and self.t + self.dt / 2 <= self.playhead:
            self.step()
            if time.perf_counter() - start > budget_s:
                break
        # Slower than real time: show it slower rather than fall ever further behind.
        self.playhead = min(self.playhead, self.t + MAX_LAG_S)

    def _inputs(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, h): the input to apply at state x and the barrier values there."""
        s = self.setup
        u_ref, _ = s.controller.compute(self.t, x)
        if self.barrier_on:
            assert s.safety_filter is not None
            res = s.safety_filter.filter(x, u_ref)
            return res.u, res.h
        return u_ref, self._barrier_values(x)

    def _barrier_values(self, x: np.ndarray) -> np.ndarray:
        values = [b.evaluate(self.setup.system, x).h for b in self.setup.barriers]
        return np.concatenate(values) if values else np.zeros(0)

    def step(self) -> None:
        """One control step; sets ``stop_reason`` instead where the run cannot go on."""
        plant, t = self.plant, self.t
        x = plant.state()
        if not np.isfinite(x).all():
            self.stop_reason = f"non-finite state at t = {t:.4f} s: {x.tolist()}"
            return
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                u, _ = self._inputs(x if self.faults is None else self.faults.measure(x))
            except NoSolutionFound as exc:
                self.stop_reason = f"QP failed at t = {t:.4f} s: {exc}"
                return
            if not np.isfinite(u).all():
                self.stop_reason = f"non-finite input at t = {t:.4f} s"
                return
            plant.step(u if self.faults is None else self.faults.actuate(u), self.dt)
            if plant is not self.setup.system:  # shown: the model at the plant's joints
                self.setup.system.set_state(plant.state())
        self.steps += 1

    def status(self) -> Status:
        from mjcbf.systems.linalg import singular_values

        x = self.setup.system.state()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            h = self._barrier_values(x) if np.isfinite(x).all() else np.zeros(0)
            phi = self.setup.system.compute_phi(x)
            sigma = float(singular_values(phi)[-1]) if np.isfinite(phi).all() else np.nan
        return Status(self.t, self.barrier_on, sigma, h, self.labels)


class ReplaySession(Session):
    """A recorded rollout shown at its own times: sample i at t[i]."""

    def __init__(self, rollout: Rollout, data: Any, model: Any, duration: float | None) -> None:
        last = float(rollout.t[-1])
        super().__init__(end=last if duration is None else min(duration, last))
        self.rollout, self.data, self.model = rollout, data, model
        self.filtered = bool(np.isfinite(rollout.filter_time_us).any())
        self.index = -1
        self.catch_up()

    @property
    def t(self) -> float:
        return float(self.rollout.t[self.index])

    def key(self, key: int) -> str | None:
        if key == KEY_PAUSE and self.finished:  # at the end: from the start again
            self.playhead, self.paused = 0.0, False
            self.catch_up()
            return "replaying from the start"
        return super().key(key)

    def catch_up(self, budget_s: float = np.inf) -> None:
        import mujoco

        i = int(np.searchsorted(self.rollout.t, self.playhead + 1e-9, side="right")) - 1
        i = min(max(i, 0), self.rollout.steps - 1)
        if i != self.index:
            self.index = i
            self.data.qpos[:] = self.rollout.qpos[i]
            mujoco.mj_forward(self.model, self.data)

    def status(self) -> Status:
        r, i = self.rollout, self.index
        h = r.h[i] if r.h.ndim == 2 else np.zeros(0)
        return Status(self.t, self.filtered, float(r.sigma_min[i]), h, r.barrier_labels)


# --- the command ---------------------------------------------------------------------------------
def run_view(args: argparse.Namespace) -> int:
    """``mjcbf view``: the arguments are checked first (exit 2), then the display (exit 1)."""
    from mjcbf.app.cli import EXIT_INTERNAL

    target: Path = args.target
    if target.is_dir():
        return _replay(args)
    if not target.exists():
        raise ScenarioError(
            f"{target}: no such file or directory; mjcbf view takes a scenario file or a run "
            "directory (with rollout.npz)"
        )
    if args.scenario is not None:
        raise ScenarioError(f"--scenario is for replaying a run directory; {target} is a file")
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    scn = load_scenario(target, args.overrides)
    probe = _probe_system(scn)
    try:
        check_display(probe.model)
    except DisplayUnavailable as exc:
        print(f"mjcbf: error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    setup = build(scn, cbf=True)
    for note in setup.notes:
        print(f"mjcbf: {note}", file=sys.stderr)
    for warning in setup.warnings:
        print(f"mjcbf: warning: {warning}", file=sys.stderr)
    session = LiveSession(setup, args.duration or scn.duration, barrier_on=not args.no_cbf)
    print(
        f"mjcbf view: {scn.name} live, {session.end:g} s at real time; keys: B barrier on/off, "
        f"space pause, {CAMERA_KEYS}; close the window to quit"
    )
    system = setup.system
    return _show(
        system.model, system.data, session, _camera(scn, system.model), args.screenshot,
        _in_scene(scn, system.model),
    )  # fmt: skip


def _in_scene(scn: Scenario, model: Any) -> Any:
    """The model shown: the scenario's file with a floor and a light where it ships none."""
    from mjcbf.app.scene import model_in_scene

    return model_in_scene(getattr(scn.system, "model", None), model, simplify=False)


def _probe_system(scn: Scenario) -> Any:
    """The scenario's system, refused (as a user error) when it has no MuJoCo model."""
    system = scn.case.build_system(scn)
    if system.model is None or system.data is None:
        raise ScenarioError(
            f"{scn.file}: system type '{scn.system_type}' has no MuJoCo model to show; "
            "mjcbf view needs one"
        )
    return system


def _replay(args: argparse.Namespace) -> int:
    from mjcbf.app.cli import EXIT_INTERNAL
    from mjcbf.scenario import load_scenario

    run_dir: Path = args.target
    if args.no_cbf:
        raise ScenarioError(f"--no-cbf is for a live view; {run_dir} is replayed as recorded")
    rollout = _load_rollout(run_dir)
    scn = load_scenario(args.scenario or _scenario_of(run_dir), args.overrides)
    system = _probe_system(scn)
    nq = system.model.nq
    if rollout.qpos.ndim != 2 or rollout.qpos.shape[1] != nq:
        cols = rollout.qpos.shape[1] if rollout.qpos.ndim == 2 else "no"
        raise ScenarioError(
            f"{run_dir / 'rollout.npz'}: qpos has {cols} columns, the model of {scn.file} has "
            f"nq = {nq}; pass --scenario with the scenario this run was made from"
        )
    try:
        check_display(system.model)
    except DisplayUnavailable as exc:
        print(f"mjcbf: error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    session = ReplaySession(rollout, system.data, system.model, args.duration)
    barrier = "with the barrier" if session.filtered else "without the barrier"
    print(
        f"mjcbf view: replaying {run_dir} ({rollout.steps} steps, {session.end:g} s, "
        f"{barrier}); keys: space pause (at the end: from the start), {CAMERA_KEYS}; close "
        "the window to quit"
    )
    return _show(
        system.model, system.data, session, _camera(scn, system.model), args.screenshot,
        _in_scene(scn, system.model),
    )  # fmt: skip


def _load_rollout(run_dir: Path) -> Rollout:
    from mjcbf.sim.rollout import Rollout
    from mjcbf.storage.files import not_regular

    path = run_dir / "rollout.npz"
    if not path.exists():
        raise ScenarioError(
            f"{run_dir}: not a run directory (no rollout.npz); mjcbf view takes a scenario "
            "file or a run directory written by mjcbf run"
        )
    reason = not_regular(path)
    if reason is not None:
        raise ScenarioError(f"{path}: {reason}")
    try:
        rollout = Rollout.load(path)
        rollout.t, rollout.qpos = np.asarray(rollout.t, float), np.asarray(rollout.qpos, float)
    except Exception as exc:  # a truncated or foreign file: numpy and zipfile raise many types
        raise ScenarioError(f"{path}: cannot be read ({type(exc).__name__}: {exc})") from None
    if rollout.steps == 0:
        raise ScenarioError(f"{path}: no steps to replay")
    if len(rollout.qpos) != rollout.steps or not np.isfinite(rollout.t).all():
        raise ScenarioError(f"{path}: t and qpos do not match (not a rollout mjcbf wrote?)")
    return rollout


def _scenario_of(run_dir: Path) -> Path:
    """The scenario file a run directory's metrics.json names."""
    from mjcbf.storage.files import FileRefused, read_capped

    path = run_dir / "metrics.json"
    try:
        metrics = json.loads(read_capped(path, METRICS_MAX_BYTES, "metrics files"))
        name = metrics["scenario_file"]
        if not isinstance(name, str):
            raise TypeError
    except FileRefused as exc:
        raise ScenarioError(f"{path}: {exc.reason}; pass --scenario SCENARIO") from None
    except (ValueError, KeyError, TypeError):
        raise ScenarioError(
            f"{path}: no scenario_file (not written by mjcbf run?); pass --scenario SCENARIO"
        ) from None
    if not Path(name).is_file():
        raise ScenarioError(
            f"{path}: scenario_file {name!r} is not a file here (relative names are read from "
            "the folder mjcbf run ran in); pass --scenario SCENARIO"
        )
    return Path(name)


def _camera(scn: Scenario, model: Any) -> int:
    """The scenario's video camera (-1: MuJoCo's free camera)."""
    import mujoco

    if scn.video.camera is None:
        return -1
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, scn.video.camera))


# --- the display and the viewer ----------------------------------------------------------------
def check_display(model: Any) -> None:
    """Raise DisplayUnavailable unless a GLFW window with MuJoCo's render context can open.

    The viewer opens its window on a thread of its own, where a failure would leave
    ``launch_passive`` waiting forever; so the same steps are tried here first.
    """
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise DisplayUnavailable(
            f"mjcbf view needs a display (DISPLAY is not set); {HEADLESS_HINT}"
        )
    try:
        import glfw
        import mujoco
        import mujoco.viewer  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - no glfw, or no GLFW library
        raise DisplayUnavailable(
            f"mjcbf view needs MuJoCo's viewer, which cannot load ({type(exc).__name__}: {exc})"
        ) from None
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # pyglfw reports errors as warnings
        warnings.simplefilter("always")
        problem = None
        try:
            if not glfw.init():
                problem = "GLFW cannot initialize"
            else:
                problem = _try_window(glfw, mujoco, model)
        except Exception as exc:  # noqa: BLE001 - GLFWError, where pyglfw is set to raise
            problem = f"GLFW failed ({_glfw_message(exc)})"
        finally:
            glfw.terminate()
    if problem is not None:
        why = "; ".join(_glfw_message(w.message) for w in caught[:2])
        raise DisplayUnavailable(
            f"mjcbf view needs a display ({problem}{': ' + why if why else ''}); {HEADLESS_HINT}"
        )


def _glfw_message(warning: Any) -> str:
    """pyglfw's GLFWError text without its wrapping: "(65550) b'X11: ...'" -> 'X11: ...'."""
    import re

    text = str(warning)
    found = re.fullmatch(r"\(\d+\) b(['\"])(.*)\1", text, flags=re.DOTALL)
    return found.group(2) if found else text


def _try_window(glfw: Any, mujoco: Any, model: Any) -> str | None:
    glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
    window = glfw.create_window(64, 64, "mjcbf", None, None)
    glfw.default_window_hints()
    if not window:
        return "GLFW cannot open a window"
    try:
        glfw.make_context_current(window)
        mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150).free()
    except Exception as exc:  # noqa: BLE001 - mjr_makeContext raises FatalError
        return f"no OpenGL context for MuJoCo ({exc})"
    finally:
        glfw.make_context_current(None)
        glfw.destroy_window(window)
    return None


def _show(
    model: Any,
    data: Any,
    session: Session,
    camera: int,
    screenshot: Path | None,
    shown: Any = None,
) -> int:
    """The viewer loop: keys, the session up to the wall clock, an overlay, ~60 syncs a second;
    until the window closes (or, with ``screenshot``, the end is shown and saved). ``shown``:
    the model displayed in place of ``model`` (the same positions in a scene), its data
    following ``data`` at each sync; without a named ``camera`` the view frames the robot."""
    import queue
    import threading

    import mujoco
    import mujoco.viewer

    from mjcbf.app.cli import EXIT_INTERNAL, EXIT_OK
    from mjcbf.app.render import fit_free_camera

    shown = model if shown is None else shown
    view_data = data if shown is model else mujoco.MjData(shown)

    def mirror() -> None:
        if view_data is not data:
            view_data.qpos[:] = data.qpos
            view_data.mocap_pos[:] = data.mocap_pos
            view_data.mocap_quat[:] = data.mocap_quat
            mujoco.mj_forward(shown, view_data)

    mirror()
    keys: queue.SimpleQueue[int] = queue.SimpleQueue()
    before = set(threading.enumerate())
    try:
        viewer = mujoco.viewer.launch_passive(
            shown, view_data, key_callback=keys.put, show_left_ui=False, show_right_ui=False
        )
    except RuntimeError as exc:  # e.g. macOS outside mjpython
        print(f"mjcbf: error: MuJoCo's viewer cannot open here ({exc})", file=sys.stderr)
        return EXIT_INTERNAL
    threads = [t for t in threading.enumerate() if t not in before]  # the viewer's own
    rc = EXIT_OK
    try:
        with viewer.lock():
            if camera >= 0:
                viewer.cam.type, viewer.cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, camera
            else:  # the robot in the middle of the window, filling it
                rect = getattr(viewer, "viewport", None)
                aspect = rect.width / rect.height if rect is not None and rect.height else 1.6
                fit_free_camera(
                    shown, [np.array(data.qpos)], viewer.cam, 1.5, aspect
                )  # room to move
        last, next_print, ended_at, printed = time.perf_counter(), 0.0, None, ""
        while viewer.is_running():
            while not keys.empty():
                said = session.key(keys.get())
                if said:
                    print(f"mjcbf view: {said}", flush=True)
            now = time.perf_counter()
            with viewer.lock():  # the viewer's panels (reset, sliders) write data too
                session.tick(now - last)
                mirror()
            last = now
            status = session.status()
            if hasattr(viewer, "set_texts"):  # mujoco >= 3.3
                left, right = zip(*status.rows(), strict=True)
                viewer.set_texts((None, None, "\n".join(left), "\n".join(right)))
            viewer.sync()
            due = session.t >= next_print - 1e-9 or (session.finished and ended_at is None)
            if due and status.line() != printed:
                printed = status.line()
                print(f"  {printed}", flush=True)
                next_print = (np.floor(session.t / PRINT_EVERY_S + 1e-9) + 1) * PRINT_EVERY_S
            if session.finished and ended_at is None:
                ended_at = now
                if session.stop_reason:
                    print(f"mjcbf: simulation stopped: {session.stop_reason}", file=sys.stderr)
                    rc = EXIT_INTERNAL
                if screenshot is None:
                    print("mjcbf view: the end; close the window to quit", flush=True)
            elif not session.finished:
                ended_at = None
            if screenshot is not None and ended_at is not None:
                if now - ended_at >= SCREENSHOT_AFTER_S:
                    if not save_screenshot(screenshot):
                        rc = EXIT_INTERNAL
                    break
            time.sleep(max(0.0, FRAME_S - (time.perf_counter() - now)))
    finally:
        viewer.close()
        for t in threads:  # a process that exits while the window closes may crash (X errors)
            t.join(timeout=10)
    return rc


def save_screenshot(path: Path) -> bool:
    """The screen as a PNG at ``path`` (written atomically); False, with one line, if it could
    not be captured."""
    from mjcbf.storage.io import atomic_path

    try:
        from PIL import ImageGrab

        image = ImageGrab.grab()
        with atomic_path(path) as tmp:
            image.save(tmp, format="PNG")
    except Exception as exc:  # noqa: BLE001 - Pillow without XCB, no X server, a write error
        print(
            f"mjcbf: error: --screenshot {path}: the screen could not be saved "
            f"({type(exc).__name__}: {exc})",
            file=sys.stderr,
        )
        return False
    print(f"wrote {path}")
    return True
