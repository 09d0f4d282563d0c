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

from mjcbf.app.gl import OffscreenRenderer, opened_gl_contexts
from mjcbf.app.overlay import Canvas
from mjcbf.exceptions import VideoUnavailable
from mjcbf.sim.progress import text_progress
from mjcbf.storage.io import atomic_path, checkpoint, interrupts_held

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario, VideoConfig
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem

__all__ = [
    "QUALITY",
    "Panel",
    "VideoUnavailable",
    "add_line",
    "add_polyline",
    "add_segment",
    "add_sphere",
    "fit_free_camera",
    "frame_indices",
    "open_mp4_writer",
    "playback",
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


def add_line(scene: mujoco.MjvScene, p0: Any, p1: Any, pixels: float, rgba: Any) -> None:
    """A flat GL line ``pixels`` wide from p0 to p1 [m]: a few pixels to rasterize where a
    capsule is a few hundred triangles (a top-down view cannot tell them apart)."""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    line = mujoco.mjtGeom.mjGEOM_LINE
    mujoco.mjv_initGeom(g, line, _ZERO3, _ZERO3, _EYE9, np.asarray(rgba, np.float32))
    mujoco.mjv_connector(
        g, line, float(pixels), np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    )
    scene.ngeom += 1


def add_polyline(
    scene: mujoco.MjvScene,
    points: np.ndarray,
    width: float,
    rgba: Any,
    max_segments: int = 300,
    pixels: float | None = None,
) -> None:
    """A trail as capsules ``width`` [m] thick, or as flat lines ``pixels`` wide where given,
    thinned to at most ``max_segments`` (scene geoms are limited)."""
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
            if pixels is None:
                add_segment(scene, a, b, width, color)
            else:
                add_line(scene, a, b, pixels, color)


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
        "speed": video.speed,
    }


def playback(speed: float) -> str:
    """The video's pace, written beside its clock: '' at real time, else e.g. ' (2x)'."""
    return "" if speed == 1 else f" ({speed:g}x)"


