"""The video of the magnetic-needle case study (reads a finished Rollout); its figures are in
mjcbf.cases.needle.figures."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.app.render import add_polyline, render_video, text_progress, video_options
from mjcbf.cases.needle.figures import (  # noqa: F401 - their former home
    NEEDLE_HALF_LENGTH,
    plot_needle_signals,
    plot_snapshots,
)
from mjcbf.cases.needle.system import MagneticNeedle
from mjcbf.sim.rollout import Rollout

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario


def render_needle_video(
    scn: Scenario,
    system: MagneticNeedle,
    rollout: Rollout,
    path: Path,
    path_points: np.ndarray,
    current_limit: float | None,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
) -> int:
    """Dish, coils coloured by current (red +, blue -), needle, reference ghost and path."""
    import mujoco

    model = system.model
    ghost = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ghost")
    mocap = int(model.body_mocapid[ghost]) if ghost >= 0 else -1
    path3 = np.column_stack([path_points[:, :2], np.full(len(path_points), 0.0012)])
    limit = current_limit or max(1e-9, float(np.abs(rollout.u).max()))
    base_rgba = model.geom_rgba.copy()
    trail: list[np.ndarray] = []

    def decorate(scene: Any, idx: int, data: Any) -> None:
        # Opaque and few segments: transparent geoms are sorted and blended per frame, which
        # costs most of the frame time on a software renderer.
        add_polyline(scene, path3, 0.0004, (0.2, 0.35, 0.95, 1.0))
        trail.append(np.array([rollout.z[idx, 0], rollout.z[idx, 1], 0.0016]))
        add_polyline(scene, np.array(trail), 0.0003, (1.0, 0.55, 0.1, 1.0), max_segments=80)

    def prepare(idx: int, data: Any) -> None:
        if mocap >= 0:
            x, y, th = rollout.z_ref[idx]
            data.mocap_pos[mocap] = [x, y, 0.0]
            data.mocap_quat[mocap] = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
        for c, g in enumerate(system.coil_geoms):
            level = float(np.clip(rollout.u[idx, c] / limit, -1.0, 1.0))
            grey = base_rgba[g, :3]
            hot = np.array([0.9, 0.15, 0.1]) if level > 0 else np.array([0.1, 0.3, 0.9])
            model.geom_rgba[g, :3] = (1 - abs(level)) * grey + abs(level) * hot

    try:
        return render_video(
            model,
            rollout.qpos,
            rollout.dt,
            path,
            decorate=decorate,
            prepare=prepare,
            **video_options(scn.video),
            progress=text_progress(f"video {path.name}", log),
            render_times_ns=render_times_ns,
        )
    finally:
        model.geom_rgba[:] = base_rgba
