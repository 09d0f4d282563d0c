"""``mjcbf compare SCENARIO --targets N``: every method on N seeded random targets.

The paper's single paths say how a method behaves on one motion; users send arms to many
poses. Here each target is a pair (start, goal) of joint vectors drawn uniformly inside the
ranges (less 0.05 rad; a revolute range wider than 2 pi drawn in [-pi, pi]), both *regular*
(sigma_min >= 1.5 sqrt(eps)). A target is *clear* when the straight joint path between them
stays at sigma_min >= 1.2 sqrt(eps) (100 samples): reachable without nearing a singularity.
Every method gets the same start, the goal's 6-D pose (its joints where the method has a
posture or a joint path), the scenario's rates, speeds and duration, and runs kinematically
(qdot = u). Per method: the success rate (final position error < 5 mm and orientation error
< 0.02 rad), over all targets and over the clear ones; the time stuck (error above tolerance,
the task moving at < 10 % of the nominal's speed); RMS task error; peak joint speed; the least
sigma_min and the steps below sqrt(eps); steps out of a joint range; the median step time.

Writes ``DIR/<name>-targets/``: ``targets.json`` (every run), ``targets.md`` (the table),
``targets.png`` (success per method; least sigma_min per run).
"""

from __future__ import annotations

import copy
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mjcbf.sim.deadlock import POSITION_TOLERANCE, ROTATION_TOLERANCE, STUCK_FRACTION

#: how far inside the ranges targets are drawn [rad or m]
RANGE_INSET = 0.05
#: regular: sigma_min >= REGULAR sqrt(eps); clear: the straight path stays >= CLEAR sqrt(eps)
REGULAR, CLEAR = 1.5, 1.2

#: method key -> label; the mjcbf variants first
METHODS = {
    "cbf": "mjcbf filter, defaults (task-space nominal, posture, escape by a planned detour)",
    "cbf_planned": "mjcbf filter, planned joint-path reference (+ escape)",
    "cbf_no_escape": "mjcbf filter, task-space nominal, posture, no escape",
    "cbf_joint": "mjcbf filter, straight joint-path reference",
    "manipulability_barrier": "CBF on Yoshikawa's w = sqrt(det M) (OSCBF-style)",
    "pinv": "pseudo-inverse (no filter)",
    "scaling": "velocity scaling (MoveIt Servo's rule)",
    "nullspace": "soft manipulability (null-space gradient, pink's idea)",
    "mink": "mink solve_ik + ConfigurationLimit + VelocityLimit",
    "mink_damping": "mink, damping 1e-1",
    "mink_posture": "mink + PostureTask (goal joints)",
    "mink_singularity_limit": "mink + mjcbf SingularityLimit",
}
CBF_METHODS = ("cbf", "cbf_planned", "cbf_no_escape", "cbf_joint")
MINK_METHODS = ("mink", "mink_damping", "mink_posture", "mink_singularity_limit")


def add_arguments(c: Any) -> None:
    """``--targets``, ``--seed``, ``--workers`` on ``mjcbf compare``."""
    c.add_argument(
        "--targets",
        type=int,
        default=None,
        metavar="N",
        help="run every method on N seeded random (start, goal) pairs instead of the "
        "scenario's path; writes DIR/<name>-targets/",
    )
    c.add_argument("--seed", type=int, default=0, help="the target set's seed (default 0)")
    c.add_argument("--workers", type=int, default=1, help="processes for --targets (default 1)")
    c.add_argument(
        "--reuse",
        type=Path,
        default=None,
        metavar="TARGETS_JSON",
        help="with --targets and --methods: the other methods' records from an earlier "
        "targets.json of the same target set, as they are (reuse only what a change does "
        "not touch)",
    )