def frame_indices(
    n_samples: int, dt: float, fps: float, duration: float | None = None, speed: float = 1.0
) -> np.ndarray:
    """Rollout sample shown in each frame: frame k shows simulation time k speed / fps [s]
    (``speed``: simulated seconds per second of video; ``duration``: simulated seconds)."""
    total = n_samples * dt if duration is None else min(duration, n_samples * dt)
    n_frames = max(1, int(round(total * fps / speed)))
    t = np.arange(n_frames) * speed / fps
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
    model: mujoco.MjModel,
    samples: list[np.ndarray],
    cam: mujoco.MjvCamera,
    margin: float = 1.08,
    aspect: float = 4 / 3,
) -> None:
    """Point the free camera ``cam`` at what the robot sweeps over ``samples`` (qpos rows): the
    corners of every geom's bounding box on a body other than the world (the floor and the
    world's own geoms left out), seen straight down where the motion is planar in x-y (a planar
    arm), else from 30 degrees above; the view is centred on them and as close as lets them fit
    both the frame's height and its width (``aspect`` = width / height), with ``margin``."""
    data = mujoco.MjData(model)
    own = np.flatnonzero(model.geom_bodyid != 0)
    moving = [b for b in range(1, model.nbody) if model.body_weldid[b] != 0]
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    points, swept = [], []
    for q in samples:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        swept.append(data.xpos[moving] if moving else data.xpos[1:])
        if own.size:
            rot = data.geom_xmat[own].reshape(-1, 3, 3)
            centre = data.geom_xpos[own] + np.einsum("gij,gj->gi", rot, model.geom_aabb[own, :3])
            corners = signs[None] * model.geom_aabb[own, None, 3:]  # (G, 8, 3) in geom frames
            points.append(
                (centre[:, None] + np.einsum("gij,gkj->gki", rot, corners)).reshape(-1, 3)
            )
    moved = np.vstack(swept) if swept else np.zeros((1, 3))
    pts = np.vstack(points) if points else moved
    extent = moved.max(axis=0) - moved.min(axis=0)
    planar = extent[2] < 0.05 * max(extent[0], extent[1], 1e-9)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.elevation, cam.azimuth = (-90.0, 90.0) if planar else (-30.0, 135.0)
    el, az = np.radians(cam.elevation), np.radians(cam.azimuth)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(forward, [0.0, 0.0, 1.0]) if not planar else np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_y = np.tan(np.radians(model.vis.global_.fovy) / 2)
    tan_x = tan_y * aspect
    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    for _ in range(2):  # centre the projected extent, then fit the distance to it
        rel = pts - lookat
        x, y, depth = rel @ right, rel @ up, rel @ forward
        lookat = lookat + right * 0.5 * (x.max() + x.min()) + up * 0.5 * (y.max() + y.min())
    rel = pts - lookat
    x, y, depth = rel @ right, rel @ up, rel @ forward
    need = np.maximum(np.abs(x) * margin / tan_x, np.abs(y) * margin / tan_y) - depth
    cam.lookat[:] = lookat
    cam.distance = max(float(need.max()), 1e-3)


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
    workers: int | None = None,
    speed: float = 1.0,
) -> int:
    """Render runs side by side (one ``width`` x ``height`` panel each, left to right, the same
    time base) to an MP4, ``speed`` simulated seconds a second; returns the frame count.

    The camera is the model's ``camera`` if named, else a free camera fitted to what the runs
    sweep (``fit_free_camera``). ``finish(canvas, frame)`` draws on the whole composed frame
    last. The file appears under ``path`` only when complete (written to a temporary name
    first). ``render_times_ns``, if given, receives each frame's rasterization and read-back
    time [ns] (all panels). ``workers`` processes render consecutive parts of the video at once
    (default :func:`render_workers`); their parts are joined without re-encoding.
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
    frames = frame_indices(longest, dt, fps, duration, speed)
    free = mujoco.MjvCamera()
    if cam_id < 0:
        picks = np.linspace(0, longest - 1, 24).astype(int)
        sweep = [p.qpos[min(i, len(p.qpos) - 1)] for p in panels for i in picks]
        fit_free_camera(model, sweep, free, aspect=width / height)
    job = _Job(model, panels, frames, fps, width, height, cam_id, free, shadows, reflections,
               preset, finish, render_times_ns is not None, quality == "fast")  # fmt: skip
    count = render_workers(len(frames)) if workers is None else max(1, int(workers))
    with atomic_path(path) as tmp:
        if count > 1 and not opened_gl_contexts():
            times = _render_parallel(job, tmp, count, progress)
        else:
            times = _render_range(job, 0, len(frames), tmp, progress)
    if render_times_ns is not None:
        render_times_ns.extend(times)
    if progress is not None:
        progress(1.0)
    return len(frames)


#: videos shorter than this [frames] are rendered by one process (starting more costs more)
PARALLEL_MIN_FRAMES = 90


def render_workers(frames: int) -> int:
    """Processes that render a video of ``frames`` frames: one per processor this process may
    use (at most 4), or ``MJCBF_RENDER_WORKERS``; 1 for short videos or where processes cannot
    be forked."""
    import multiprocessing
    import os

    if frames < PARALLEL_MIN_FRAMES or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    env = os.environ.get("MJCBF_RENDER_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"MJCBF_RENDER_WORKERS={env!r}: expected a whole number") from None
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    return max(1, min(4, cpus))


@dataclass
class _Job:
    """What every part of a video is rendered with."""

    model: mujoco.MjModel
    panels: list[Panel]
    frames: np.ndarray
    fps: float
    width: int
    height: int
    cam_id: int
    free: mujoco.MjvCamera
    shadows: bool
    reflections: bool
    preset: str
    finish: Callable[[Canvas, int], None] | None
    timed: bool
    flat: bool = False


def _render_range(
    job: _Job,
    start: int,
    stop: int,
    path: Path,
    progress: Callable[[float], None] | None = None,
    done: Any = None,
) -> list[int]:
    """Frames [start, stop) of the job to the MP4 ``path``; returns their render times [ns].
    Panels whose decorations keep state (trails) see every earlier frame first (kinematics and
    decorations, no rasterization). ``done`` (a shared counter) counts finished frames."""
    panels, width, height, frames = job.panels, job.width, job.height, job.frames
    model = job.model
    # one buffer for all panels, each drawn into its own viewport and read back at once: one
    # synchronisation with the (software) rasterizer per frame instead of one per panel
    renderer = OffscreenRenderer(model, height=height, width=width * len(panels), max_geom=2000)
    _copy_camera(job.free, renderer.camera)
    data = mujoco.MjData(model)
    times: list[int] = []
    try:
        for idx in frames[:start]:  # the state of the decorations at the first frame
            for panel in panels:
                if panel.decorate is None:
                    continue
                sample = min(int(idx), len(panel.qpos) - 1)
                data.qpos[:] = panel.qpos[sample]
                if panel.prepare is not None:
                    panel.prepare(sample, data)
                mujoco.mj_kinematics(model, data)
                renderer.scene.ngeom = 0  # thrown away: only the panel's own state counts
                panel.decorate(renderer.scene, sample, data)
        writer = BackgroundWriter(open_mp4_writer(path, job.fps, job.preset))
        try:
            for k in range(start, stop):
                idx = frames[k]
                checkpoint()  # a Ctrl-C whose KeyboardInterrupt was lost in a finalizer
                cameras = []
                t0 = time.perf_counter_ns()
                for j, panel in enumerate(panels):
                    sample = min(int(idx), len(panel.qpos) - 1)
                    _prepare_panel(model, renderer, data, panel, sample, job.cam_id,
                                   job.shadows, job.reflections, job.flat)  # fmt: skip
                    renderer.draw(j * width, width)
                    # the two eyes' cameras are offset by the inter-pupillary distance;
                    # mono is their mean
                    eyes = renderer.scene.camera
                    cameras.append(mujoco.mjv_averageCamera(eyes[0], eyes[1]))
                image = renderer.read()
                if job.timed:  # per panel: the rate of one panel's size
                    share = (time.perf_counter_ns() - t0) // len(panels)
                    times.extend([share] * len(panels))
                for j, panel in enumerate(panels):
                    if panel.overlay is not None and height >= OVERLAY_MIN_HEIGHT:
                        canvas = Canvas(image[:, j * width : (j + 1) * width])
                        sample = min(int(idx), len(panel.qpos) - 1)
                        panel.overlay(canvas, sample, cameras[j])
                        canvas.finish()
                for j in range(1, len(panels)):  # a line between the runs
                    image[:, j * width - 1 : j * width + 1] = 235
                if job.finish is not None:
                    canvas = Canvas(image)
                    job.finish(canvas, k)
                    canvas.finish()
                writer.append_data(image)
                if done is not None:
                    with done.get_lock():
                        done.value += 1
                if progress is not None and k % 10 == 0:
                    progress((k + 1) / len(frames))
        finally:
            writer.close()
    finally:
        renderer.close()
    return times


def _render_parallel(
    job: _Job, path: Path, count: int, progress: Callable[[float], None] | None
) -> list[int]:
    """The job's frames in ``count`` consecutive parts, each by a forked process into its own
    MP4, then joined into ``path`` (stream copy: the parts share every encoder setting)."""
    import multiprocessing
    import shutil
    import tempfile

    ctx = multiprocessing.get_context("fork")
    n = len(job.frames)
    bounds = np.linspace(0, n, count + 1).astype(int)
    done = ctx.Value("i", 0)
    results = ctx.Queue()
    parts_dir = Path(tempfile.mkdtemp(prefix=".mjcbf-video-", dir=path.parent))
    parts = [parts_dir / f"part{k}.mp4" for k in range(count)]
    procs = [
        ctx.Process(target=_render_part, args=(job, int(a), int(b), parts[k], done, results, k))
        for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))
    ]
    try:
        for proc in procs:
            proc.start()
        outcomes: dict[int, tuple[str, Any]] = {}
        while len(outcomes) < count:
            checkpoint()
            try:
                k, status, value = results.get(timeout=0.2)
                outcomes[k] = (status, value)
            except Exception:  # queue.Empty: nothing finished yet
                if any(p.exitcode not in (None, 0) for p in procs) and results.empty():
                    time.sleep(0.2)
                    if results.empty():
                        raise RuntimeError("a video worker process died") from None
            if progress is not None:
                progress(min(done.value, n - 1) / n)
        for proc in procs:
            proc.join()
        failed = [v for s, v in outcomes.values() if s != "ok"]
        if failed:
            raise RuntimeError(f"rendering the video failed: {failed[0]}")
        _join_mp4(parts, path)
        return [t for k in range(count) for t in outcomes[k][1]]
    finally:
        with interrupts_held():  # a second Ctrl-C must not leave the parts behind
            for proc in procs:
                if proc.is_alive():
                    proc.terminate()
                proc.join()
            shutil.rmtree(parts_dir, ignore_errors=True)


def _render_part(
    job: _Job, start: int, stop: int, path: Path, done: Any, results: Any, k: int
) -> None:
    """A worker process: frames [start, stop) to ``path``; ('ok', times) or ('error', why)."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        results.put((k, "ok", _render_range(job, start, stop, path, done=done)))
    except BaseException as exc:  # reported to the parent, which raises it
        results.put((k, "error", f"{type(exc).__name__}: {exc}"))
    finally:
        results.close()
        results.join_thread()
        os._exit(0)


