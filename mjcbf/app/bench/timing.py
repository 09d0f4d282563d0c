"""Timing helpers of ``mjcbf bench``: statistics, the machine, and sections that record how
much of the CPU other processes took meanwhile."""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import math
import os
import platform
import time
import warnings
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

ns = time.perf_counter_ns


def stats(samples_ns: Any) -> dict:
    """Median and p99 [us] of timings in ns."""
    a = np.asarray(samples_ns, dtype=float) / 1e3
    if a.size == 0:
        return {"median_us": None, "p99_us": None, "n": 0}
    return {
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "n": int(a.size),
    }


def stats_us(samples_us: Any) -> dict:
    return stats(np.asarray(samples_us, dtype=float) * 1e3)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unavailable"


def _openblas_core() -> str | None:
    """The BLAS's detected core type (e.g. OpenBLAS's ``SkylakeX`` or ``Haswell``), as
    threadpoolctl reports it (``pip install threadpoolctl``; None without it)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    for info in threadpool_info():
        if info.get("user_api") == "blas" and info.get("architecture"):
            return str(info["architecture"])
    return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    """Date, versions and machine of this run."""
    import mjcbf

    dists = [
        "numpy",
        "scipy",
        "mujoco",
        "proxsuite",
        "qpsolvers",
        "daqp",
        "quadprog",
        "osqp",
        "clarabel",
        "cvxpy",
        "imageio",
        "imageio-ffmpeg",
    ]
    from mjcbf import accel

    versions = {"mjcbf": mjcbf.__version__, "python": platform.python_version()}
    versions.update({d: _version(d) for d in dists})
    versions["mink"] = _version("mink")
    # the 3+ joint step's small arithmetic: compiled (mjcbf[fast]) or numpy
    versions["kernels"] = accel.describe()
    try:
        import imageio_ffmpeg

        versions["ffmpeg"] = imageio_ffmpeg.get_ffmpeg_version()
    except Exception:  # noqa: BLE001 - informative only
        versions["ffmpeg"] = "unavailable"
    mem = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        kb = Path("/proc/meminfo").read_text().split("\n")[0].split()[1]
        mem = round(int(kb) / 2**20, 1)
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": versions,
        "machine": {
            "cpu": _cpu_model(),
            "logical_cores": os.cpu_count(),
            "usable_cores": len(os.sched_getaffinity(0)),
            "memory_gib": mem,
            "platform": platform.platform(),
            "openblas_coretype_env": os.environ.get("OPENBLAS_CORETYPE"),
            "openblas_coretype_set": "OPENBLAS_CORETYPE" in os.environ,
            "openblas_core_detected": _openblas_core(),
            "mujoco_gl": os.environ.get("MUJOCO_GL"),
            "load_average_start": list(os.getloadavg()),
            "speed_probe_us_start": speed_probe(),
        },
    }


def _cpu_counters() -> tuple[float, float, float]:
    """(busy, steal) CPU seconds of the whole machine (/proc/stat, all cores) and this
    process's own CPU seconds (all threads, plus finished children such as ffmpeg)."""
    own = sum(os.times()[:4])
    try:
        vals = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:9]]
    except (OSError, ValueError):
        return math.nan, math.nan, own
    tick = os.sysconf("SC_CLK_TCK")
    busy = vals[0] + vals[1] + vals[2] + vals[5] + vals[6]  # user nice system irq softirq
    return busy / tick, vals[7] / tick, own


def speed_probe(n: int = 3000) -> float:
    """Median time [us] of one 2x2 numpy matmul: how fast the machine runs small numpy calls
    right now (compare runs with it; it rises when the cores are shared)."""
    a = np.ones((2, 2))
    t = np.empty(n)
    for i in range(n):
        t0 = ns()
        a @ a
        t[i] = ns() - t0
    return float(np.median(t)) / 1e3


@contextlib.contextmanager
def section(name: str, into: list) -> Iterator[None]:
    """Wall [s], this process's CPU [s], and the CPU that other processes (and the hypervisor,
    as steal) took meanwhile, in cores: above ~0.1 the timings of the section are inflated."""
    w0 = time.perf_counter()
    b0, s0, o0 = _cpu_counters()
    try:
        yield
    finally:
        wall = time.perf_counter() - w0
        b1, s1, o1 = _cpu_counters()
        into.append(
            {
                "section": name,
                "wall_s": wall,
                "cpu_s": o1 - o0,
                "other_processes_cores": max(0.0, (b1 - b0) - (o1 - o0)) / wall,
                "steal_cores": (s1 - s0) / wall,
                "load_1min_end": os.getloadavg()[0],
                "speed_probe_us_end": speed_probe(),
            }
        )


class Phases:
    """Consecutive sections of one scenario: each call ends the last and starts the next."""

    def __init__(self, prefix: str, into: list, log: TextIO) -> None:
        self.prefix, self.into, self.log = prefix, into, log
        self._cm: Any = None

    def __call__(self, name: str) -> None:
        self.close()
        print(f"[bench] {self.prefix}: {name}", file=self.log)
        self._cm = section(f"{self.prefix}: {name}", self.into)
        self._cm.__enter__()

    def close(self) -> None:
        if self._cm is not None:
            self._cm.__exit__(None, None, None)
            self._cm = None


def quiet() -> contextlib.ExitStack:
    """Silence the solvers' warnings and mjcbf's progress on stderr."""
    stack = contextlib.ExitStack()
    stack.enter_context(warnings.catch_warnings())
    warnings.simplefilter("ignore")
    stack.enter_context(contextlib.redirect_stderr(io.StringIO()))
    return stack