# --- the target set -------------------------------------------------------------------------
def draw_targets(scn: Any, n: int, seed: int) -> list[dict]:
    """n (start, goal) pairs for the scenario's arm (see the module docstring)."""
    arm = scn.system.arm()
    eps = float(scn.barrier.eps)
    lo, hi = arm.joint_limits()
    lo = np.where(np.isfinite(lo), lo, -math.pi)
    hi = np.where(np.isfinite(hi), hi, math.pi)
    wide = (hi - lo) > 2 * math.pi
    lo = np.where(wide, np.maximum(lo, -math.pi), lo) + RANGE_INSET
    hi = np.where(wide, np.minimum(hi, math.pi), hi) - RANGE_INSET
    rng = np.random.default_rng(seed)

    def sigma(q: np.ndarray) -> float:
        return float(arm.phi_svd(q)[1][-1])

    def regular() -> np.ndarray:
        while True:
            q = rng.uniform(lo, hi)
            if sigma(q) >= REGULAR * math.sqrt(eps):
                return q

    out = []
    for i in range(n):
        start, goal = regular(), regular()
        path_sigma = min(sigma(start + s * (goal - start)) for s in np.linspace(0, 1, 100))
        out.append({"index": i, "start": start.tolist(), "goal": goal.tolist(),
                    "path_min_sigma": path_sigma,
                    "clear": bool(path_sigma >= CLEAR * math.sqrt(eps))})  # fmt: skip
    return out


def _scenario_for(base: Any, target: dict, method: str) -> Any:
    """The base scenario from the target's start to its goal (one joints waypoint)."""
    from mjcbf.scenario.model import WaypointConfig

    scn = copy.deepcopy(base)
    goal = np.array(target["goal"])
    scn.system.initial_state = np.array(target["start"])
    ref = scn.controller.reference
    ref.waypoints = [WaypointConfig(np.array(scn.system.arm().task(goal)), scn.duration)]
    ref.joints = [goal]
    ref.interpolate = {"cbf_joint": "joint", "cbf_planned": "planned"}.get(method, "task")
    ref.escape = method in ("cbf", "cbf_planned")
    return scn


# --- one run --------------------------------------------------------------------------------
def run_target(base: Any, target: dict, methods: list[str]) -> list[dict]:
    """Every method on one target: one record each."""
    return [_run_one(base, target, m) for m in methods]


def _run_one(base: Any, target: dict, method: str) -> dict:
    scn = _scenario_for(base, target, method)
    t0 = time.perf_counter()
    plans: list[dict] = []
    if method in MINK_METHODS:
        q, step_us = _run_mink(scn, method)
    else:
        q, step_us = _run_mjcbf(scn, method, plans)
    wall = time.perf_counter() - t0
    return {"method": method, "index": target["index"], "clear": target["clear"],
            "wall_s": wall, **_score(scn, q, step_us), "detours": plans}  # fmt: skip


#: Scoring every step of every run costs as much as a run; the error, sigma_min and ranges are
#: read every SCORE_STRIDE steps and at the end (a dip shorter than that can be missed: the
#: filtered runs' own records, every step, are what the tests assert on)
SCORE_STRIDE = 4


