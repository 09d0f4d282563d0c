"""The measurements of ``mjcbf bench`` on whole runs: rollouts, a run with its video, ``mjcbf
run`` in a new process, and offscreen rendering and encoding."""

from __future__ import annotations

import gc
import io
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.app.bench.pieces import time_pieces
from mjcbf.app.bench.qp_replay import compare_solvers, record_qps
from mjcbf.app.bench.step import time_control_step
from mjcbf.app.bench.timing import Phases, ns, quiet, stats, stats_us
from mjcbf.app.presenters.base import presenter_for

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout

RESOLUTIONS = ((640, 480), (1280, 720))


def bench_scenario(path: Path, quick: bool, tmp: Path, log: TextIO, sections: list) -> dict:
    """Every measurement of one scenario."""
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    case = load_scenario(path).case
    overrides = list(presenter_for(case).bench.quick_overrides) if quick else []
    scn = load_scenario(path, overrides)
    phase = Phases(scn.name, sections, log)
    phase("setup")
    t0 = time.perf_counter()
    with quiet():
        build(scn, cbf=True)  # the first build makes what is cached (the needle's obstacles)
    setup_s = time.perf_counter() - t0

    phase("rollouts")
    repeats = 1 if quick else presenter_for(case).bench.rollout_repeats
    in_rollout, sim, rollout = time_rollouts(scn, repeats, warm_up=not quick)

    phase("control step, and peer tools in lockstep")
    with quiet():
        found = presenter_for(case).bench_peers(scn)
        steppers = found if isinstance(found, list) else []
        timed = time_control_step(scn, repeats, steppers)
    step = timed.pop("mjcbf")
    peers: dict | None = timed or (found if isinstance(found, dict) else None)

    phase("recording QPs")
    with quiet():
        problems, solve_ns, _ = record_qps(scn)
    in_rollout["qp_solve"] = stats(solve_ns)

    phase("filter pieces")
    with quiet():
        breakdown = time_pieces(scn, rollout, 1 if quick else 3, 150 if quick else None)

    phase(f"solvers on {len(problems)} QPs")
    if quick:
        problems = problems[:10]
    solvers = compare_solvers(problems, 1 if quick else 3, 5 if quick else None)

    phase("run with video")
    with quiet():
        with_video = time_run_with_video(scn, tmp / scn.name)
    out = {
        "name": scn.name,
        "file": str(path),
        "system_type": scn.system_type,
        "control_dt_ms": scn.control_dt * 1e3,
        "overrides": overrides,
        "setup_s": setup_s,
        "filter_in_rollout": in_rollout,
        "filter_breakdown": breakdown,
        "simulation": sim,
        "control_step": step,
        "peers": peers,
        "run_with_video": with_video,
        "solvers": solvers,
    }
    if not quick and presenter_for(case).bench.target(scn.name, "run_with_video_s") is not None:
        phase("mjcbf run in a new process")
        out["cli_run"] = time_cli_run(path, tmp / "cli")
    phase.close()
    return out


def time_rollouts(scn: Scenario, repeats: int, warm_up: bool) -> tuple[dict, dict, Rollout]:
    """The filter step as the rollouts recorded it, and the simulation's real-time factor."""
    from mjcbf.app.runner import simulate_scenario

    runs = []
    with quiet():
        if warm_up:
            simulate_scenario(scn, cbf=True)  # untimed: caches, lazy imports
        for _ in range(repeats):
            gc.collect()
            runs.append(simulate_scenario(scn, cbf=True)[:2])
    rollout = runs[0][0]
    steps = rollout.steps
    ft = np.concatenate([r.filter_time_us for r, _ in runs])
    called_all = np.concatenate([r.filter_status >= 2 for r, _ in runs])
    walls = [m["wall_time_s"] for _, m in runs]
    in_rollout = {
        "all": stats_us(ft),
        "mean_us": float(ft.mean()) if ft.size else None,
        "solving": stats_us(ft[called_all]),
        "inactive": stats_us(ft[~called_all]),
        "per_rollout_median_us": [float(np.median(r.filter_time_us)) for r, _ in runs],
        "rollouts": repeats,
        "solver_calls": int((rollout.filter_status >= 2).sum()),
        "steps": int(steps),
    }
    wall = float(np.median(walls))
    sim = {
        "simulated_s": steps * scn.control_dt,
        "wall_s": wall,
        "wall_s_each": walls,
        "real_time_factor": steps * scn.control_dt / wall,
        "mean_loop_step_us": wall / steps * 1e6 if steps else None,
        "complete": bool(rollout.complete),
    }
    return in_rollout, sim, rollout


