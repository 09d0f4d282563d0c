"""The arm's video: the arm, its targets (the active one bright) and the end-effector trail."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import mujoco
import numpy as np

from mjcbf.app.render import add_polyline, add_sphere, render_video, text_progress, video_options

if TYPE_CHECKING:
    from mjcbf.cases.arm.system import MujocoArm
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout


def render_arm_video(
    scn: Scenario,
    system: MujocoArm,
    rollout: Rollout,
    path: Path,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
) -> int:
    """Render ``rollout`` of the arm to ``path``; returns the frame count."""
    waypoints = scn.controller.waypoints or []
    targets = [w.target for w in waypoints]
    ends = np.array([w.until for w in waypoints])
    pos_idx = list(system.position_index)
    rows = [("xyz".index(system.components[i])) for i in pos_idx]  # position rows only
    trail: list[np.ndarray] = []

    def decorate(scene: mujoco.MjvScene, idx: int, data: Any) -> None:
        p = system.point_position(data)
        trail.append(p)
        add_polyline(scene, np.array(trail), 0.012, (0.9, 0.35, 0.1, 1.0), max_segments=40)
        active = min(int(np.searchsorted(ends, rollout.t[idx], side="right")), len(targets) - 1)
        for k, target in enumerate(targets):
            pos = p.copy()
            pos[rows] = np.asarray(target)[pos_idx]
            rgba = (0.1, 0.75, 0.2, 0.95) if k == active else (0.1, 0.75, 0.2, 0.3)
            add_sphere(scene, pos, 0.05, rgba)

    return render_video(
        system.model,
        rollout.qpos,
        rollout.dt,
        path,
        decorate=decorate,
        **video_options(scn.video),
        progress=text_progress(f"video {path.name}", log),
        render_times_ns=render_times_ns,
    )