def _run_mjcbf(
    scn: Any, method: str, plans: list[dict] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The joint trajectory (steps + 1, n) and the step times [us] of an mjcbf method or a
    baseline (the baselines without rows, saturated to the velocity box as in compare);
    ``plans`` gets the detours the controller planned."""
    from mjcbf.app.compare import _run_method

    if method in CBF_METHODS:
        from mjcbf.scenario.build import build
        from mjcbf.sim.loop import simulate

        setup = build(scn, check=False)  # (the scenario was checked when the set was drawn)
        r = simulate(
            setup.system, setup.controller, scn.duration, scn.control_dt, setup.safety_filter
        )
        if plans is not None:
            plans.extend(getattr(setup.controller, "plans", []))
        return np.vstack([r.x, setup.system.state()]), r.filter_time_us  # (the filter's)
    if method == "manipulability_barrier":
        return _run_manipulability(scn)
    out: dict = {"eps": float(scn.barrier.eps), "threshold_sigma": math.sqrt(scn.barrier.eps)}
    entry, r, _ = _run_method(scn, method, out, None, check=False)
    q = np.vstack([r.x, r.x[-1:]]) if r.steps else r.x
    return q, np.full(r.steps, entry["step_time_us_median"] or np.nan)


def _run_manipulability(scn: Any) -> tuple[np.ndarray, np.ndarray]:
    """The CBF filter with one Yoshikawa row (and the joint-range rows), the pinv nominal."""
    from mjcbf.barriers.manipulability import ManipulabilityBarrier
    from mjcbf.scenario.build import build, build_filter
    from mjcbf.sim.loop import simulate

    setup = build(scn, cbf=False, check=False)
    system = setup.system
    rows = [b for b in setup.barriers if "lambda" not in b.labels[0]]  # the joint ranges
    w_min = manipulability_floor(scn)
    flt = build_filter(scn, system, [ManipulabilityBarrier(system, w_min), *rows])
    r = simulate(system, setup.controller, scn.duration, scn.control_dt, safety_filter=flt)
    return np.vstack([r.x, system.state()]), r.filter_time_us


def manipulability_floor(scn: Any) -> float:
    """w_min: the w a regular pose of this arm has when its sigma_min is at sqrt(eps) (the
    median over 500 seeded regular samples of w / sigma_min, times sqrt(eps))."""
    arm = scn.system.arm()
    rng = np.random.default_rng(1)
    lo, hi = arm.joint_limits()
    lo = np.maximum(np.where(np.isfinite(lo), lo, -math.pi), -math.pi)
    hi = np.minimum(np.where(np.isfinite(hi), hi, math.pi), math.pi)
    ratios: list[float] = []
    while len(ratios) < 500:
        s = arm.phi_svd(rng.uniform(lo, hi))[1]
        if s[-1] >= REGULAR * math.sqrt(scn.barrier.eps):
            ratios.append(float(np.prod(s) / s[-1]))
    return float(np.median(ratios) * math.sqrt(scn.barrier.eps))


def _run_mink(scn: Any, method: str) -> tuple[np.ndarray, np.ndarray]:
    """mink's differential IK on the same start, goal pose, rates and speeds."""
    import mink

    from mjcbf.app.presenters.arm.peers import MinkStepper, _model_with_frame

    model, frame = _model_with_frame(scn)
    stepper = MinkStepper(scn, model, frame, with_barrier=method == "mink_singularity_limit")
    stepper.reset()
    tasks: list[Any] = [stepper.task]
    if method == "mink_posture":
        posture = mink.PostureTask(model, cost=1e-2)
        q_goal = stepper.q0.copy()
        q_goal[stepper.probe.qpos_adr] = scn.controller.reference.joints[0]
        posture.set_target(q_goal)
        tasks.append(posture)
    damping = 1e-1 if method == "mink_damping" else 1e-12
    steps = int(round(scn.duration / scn.control_dt))
    adr = stepper.probe.qpos_adr
    q = np.empty((steps + 1, len(adr)))
    times = np.empty(steps)
    stepper.task.set_target(stepper.targets[0])
    dt = scn.control_dt
    for i in range(steps):
        q[i] = stepper.conf.q[adr]
        t0 = time.perf_counter()
        v = mink.solve_ik(
            stepper.conf, tasks, dt, solver="daqp", damping=damping, limits=stepper.limits
        )
        stepper.conf.integrate_inplace(v, dt)
        times[i] = (time.perf_counter() - t0) * 1e6
    q[steps] = stepper.conf.q[adr]
    return q, times


def _score(scn: Any, q: np.ndarray, step_us: np.ndarray) -> dict:
    """The per-run numbers from the joint trajectory q (steps + 1, n)."""
    arm = scn.system.arm()
    eps = float(scn.barrier.eps)
    goal = scn.controller.reference.waypoints[0].target
    pos, rot = arm.task_split()
    dt = scn.control_dt
    speed = np.abs(np.diff(q, axis=0)) / dt if len(q) > 1 else np.zeros((0, q.shape[1]))
    q = np.vstack([q[:-1:SCORE_STRIDE], q[-1:]])
    dt = dt * SCORE_STRIDE  # (the last interval is shorter: counted as one stride)
    z = np.array([arm.task(qi) for qi in q])
    err = np.array([arm.task_error(goal, zi) for zi in z])
    pos_err = np.linalg.norm(err[:, pos], axis=1)
    rot_err = np.linalg.norm(err[:, rot], axis=1) if rot else np.zeros(len(q))
    sig = np.array([float(arm.phi_svd(qi)[1][-1]) for qi in q])
    lo, hi = arm.joint_limits()
    out_of_range = np.maximum(lo - q, q - hi).max(axis=1) > 0
    far = (pos_err > POSITION_TOLERANCE) | (rot_err > ROTATION_TOLERANCE)
    moved = np.linalg.norm(np.diff(z, axis=0), axis=1) / dt
    kp = float(np.mean(scn.controller.kp))
    asked = kp * np.linalg.norm(err[:-1], axis=1)
    stuck = far[:-1] & (moved < STUCK_FRACTION * asked)  # (as mjcbf.sim.deadlock, no rows)
    finite = np.isfinite(q).all()
    return {
        "success": bool(finite and not far[-1]),
        "final_position_error_m": float(pos_err[-1]),
        "final_orientation_error_rad": float(rot_err[-1]),
        "stuck_time_s": float(stuck.sum() * dt),
        "rms_task_error": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "peak_joint_speed": float(speed.max(initial=0.0)),
        "min_sigma": float(np.nanmin(sig)),
        "steps_below_threshold": int(np.sum(sig < math.sqrt(eps))) * SCORE_STRIDE,
        "steps_out_of_range": int(out_of_range.sum()) * SCORE_STRIDE,
        "step_us_median": float(np.nanmedian(step_us)) if np.isfinite(step_us).any() else None,
    }


# --- the whole set --------------------------------------------------------------------------
def _job(args: tuple) -> list[dict]:
    file, overrides, target, methods = args
    from mjcbf.scenario import load_scenario

    return run_target(load_scenario(file, overrides), target, methods)


def run_targets(
    file: Path,
    overrides: list[str],
    n: int,
    seed: int,
    methods: list[str],
    workers: int = 1,
    log: TextIO | None = None,
    partial: Path | None = None,
) -> dict:
    """Every method on n seeded targets of the scenario ``file``: the records and the table.
    ``partial``: a JSON file rewritten every 10 targets with the records so far."""
    from mjcbf.scenario import load_scenario

    base = load_scenario(file, overrides)
    targets = draw_targets(base, n, seed)
    records: list[dict] = _resumed(partial, targets, methods, log or sys.stderr)
    done = {r["index"] for r in records}
    jobs = [(file, overrides, t, methods) for t in targets if t["index"] not in done]
    started = time.perf_counter()
    log = log or sys.stderr
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            for k, recs in enumerate(pool.map(_job, jobs), len(done) + 1):
                records.extend(recs)
                _progress(log, k, n, started)
                _save_partial(partial, k, records, targets)
    else:
        for k, job in enumerate(jobs, len(done) + 1):
            records.extend(_job(job))
            _progress(log, k, n, started)
            _save_partial(partial, k, records, targets)
    eps = float(base.barrier.eps or 0.0)  # (compare refuses a scenario without eps)
    return {"scenario": base.name, "seed": seed, "n": n, "eps": eps,
            "targets": targets, "records": records,
            "table": table(records, methods, eps)}  # fmt: skip


def reused(result: dict, path: Path) -> dict:
    """``result`` with the records of the methods it did not run taken from the earlier
    targets.json ``path`` (which must hold the same targets); the table over both, in
    :data:`METHODS`' order."""
    from mjcbf.exceptions import ScenarioError

    old = json.loads(Path(path).read_text())
    a, b = old.get("targets") or [], result["targets"]
    same = len(a) == len(b) and all(
        t["clear"] == u["clear"] and np.allclose(t["start"] + t["goal"], u["start"] + u["goal"])
        for t, u in zip(a, b, strict=False)
    )
    if not same:
        raise ScenarioError(f"--reuse {path}: not the same target set (scenario, n, seed)")
    ran = {r["method"] for r in result["records"]}
    kept = [r for r in old["records"] if r["method"] in METHODS and r["method"] not in ran]
    records = result["records"] + kept
    methods = [m for m in METHODS if m in ran or any(r["method"] == m for r in kept)]
    reuse = sorted({r["method"] for r in kept}, key=list(METHODS).index)
    return {**result, "records": records, "table": table(records, methods, result["eps"]),
            "reused": {"from": str(path), "methods": reuse}}  # fmt: skip


def _save_partial(path: Path | None, k: int, records: list[dict], targets: list[dict]) -> None:
    if path is not None and k % 10 == 0:
        from mjcbf.storage.io import write_json

        done = {r["index"] for r in records}
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, {"done": len(done), "targets": [t for t in targets if t["index"] in done],
                          "records": records})  # fmt: skip


