"""Offscreen MuJoCo rendering of a finished rollout to MP4 (EGL when MUJOCO_GL is unset).

Rendering reads a Rollout after the loop; it never sits inside the control loop. Scene
decorations (targets, trails, ghosts) come from a callback that adds geoms to the scene.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import mujoco
import numpy as np

from mjcbf.app.gl import OffscreenRenderer
from mjcbf.app.progress import text_progress
from mjcbf.exceptions import VideoUnavailable
from mjcbf.io import atomic_path, checkpoint

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario, VideoConfig
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem

__all__ = [
    "QUALITY",
    "VideoUnavailable",
    "add_polyline",
    "add_segment",
    "add_sphere",
    "frame_indices",
    "open_mp4_writer",
    "render_system_video",
    "render_video",
    "text_progress",
    "video_options",
]

#: quality presets: (MSAA samples, shadows, reflections, x264 preset)
QUALITY = {
    "fast": (0, False, False, "ultrafast"),
    "high": (4, True, True, "medium"),
}

Decorate = Callable[[mujoco.MjvScene, int, mujoco.MjData], None]


def add_sphere(scene: mujoco.MjvScene, pos: Any, radius: float, rgba: Any) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        np.array([radius, 0, 0], dtype=float),
        np.asarray(pos, dtype=float),
        np.eye(3).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    scene.ngeom += 1


def add_segment(scene: mujoco.MjvScene, p0: Any, p1: Any, width: float, rgba: Any) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        np.zeros(3),
        np.zeros(3),
        np.eye(3).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    mujoco.mjv_connector(
        g,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        width,
        np.asarray(p0, dtype=float),
        np.asarray(p1, dtype=float),
    )
    scene.ngeom += 1


def add_polyline(
    scene: mujoco.MjvScene, points: np.ndarray, width: float, rgba: Any, max_segments: int = 300
) -> None:
    """A trail as capsules, thinned to at most ``max_segments`` (scene geoms are limited)."""
    if len(points) < 2:
        return
    step = max(1, int(np.ceil((len(points) - 1) / max_segments)))
    pts = points[::step]
    if not np.array_equal(pts[-1], points[-1]):
        pts = np.vstack([pts, points[-1]])
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if np.linalg.norm(b - a) > 1e-9:
            add_segment(scene, a, b, width, rgba)


def open_mp4_writer(path: str | Path, fps: float, preset: str) -> Any:
    """The libx264 writer every mjcbf video uses (yuv420p, CRF 20, x264 ``preset``)."""
    import imageio.v2 as imageio

    return imageio.get_writer(
        str(path),
        fps=fps,
        codec="libx264",
        quality=None,
        macro_block_size=1,
        pixelformat="yuv420p",
        ffmpeg_params=["-preset", preset, "-crf", "20"],
        ffmpeg_log_level="error",
    )


def video_options(video: VideoConfig) -> dict:
    """render_video keywords from a scenario's ``video`` section (fps, size, preset, camera)."""
    return {
        "fps": video.fps,
        "width": video.width,
        "height": video.height,
        "quality": video.quality,
        "camera": video.camera,
        "duration": video.duration,
    }


def frame_indices(
    n_samples: int, dt: float, fps: float, duration: float | None = None
) -> np.ndarray:
    """Rollout sample shown in each frame: frame k shows simulation time k / fps [s]."""
    total = n_samples * dt if duration is None else min(duration, n_samples * dt)
    n_frames = max(1, int(round(total * fps)))
    t = np.arange(n_frames) / fps
    return np.minimum(np.round(t / dt).astype(int), n_samples - 1)


def render_video(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    dt: float,
    path: str | Path,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    quality: str = "fast",
    camera: str | None = None,
    decorate: Decorate | None = None,
    prepare: Callable[[int, mujoco.MjData], None] | None = None,
    duration: float | None = None,
    progress: Callable[[float], None] | None = None,
    render_times_ns: list[int] | None = None,
) -> int:
    """Render the positions ``qpos`` (N, nq) sampled every ``dt`` [s] to an MP4; returns frames.

    ``prepare(sample, data)`` runs before kinematics (set mocap poses or model colours there),
    ``decorate(scene, sample, data)`` after the scene update (add geoms). The file appears under
    ``path`` only when complete (written to a temporary name first). ``render_times_ns``, if
    given, receives the time of each frame's rasterization and read-back [ns].
    """
    samples, shadows, reflections, preset = QUALITY[quality]
    model.vis.quality.offsamples = samples
    if quality == "fast":  # coarser spheres and capsules: software rasterization is the cost
        model.vis.quality.numslices, model.vis.quality.numstacks = 12, 6
    cam = -1
    if camera is not None:
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"camera '{camera}' does not exist. Available cameras: {names}")
    renderer = OffscreenRenderer(model, height=height, width=width, max_geom=2000)
    data = mujoco.MjData(model)
    frames = frame_indices(len(qpos), dt, fps, duration)
    try:
        with atomic_path(path) as tmp:
            writer = open_mp4_writer(tmp, fps, preset)
            try:
                for k, idx in enumerate(frames):
                    checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
                    data.qpos[:] = qpos[idx]
                    if prepare is not None:  # e.g. mocap ghosts, colours, before kinematics
                        prepare(int(idx), data)
                    mujoco.mj_forward(model, data)
                    renderer.update_scene(data, camera=cam)
                    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
                    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
                    if decorate is not None:
                        decorate(renderer.scene, int(idx), data)
                    t0 = time.perf_counter_ns()
                    image = renderer.render()
                    if render_times_ns is not None:
                        render_times_ns.append(time.perf_counter_ns() - t0)
                    writer.append_data(image)
                    if progress is not None and k % 10 == 0:
                        progress((k + 1) / len(frames))
            finally:
                writer.close()
    finally:
        renderer.close()
    if progress is not None:
        progress(1.0)
    return len(frames)


def render_system_video(
    scn: Scenario,
    system: ControlAffineSystem,
    rollout: Rollout,
    path: Path,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
) -> int:
    """The scenario's video of a system with a MuJoCo model, as it moves (no decorations)."""
    if system.model is None:
        raise VideoUnavailable(
            f"system type '{scn.system_type}' has no MuJoCo model to render; pass --no-video"
        )
    return render_video(
        system.model,
        rollout.qpos,
        rollout.dt,
        path,
        **video_options(scn.video),
        progress=text_progress(f"video {path.name}", log),
        render_times_ns=render_times_ns,
    )
