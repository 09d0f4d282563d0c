"""``mjcbf bench``: where the time of a run goes, measured in one process.

For each scenario (default: both shipped case studies):

- the filter step broken into its pieces (phi / Jacobian, barrier evaluation, closest-point
  queries, QP assembly, QP solve, physics step), timed one by one on the states of a real
  rollout, and the whole ``SafetyFilter.filter`` call as the rollout itself recorded it;
- the real-time factor of the simulation alone and of the whole ``run_scenario`` with video;
- a solver comparison on the sequence of QPs that the default filter sent to its solver in a
  real rollout, each answer compared with an exact reference (quadprog's dual active-set method,
  certified by its KKT residuals and cross-checked with DAQP).

Then offscreen rendering of the arm at 640x480 and 1280x720 for each quality preset, and the
cost of encoding. Results go to stdout as Markdown, and to ``--json`` / ``--markdown`` files.

Only public pieces of mjcbf are used; QPs are recorded by wrapping the ``solve`` method of one
filter's solver instance, and whole-run phases by wrapping module functions for one call.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib.metadata
import io
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from unittest import mock

import numpy as np

ns = time.perf_counter_ns
REPO = Path(__file__).resolve().parents[1]
SHIPPED = ("two_link_singularity.yaml", "needle_suture.yaml")
RESOLUTIONS = ((640, 480), (1280, 720))
EXACT_TOL = 1e-6  # the acceptance threshold on max |x - x_exact|
NO_BOUND = 1e19  # |bound| >= this is ProxSuite's INF (1e20): no bound
BEGIN, END = "<!-- BEGIN mjcbf bench -->", "<!-- END mjcbf bench -->"

#: shortened scenarios for --quick (they still contain solver calls)
QUICK_OVERRIDES = {
    "mujoco_arm": ["simulation.duration=2.0", "video.duration=0.5"],
    "magnetic_needle": ["simulation.duration=12.0", "video.duration=0.5"],
}

#: clean rollouts per scenario type (pooled for the filter-step statistics; 1 with --quick)
ROLLOUT_REPEATS = {"mujoco_arm": 5, "magnetic_needle": 3}

#: acceptance targets of the benchmark issue
TARGETS = {
    "arm_filter_median_us": 30.0,
    "needle_filter_median_us": 100.0,
    "default_vs_fastest_exact": 2.0,
    "render_fps_640x480_fast": 100.0,
    "arm_run_with_video_s": 10.0,
}


# ------------------------------------------------------------------------------ helpers
def _stats(samples_ns) -> dict:
    """Median and p99 [us] of timings in ns."""
    a = np.asarray(samples_ns, dtype=float) / 1e3
    if a.size == 0:
        return {"median_us": None, "p99_us": None, "n": 0}
    return {
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "n": int(a.size),
    }


def _stats_us(samples_us) -> dict:
    return _stats(np.asarray(samples_us, dtype=float) * 1e3)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unavailable"


def _openblas_core() -> str | None:
    """OpenBLAS's detected core type (numpy's bundled library), if it can be asked."""
    import ctypes

    libdir = Path(np.__file__).resolve().parent.parent / "numpy.libs"
    for lib in sorted(libdir.glob("*openblas*")):
        try:
            handle = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for sym in ("scipy_openblas_get_corename64_", "openblas_get_corename64_"):
            fn = getattr(handle, sym, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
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
    versions = {"mjcbf": mjcbf.__version__, "python": platform.python_version()}
    versions.update({d: _version(d) for d in dists})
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


@contextlib.contextmanager
def _timed(module, name: str, into: dict, key: str):
    """Wrap ``module.name`` for the duration: its wall time [s] accumulates in into[key]."""
    original = getattr(module, name)
    into.setdefault(key, 0.0)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            into[key] += time.perf_counter() - t0

    with mock.patch.object(module, name, wrapper):
        yield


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
def _section(name: str, into: list):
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


class _Phases:
    """Consecutive sections of one scenario: each call ends the last and starts the next."""

    def __init__(self, prefix: str, into: list, log) -> None:
        self.prefix, self.into, self.log, self._cm = prefix, into, log, None

    def __call__(self, name: str) -> None:
        self.close()
        print(f"[bench] {self.prefix}: {name}", file=self.log)
        self._cm = _section(f"{self.prefix}: {name}", self.into)
        self._cm.__enter__()

    def close(self) -> None:
        if self._cm is not None:
            self._cm.__exit__(None, None, None)
            self._cm = None


def _quiet():
    """Silence the solvers' warnings and mjcbf's progress on stderr."""
    stack = contextlib.ExitStack()
    stack.enter_context(warnings.catch_warnings())
    warnings.simplefilter("ignore")
    stack.enter_context(contextlib.redirect_stderr(io.StringIO()))
    return stack


# ------------------------------------------------------------------------------ QP recording
def record_qps(scn) -> tuple[list[tuple], list[int], object]:
    """Simulate with the default filter, recording every QP sent to its solver.

    Returns (problems (H, g, C, l, lb, ub) copies, in-rollout solve times [ns], rollout).
    The solver instance's ``solve`` is wrapped; the answers are unchanged. The single-row
    closed form is switched off here, so every QP of the rollout reaches the solver and the
    comparison replays the whole sequence (the closed form is one of the compared methods).
    """
    import dataclasses

    from mjcbf.build import build
    from mjcbf.simulate import simulate

    scn = dataclasses.replace(
        scn, filter=dataclasses.replace(scn.filter, single_row_closed_form=False)
    )
    setup = build(scn, cbf=True)
    solver = setup.safety_filter.solver
    original = solver.solve
    problems: list[tuple] = []
    times: list[int] = []

    def recording_solve(H, g, C, l, lb=None, ub=None):
        t0 = ns()
        sol = original(H, g, C, l, lb, ub)
        times.append(ns() - t0)
        problems.append(tuple(None if a is None else np.array(a) for a in (H, g, C, l, lb, ub)))
        return sol

    solver.solve = recording_solve
    try:
        rollout = simulate(
            setup.system,
            setup.controller,
            scn.duration,
            scn.control_dt,
            safety_filter=setup.safety_filter,
        )
    finally:
        del solver.solve
    return problems, times, rollout


# ------------------------------------------------------------------------------ filter pieces
def time_pieces(scn, rollout, passes: int, max_states: int | None) -> dict:
    """Each piece of the filter step, timed alone on the rollout's states [us].

    phi is timed at a state not yet cached (the system caches per state); the other pieces
    run with phi cached, as in the control loop where the nominal controller asks first.
    """
    from mjcbf.barriers import EigenvalueBarrier
    from mjcbf.build import build
    from mjcbf.safety_filter import NoSolutionFound

    n = rollout.steps
    stride = 1 if not max_states or n <= max_states else int(math.ceil(n / max_states))
    idx = np.arange(0, n, stride)
    X, V, U, T = rollout.x[idx], rollout.u_ref[idx], rollout.u[idx], rollout.t[idx]
    setup = build(scn, cbf=True)
    system, flt, ctl = setup.system, setup.safety_filter, setup.controller
    barriers = flt.barriers
    dummy = X[0] + 0.123  # a state that is never asked: it evicts the per-state caches
    geometry = [b for b in barriers if hasattr(b, "geometry") and hasattr(b, "activation_distance")]
    generic = None
    if not any(isinstance(b, EigenvalueBarrier) for b in barriers):
        with contextlib.suppress(NotImplementedError):
            system.compute_phi_derivatives(X[0])
            eps = scn.barrier.eps if scn.barrier.eps else 0.05
            generic = EigenvalueBarrier(system.n_task, system.n_input, eps)

    t: dict[str, list[int]] = {
        k: []
        for k in (
            "phi",
            "barrier",
            "closest",
            "closest_uncached",
            "generic",
            "assembly",
            "controller",
            "step",
        )
    }
    gc.collect()
    for _ in range(passes):
        for x, v, u, tt in zip(X, V, U, T, strict=True):
            system.compute_phi(dummy)
            t0 = ns()
            system.compute_phi(x)
            t["phi"].append(ns() - t0)

            for b in geometry:
                # The barrier's own query (its neighbor list, refreshed as the rollout moves;
                # timed before the barrier so the refreshes are counted here), and the plain
                # ObstacleSet query (a KD-tree query every time) for comparison.
                s = b.geometry.to_unit(x)
                t0 = ns()
                b.neighbors.closest_points(s)
                t["closest"].append(ns() - t0)
                t0 = ns()
                b.geometry.obstacles.closest_points(s, b.activation_distance)
                t["closest_uncached"].append(ns() - t0)
            t0 = ns()
            values = [b.evaluate(system, x) for b in barriers]
            t["barrier"].append(ns() - t0)
            if generic is not None:
                t0 = ns()
                generic.evaluate(system, x)
                t["generic"].append(ns() - t0)

            for b, bv in zip(barriers, values, strict=True):
                b.evaluate = lambda _sys, _x, _bv=bv: _bv  # instance-level: values given
            try:
                t0 = ns()
                flt.build_problem(x, v)
                t["assembly"].append(ns() - t0)
            finally:
                for b in barriers:
                    del b.evaluate

            t0 = ns()
            ctl.compute(float(tt), x)
            t["controller"].append(ns() - t0)

            system.set_state(x)
            t0 = ns()
            system.step(u, scn.control_dt)
            t["step"].append(ns() - t0)

    # The whole filter call in a tight loop on the same states (phi cached, as in the loop);
    # a fresh filter per pass so its solver sees the rollout's warm-start sequence.
    calls, solving = [], []
    for _ in range(passes):
        setup = build(scn, cbf=True)
        system, flt = setup.system, setup.safety_filter
        gc.collect()
        for x, v in zip(X, V, strict=True):
            system.compute_phi(x)
            t0 = ns()
            try:
                res = flt.filter(x, v)
            except NoSolutionFound:
                continue
            calls.append(ns() - t0)
            solving.append(res.solver_called)
    calls_a, solving_a = np.array(calls), np.array(solving, dtype=bool)
    pieces = {
        "phi_jacobian": _stats(t["phi"]),
        "barrier": _stats(t["barrier"]),
        "closest_points": _stats(t["closest"]) if geometry else None,
        "closest_points_uncached": _stats(t["closest_uncached"]) if geometry else None,
        "generic_eigenvalue_barrier": _stats(t["generic"]) if generic is not None else None,
        "qp_assembly": _stats(t["assembly"]),
        "nominal_controller": _stats(t["controller"]),
        "physics_step": _stats(t["step"]),
        "filter_call_replay": _stats(calls_a),
        "filter_call_replay_solving": _stats(calls_a[solving_a]),
        "filter_call_replay_inactive": _stats(calls_a[~solving_a]),
    }
    return {"states": int(len(idx)), "stride": stride, "passes": passes, "pieces": pieces}


# ------------------------------------------------------------------------------ reference
def _rows_form(H, g, C, l, lb, ub):
    """All constraints as rows A x >= b, unbounded ones dropped."""
    n = H.shape[0]
    A, b = [C], [l]
    if lb is not None:
        A.append(np.eye(n))
        b.append(lb)
    if ub is not None:
        A.append(-np.eye(n))
        b.append(-ub)
    A, b = np.vstack(A), np.concatenate(b)
    keep = b > -NO_BOUND
    return A[keep], b[keep]


def exact_reference(problems: list[tuple]) -> tuple[list[np.ndarray], dict]:
    """Exact solutions: quadprog (Goldfarb-Idnani dual active set), certified by KKT residuals
    and cross-checked with DAQP (primal active set). Returns (solutions, summary)."""
    import quadprog

    xs, kkt, diff_daqp = [], 0.0, 0.0
    daqp_solve = _daqp_native()
    for H, g, C, l, lb, ub in problems:
        A, b = _rows_form(H, g, C, l, lb, ub)
        x, _, _, _, lam, _ = quadprog.solve_qp(H, -g, A.T, b)
        slack = A @ x - b
        res = max(
            float(np.abs(H @ x + g - A.T @ lam).max()),  # stationarity
            float(max(0.0, -slack.min())) if slack.size else 0.0,  # primal feasibility
            float(max(0.0, -lam.min())) if lam.size else 0.0,  # dual feasibility
            float(np.abs(lam * slack).max()) if lam.size else 0.0,  # complementarity
        )
        kkt = max(kkt, res)
        if daqp_solve is not None:
            xd = daqp_solve(H, g, C, l, lb, ub)
            diff_daqp = max(diff_daqp, float(np.abs(xd - x).max()) if xd is not None else math.inf)
        xs.append(x)
    summary = {
        "method": "quadprog.solve_qp (Goldfarb-Idnani dual active set, exact up to rounding), "
        "box bounds as rows, unbounded rows dropped",
        "max_kkt_residual": kkt,
        "max_abs_diff_daqp": diff_daqp if daqp_solve is not None else None,
    }
    return xs, summary


# ------------------------------------------------------------------------------ solvers
def _daqp_native():
    try:
        import daqp
    except ImportError:
        return None
    from ctypes import c_int

    def solve(H, g, C, l, lb, ub):
        rows = C.shape[0]
        if lb is not None:
            bu = np.concatenate((np.minimum(ub, 1e30), np.full(rows, 1e30)))
            bl = np.concatenate((np.maximum(lb, -1e30), l))
        else:
            bu, bl = np.full(rows, 1e30), l
        x, _, flag, _ = daqp.solve(H, g, C, bu, bl, np.zeros(bu.size, dtype=c_int))
        return np.asarray(x) if flag > 0 else None

    return solve


def _quadprog_native():
    import quadprog

    def solve(H, g, C, l, lb, ub):
        A, b = _rows_form(H, g, C, l, lb, ub)
        return quadprog.solve_qp(H, -g, A.T, b)[0]

    return solve


def _qpsolvers_defaults(backend: str):
    """A qpsolvers backend with its own default settings (mjcbf passes tight ones)."""
    import qpsolvers

    def solve(H, g, C, l, lb, ub):
        problem = qpsolvers.Problem(H, g, -C, -l, lb=lb, ub=ub)
        sol = qpsolvers.solve_problem(problem, solver=backend)
        return np.array(sol.x) if sol.found and sol.x is not None else None

    return solve


def _mjcbf_solver(name: str, n: int, rows: int, box: bool):
    from mjcbf.qp import make_solver

    solver = make_solver(name, n, rows, box)

    def solve(H, g, C, l, lb, ub):
        sol = solver.solve(H, g, C, l, lb, ub)
        return sol.x if sol.solved else None

    return solve


def _mjcbf_default(n: int, rows: int, box: bool):
    """What the default SafetyFilter runs on a QP it has built: one row without bounds, the
    closed-form projection (filter.single_row_closed_form; the filter calls it with v known,
    here in QP form); otherwise the certified guess, then ProxSuite."""
    from mjcbf.active_set import GuessThenSolve, minimize_one_row
    from mjcbf.qp import ProxsuiteSolver

    if rows == 1 and not box:
        return lambda H, g, C, l, lb, ub: minimize_one_row(H, g, C[0], float(l[0]))
    solver = GuessThenSolve(ProxsuiteSolver(n, rows, box))

    def solve(H, g, C, l, lb, ub):
        sol = solver.solve(H, g, C, l, lb, ub)
        return sol.x if sol.solved else None

    return solve


def _cvxpy_rebuilt(info: dict):
    import cvxpy as cp

    def solve(H, g, C, l, lb, ub):
        x = cp.Variable(H.shape[0])
        cons = [C @ x >= l]
        if lb is not None:
            cons += [x >= lb, x <= ub]
        prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, H) + g @ x), cons)
        prob.solve()
        info.setdefault("solver", prob.solver_stats.solver_name)
        return None if x.value is None else np.array(x.value)

    return solve


def closed_form_numpy(H, g, C, l, lb=None, ub=None):
    """One row, no box: u = v + max(0, (l - c.v) / (c H^-1 c)) H^-1 c with v = -H^-1 g."""
    w = np.linalg.solve(H, np.column_stack((g, C[0])))
    v, hc = -w[:, 0], w[:, 1]
    gap = l[0] - C[0] @ v
    return v if gap <= 0.0 else v + (gap / (C[0] @ hc)) * hc


def closed_form_floats(H, g, C, l, lb=None, ub=None):
    """The same projection for two inputs, in plain float arithmetic."""
    (a, b), (c, d) = H.tolist()
    g0, g1 = g.tolist()
    c0, c1 = C[0].tolist()
    det = a * d - b * c
    v0, v1 = (b * g1 - d * g0) / det, (c * g0 - a * g1) / det  # -H^-1 g
    h0, h1 = (d * c0 - b * c1) / det, (a * c1 - c * c0) / det  # H^-1 c
    gap = float(l[0]) - (c0 * v0 + c1 * v1)
    if gap > 0.0:
        k = gap / (c0 * h0 + c1 * h1)
        v0, v1 = v0 + k * h0, v1 + k * h1
    return np.array((v0, v1))


def _available(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def solver_table(n: int, rows: int, box: bool, cvxpy_info: dict) -> list[dict]:
    """The solvers compared: label, settings, factory (None: unavailable), applicability."""
    import qpsolvers

    have = set(qpsolvers.available_solvers)
    single = rows == 1 and not box
    from mjcbf.qp import BACKEND_SETTINGS

    prox_tight = BACKEND_SETTINGS["proxqp"]
    osqp_tight = BACKEND_SETTINGS["osqp"]
    clarabel_tight = BACKEND_SETTINGS["clarabel"]

    def fmt(d):
        return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items())

    def qps(backend):
        return (lambda: _qpsolvers_defaults(backend)) if backend in have else None

    def mj(name, backend=None):
        if backend is not None and backend not in have:
            return None
        return lambda: _mjcbf_solver(name, n, rows, box)

    table = [
        dict(
            key="mjcbf_default",
            label="mjcbf default: one-row closed form, else certified active-set guess + ProxSuite",
            settings="one row without box (the arm): mjcbf.active_set.minimize_one_row, the "
            "filter's closed form; otherwise GuessThenSolve(ProxsuiteSolver)",
            make=lambda: _mjcbf_default(n, rows, box),
        ),
        dict(
            key="proxsuite",
            label="ProxSuite alone, reused + warm start (filter.active_set_guess: false)",
            settings="mjcbf.qp.ProxsuiteSolver: eps_abs=1e-9, eps_rel=0, duality-gap check 1e-9",
            make=mj("proxsuite"),
        ),
        dict(
            key="qpsolvers:proxqp",
            label="ProxSuite via qpsolvers (filter.solver: qpsolvers:proxqp)",
            settings=fmt(prox_tight) + " (mjcbf.qp.BACKEND_SETTINGS); rebuilt each step",
            make=mj("qpsolvers:proxqp", "proxqp"),
        ),
        dict(
            key="qpsolvers:proxqp-defaults",
            label="ProxSuite via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("proxqp"),
        ),
        dict(
            key="qpsolvers:daqp",
            label="DAQP via qpsolvers (filter.solver: qpsolvers:daqp)",
            settings="backend defaults (active set)",
            make=mj("qpsolvers:daqp", "daqp"),
        ),
        dict(
            key="daqp",
            label="DAQP, native daqp.solve",
            settings="defaults (active set)",
            make=(lambda: _daqp_native()) if _available("daqp") else None,
        ),
        dict(
            key="qpsolvers:quadprog",
            label="quadprog via qpsolvers (filter.solver: qpsolvers:quadprog)",
            settings="exact dual active set",
            make=mj("qpsolvers:quadprog", "quadprog"),
        ),
        dict(
            key="quadprog",
            label="quadprog, native solve_qp",
            settings="exact dual active set",
            make=_quadprog_native if _available("quadprog") else None,
        ),
        dict(
            key="qpsolvers:osqp",
            label="OSQP via qpsolvers (filter.solver: qpsolvers:osqp)",
            settings=fmt(osqp_tight) + " (mjcbf.qp.BACKEND_SETTINGS)",
            make=mj("qpsolvers:osqp", "osqp"),
        ),
        dict(
            key="qpsolvers:osqp-defaults",
            label="OSQP via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("osqp"),
        ),
        dict(
            key="qpsolvers:clarabel",
            label="Clarabel via qpsolvers (filter.solver: qpsolvers:clarabel)",
            settings=fmt(clarabel_tight) + " (mjcbf.qp.BACKEND_SETTINGS)",
            make=mj("qpsolvers:clarabel", "clarabel"),
        ),
        dict(
            key="qpsolvers:clarabel-defaults",
            label="Clarabel via qpsolvers, backend defaults",
            settings="backend defaults",
            make=qps("clarabel"),
        ),
        dict(
            key="cvxpy",
            label="cvxpy, problem rebuilt each step",
            settings="cvxpy defaults (solver chosen by cvxpy)",
            make=(lambda: _cvxpy_rebuilt(cvxpy_info)) if _available("cvxpy") else None,
            slow=True,
        ),
        dict(
            key="closed_form",
            label="closed-form projection, numpy",
            settings="exact for one row and no box",
            make=(lambda: closed_form_numpy) if single else None,
            applicable=single,
        ),
        dict(
            key="closed_form_floats",
            label="closed-form projection, plain floats (2 inputs)",
            settings="exact for one row, no box, n = 2",
            make=(lambda: closed_form_floats) if single and n == 2 else None,
            applicable=single and n == 2,
        ),
    ]
    for row in table:
        row.setdefault("applicable", True)
        row.setdefault("slow", False)
    return table


def compare_solvers(problems: list[tuple], passes: int, slow_limit: int | None) -> dict:
    """Replay the recorded QPs through every solver: time per solve and error vs exact."""
    if not problems:
        return {"problems": 0, "reference": None, "solvers": []}
    H, _, C, _, lb, _ = problems[0]
    n, rows, box = H.shape[0], C.shape[0], lb is not None
    with _quiet():
        exact, reference = exact_reference(problems)
    cvxpy_info: dict = {}
    table = solver_table(n, rows, box, cvxpy_info)
    results, runnable = [], []
    for row in table:
        entry = {
            "key": row["key"],
            "label": row["label"],
            "settings": row["settings"],
            "applicable": row["applicable"],
            "available": row["make"] is not None or not row["applicable"],
        }
        results.append(entry)
        if not row["applicable"] or row["make"] is None:
            entry.update(median_us=None, p99_us=None, max_abs_error=None, within_tol=None)
            entry["note"] = (
                "n/a (needs one row and no box)" if not row["applicable"] else ("not installed")
            )
            continue
        todo = problems if not row["slow"] or not slow_limit else problems[:slow_limit]
        runnable.append((row, entry, todo, {"times": [], "errors": [], "failures": 0}))
    # Passes outermost, so a change of machine load spreads over all solvers alike.
    with _quiet():
        for p in range(passes):
            for row, _, todo, acc in runnable:
                if row["slow"] and p > 0:
                    continue
                solve = row["make"]()  # fresh per pass: the warm-start chain restarts
                gc.collect()
                for i, (H, g, C, l, lb, ub) in enumerate(todo):
                    t0 = ns()
                    try:
                        x = solve(H, g, C, l, lb, ub)
                    except Exception:  # noqa: BLE001 - a backend fault counts as a failure
                        x = None
                    acc["times"].append(ns() - t0)
                    if p == 0:
                        if x is None or not np.all(np.isfinite(x)):
                            acc["failures"] += 1
                        else:
                            acc["errors"].append(float(np.abs(np.asarray(x) - exact[i]).max()))
    for row, entry, todo, acc in runnable:
        st = _stats(acc["times"])
        err = max(acc["errors"]) if acc["errors"] else None
        entry.update(
            median_us=st["median_us"],
            p99_us=st["p99_us"],
            solves=st["n"],
            problems=len(todo),
            failures=acc["failures"],
            max_abs_error=err,
            within_tol=bool(acc["failures"] == 0 and err is not None and err <= EXACT_TOL),
        )
        if row["key"] == "cvxpy" and cvxpy_info.get("solver"):
            entry["settings"] += f": {cvxpy_info['solver']}"
    default = next(r for r in results if r["key"] == "mjcbf_default")
    for r in results:
        base = default.get("median_us")
        r["ratio_to_default"] = r["median_us"] / base if r.get("median_us") and base else None
    return {
        "problems": len(problems),
        "n_variables": n,
        "n_rows": rows,
        "box": box,
        "reference": reference,
        "tolerance": EXACT_TOL,
        "solvers": results,
    }


# ------------------------------------------------------------------------------ whole runs
def time_run_with_video(scn, tmp: Path) -> dict:
    """``run_scenario`` with video (both runs, files, plots, MP4), split into its phases [s]."""
    import mjcbf.needle_outputs
    import mjcbf.runner
    from mjcbf.runner import run_scenario

    phases: dict[str, float] = {}
    render_ns: list[int] = []
    video = tmp / f"{scn.name}.mp4"
    with contextlib.ExitStack() as stack:
        stack.enter_context(_timed_renderer(render_ns))
        stack.enter_context(_timed(mjcbf.runner, "render_rollout_video", phases, "video_s"))
        stack.enter_context(_timed(mjcbf.needle_outputs, "render_needle_video", phases, "video_s"))
        stack.enter_context(_timed(mjcbf.runner, "write_arm_plots", phases, "plots_s"))
        stack.enter_context(_timed(mjcbf.runner, "write_needle_plots", phases, "plots_s"))
        stack.enter_context(_timed(mjcbf.runner, "simulate_scenario", phases, "simulate_s"))
        t0 = time.perf_counter()
        out = run_scenario(scn, tmp / "runs", video=video, make_video=True, log=io.StringIO())
        wall = time.perf_counter() - t0
    frames = out.metrics.get("video", {}).get("frames", 0)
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
        "video_render_ms_per_frame": _render_ms(render_ns),
        "video_render_fps": 1e3 / _render_ms(render_ns) if render_ns else None,
        "video_config": f"{scn.video.width}x{scn.video.height} {scn.video.quality}",
    }


def time_cli_run(path: Path, tmp: Path) -> dict:
    """``mjcbf run SCENARIO`` in a new process (imports included) [s]."""
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    cmd = [sys.executable, "-m", "mjcbf.cli", "run", str(path), "--out", str(tmp / "cli")]
    cmd += ["--video", str(tmp / "cli.mp4")]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t0
    return {"command": "mjcbf run " + path.name, "wall_s": wall, "exit_code": proc.returncode}


# ------------------------------------------------------------------------------ scenarios
def bench_scenario(path: Path, quick: bool, tmp: Path, log, sections: list) -> dict:
    """Every measurement of one scenario."""
    from mjcbf.build import build
    from mjcbf.runner import simulate_scenario
    from mjcbf.scenario import load_scenario

    probe = load_scenario(path)
    overrides = QUICK_OVERRIDES.get(probe.system_type, []) if quick else []
    scn = load_scenario(path, overrides)
    phase = _Phases(scn.name, sections, log)
    phase("setup")
    t0 = time.perf_counter()
    with _quiet():
        build(scn, cbf=True)  # the first build meshes the singular set (needle), cached after
    setup_s = time.perf_counter() - t0

    phase("rollouts")
    repeats = 1 if quick else ROLLOUT_REPEATS.get(scn.system_type, 3)
    runs = []
    with _quiet():
        if not quick:
            simulate_scenario(scn, cbf=True)  # warm-up, untimed: caches, lazy imports
        for _ in range(repeats):
            gc.collect()
            runs.append(simulate_scenario(scn, cbf=True)[:2])
    rollout = runs[0][0]
    called = rollout.filter_status >= 2
    steps = rollout.steps
    ft = np.concatenate([r.filter_time_us for r, _ in runs])
    called_all = np.concatenate([r.filter_status >= 2 for r, _ in runs])
    walls = [m["wall_time_s"] for _, m in runs]
    in_rollout = {
        "all": _stats_us(ft),
        "solving": _stats_us(ft[called_all]),
        "inactive": _stats_us(ft[~called_all]),
        "per_rollout_median_us": [float(np.median(r.filter_time_us)) for r, _ in runs],
        "rollouts": repeats,
        "solver_calls": int(called.sum()),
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

    phase("recording QPs")
    with _quiet():
        problems, solve_ns, _ = record_qps(scn)
    in_rollout["qp_solve"] = _stats(solve_ns)

    phase("filter pieces")
    with _quiet():
        breakdown = time_pieces(scn, rollout, 1 if quick else 3, 150 if quick else None)

    phase(f"solvers on {len(problems)} QPs")
    if quick:
        problems = problems[:10]
    solvers = compare_solvers(problems, 1 if quick else 3, 5 if quick else None)

    phase("run with video")
    with _quiet():
        with_video = time_run_with_video(scn, tmp / scn.name)
    out = {
        "name": scn.name,
        "file": str(path),
        "system_type": scn.system_type,
        "overrides": overrides,
        "setup_s": setup_s,
        "filter_in_rollout": in_rollout,
        "filter_breakdown": breakdown,
        "simulation": sim,
        "run_with_video": with_video,
        "solvers": solvers,
    }
    if not quick and scn.system_type == "mujoco_arm":
        phase("mjcbf run in a new process")
        out["cli_run"] = time_cli_run(path, tmp / "cli")
    phase.close()
    return out


# ------------------------------------------------------------------------------ rendering
def bench_render(path: Path, frames: int, tmp: Path, log, sections: list) -> dict:
    """Render fps of the arm (plain model and the arm video's scene) and encode cost."""
    import mujoco

    import mjcbf.render as render
    from mjcbf.build import build
    from mjcbf.runner import render_rollout_video, simulate_scenario
    from mjcbf.scenario import load_scenario

    base = load_scenario(path, ["simulation.duration=4.0"])
    with _quiet():
        rollout, _, _ = simulate_scenario(base, cbf=True)
    qpos = rollout.qpos
    gl_renderer = None
    results = []
    phase = _Phases("render", sections, log)
    for quality, preset_cfg in render.QUALITY.items():
        samples, shadows, reflections, preset = preset_cfg[:4]  # (MSAA, shadows, refl., x264)
        for width, height in RESOLUTIONS:
            phase(f"{quality} {width}x{height}")
            model = build(base, cbf=False).system.model
            model.vis.quality.offsamples = samples
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, height)
            renderer = mujoco.Renderer(model, height=height, width=width, max_geom=2000)
            cam = -1
            if base.video.camera:
                cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, base.video.camera)
            if gl_renderer is None:
                gl_renderer = _gl_renderer_name(renderer)
            data = mujoco.MjData(model)
            warm = 1 if frames < 10 else 2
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
            encode = time_encode(images, base.video.fps, preset, tmp / f"enc-{quality}-{width}.mp4")
            video = time_render_video(
                load_scenario(
                    path,
                    [
                        "simulation.duration=4.0",
                        f"video.width={width}",
                        f"video.height={height}",
                        f"video.quality={quality}",
                        f"video.duration={frames / base.video.fps}",
                    ],
                ),
                rollout,
                tmp / f"video-{quality}-{width}.mp4",
                render_rollout_video,
            )
            r = float(np.median(render_ns)) / 1e6
            results.append(
                {
                    "quality": quality,
                    "width": width,
                    "height": height,
                    "x264_preset": preset,
                    "frames": frames,
                    "render_ms_per_frame": r,
                    "render_fps": 1e3 / r,
                    "render_p99_ms": float(np.percentile(render_ns, 99)) / 1e6,
                    "scene_update_ms_per_frame": float(np.median(scene_ns)) / 1e6,
                    **encode,
                    **video,
                }
            )
            del images
    phase.close()
    return {"gl_renderer": gl_renderer, "scenario": base.name, "results": results}