def _resumed(path: Path | None, targets: list[dict], methods: list[str], log: TextIO) -> list:
    """The records of an earlier, interrupted run of the same target set and methods (its
    partial.json), so that only the rest is run."""
    if path is None or not path.is_file():
        return []
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    same = {t["index"]: t for t in targets}
    kept = [
        r
        for r in old.get("records", [])
        if r.get("method") in methods
        and any(
            t["index"] == r["index"] and same.get(t["index"]) == t for t in old.get("targets", [])
        )
    ]
    indices = {r["index"] for r in kept}
    complete = {i for i in indices if sum(r["index"] == i for r in kept) == len(methods)}
    kept = [r for r in kept if r["index"] in complete]
    if complete:
        print(f"[targets] resuming: {len(complete)} targets already run ({path})", file=log)
    return kept


def _progress(log: TextIO, k: int, n: int, started: float) -> None:
    elapsed = time.perf_counter() - started
    left = elapsed / k * (n - k)
    print(f"[targets] {k}/{n}  {elapsed:.0f} s elapsed, ~{left:.0f} s left", file=log, flush=True)


def table(records: list[dict], methods: list[str], eps: float) -> list[dict]:
    """One row per method: success rates and the medians / worst values."""
    rows = []
    for m in methods:
        rs = [r for r in records if r["method"] == m]
        clear = [r for r in rs if r["clear"]]
        if not rs:
            continue

        def rate(group: list[dict]) -> float | None:
            return float(np.mean([r["success"] for r in group])) if group else None

        rows.append({
            "method": m, "label": METHODS[m], "runs": len(rs), "clear_runs": len(clear),
            "success": rate(rs), "success_clear": rate(clear),
            "holds_threshold": float(np.mean([r["steps_below_threshold"] == 0 for r in rs])),
            "min_sigma": float(min(r["min_sigma"] for r in rs)),
            "stuck_time_s_mean": float(np.mean([r["stuck_time_s"] for r in rs])),
            "rms_task_error_median": float(np.median([r["rms_task_error"] for r in rs])),
            "peak_joint_speed_max": float(max(r["peak_joint_speed"] for r in rs)),
            "steps_below_threshold_total": int(sum(r["steps_below_threshold"] for r in rs)),
            "steps_out_of_range_total": int(sum(r["steps_out_of_range"] for r in rs)),
            "step_us_median": _median([r["step_us_median"] for r in rs]),
            "planning_ms": [1e3 * p["planning_time_s"] for r in rs for p in r.get("detours", [])],
            "detours_found": sum(p["found"] for r in rs for p in r.get("detours", [])),
        })  # fmt: skip
    return rows


