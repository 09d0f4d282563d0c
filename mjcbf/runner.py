"""One scenario run end to end: simulate (with and without the barrier), write data and video."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjcbf import __version__
from mjcbf.build import build
from mjcbf.io import checkpoint, interrupt_handled, interrupts_held, write_json
from mjcbf.metrics import compute_metrics, spike_ratio
from mjcbf.plots import plot_barriers, plot_joints, plot_task_path
from mjcbf.render import (
    VideoUnavailable,
    add_polyline,
    add_sphere,
    render_video,
    text_progress,
    video_options,
)
from mjcbf.rollout import Rollout
from mjcbf.scenario import Scenario
from mjcbf.simulate import simulate


@dataclass
class RunOutput:
    out_dir: Path
    rollout: Rollout
    metrics: dict
    nominal: Rollout | None = None
    video: Path | None = None
    files: list[Path] = field(default_factory=list)


def run_name(scn: Scenario, cbf: bool) -> str:
    return scn.name if cbf else f"{scn.name}-nocbf"


def simulate_scenario(scn: Scenario, cbf: bool) -> tuple[Rollout, dict, object]:
    """Build fresh objects and simulate; returns (rollout, metrics, setup)."""
    setup = build(scn, cbf=cbf)
    t0 = time.perf_counter()
    rollout = simulate(
        setup.system,
        setup.controller,
        scn.duration,
        scn.control_dt,
        safety_filter=setup.safety_filter,
        monitor_barriers=setup.barriers,
    )
    wall = time.perf_counter() - t0
    waypoints = scn.controller.waypoints or []
    task_error = np.array(
        [setup.system.task_error(zr, z) for zr, z in zip(rollout.z_ref, rollout.z, strict=True)]
    ).reshape(rollout.z.shape)
    metrics = compute_metrics(
        rollout, scn.name, cbf, [w.until for w in waypoints], task_error=task_error
    )
    if scn.system_type == "magnetic_needle":
        metrics.update(needle_metrics(rollout, setup.barriers))
    metrics["wall_time_s"] = wall
    metrics["real_time_factor"] = rollout.steps * rollout.dt / wall if wall > 0 else None
    metrics["scenario_file"] = str(scn.file)
    metrics["mjcbf_version"] = __version__
    if setup.safety_filter is not None:
        metrics["filter"] = setup.safety_filter.describe()
    metrics["eps"] = scn.barrier.eps
    metrics["interrupted"] = bool(rollout.interrupted)
    metrics["warnings"] = list(setup.warnings)
    metrics.update(recovery_metrics(rollout))
    return rollout, metrics, setup


def recovery_metrics(r: Rollout) -> dict:
    """For a start outside the safe set: the initial margin and when every barrier held again."""
    if not r.steps or not r.h.size:
        return {}
    worst = r.h.min(axis=1)
    out = {"initial_min_barrier": float(worst[0])}
    if worst[0] < 0:
        safe = np.flatnonzero(worst >= 0)
        out["recovered_at_s"] = float(r.t[safe[0]]) if safe.size else None
    return out


def needle_metrics(r: Rollout, barriers) -> dict:
    """The paper's needle numbers: RMS position [mm] and orientation [rad] error, peak current."""
    from mjcbf.systems.magnetic_needle import wrap_angle

    if not r.steps:
        return {}
    e = r.z_ref - r.z
    pos = np.hypot(e[:, 0], e[:, 1])
    ang = wrap_angle(e[:, 2])
    out = {
        "rms_position_error_mm": float(1e3 * np.sqrt(np.mean(pos**2))),
        "max_position_error_mm": float(1e3 * pos.max()),
        "rms_orientation_error_rad": float(np.sqrt(np.mean(ang**2))),
        "max_current_A": float(np.abs(r.u).max()),
    }
    if barriers and hasattr(barriers[0], "truncations"):
        out["barrier_rows_truncated"] = int(barriers[0].truncations)
    if barriers and hasattr(barriers[0], "distance"):
        d = np.array([barriers[0].distance(x) for x in r.x])
        out["min_obstacle_distance"] = float(d.min())
        out["min_distance_barrier"] = float(0.5 * (d.min() ** 2 - barriers[0].delta ** 2))
    return out