def _gl_renderer_name(renderer) -> str | None:
    """GL_RENDERER of the current context (e.g. Mesa llvmpipe), best effort."""
    try:
        from OpenGL import GL

        ctx = getattr(renderer, "_gl_context", None)
        if ctx is not None:
            ctx.make_current()
        name = GL.glGetString(GL.GL_RENDERER)
        return name.decode() if name else None
    except Exception:  # noqa: BLE001 - informative only
        return None


def time_encode(images: list, fps: float, preset: str, path: Path) -> dict:
    """Encode frames with libx264 as render_video does: wall and ffmpeg CPU per frame."""
    from mjcbf.render import open_mp4_writer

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


@contextlib.contextmanager
def _timed_renderer(times: list[int]):
    """While active, every ``mujoco.Renderer.render`` call appends its time [ns] to times."""
    import mujoco

    base = mujoco.Renderer

    class TimedRenderer(base):
        def render(self, *args, **kwargs):
            t0 = ns()
            out = super().render(*args, **kwargs)
            times.append(ns() - t0)
            return out

    with mock.patch.object(mujoco, "Renderer", TimedRenderer):
        yield


def _render_ms(times: list[int]) -> float | None:
    """Median render time [ms], the first (context warm-up) frame left out."""
    if not times:
        return None
    return float(np.median(times[1:] if len(times) > 1 else times)) / 1e6