def _median(values: list) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(vals)) if vals else None


def markdown(result: dict) -> str:
    """The table as markdown."""
    th = math.sqrt(result["eps"])
    head = (
        f"{result['scenario']}: {result['n']} targets (seed {result['seed']}), "
        f"{sum(t['clear'] for t in result['targets'])} clear; sqrt(eps) = {th:.3g}\n\n"
        "| method | success | success (clear) | runs at >= sqrt(eps) | min sigma | "
        "stuck [s] (mean) | RMS error (median) | peak speed [rad/s] | steps < sqrt(eps) | "
        "steps out of range | us/step | detours planned (found) | planning [ms] "
        "(median / max) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    if result.get("reused"):
        names = ", ".join(result["reused"]["methods"])
        head = (
            head.split("\n\n")[0] + f" (rows {names}: from {result['reused']['from']}, an "
            "earlier run of the same targets)\n\n" + head.split("\n\n", 1)[1]
        )

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.0f} %"

    lines = [
        f"| {r['label']} | {pct(r['success'])} | {pct(r['success_clear'])} | "
        f"{pct(r['holds_threshold'])} | {r['min_sigma']:.3g} | {r['stuck_time_s_mean']:.2f} | "
        f"{r['rms_task_error_median']:.3g} | {r['peak_joint_speed_max']:.3g} | "
        f"{r['steps_below_threshold_total']} | {r['steps_out_of_range_total']} | "
        f"{'n/a' if r['step_us_median'] is None else format(r['step_us_median'], '.0f')} | "
        f"{_planning(r)} |"
        for r in result["table"]
    ]
    return head + "\n".join(lines) + "\n"