def run_scenario(
    scn: Scenario,
    out_root: str | Path = "runs",
    video: str | Path | None = None,
    make_video: bool = True,
    cbf: bool = True,
    log=None,
) -> RunOutput:
    """Run a scenario and write ``out_root/<name>[-nocbf]/`` and the MP4.

    With the barrier, the nominal run is simulated too (written beside it as ``<name>-nocbf``)
    so the figures and the spike ratio compare the two.
    """
    log = log or sys.stderr  # looked up now: the caller may have redirected sys.stderr
    out_root = Path(out_root)
    rollout, metrics, setup = simulate_scenario(scn, cbf)
    for warning in setup.warnings:
        print(f"mjcbf: warning: {warning}", file=log)

    # From here on, Ctrl-C or SIGTERM saves what exists: rollouts and metrics.json are written
    # with the signals held; an interrupt elsewhere skips the remaining plots and the video.
    def interrupted(during: str) -> None:
        metrics["interrupted"] = True
        metrics.setdefault("interrupted_during", during)

    nominal = None
    if cbf and not rollout.interrupted:
        try:
            nominal, nominal_metrics, _ = simulate_scenario(scn, cbf=False)
        except KeyboardInterrupt:  # while building or summarizing it: the filtered run is kept
            interrupt_handled()
            interrupted("running the nominal comparison")
    if nominal is not None:
        metrics["comparison"] = {
            "nominal_max_abs_u": nominal_metrics["max_abs_u"],
            "spike_ratio": spike_ratio(nominal_metrics, metrics),
            "nominal_min_sigma": nominal_metrics["min_sigma"],
            "nominal_min_barrier": nominal_metrics["min_barrier"],
        }
        nominal_dir = out_root / run_name(scn, False)
        with interrupts_held() as held:
            nominal.save(nominal_dir / "rollout.npz")
            write_json(nominal_dir / "metrics.json", nominal_metrics)
        if nominal.interrupted or held:
            interrupted("running the nominal comparison")

    out_dir = out_root / run_name(scn, cbf)
    out = RunOutput(out_dir, rollout, metrics, nominal)
    with interrupts_held() as held:
        rollout.save(out_dir / "rollout.npz")
    if held:
        interrupted("writing rollout.npz")
    out.files.append(out_dir / "rollout.npz")
    filtered, base = (rollout, nominal) if cbf else (None, rollout)  # nominal: None if stopped
    runs = [r for r in (base, filtered) if r is not None]
    if metrics["interrupted"] and not rollout.interrupted:
        metrics["plots"] = "skipped: run interrupted"
    elif all(r.steps > 0 for r in runs):
        try:
            if scn.system_type == "magnetic_needle":
                out.files += write_needle_plots(scn, base, filtered, out_dir)
            else:
                out.files += write_arm_plots(scn, setup, base, filtered, out_dir)
            checkpoint()  # an interrupt lost in matplotlib's finalizers is taken here
        except KeyboardInterrupt:  # each figure is written atomically: the finished ones stay
            interrupt_handled()
            interrupted("writing the plots")
            metrics["plots"] = "interrupted"
    else:
        metrics["plots"] = "skipped: a run has no steps"

    if make_video and metrics["interrupted"]:
        metrics["video"] = {"skipped": "run interrupted"}
    elif make_video and rollout.steps == 0:
        metrics["video"] = {"skipped": "no steps to show"}
    elif make_video:
        path = Path(video) if video else Path("videos") / f"{run_name(scn, cbf)}.mp4"
        try:
            frames = render(scn, setup, rollout, path, log)
        except KeyboardInterrupt:
            # The MP4 was being written under a temporary name, now removed: save the rest.
            interrupt_handled()
            interrupted("writing the video")
            metrics["video"] = {"path": str(path), "interrupted": True}
            with interrupts_held():
                write_json(out_dir / "metrics.json", metrics)
            out.files.append(out_dir / "metrics.json")
            return out
        except VideoUnavailable as exc:
            # No OpenGL: the data is complete; say so in metrics.json, then report it.
            metrics["video"] = {"path": str(path), "unavailable": str(exc)}
            write_json(out_dir / "metrics.json", metrics)
            raise
        metrics["video"] = {
            "path": str(path),
            "frames": frames,
            "fps": scn.video.fps,
            "width": scn.video.width,
            "height": scn.video.height,
            "quality": scn.video.quality,
        }
        out.video = path
    with interrupts_held() as held:
        write_json(out_dir / "metrics.json", metrics)  # last: its presence marks a finished run
    if held:  # it was written whole; a second write says the run was interrupted at the end
        interrupted("writing metrics.json")
        write_json(out_dir / "metrics.json", metrics)
    out.files.append(out_dir / "metrics.json")
    return out


