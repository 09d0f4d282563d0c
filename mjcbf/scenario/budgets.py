"""Work and memory a run, its video and a sweep will need, estimated before any of it starts and
refused in one line naming the key when beyond the stated budgets.

Budgets (the numbers are a public interface of the error messages):

- memory of one ``mjcbf run`` (both runs, their records and rollouts, the metrics and plots):
  at most :func:`memory_budget` (the smaller of 8 GiB and half the machine's memory);
- a sweep's workers together: the same budget (the process pool's workers are reduced to fit);
- video: at most :data:`MAX_VIDEO_PIXELS` rendered pixels (frames x width x height x panels);
- a sweep checks at most :data:`MAX_CHECKED_RUNS` runs per call before the first one starts.

The memory estimate is calibrated on measured peaks: 3.5 kB per control step for the Panda
(d 6, m 7, 20 rows, ``mjcbf run`` without video), about 0.75 kB for the 2-link arm.
"""

from __future__ import annotations

import os

from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.model import Scenario
from mjcbf.systems.base import ControlAffineSystem

GIB = 1 << 30
MAX_RUN_BYTES = 8 * GIB  # the budget's upper end, whatever the machine
MAX_VIDEO_PIXELS = 20_000_000_000  # e.g. 65,000 frames of 640 x 480: ~36 min of video at 30 fps
MAX_CHECKED_RUNS = 50_000  # runs of one sweep call, each loaded and checked before any starts
#: measured peak over the estimate's parts: metrics, plots and the save's temporaries
OVERHEAD = 1.3

__all__ = [
    "MAX_CHECKED_RUNS",
    "MAX_VIDEO_PIXELS",
    "check_run_memory",
    "check_video_work",
    "memory_budget",
    "run_bytes",
]


def memory_budget() -> int:
    """The memory one run (or a sweep's workers together) may use [bytes]: the smaller of
    :data:`MAX_RUN_BYTES` and half the physical memory (where the OS tells it)."""
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return MAX_RUN_BYTES
    return min(MAX_RUN_BYTES, physical // 2) if physical > 0 else MAX_RUN_BYTES


def bytes_per_step(
    n: int, m: int, d: int, k: int, nq: int, substeps: bool = False, faults: bool = False
) -> int:
    """Estimated peak bytes per control step of one simulated run (its record, the rollout
    made of it, the SVDs of its phi), before :data:`OVERHEAD`."""
    record = 8 * (n + nq + 2 * m + 2 * d + d * m + k + 3) + k + 1
    rollout = 8 * (n + nq + 2 * m + 2 * d + 2 * k + 6) + k + 1
    svd = 16 * d * m
    lists = (160 + 8 * k if substeps else 0) + (120 + 8 * m if faults else 0)
    return record + rollout + svd + lists


def run_bytes(scn: Scenario, system: ControlAffineSystem, k: int, cbf: bool) -> int:
    """Estimated peak memory of ``scn`` run on ``system`` with ``k`` barrier rows [bytes]: one
    run, and with the barrier the nominal run too (the first run's rollout kept meanwhile)."""
    steps = round(scn.duration / scn.control_dt)
    nq = system.data.qpos.size if getattr(system, "data", None) is not None else 0
    n, m, d = system.n_state, system.n_input, system.n_task
    substeps = getattr(scn.system, "physics_dt", None) is not None or (
        getattr(scn.system, "plant", None) in ("actuated", "torque")
    )
    one = bytes_per_step(n, m, d, k, nq, substeps, scn.faults is not None)
    kept = 8 * (n + nq + 2 * m + 2 * d + 2 * k + 6) + k + 1 if cbf else 0
    return int(OVERHEAD * steps * (one + kept))


def _size(b: float) -> str:
    return f"{b / GIB:.3g} GiB" if b >= GIB / 10 else f"{b / (1 << 20):.3g} MiB"


def check_run_memory(scn: Scenario, system: ControlAffineSystem, k: int, cbf: bool) -> None:
    """Refuse (ScenarioError naming ``simulation.duration``) a run whose estimated memory is
    beyond :func:`memory_budget`."""
    need, budget = run_bytes(scn, system, k, cbf), memory_budget()
    if need <= budget:
        return
    steps = round(scn.duration / scn.control_dt)
    fit = int(steps * budget / need)
    runs = "both runs" if cbf else "the run"
    raise ScenarioError(
        f"{scn.file}: simulation.duration: {steps:,} control steps need about {_size(need)} "
        f"({need / steps / 1e3:.2g} kB per step, {runs}); the memory budget is "
        f"{_size(budget)}: at most about {fit:,} steps (duration {fit * scn.control_dt:.4g} s)"
    )


def check_video_work(scn: Scenario, panels: int) -> None:
    """Refuse (ScenarioError naming ``video``) a video of more than :data:`MAX_VIDEO_PIXELS`
    pixels to render: frames (fps x the shown duration) x width x height x ``panels``."""
    v = scn.video
    shown = scn.duration if v.duration is None else min(v.duration, scn.duration)
    frames = shown * v.fps
    pixels = frames * v.width * v.height * panels
    if pixels <= MAX_VIDEO_PIXELS:
        return
    raise ScenarioError(
        f"{scn.file}: video: {frames:,.0f} frames of {panels} x {v.width} x {v.height} pixels "
        f"({pixels:.3g} pixels) are beyond the {MAX_VIDEO_PIXELS:.3g} mjcbf renders; lower "
        "video.duration, video.fps or the size, or run with --no-video"
    )