def time_render_video(scn, rollout, path: Path, render_fn: Callable) -> dict:
    """The arm video as mjcbf makes it (decorations, encoder): renderer time and total wall."""
    from mjcbf.build import build

    times: list[int] = []
    system = build(scn, cbf=False).system
    with _timed_renderer(times):
        t0 = time.perf_counter()
        frames = render_fn(scn, system, rollout, path, log=io.StringIO())
        wall = time.perf_counter() - t0
    r = _render_ms(times)
    return {
        "video_frames": frames,
        "video_render_ms_per_frame": r,
        "video_render_fps": 1e3 / r,
        "video_wall_fps": frames / wall,
    }


# ------------------------------------------------------------------------------ targets
def evaluate_targets(results: dict) -> list[dict]:
    """Each acceptance target of the benchmark issue: measured, met."""
    out = []
    quick = results["quick"]

    def add(what, target, measured, met, note=""):
        out.append(
            {"target": what, "limit": target, "measured": measured, "met": met, "note": note}
        )

    for s in results["scenarios"]:
        kind = "arm" if s["system_type"] == "mujoco_arm" else "needle"
        key = f"{kind}_filter_median_us"
        fr = s["filter_in_rollout"]
        med = fr["all"]["median_us"]
        add(
            f"{s['name']}: filter step median [us]",
            TARGETS[key],
            med,
            med is not None and med <= TARGETS[key],
            f"in the rollout (SafetyFilter.filter as recorded); solving steps "
            f"{_fmt(fr['solving']['median_us'])} us, inactive "
            f"{_fmt(fr['inactive']['median_us'])} us",
        )
        sv = s["solvers"]
        rows = [r for r in sv["solvers"] if r.get("median_us") is not None]
        default = next((r for r in rows if r["key"] == "mjcbf_default"), None)
        alone = next((r for r in rows if r["key"] == "proxsuite"), None)
        exact = [r for r in rows if r["within_tol"] and r["key"] != "mjcbf_default"]
        if default and exact:
            best = min(exact, key=lambda r: r["median_us"])
            ratio = default["median_us"] / best["median_us"]
            note = (
                f"default path {_fmt(default['median_us'])} us, "
                f"{'exact' if default['within_tol'] else 'NOT within tolerance'}; fastest "
                f"exact: {best['label']} ({_fmt(best['median_us'])} us)"
            )
            general = [r for r in exact if not r["key"].startswith("closed_form")]
            if general:
                gbest = min(general, key=lambda r: r["median_us"])
                if gbest is not best:
                    note += (
                        f"; fastest general QP solver: {gbest['label']} "
                        f"({_fmt(gbest['median_us'])} us)"
                    )
            if alone:
                note += (
                    f"; ProxSuite alone {_fmt(alone['median_us'])} us = "
                    f"{alone['median_us'] / best['median_us']:.1f}x the fastest"
                )
            add(
                f"{s['name']}: default solver path median / fastest exact solver",
                TARGETS["default_vs_fastest_exact"],
                ratio,
                bool(default["within_tol"]) and ratio <= TARGETS["default_vs_fastest_exact"],
                note,
            )
        failing = [r["label"] for r in sv["solvers"] if r.get("within_tol") is False]
        computed = all(
            r["max_abs_error"] is not None or r.get("failures") or not r["applicable"]
            for r in sv["solvers"]
            if r["available"] and r["applicable"]
        )
        add(
            f"{s['name']}: every answer within {EXACT_TOL:g} of exact, or marked failing",
            EXACT_TOL,
            len(failing),
            computed,
            ("failing: " + "; ".join(failing)) if failing else "all within tolerance",
        )
        if s["system_type"] == "mujoco_arm":
            rv = s["run_with_video"]
            cli = s.get("cli_run")
            measured = cli["wall_s"] if cli else rv["wall_s"]
            add(
                f"{s['name']}: whole run with video [s]"
                + (" (quick: shortened, not the target run)" if quick else ""),
                TARGETS["arm_run_with_video_s"],
                measured,
                (not quick) and measured <= TARGETS["arm_run_with_video_s"],
                f"new process (mjcbf run) {_fmt(cli['wall_s'] if cli else None)} s; in-process "
                f"run_scenario {_fmt(rv['wall_s'])} s, of which video {_fmt(rv['video_s'])} s "
                f"({rv['video_frames']} frames), plots {_fmt(rv['plots_s'])} s, simulations "
                f"{_fmt(rv['simulate_both_runs_s'])} s",
            )
    rend = results.get("render")
    if rend:
        short = next(
            (
                r
                for r in rend["results"]
                if r["quality"] == "fast" and (r["width"], r["height"]) == (640, 480)
            ),
            None,
        )
        arm = next((s for s in results["scenarios"] if s["system_type"] == "mujoco_arm"), None)
        whole = arm["run_with_video"] if arm else None
        if whole and whole["video_config"] == "640x480 fast" and whole["video_render_fps"]:
            measured, where = whole["video_render_fps"], f"the arm's whole video ({arm['name']})"
        else:
            measured, where = short["video_render_fps"], "short arm video"
        add(
            "offscreen render fps, 640x480, 'fast' (arm video, as mjcbf renders it)",
            TARGETS["render_fps_640x480_fast"],
            measured,
            measured >= TARGETS["render_fps_640x480_fast"],
            f"Renderer.render in {where}; short video ({short['frames']} frames) "
            f"{_fmt(short['video_render_fps'])} fps; the model alone "
            f"{_fmt(short['render_fps'])} fps",
        )
    return out


