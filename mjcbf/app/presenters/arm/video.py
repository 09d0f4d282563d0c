"""The arm's video: the nominal and the filtered run side by side (or one run alone), each with
its targets (the active one bright), the task point's trail, and what the filter watches: time,
the current waypoint, sigma_min against its threshold sqrt(eps), the least barrier value."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import mujoco
import numpy as np

from mjcbf.app.overlay import BAD, GOOD, WARN, WHITE, Canvas
from mjcbf.app.render import (
    Panel,
    add_polyline,
    add_sphere,
    playback,
    render_panels,
    text_progress,
    video_options,
)

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.mujoco_arm import MujocoArm

TRAIL_RGBA = (0.25, 0.8, 1.0, 1.0)  # cyan: against the orange arm and the dark floor
TARGET_RGBA = (0.2, 0.85, 0.3)
#: panel labels, and the colour each run's label is drawn in
LABELS = {False: ("without CBF (pseudo-inverse)", WARN), True: ("with CBF", GOOD)}


def render_arm_video(
    scn: Scenario,
    system: MujocoArm,
    rollout: Rollout,
    path: Path,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
    nominal: Rollout | None = None,
    filtered: bool = True,
) -> int:
    """Render ``rollout`` (the filtered run when ``filtered``) to ``path``, beside ``nominal``
    when given; returns the frame count."""
    runs = [(nominal, False), (rollout, filtered)] if nominal is not None else [(rollout, filtered)]
    threshold = float(np.sqrt(scn.barrier.eps)) if scn.barrier.eps else None
    top = max(float(np.nanmax(r.sigma_min)) for r, _ in runs if r.steps)
    panels = [_panel(scn, system, r, cbf, threshold, top) for r, cbf in runs]
    return render_panels(
        shown_model(scn, system),
        panels,
        rollout.dt,
        path,
        **video_options(scn.video),
        progress=text_progress(f"video {path.name}", log),
        render_times_ns=render_times_ns,
    )


def shown_model(scn: Scenario, system: MujocoArm) -> mujoco.MjModel:
    """The model the video shows: the arm's file in its scene (a floor, a light, lighter meshes
    for the 'fast' preset: ``mjcbf.app.scene``) where it needs one, else the simulated model."""
    from mjcbf.app.scene import model_in_scene

    source = getattr(scn.system, "model", None)
    return model_in_scene(source, system.model, simplify=scn.video.quality == "fast")


def _panel(
    scn: Scenario,
    system: MujocoArm,
    run: Rollout,
    cbf: bool,
    threshold: float | None,
    top: float,
) -> Panel:
    waypoints = scn.controller.waypoints or []
    targets = [w.target for w in waypoints]
    ends = [w.until for w in waypoints]
    pos_idx = list(system.position_index)
    rows = [("xyz".index(system.components[i])) for i in pos_idx]  # position rows only
    trail: list[np.ndarray] = []

    def active(sample: int) -> int:
        return min(int(np.searchsorted(ends, run.t[sample], side="right")), len(targets) - 1)

    def decorate(scene: mujoco.MjvScene, sample: int, data: Any) -> None:
        p = system.point_position(data)
        trail.append(p)
        add_polyline(scene, np.array(trail), 0.012, TRAIL_RGBA, max_segments=40)
        now = active(sample)
        for k, target in enumerate(targets):
            pos = p.copy()
            pos[rows] = np.asarray(target)[pos_idx]
            add_sphere(scene, pos, 0.05, (*TARGET_RGBA, 0.95 if k == now else 0.3))

    label, color = LABELS[cbf]
    pace = playback(scn.video.speed)

    def overlay(canvas: Canvas, sample: int, camera: Any) -> None:
        sigma = float(run.sigma_min[sample])
        lines: list[tuple[str, Any]] = [(label, color)]
        now = f"t = {run.t[sample]:5.2f} s{pace}   waypoint {active(sample) + 1}/{len(targets)}"
        lines.append((now, WHITE))
        if threshold is not None:
            ok = sigma >= threshold
            lines.append(
                (f"sigma_min {sigma:.3g}  (threshold {threshold:.3g})", GOOD if ok else BAD)
            )
        if run.h.shape[1]:
            h = float(np.min(run.h[sample]))
            lines.append((f"least barrier h {h:+.3g}", GOOD if h >= 0 else BAD))
        if sample == run.steps - 1 and not run.complete:
            lines.append(("stopped: " + run.stop_reason[:48], BAD))
        margin = canvas.px(10)
        canvas.text_block(margin, margin, lines)
        if threshold is not None:
            w = canvas.width // 2
            canvas.gauge(
                margin,
                canvas.height - canvas.px(40),
                w,
                canvas.px(12),
                sigma,
                threshold,
                max(top, 2.0 * threshold),
                "sigma_min (mark: threshold)",
            )

    return Panel(run.qpos, label, decorate=decorate, overlay=overlay)