def _join_mp4(parts: list[Path], path: Path) -> None:
    """Concatenate MP4 ``parts`` (same encoder settings) into ``path`` without re-encoding."""
    import subprocess

    import imageio_ffmpeg

    listing = parts[0].parent / "parts.txt"
    listing.write_text("".join(f"file '{p.name}'\n" for p in parts))
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-f", "concat", "-safe", "0",
           "-i", str(listing), "-c", "copy", "-movflags", "+faststart", str(path)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"joining the video's parts failed: {done.stderr.strip()[:300]}")


def _copy_camera(src: mujoco.MjvCamera, dst: mujoco.MjvCamera) -> None:
    dst.type, dst.lookat[:], dst.distance = src.type, src.lookat, src.distance
    dst.azimuth, dst.elevation = src.azimuth, src.elevation


def _prepare_panel(
    model: mujoco.MjModel,
    renderer: OffscreenRenderer,
    data: mujoco.MjData,
    panel: Panel,
    sample: int,
    cam_id: int,
    shadows: bool = False,
    reflections: bool = False,
    flat_planes: bool = False,
) -> None:
    """The scene of one panel at ``sample``, with its decorations, ready to rasterize
    (``flat_planes``: planes as thin boxes, the 'fast' preset)."""
    data.qpos[:] = panel.qpos[sample]
    if panel.prepare is not None:  # e.g. mocap ghosts, colours, before kinematics
        panel.prepare(sample, data)
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=cam_id, keep_free_camera=True)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
    if flat_planes:
        flatten_planes(renderer.scene)
    if panel.decorate is not None:
        panel.decorate(renderer.scene, sample, data)


#: half-thickness [m] of the box a plane is drawn as, and its half-size where the plane has none
FLAT_PLANE_HALF = (1e-5, 50.0)


def flatten_planes(scene: mujoco.MjvScene) -> None:
    """Draw each plane of the scene as a thin box of the plane's size: MuJoCo draws a plane as a
    grid of small squares (for lighting per vertex), which a software rasterizer pays for with
    a third of a simple frame; a flat floor looks the same under directional lights."""
    plane, box = mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_BOX
    for i in range(scene.ngeom):
        g = scene.geoms[i]
        if g.type == plane:
            g.type = box
            half = FLAT_PLANE_HALF[1]
            g.size[:] = [g.size[0] or half, g.size[1] or half, FLAT_PLANE_HALF[0]]
            g.pos[:] = g.pos - FLAT_PLANE_HALF[0] * np.asarray(g.mat).reshape(3, 3)[:, 2]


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