def time_run_with_video(scn: Scenario, tmp: Path) -> dict:
    """``run_scenario`` with video (both runs, files, plots, MP4), split into its phases [s]."""
    from mjcbf.app.runner import run_scenario

    video = tmp / f"{scn.name}.mp4"
    t0 = time.perf_counter()
    out = run_scenario(scn, tmp / "runs", video=video, make_video=True, log=io.StringIO())
    wall = time.perf_counter() - t0
    phases = out.phase_s
    frames = out.metrics.get("video", {}).get("frames", 0)
    render_ms = _render_ms(out.render_times_ns)
    return {
        "simulated_s": scn.duration,
        "wall_s": wall,
        "real_time_factor": scn.duration / wall,
        "simulate_both_runs_s": phases["simulate_s"],
        "plots_s": phases["plots_s"],
        "video_s": phases["video_s"],
        "other_s": wall - phases["simulate_s"] - phases["plots_s"] - phases["video_s"],
        "video_frames": frames,
        "video_fps": frames / phases["video_s"] if phases["video_s"] > 0 else None,
        "video_seconds": frames / scn.video.fps,
        "video_render_ms_per_frame": render_ms,
        "video_render_fps": 1e3 / render_ms if render_ms else None,
        "video_config": f"{scn.video.width}x{scn.video.height} {scn.video.quality}",
    }


def time_cli_run(path: Path, tmp: Path) -> dict:
    """``mjcbf run SCENARIO`` in a new process (imports included) [s]."""
    runs = tmp / f"cli-{path.stem}"  # its own folder: only this scenario's runs are read back
    cmd = [sys.executable, "-m", "mjcbf", "run", str(path), "--out", str(runs)]
    cmd += ["--video", str(tmp / f"cli-{path.stem}.mp4")]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ), check=False)
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"command": "mjcbf run " + path.name, "wall_s": wall}
    out["exit_code"] = proc.returncode
    found = sorted(runs.glob("*/metrics.json"))
    for metrics in found:
        phases = json.loads(metrics.read_text()).get("phases_s", {})
        if phases.get("video_s"):  # the filtered run's: it renders the video
            out["video_s"] = phases["video_s"]
            out["video_share"] = phases["video_s"] / wall if wall > 0 else None
    return out


def bench_render(path: Path, frames: int, tmp: Path, log: TextIO, sections: list) -> dict:
    """Render fps of the scenario's model (alone, and in the case's video scene) and the
    encoder's cost, for each quality preset at each resolution."""
    from mjcbf.app.render import QUALITY
    from mjcbf.app.runner import simulate_scenario
    from mjcbf.scenario import load_scenario

    base = load_scenario(path, ["simulation.duration=4.0"])
    with quiet():
        rollout, _, _ = simulate_scenario(base, cbf=True)
    gl_renderer = None
    results = []
    phase = Phases("render", sections, log)
    for quality, (samples, shadows, reflections, preset) in QUALITY.items():
        for width, height in RESOLUTIONS:
            phase(f"{quality} {width}x{height}")
            plain, images, name = _render_plain(
                base, rollout, frames, quality, width, height, (samples, shadows, reflections)
            )
            gl_renderer = gl_renderer or name
            encode = time_encode(images, base.video.fps, preset, tmp / f"enc-{quality}-{width}.mp4")
            scn = load_scenario(
                path,
                [
                    "simulation.duration=4.0",
                    f"video.width={width}",
                    f"video.height={height}",
                    f"video.quality={quality}",
                    f"video.duration={frames / base.video.fps}",
                ],
            )
            video = time_render_video(scn, rollout, tmp / f"video-{quality}-{width}.mp4")
            results.append(
                {
                    "quality": quality,
                    "width": width,
                    "height": height,
                    "x264_preset": preset,
                    "frames": frames,
                    **plain,
                    **encode,
                    **video,
                }
            )
            del images
    phase.close()
    return {"gl_renderer": gl_renderer, "scenario": base.name, "results": results}