# ------------------------------------------------------------------------------ markdown
def _fmt(x, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.2e}"
    return f"{x:.{digits}g}" if abs(x) < 10**digits else f"{x:.0f}"


PIECE_LABELS = {
    "phi_jacobian": "phi / Jacobian (uncached state)",
    "barrier": "barrier evaluation (configured barrier)",
    "closest_points": "closest-point query (part of the barrier; its neighbor list)",
    "closest_points_uncached": "closest-point query, a KD-tree query each time (for comparison)",
    "generic_eigenvalue_barrier": "generic EigenvalueBarrier (eigh + dphi), for comparison",
    "qp_assembly": "QP assembly (build_problem, barrier values given)",
    "nominal_controller": "nominal controller (pinv)",
    "physics_step": "physics step (system.step)",
    "filter_call_replay": "whole filter call, tight replay",
    "filter_call_replay_solving": "  steps that call the solver",
    "filter_call_replay_inactive": "  steps where v is already safe",
}


def to_markdown(results: dict) -> str:
    """The results as Markdown tables."""
    meta, mach, v = results["meta"], results["meta"]["machine"], results["meta"]["versions"]
    env = mach["openblas_coretype_env"]
    coretype = f"= {env}" if mach["openblas_coretype_set"] else "not set"
    gl = (results.get("render") or {}).get("gl_renderer") or "n/a"
    L = []
    quick = " (QUICK smoke mode: shortened runs, not the reference numbers)"
    L.append(
        f"Generated by `{results['command']}` on {meta['date']}"
        + (quick if results["quick"] else "")
        + f", {results['wall_s']:.0f} s."
    )
    L.append("")
    L.append(
        f"Machine: {mach['cpu']}, {mach['logical_cores']} logical cores "
        f"({mach['usable_cores']} usable), {mach['memory_gib']} GiB, {mach['platform']}; "
        f"OPENBLAS_CORETYPE {coretype} (OpenBLAS detected {mach['openblas_core_detected']}); "
        f"MUJOCO_GL={mach['mujoco_gl']}; GL renderer {gl}. "
        f"Load average (1 min) at start {mach['load_average_start'][0]:.2f}, at end "
        f"{mach['load_average_end'][0]:.2f}."
    )
    L.append("")
    L.append("Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".")
    L.append("")
    L.append("### Targets")
    L.append("")
    L.append("| target | limit | measured | met | detail |")
    L.append("| --- | --- | --- | --- | --- |")
    for t in results["targets"]:
        L.append(
            f"| {t['target']} | {_fmt(t['limit'])} | {_fmt(t['measured'])} | "
            f"{'**yes**' if t['met'] else '**no**'} | {t['note']} |"
        )
    L.append("")
    L.append(
        "Contention: CPU used by other processes while each section ran, in cores (of "
        f"{mach['logical_cores']}), from /proc/stat minus this process and its children; "
        "above ~0.1 the section's timings are inflated by sharing the cores. Speed probe: "
        "median of one 2x2 numpy matmul (the unit of the filter's cost), "
        f"{_fmt(mach['speed_probe_us_start'])} us at the start."
    )
    L.append("")
    L.append(
        "| section | wall [s] | own CPU [s] | other processes [cores] | steal [cores] | "
        "speed probe at end [us] |"
    )
    L.append("| --- | --- | --- | --- | --- | --- |")
    for sec in results.get("sections", []):
        L.append(
            f"| {sec['section']} | {_fmt(sec['wall_s'])} | {_fmt(sec['cpu_s'])} | "
            f"{sec['other_processes_cores']:.2f} | {sec['steal_cores']:.2f} | "
            f"{_fmt(sec['speed_probe_us_end'])} |"
        )
    L.append("")
    for s in results["scenarios"]:
        fr, bd = s["filter_in_rollout"], s["filter_breakdown"]
        L.append(f"### Filter step: {s['name']}")
        L.append("")
        per = ", ".join(_fmt(m) for m in fr.get("per_rollout_median_us", []))
        L.append(
            f"{fr['steps']} control steps, {fr['solver_calls']} of them call the solver; the "
            f"rollout rows pool {fr.get('rollouts', 1)} rollouts (medians {per} us). Pieces "
            f"timed one by one on {bd['states']} rollout states x {bd['passes']} passes "
            f"(perf_counter_ns)."
        )
        L.append("")
        L.append("| piece | median [us] | p99 [us] | samples |")
        L.append("| --- | --- | --- | --- |")
        for key, label in PIECE_LABELS.items():
            st = bd["pieces"].get(key)
            if st is None:
                L.append(f"| {label} | n/a | n/a | 0 |")
                continue
            if key == "filter_call_replay":
                qs = fr["qp_solve"]
                L.append(
                    f"| QP solve (default path, in the rollout) | {_fmt(qs['median_us'])} | "
                    f"{_fmt(qs['p99_us'])} | {qs['n']} |"
                )
            L.append(f"| {label} | {_fmt(st['median_us'])} | {_fmt(st['p99_us'])} | {st['n']} |")
        for key, label in (
            ("all", "**whole filter call, in the rollout (target)**"),
            ("solving", "  steps that call the solver"),
            ("inactive", "  steps where v is already safe"),
        ):
            st = fr[key]
            L.append(f"| {label} | {_fmt(st['median_us'])} | {_fmt(st['p99_us'])} | {st['n']} |")
        L.append("")
    L.append("### Whole runs")
    L.append("")
    L.append(
        "RTF = simulated time / wall time. Without video: `simulate_scenario` (the filtered run "
        "alone). With video: `run_scenario` in this process (filtered and nominal runs, files, "
        "plots, MP4), split into its phases; the arm's `mjcbf run` is also timed in a new "
        "process (imports included)."
    )
    L.append("")
    L.append(
        "| scenario | simulated [s] | RTF without video | mean loop step [us] | with video: "
        "wall [s] | RTF | both simulations [s] | plots [s] | video [s] | frames (config) | "
        "render fps in the video | `mjcbf run`, new process [s] |"
    )
    L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for s in results["scenarios"]:
        sim, rv = s["simulation"], s["run_with_video"]
        cli = s.get("cli_run")
        L.append(
            f"| {s['name']} | {_fmt(sim['simulated_s'])} | {_fmt(sim['real_time_factor'])} | "
            f"{_fmt(sim['mean_loop_step_us'])} | {_fmt(rv['wall_s'])} | "
            f"{_fmt(rv['real_time_factor'])} | {_fmt(rv['simulate_both_runs_s'])} | "
            f"{_fmt(rv['plots_s'])} | {_fmt(rv['video_s'])} | {rv['video_frames']} "
            f"({rv['video_config']}) | {_fmt(rv['video_render_fps'])} | "
            f"{_fmt(cli['wall_s']) if cli else 'n/a'} |"
        )
    L.append("")
    for s in results["scenarios"]:
        sv = s["solvers"]
        ref = sv["reference"]
        L.append(f"### Solvers: {s['name']}")
        L.append("")
        if not sv["problems"]:
            L.append("No QP reached the solver in this rollout.")
            L.append("")
            continue
        L.append(
            f"{sv['problems']} QPs recorded from the rollout ({sv['n_variables']} variables, "
            f"{sv['n_rows']} rows{', box bounds' if sv['box'] else ''}), replayed in order. "
            f"Exact reference: {ref['method']}; largest KKT residual "
            f"{_fmt(ref['max_kkt_residual'])}, "
            f"largest difference from DAQP {_fmt(ref['max_abs_diff_daqp'])}. Error = max over "
            f"QPs of max_i |x_i - x_exact_i|; tolerance {sv['tolerance']:g}."
        )
        L.append("")
        L.append(
            "| solver | settings | median [us] | p99 [us] | max abs error | ratio to default "
            "| within 1e-6 |"
        )
        L.append("| --- | --- | --- | --- | --- | --- | --- |")
        for r in sv["solvers"]:
            if r.get("median_us") is None:
                L.append(f"| {r['label']} | {r['settings']} | {r['note']} | | | | |")
                continue
            ok = "yes" if r["within_tol"] else "**no**"
            if r.get("failures"):
                ok += f" ({r['failures']} of {r['problems']} failed)"
            L.append(
                f"| {r['label']} | {r['settings']} | {_fmt(r['median_us'])} | "
                f"{_fmt(r['p99_us'])} | {_fmt(r['max_abs_error'])} | "
                f"{_fmt(r['ratio_to_default'])} | {ok} |"
            )
        L.append("")
    rend = results.get("render")
    if rend:
        L.append(f"### Rendering ({rend['scenario']}, offscreen)")
        L.append("")
        L.append(
            "render = `mujoco.Renderer.render` alone (mjr_render + readPixels); plain = the model "
            "only; video scene = inside `render_video` with the arm video's trail and targets; "
            "encode = libx264 through imageio as `render_video` does (wall, and ffmpeg CPU); "
            "video = the whole `render_video` call (render + scene + encode)."
        )
        L.append("")
        L.append(
            "| preset | resolution | render fps, plain | render fps, video scene | scene update "
            "[ms] | x264 preset | encode fps | encode CPU [ms/frame] | video fps (all) |"
        )
        L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in rend["results"]:
            L.append(
                f"| {r['quality']} | {r['width']}x{r['height']} | {_fmt(r['render_fps'])} | "
                f"{_fmt(r['video_render_fps'])} | {_fmt(r['scene_update_ms_per_frame'])} | "
                f"{r['x264_preset']} | {_fmt(r['encode_fps'])} | "
                f"{_fmt(r['encode_cpu_ms_per_frame'])} | {_fmt(r['video_wall_fps'])} |"
            )
        L.append("")
    return "\n".join(L) + "\n"


def write_markdown(path: Path, body: str) -> None:
    """Write the generated block; text of an existing file outside its markers is kept."""
    block = f"{BEGIN}\n{body}{END}\n"
    text = block
    if path.is_file():
        old = path.read_text()
        if BEGIN in old and END in old:
            head, rest = old.split(BEGIN, 1)
            tail = rest.split(END, 1)[1].lstrip("\n")
            text = head + block + ("\n" + tail if tail else "")
        else:
            text = "# Benchmarks\n\n" + block
    else:
        text = "# Benchmarks\n\n" + block
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


# ------------------------------------------------------------------------------ entry points
def default_scenarios() -> list[Path]:
    """The shipped case studies (repository's scenarios/, else ./scenarios/)."""
    for root in (REPO / "scenarios", Path("scenarios")):
        if all((root / n).is_file() for n in SHIPPED):
            return [root / n for n in SHIPPED]
    return [Path("scenarios") / n for n in SHIPPED]


def benchmark(scenarios: list[Path], quick: bool = False, log=sys.stderr) -> dict:
    """Run every measurement; returns the JSON-ready results."""
    from mjcbf.scenario import load_scenario

    os.environ.setdefault("MUJOCO_GL", "egl")
    t0 = time.perf_counter()
    sections: list[dict] = []
    results = {"meta": machine_info(), "quick": quick, "scenarios": [], "sections": sections}
    with tempfile.TemporaryDirectory(prefix="mjcbf-bench-") as tmp_s:
        tmp = Path(tmp_s)
        for path in scenarios:
            results["scenarios"].append(bench_scenario(Path(path), quick, tmp, log, sections))
        arm = next(
            (Path(p) for p in scenarios if load_scenario(p).system_type == "mujoco_arm"),
            REPO / "scenarios" / SHIPPED[0],
        )
        results["render"] = bench_render(arm, 2 if quick else 60, tmp / "render", log, sections)
    results["meta"]["machine"]["load_average_end"] = list(os.getloadavg())
    results["wall_s"] = time.perf_counter() - t0
    results["targets"] = evaluate_targets(results)
    return results


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to the CLI's subparsers."""
    b = subparsers.add_parser(
        "bench", help="time the filter pieces, QP solvers, rendering and whole runs"
    )
    b.add_argument("--json", type=Path, default=None, metavar="PATH", help="write results as JSON")
    b.add_argument(
        "--markdown", type=Path, default=None, metavar="PATH", help="write the Markdown tables"
    )
    b.add_argument(
        "--quick", action="store_true", help="smoke mode: shortened runs, few samples (~30 s)"
    )
    b.add_argument(
        "--scenarios",
        type=Path,
        nargs="+",
        default=None,
        metavar="YAML",
        help="scenario files (default: the shipped two_link_singularity and needle_suture)",
    )
    return b


def run_bench(args) -> int:
    """``mjcbf bench``: measure, print the Markdown, write the files; returns the exit code."""
    scenarios = args.scenarios or default_scenarios()
    results = benchmark(scenarios, quick=args.quick)
    cmd = "mjcbf bench" + (" --quick" if args.quick else "")
    if args.scenarios:
        cmd += " --scenarios " + " ".join(str(p) for p in args.scenarios)
    results["command"] = cmd
    body = to_markdown(results)
    print(body)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(_jsonable(results), indent=2) + "\n")
    if args.markdown:
        write_markdown(args.markdown, body)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point: ``python -m mjcbf.bench [--json PATH] ...``."""
    parser = argparse.ArgumentParser(prog="mjcbf")
    add_parser(parser.add_subparsers(dest="command", required=True))
    return run_bench(parser.parse_args(["bench", *(sys.argv[1:] if argv is None else argv)]))


if __name__ == "__main__":
    sys.exit(main())
