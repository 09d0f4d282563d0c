"""One scenario run end to end: simulate (with and without the barrier), write data and video."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mjcbf import __version__
from mjcbf.app.background import Background
from mjcbf.app.presenters.base import presenter_for
from mjcbf.exceptions import OutputError, ScenarioError, VideoUnavailable
from mjcbf.scenario.budgets import check_video_work
from mjcbf.scenario.build import Setup, build
from mjcbf.scenario.model import Scenario
from mjcbf.sim.faults import FaultInjector
from mjcbf.sim.loop import simulate
from mjcbf.sim.metrics import EFFECT_KEYS, compute_metrics, effect_metrics, spike_ratio
from mjcbf.sim.rollout import Rollout
from mjcbf.storage.io import (
    check_target,
    checkpoint,
    interrupt_handled,
    interrupts_held,
    write_json,
)
from mjcbf.storage.lock import FolderLock


@dataclass
class RunOutput:
    out_dir: Path
    rollout: Rollout
    metrics: dict
    nominal: Rollout | None = None
    video: Path | None = None
    files: list[Path] = field(default_factory=list)
    #: wall time [s] of each phase of the run, by key ``simulate_s`` (both runs), ``plots_s``
    #: and ``video_s``
    phase_s: dict[str, float] = field(default_factory=dict)
    #: render time of each video frame [ns] (rasterization and read-back)
    render_times_ns: list[int] = field(default_factory=list)


def run_name(scn: Scenario, cbf: bool) -> str:
    return scn.name if cbf else f"{scn.name}-nocbf"


def simulate_scenario(scn: Scenario, cbf: bool) -> tuple[Rollout, dict, Setup]:
    """Build fresh objects and simulate; returns (rollout, metrics, setup)."""
    return simulate_setup(scn, build(scn, cbf=cbf), cbf)


def simulate_setup(scn: Scenario, setup: Setup, cbf: bool) -> tuple[Rollout, dict, Setup]:
    """Simulate the built ``setup`` of ``scn``; returns (rollout, metrics, setup)."""
    t0 = time.perf_counter()
    rollout = simulate(
        setup.system,
        setup.controller,
        scn.duration,
        scn.control_dt,
        safety_filter=setup.safety_filter,
        monitor_barriers=setup.barriers,
        faults=FaultInjector.of(scn.faults, setup.system.n_input),
        plant=setup.plant,
    )
    wall = time.perf_counter() - t0
    return rollout, run_metrics(scn, setup, rollout, cbf, wall), setup


def run_metrics(scn: Scenario, setup: Setup, rollout: Rollout, cbf: bool, wall: float) -> dict:
    """metrics.json of one run (the keys are a public interface)."""
    system = setup.system
    if system.task_error_is_difference:  # the same subtraction, all rows at once
        task_error = rollout.z_ref - rollout.z
    else:
        task_error = np.array(
            [system.task_error(zr, z) for zr, z in zip(rollout.z_ref, rollout.z, strict=True)]
        ).reshape(rollout.z.shape)
    metrics = compute_metrics(
        rollout, scn.name, cbf, scn.controller.reference.segment_ends, task_error=task_error
    )
    metrics.update(scn.case.extra_metrics(scn, setup, rollout))
    for key, value in effect_metrics(
        rollout,
        float(np.sqrt(scn.barrier.eps)) if scn.barrier.eps else None,
        system.state_limits(),
        input_limit(scn, system),
    ).items():
        metrics.setdefault(key, value)  # a case's own (the needle's map threshold) first
    metrics["wall_time_s"] = wall
    metrics["real_time_factor"] = rollout.steps * rollout.dt / wall if wall > 0 else None
    metrics["scenario_file"] = str(scn.file)
    metrics["mjcbf_version"] = __version__
    if setup.safety_filter is not None:
        metrics["filter"] = setup.safety_filter.describe()
    metrics["eps"] = scn.barrier.eps
    metrics["interrupted"] = bool(rollout.interrupted)
    metrics["warnings"] = list(setup.warnings)
    metrics["warnings"] += scn.case.run_warnings(scn, setup, metrics)
    metrics.update(recovery_metrics(rollout))
    if scn.faults is not None:
        metrics["faults"] = scn.faults.describe()
    return metrics


def input_limit(scn: Scenario, system: Any = None) -> np.ndarray | None:
    """The inputs' limits [input units]: the system's own bounds (a torque plant's motors),
    else the velocity box, else the larger bound of each input; None without any."""
    own = getattr(system, "input_bounds", lambda: None)()
    if own is not None:
        return np.maximum(np.abs(own[0]), np.abs(own[1]))
    flt = scn.filter
    if flt.velocity_limit is not None:
        return np.asarray(flt.velocity_limit, dtype=float)
    if flt.input_lower is None and flt.input_upper is None:
        return None
    lo = np.abs(flt.input_lower) if flt.input_lower is not None else 0.0
    hi = np.abs(flt.input_upper) if flt.input_upper is not None else 0.0
    return np.asarray(np.maximum(lo, hi), dtype=float)


def recovery_metrics(r: Rollout) -> dict:
    """For a start outside the safe set: the initial margin and when every barrier held again."""
    if not r.steps or not r.h.size:
        return {}
    worst = r.h.min(axis=1)
    out: dict[str, Any] = {"initial_min_barrier": float(worst[0])}
    if worst[0] < 0:
        safe = np.flatnonzero(worst >= 0)
        out["recovered_at_s"] = float(r.t[safe[0]]) if safe.size else None
    return out


class _Run:
    """The state of one ``run_scenario`` call, its steps as methods."""

    def __init__(self, scn: Scenario, out_root: Path, cbf: bool, log: TextIO) -> None:
        self.scn, self.out_root, self.cbf, self.log = scn, out_root, cbf, log
        self.phase_s = {"simulate_s": 0.0, "plots_s": 0.0, "video_s": 0.0}
        #: locks a run folder and removes its old metrics.json (run_scenario sets it)
        self.claim: Callable[[Path], None] = lambda folder: None
        #: the nominal run's (rollout, metrics), being simulated beside the filtered one
        self._nominal: Background[tuple[Rollout, dict]] | None = None

    def interrupted(self, during: str) -> None:
        self.metrics["interrupted"] = True
        self.metrics.setdefault("interrupted_during", during)

    def folders(self) -> list[Path]:
        """The run folders this run writes: its own, and with the barrier the nominal's."""
        names = [run_name(self.scn, self.cbf)] + ([run_name(self.scn, False)] if self.cbf else [])
        return [self.out_root / name for name in names]

    def simulate(self) -> None:
        """Build, claim the run's folder (after the build: a refused scenario writes nothing),
        then simulate. With the barrier, the nominal run is built too and simulated at the
        same time in a forked process (:mod:`mjcbf.app.background`; it writes nothing)."""
        t0 = time.perf_counter()
        setup = build(self.scn, cbf=self.cbf)
        self.claim(self.out_root / run_name(self.scn, self.cbf))
        if self.cbf:
            scn, nominal_setup = self.scn, build(self.scn, cbf=False, check=False)
            self._nominal = Background(lambda: simulate_setup(scn, nominal_setup, False)[:2])
        try:
            self.rollout, self.metrics, self.setup = simulate_setup(self.scn, setup, self.cbf)
        except BaseException:
            if self._nominal is not None:
                self._nominal.cancel()
            raise
        self.phase_s["simulate_s"] += time.perf_counter() - t0
        for note in self.setup.notes:
            print(f"mjcbf: {note}", file=self.log)
        for warning in self.metrics["warnings"]:  # the setup's, then the run's cross-checks
            print(f"mjcbf: warning: {warning}", file=self.log)

    def simulate_nominal(self) -> Rollout | None:
        """With the barrier: the nominal run too, written beside it as ``<name>-nocbf``."""
        pending, self._nominal = self._nominal, None
        if pending is None or self.rollout.interrupted:
            if pending is not None:
                pending.cancel()
            return None
        t0 = time.perf_counter()
        stopped = False
        try:
            self.claim(self.out_root / run_name(self.scn, False))  # its folder, before it ends
            try:
                nominal, nominal_metrics = pending.result()
            except KeyboardInterrupt:  # it stops where it is, as the filtered run would
                interrupt_handled()
                stopped = True
                pending.interrupt()
                nominal, nominal_metrics = pending.result()
        except KeyboardInterrupt:  # a second one, or outside its loop: the filtered run is kept
            interrupt_handled()
            pending.cancel()
            self.interrupted("running the nominal comparison")
            return None
        except BaseException:  # its folder refused, or it failed: it must not run on
            pending.cancel()
            raise
        finally:
            self.phase_s["simulate_s"] += time.perf_counter() - t0
        if stopped:  # Ctrl-C came: the run stops here, even if the nominal had just finished
            self.interrupted("running the nominal comparison")
        self.metrics["comparison"] = {
            "nominal_max_abs_u": nominal_metrics["max_abs_u"],
            "spike_ratio": spike_ratio(nominal_metrics, self.metrics),
            "nominal_min_sigma": nominal_metrics["min_sigma"],
            "nominal_min_barrier": nominal_metrics["min_barrier"],
        }
        for key in EFFECT_KEYS:
            if key in nominal_metrics:
                self.metrics["comparison"][f"nominal_{key}"] = nominal_metrics[key]
        nominal_dir = self.out_root / run_name(self.scn, False)
        with interrupts_held() as held:
            nominal.save(nominal_dir / "rollout.npz")
            write_json(nominal_dir / "metrics.json", nominal_metrics)
        if nominal.interrupted or held:
            self.interrupted("running the nominal comparison")
        return nominal

    def save_rollout(self, out: RunOutput) -> None:
        with interrupts_held() as held:
            self.rollout.save(out.out_dir / "rollout.npz")
        if held:
            self.interrupted("writing rollout.npz")
        out.files.append(out.out_dir / "rollout.npz")

    def write_plots(self, out: RunOutput, nominal: Rollout | None) -> None:
        m = self.metrics
        filtered, base = (self.rollout, nominal) if self.cbf else (None, self.rollout)
        runs = [r for r in (base, filtered) if r is not None]
        if m["interrupted"] and not self.rollout.interrupted:
            m["plots"] = "skipped: run interrupted"
            return
        if not all(r.steps > 0 for r in runs):
            m["plots"] = "skipped: a run has no steps"
            return
        t0 = time.perf_counter()
        try:
            # Data near the float limit (a run stopped at non-finite values, reported as such)
            # overflows matplotlib's tick arithmetic; its RuntimeWarnings would say nothing more.
            with np.errstate(over="ignore", invalid="ignore"):
                out.files += presenter_for(self.scn.case).write_plots(
                    self.scn, self.setup, base, filtered, out.out_dir
                )
            checkpoint()  # an interrupt lost in matplotlib's finalizers is taken here
        except KeyboardInterrupt:  # each figure is written atomically: the finished ones stay
            interrupt_handled()
            self.interrupted("writing the plots")
            m["plots"] = "interrupted"
        finally:
            self.phase_s["plots_s"] += time.perf_counter() - t0

    def write_video(self, out: RunOutput, video: str | Path | None) -> bool:
        """The MP4; False when interrupted (metrics.json is then written here)."""
        m, scn = self.metrics, self.scn
        if m["interrupted"]:
            m["video"] = {"skipped": "run interrupted"}
            return True
        if self.rollout.steps == 0:
            m["video"] = {"skipped": "no steps to show"}
            return True
        path = Path(video) if video else Path("videos") / f"{run_name(scn, self.cbf)}.mp4"
        t0 = time.perf_counter()
        try:
            beside = out.nominal if scn.video.layout == "side_by_side" else None
            frames = presenter_for(scn.case).render_video(
                scn, self.setup, self.rollout, path, self.log, out.render_times_ns, nominal=beside
            )
        except KeyboardInterrupt:
            # The MP4 was being written under a temporary name, now removed: save the rest.
            interrupt_handled()
            self.interrupted("writing the video")
            m["video"] = {"path": str(path), "interrupted": True}
            with interrupts_held():
                write_json(out.out_dir / "metrics.json", m)
            out.files.append(out.out_dir / "metrics.json")
            return False
        except VideoUnavailable as exc:
            # No OpenGL: the data is complete; say so in metrics.json, then report it.
            m["video"] = {"path": str(path), "unavailable": str(exc)}
            write_json(out.out_dir / "metrics.json", m)
            raise
        finally:
            self.phase_s["video_s"] += time.perf_counter() - t0
        panels = 2 if beside is not None else 1
        m["video"] = {
            "path": str(path),
            "layout": scn.video.layout if out.nominal is not None else "single",
            "frames": frames,
            "fps": scn.video.fps,
            "speed": scn.video.speed,
            "width": scn.video.width * panels,  # [px] the file's: the panels side by side
            "height": scn.video.height,
            "panels": panels,
            "panel_width": scn.video.width,
            "quality": scn.video.quality,
        }
        out.video = path
        return True

    def write_metrics(self, out: RunOutput) -> None:
        self.metrics["phases_s"] = dict(self.phase_s)  # [s] simulate (both runs), plots, video
        with interrupts_held() as held:
            write_json(out.out_dir / "metrics.json", self.metrics)  # last: marks a finished run
        if held:  # it was written whole; a second write says the run was interrupted at the end
            self.interrupted("writing metrics.json")
            write_json(out.out_dir / "metrics.json", self.metrics)
        out.files.append(out.out_dir / "metrics.json")


def run_scenario(
    scn: Scenario,
    out_root: str | Path = "runs",
    video: str | Path | None = None,
    make_video: bool = True,
    cbf: bool = True,
    log: TextIO | None = None,
) -> RunOutput:
    """Run a scenario and write ``out_root/<name>[-nocbf]/`` and the MP4.

    With the barrier, the nominal run is simulated too (written beside it as ``<name>-nocbf``)
    so the figures and the spike ratio compare the two. From the first run on, Ctrl-C or SIGTERM
    saves what exists: rollouts and metrics.json are written with the signals held; an interrupt
    elsewhere skips the remaining plots and the video.
    """
    run = _Run(scn, Path(out_root), cbf, log or sys.stderr)  # stderr looked up now: redirectable
    default = Path("videos") / f"{run_name(scn, cbf)}.mp4"
    check_outputs(run.folders(), (Path(video) if video else default) if make_video else None)
    if make_video:
        check_video_work(scn, 2 if cbf and scn.video.layout == "side_by_side" else 1)
    with ExitStack() as held:
        run.claim = lambda folder: _claim(held, folder)
        return _run_in_folders(run, scn, video, make_video)


def _claim(held: ExitStack, folder: Path) -> None:
    """Lock the run folder ``folder`` for this run (a second run into it exits 2 at once) and
    remove its old metrics.json: from here on, none until this run's."""
    held.enter_context(FolderLock.on_folder(folder, f"{folder}: another mjcbf run is writing it"))
    retract(folder / "metrics.json")


def check_outputs(folders: list[Path], video: Path | None) -> None:
    """Refuse, before anything is simulated, outputs that cannot be written: a run folder that
    is a file, a file in it that is a link, device or folder, a video path without a suffix
    (ffmpeg picks the container by it) (:class:`~mjcbf.exceptions.OutputError`, or
    ScenarioError for the suffix)."""
    for folder in folders:
        check_target(folder / "metrics.json")
        check_target(folder / "rollout.npz")
    if video is not None:
        if not video.suffix:
            raise ScenarioError(
                f"--video: {video}: needs a file suffix such as .mp4 (ffmpeg picks the "
                "container by it)"
            )
        check_target(video)


def retract(path: Path) -> None:
    """Remove the old ``metrics.json`` (a file or a link; never followed) before a run
    writes anything beside it: present, it vouches for every file in its folder."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise OutputError(f"{path}: cannot remove the old file ({exc.strerror or exc})") from None


def _run_in_folders(
    run: _Run, scn: Scenario, video: str | Path | None, make_video: bool
) -> RunOutput:
    run.simulate()
    nominal = run.simulate_nominal()
    out = RunOutput(run.out_root / run_name(scn, run.cbf), run.rollout, run.metrics, nominal)
    out.phase_s = run.phase_s
    run.save_rollout(out)
    run.write_plots(out, nominal)
    if make_video and not run.write_video(out, video):
        return out
    run.write_metrics(out)
    return out
