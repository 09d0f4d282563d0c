"""Offscreen MuJoCo rendering of a finished rollout to MP4 (EGL when MUJOCO_GL is unset).

Rendering reads a Rollout after the loop; it never sits inside the control loop. Scene
decorations (targets, trails, ghosts) come from a callback that adds geoms to the scene.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import mujoco
import numpy as np

from mjcbf.app.gl import OffscreenRenderer
from mjcbf.app.overlay import Canvas
from mjcbf.exceptions import VideoUnavailable
from mjcbf.sim.progress import text_progress
from mjcbf.storage.io import atomic_path, checkpoint

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario, VideoConfig
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem

__all__ = [
    "QUALITY",
    "Panel",
    "VideoUnavailable",
    "add_polyline",
    "add_segment",
    "add_sphere",
    "fit_free_camera",
    "frame_indices",
    "open_mp4_writer",
    "render_panels",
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

#: panels smaller than this [px] carry no text overlays (it would hide the scene)
OVERLAY_MIN_HEIGHT = 200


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


_ZERO3 = np.zeros(3)
_EYE9 = np.eye(3).ravel()


def add_segment(scene: mujoco.MjvScene, p0: Any, p1: Any, width: float, rgba: Any) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    # size, position and frame are the connector's: placeholders until then
    mujoco.mjv_initGeom(
        g, mujoco.mjtGeom.mjGEOM_CAPSULE, _ZERO3, _ZERO3, _EYE9, np.asarray(rgba, np.float32)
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
    pts = np.asarray(pts, dtype=float)
    color = np.asarray(rgba, dtype=np.float32)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    for a, b, length in zip(pts[:-1], pts[1:], lengths.tolist(), strict=True):
        if length > 1e-9:
            add_segment(scene, a, b, width, color)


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


class BackgroundWriter:
    """An MP4 writer fed from a thread: the pipe to ffmpeg blocks while ffmpeg encodes, and
    in a thread that wait overlaps the next frame's rendering (a blocked write holds no GIL).
    At most ``depth`` frames wait; a write error is raised at the next ``append_data`` or at
    ``close``, which writes what is queued and closes the writer."""

    def __init__(self, writer: Any, depth: int = 4) -> None:
        import queue
        import threading

        self._writer = writer
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._drain, name="mp4-writer", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._writer.append_data(frame)
                except BaseException as exc:  # raised in the caller's thread
                    self._error = exc

    def append_data(self, frame: np.ndarray) -> None:
        """Queue ``frame`` (not copied: the caller must not change it afterwards)."""
        if self._error is not None:
            raise self._error
        self._queue.put(frame)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        self._writer.close()
        if self._error is not None:
            raise self._error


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


@dataclass
class Panel:
    """One run shown in a video: its positions and what is drawn on it.

    ``qpos`` (N, nq) sampled every ``dt`` of the video; ``prepare(sample, data)`` runs before
    kinematics (mocap poses, model colours), ``decorate(scene, sample, data)`` after the scene
    update (geoms), ``overlay(canvas, sample, camera)`` on the rendered pixels (text, gauges;
    ``camera`` is MuJoCo's GL camera of the frame, for ``overlay.project``). A run shorter than
    the longest one holds its last sample.
    """

    qpos: np.ndarray
    label: str = ""
    prepare: Callable[[int, mujoco.MjData], None] | None = None
    decorate: Decorate | None = None
    overlay: Callable[[Canvas, int, Any], None] | None = None


def fit_free_camera(
    model: mujoco.MjModel, samples: list[np.ndarray], cam: mujoco.MjvCamera, margin: float = 1.15
) -> None:
    """Point the free camera ``cam`` at the moving bodies of ``samples`` (qpos rows): it looks
    at the centre of everything they sweep, from far enough that it fills the frame; straight
    down when the motion is planar in x-y (a planar arm), else from 30 degrees above."""
    data = mujoco.MjData(model)
    moving = [b for b in range(1, model.nbody) if model.body_weldid[b] != 0]
    points = []
    for q in samples:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        points.append(data.xpos[moving] if moving else data.xpos[1:])
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in moving]
        if geoms:
            points.append(data.geom_xpos[geoms])
    pts = np.vstack(points) if points else np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    own = [g for g in range(model.ngeom) if model.geom_bodyid[g] in moving]
    size = float(np.max(model.geom_rbound[own])) if own else 0.0
    extent = hi - lo
    radius = 0.5 * float(np.linalg.norm(extent)) + 0.5 * size
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = 0.5 * (lo + hi)
    planar = extent[2] < 0.05 * max(extent[0], extent[1], 1e-9)
    cam.elevation, cam.azimuth = (-90.0, 90.0) if planar else (-30.0, 135.0)
    half_fov = np.radians(model.vis.global_.fovy) / 2
    cam.distance = margin * max(radius, 1e-3) / np.tan(half_fov)


def render_panels(
    model: mujoco.MjModel,
    panels: list[Panel],
    dt: float,
    path: str | Path,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    quality: str = "fast",
    camera: str | None = None,
    duration: float | None = None,
    progress: Callable[[float], None] | None = None,
    render_times_ns: list[int] | None = None,
    finish: Callable[[Canvas, int], None] | None = None,
    fast_slices: int = 12,
) -> int:
    """Render runs side by side (one ``width`` x ``height`` panel each, left to right, the same
    time base) to an MP4; returns the frame count.

    The camera is the model's ``camera`` if named, else a free camera fitted to what the runs
    sweep (``fit_free_camera``). ``finish(canvas, frame)`` draws on the whole composed frame
    last. The file appears under ``path`` only when complete (written to a temporary name
    first). ``render_times_ns``, if given, receives each frame's rasterization and read-back
    time [ns] (all panels).
    """
    samples, shadows, reflections, preset = QUALITY[quality]
    model.vis.quality.offsamples = samples
    if quality == "fast":  # coarser spheres and capsules: software rasterization is the cost
        model.vis.quality.numslices, model.vis.quality.numstacks = fast_slices, 6
    cam_id = -1
    if camera is not None:
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"camera '{camera}' does not exist. Available cameras: {names}")
    longest = max(len(p.qpos) for p in panels)
    frames = frame_indices(longest, dt, fps, duration)
    # one buffer for all panels, each drawn into its own viewport and read back at once: one
    # synchronisation with the (software) rasterizer per frame instead of one per panel
    renderer = OffscreenRenderer(model, height=height, width=width * len(panels), max_geom=2000)
    if cam_id < 0:
        picks = np.linspace(0, longest - 1, 24).astype(int)
        sweep = [p.qpos[min(i, len(p.qpos) - 1)] for p in panels for i in picks]
        fit_free_camera(model, sweep, renderer.camera)
    data = mujoco.MjData(model)
    try:
        with atomic_path(path) as tmp:
            writer = BackgroundWriter(open_mp4_writer(tmp, fps, preset))
            try:
                for k, idx in enumerate(frames):
                    checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
                    cameras = []
                    t0 = time.perf_counter_ns()
                    for j, panel in enumerate(panels):
                        sample = min(int(idx), len(panel.qpos) - 1)
                        _draw_panel(model, renderer, data, panel, sample, cam_id, shadows,
                                    reflections, j * width, width)  # fmt: skip
                        # the two eyes' cameras are offset by the inter-pupillary distance;
                        # mono is their mean
                        eyes = renderer.scene.camera
                        cameras.append(mujoco.mjv_averageCamera(eyes[0], eyes[1]))
                    image = renderer.read()
                    if render_times_ns is not None:  # per panel: the rate of one panel's size
                        share = (time.perf_counter_ns() - t0) // len(panels)
                        render_times_ns.extend([share] * len(panels))
                    for j, panel in enumerate(panels):
                        if panel.overlay is not None and height >= OVERLAY_MIN_HEIGHT:
                            canvas = Canvas(image[:, j * width : (j + 1) * width])
                            sample = min(int(idx), len(panel.qpos) - 1)
                            panel.overlay(canvas, sample, cameras[j])
                            canvas.finish()
                    for j in range(1, len(panels)):  # a line between the runs
                        image[:, j * width - 1 : j * width + 1] = 235
                    if finish is not None:
                        canvas = Canvas(image)
                        finish(canvas, k)
                        canvas.finish()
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


def _draw_panel(
    model: mujoco.MjModel,
    renderer: OffscreenRenderer,
    data: mujoco.MjData,
    panel: Panel,
    sample: int,
    cam_id: int,
    shadows: bool,
    reflections: bool,
    left: int,
    width: int,
) -> None:
    """Rasterize one panel at ``sample``, with its decorations, into its viewport."""
    data.qpos[:] = panel.qpos[sample]
    if panel.prepare is not None:  # e.g. mocap ghosts, colours, before kinematics
        panel.prepare(sample, data)
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=cam_id, keep_free_camera=True)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
    if panel.decorate is not None:
        panel.decorate(renderer.scene, sample, data)
    renderer.draw(left, width)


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

    One panel of ``render_panels``: ``prepare(sample, data)`` runs before kinematics (set mocap
    poses or model colours there), ``decorate(scene, sample, data)`` after the scene update
    (add geoms).
    """
    panel = Panel(qpos, prepare=prepare, decorate=decorate)
    return render_panels(
        model,
        [panel],
        dt,
        path,
        fps=fps,
        width=width,
        height=height,
        quality=quality,
        camera=camera,
        duration=duration,
        progress=progress,
        render_times_ns=render_times_ns,
    )


def render_system_video(
    scn: Scenario,
    system: ControlAffineSystem,
    rollout: Rollout,
    path: Path,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
    nominal: Rollout | None = None,
) -> int:
    """The scenario's video of a system with a MuJoCo model, as it moves (no decorations),
    beside the nominal run when given."""
    if system.model is None:
        raise VideoUnavailable(
            f"system type '{scn.system_type}' has no MuJoCo model to render; pass --no-video"
        )
    runs = [nominal, rollout] if nominal is not None else [rollout]
    return render_panels(
        system.model,
        [Panel(r.qpos) for r in runs],
        rollout.dt,
        path,
        **video_options(scn.video),
        progress=text_progress(f"video {path.name}", log),
        render_times_ns=render_times_ns,
    )