def _render_plain(
    scn: Scenario,
    rollout: Rollout,
    frames: int,
    quality: str,
    width: int,
    height: int,
    flags: tuple[int, bool, bool],
) -> tuple[dict, list, str | None]:
    """The model alone rendered at ``frames`` rollout samples: timings, images, GL renderer."""
    import mujoco

    from mjcbf.app.gl import OffscreenRenderer
    from mjcbf.scenario.build import build

    samples, shadows, reflections = flags
    model = build(scn, cbf=False).system.model
    model.vis.quality.offsamples = samples
    renderer = OffscreenRenderer(model, height=height, width=width, max_geom=2000)
    cam = -1
    if scn.video.camera:
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, scn.video.camera)
    name = _gl_renderer_name()
    data = mujoco.MjData(model)
    warm = 1 if frames < 10 else 2
    qpos = rollout.qpos
    idx = np.linspace(0, len(qpos) - 1, frames + warm).astype(int)
    scene_ns, render_ns, images = [], [], []
    for k, i in enumerate(idx):
        t0 = ns()
        data.qpos[:] = qpos[i]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera=cam)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
        t1 = ns()
        img = renderer.render()
        t2 = ns()
        if k >= warm:
            scene_ns.append(t1 - t0)
            render_ns.append(t2 - t1)
            images.append(img)
    renderer.close()
    r = float(np.median(render_ns)) / 1e6
    timings = {
        "render_ms_per_frame": r,
        "render_fps": 1e3 / r,
        "render_p99_ms": float(np.percentile(render_ns, 99)) / 1e6,
        "scene_update_ms_per_frame": float(np.median(scene_ns)) / 1e6,
    }
    return timings, images, name


def _gl_renderer_name() -> str | None:
    """GL_RENDERER of the current context (e.g. Mesa llvmpipe), best effort."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        return name.decode() if name else None
    except Exception:  # noqa: BLE001 - informative only
        return None


def time_encode(images: list, fps: float, preset: str, path: Path) -> dict:
    """Encode frames with libx264 as render_video does: wall and ffmpeg CPU per frame."""
    from mjcbf.app.render import open_mp4_writer

    path.parent.mkdir(parents=True, exist_ok=True)
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    writer = open_mp4_writer(path, fps, preset)
    for img in images:
        writer.append_data(img)
    writer.close()
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    n = max(1, len(images))
    return {
        "encode_ms_per_frame": wall / n * 1e3,
        "encode_fps": n / wall,
        "encode_cpu_ms_per_frame": cpu / n * 1e3,
    }


def _render_ms(times: list[int]) -> float | None:
    """Median render time [ms], the first (context warm-up) frame left out."""
    if not times:
        return None
    return float(np.median(times[1:] if len(times) > 1 else times)) / 1e6


def time_render_video(scn: Scenario, rollout: Rollout, path: Path) -> dict[str, Any]:
    """The case's video as mjcbf makes it (decorations, encoder): render time and total wall."""
    from mjcbf.scenario.build import build

    times: list[int] = []
    setup = build(scn, cbf=False)
    t0 = time.perf_counter()
    frames = presenter_for(scn.case).render_video(scn, setup, rollout, path, io.StringIO(), times)
    wall = time.perf_counter() - t0
    r = _render_ms(times)
    return {
        "video_frames": frames,
        "video_render_ms_per_frame": r,
        "video_render_fps": 1e3 / r if r else None,
        "video_wall_fps": frames / wall,
    }