def render(scn: Scenario, setup, rollout: Rollout, path: Path, log) -> int:
    """The scenario's video of ``rollout``; returns the frame count."""
    if scn.system_type == "magnetic_needle":
        from mjcbf.build import build_reference
        from mjcbf.needle_outputs import render_needle_video

        limit = None if scn.filter.input_upper is None else float(scn.filter.input_upper.max())
        return render_needle_video(
            scn, setup.system, rollout, path, build_reference(scn).points, limit, log=log
        )
    return render_rollout_video(scn, setup.system, rollout, path, log=log)


def write_arm_plots(scn, setup, base, filtered, out_dir: Path) -> list[Path]:
    joint_names = getattr(setup.system, "joint_names", None)
    plot_joints(base, filtered, out_dir / "joints.png", joint_names)
    plot_barriers(base, filtered, out_dir / "barriers.png", eps=scn.barrier.eps)
    targets = np.array([w.target for w in scn.controller.waypoints])
    plot_task_path(base, filtered, out_dir / "task_path.png", targets)
    return [out_dir / n for n in ("joints.png", "barriers.png", "task_path.png")]


def write_needle_plots(scn, base, filtered, out_dir: Path) -> list[Path]:
    from mjcbf.build import build_reference, build_singular_map
    from mjcbf.needle_outputs import plot_needle_signals, plot_snapshots
    from mjcbf.singular_map import plot_singular_map

    shown = filtered or base
    plot_snapshots(
        shown, build_reference(scn).sample(), out_dir / "snapshots.png", scn.system.workspace_radius
    )
    plot_singular_map(build_singular_map(scn), out_dir / "trajectory_3d.png", trajectory=shown.x)
    limit = None if scn.filter.input_upper is None else float(scn.filter.input_upper.max())
    plot_needle_signals(base, filtered, out_dir / "signals.png", scn.barrier.map.threshold, limit)
    plot_barriers(base, filtered, out_dir / "barriers.png")
    return [
        out_dir / n for n in ("snapshots.png", "trajectory_3d.png", "signals.png", "barriers.png")
    ]


def render_rollout_video(
    scn: Scenario, system, rollout: Rollout, path: Path, log=sys.stderr
) -> int:
    """Arm video: the arm, the targets (active one bright) and the end-effector trail."""
    model = system.model
    site = system.site_id
    targets = [w.target for w in scn.controller.waypoints]
    ends = np.array([w.until for w in scn.controller.waypoints])
    pos_idx = list(getattr(system, "position_index", range(len(system.components))))
    rows = [("xyz".index(system.components[i])) for i in pos_idx]  # position rows only
    trail: list[np.ndarray] = []

    def decorate(scene, idx, data):
        p = data.site_xpos[site].copy()
        trail.append(p)
        add_polyline(scene, np.array(trail), 0.012, (0.9, 0.35, 0.1, 1.0), max_segments=40)
        active = min(int(np.searchsorted(ends, rollout.t[idx], side="right")), len(targets) - 1)
        for k, target in enumerate(targets):
            pos = p.copy()
            pos[rows] = np.asarray(target)[pos_idx]
            rgba = (0.1, 0.75, 0.2, 0.95) if k == active else (0.1, 0.75, 0.2, 0.3)
            add_sphere(scene, pos, 0.05, rgba)

    return render_video(
        model,
        rollout.qpos,
        rollout.dt,
        path,
        decorate=decorate,
        **video_options(scn.video),
        progress=text_progress(f"video {path.name}", log),
    )