def _planning(row: dict) -> str:
    ms = row.get("planning_ms") or []
    if not ms:
        return "- | -"
    return (
        f"{len(ms)} ({row['detours_found']}) | {float(np.median(ms)):.0f} / {float(np.max(ms)):.0f}"
    )


def write(result: dict, out_dir: Path) -> list[Path]:
    """targets.json, targets.md and targets.png in ``out_dir``."""
    from mjcbf.storage.io import write_json

    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "targets.json", result)
    md = out_dir / "targets.md"
    md.write_text(markdown(result))
    png = out_dir / "targets.png"
    _figure(result).savefig(png, dpi=110)
    return [out_dir / "targets.json", md, png]


def _figure(result: dict) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    rows = result["table"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True)
    y = np.arange(len(rows))
    a1.barh(y - 0.2, [100 * (r["success"] or 0) for r in rows], 0.4, label="all targets")
    a1.barh(y + 0.2, [100 * (r["success_clear"] or 0) for r in rows], 0.4, label="clear targets")
    a1.set_yticks(y, [r["label"] for r in rows], fontsize=8)
    a1.invert_yaxis()
    a1.set_xlabel("reached [%]")
    a1.set_xlim(0, 100)
    a1.legend(loc="lower right", fontsize=8)
    a1.set_title(f"{result['scenario']}: {result['n']} random targets")
    th = math.sqrt(result["eps"])
    for k, r in enumerate(rows):
        sig = [x["min_sigma"] for x in result["records"] if x["method"] == r["method"]]
        a2.scatter(
            np.maximum(sig, 1e-6),
            np.full(len(sig), k) + np.random.default_rng(k).uniform(-0.3, 0.3, len(sig)),
            s=6,
        )  # noqa: E501
    a2.axvline(th, color="k", ls="--", lw=1, label="sqrt(eps)")
    a2.set_xscale("log")
    a2.set_yticks(y, [r["method"] for r in rows], fontsize=8)
    a2.invert_yaxis()
    a2.set_xlabel("least sigma_min of a run")
    a2.legend(loc="lower left", fontsize=8)
    a2.set_title("each run's least sigma_min")
    return fig


def run_command(args: Any) -> int:
    """``mjcbf compare SCENARIO --targets N``."""
    from mjcbf.exceptions import ScenarioError

    if args.targets < 1:
        raise ScenarioError(f"--targets: must be >= 1, got {args.targets}")
    methods = list(METHODS)
    if getattr(args, "methods", None):
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in METHODS]
        if unknown:
            raise ScenarioError(f"--methods: unknown {unknown}; with --targets: {list(METHODS)}")
    import importlib.util

    if importlib.util.find_spec("mink") is None:
        methods = [m for m in methods if m not in MINK_METHODS]
    name = Path(args.scenario).stem
    result = run_targets(
        Path(args.scenario),
        args.overrides,
        args.targets,
        args.seed,
        methods,
        args.workers,
        partial=Path(args.out) / f"{name}-targets" / "partial.json",
    )
    if getattr(args, "reuse", None) is not None:
        result = reused(result, args.reuse)
    out_dir = Path(args.out) / f"{result['scenario']}-targets"
    write(result, out_dir)
    print(markdown(result))
    print(f"wrote {out_dir}/ (targets.json, targets.md, targets.png)")
    return 0
