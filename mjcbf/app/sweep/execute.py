"""One run of a sweep (the same function on every backend) and what its record keeps."""

from __future__ import annotations

import math
import os
import time
from typing import Any

RECORD_VERSION = 1
#: metrics.json keys every run keeps, around the case's own (``Case.metric_keys``) before
#: ``warnings``: the deterministic ones (no wall-clock timing)
COMMON_KEYS = (
    "complete",
    "stop_reason",
    "steps",
    "max_abs_u",
    "min_sigma",
    "min_barrier",
    "initial_min_barrier",
    "recovered_at_s",
    "rms_task_error",
    "final_task_error",
    "task_end_errors",
)
QP_KEYS = ("solved", "inactive", "relaxed", "failed", "largest_constraint_violation")


def kept_metrics(metrics: dict, case_keys: tuple[str, ...] = ()) -> dict:
    """The deterministic metrics of one simulation, in a fixed order."""
    keys = (*COMMON_KEYS, *case_keys, "warnings")
    out = {k: metrics[k] for k in keys if k in metrics}
    if metrics.get("cbf") and "qp" in metrics:
        out["qp"] = {k: metrics["qp"][k] for k in QP_KEYS}
    return out


def case_keys(kept: dict) -> list[str]:
    """The case's own metrics in a kept record (``kept_metrics``), in their order."""
    common = {*COMMON_KEYS, "warnings", "qp"}
    return [k for k in kept if k not in common]


def execute_run(task: dict) -> dict:
    """Simulate one run of a sweep and return its record (the pool and Ray both call this).

    ``task``: ``id``, ``index``, ``base`` (scenario path), ``overrides``, ``cbf``, and
    ``registrations``: cases and barrier types the driver registered in-process. Errors become
    a record with status 'failed'; a run interrupted mid-way is marked 'interrupted' (never
    stored).
    """
    from mjcbf.app.runner import simulate_scenario
    from mjcbf.scenario import load_scenario, registry
    from mjcbf.sim.metrics import spike_ratio

    t0 = time.perf_counter()
    record: dict[str, Any] = {
        "version": RECORD_VERSION,
        "id": task["id"],
        "index": task["index"],
        "overrides": list(task["overrides"]),
        "cbf": bool(task["cbf"]),
        "status": "ok",
        "error": None,
        "filtered": None,
        "nominal": None,
        "comparison": None,
    }
    try:
        registry.register_all(task.get("registrations", []))
        scn = load_scenario(task["base"], list(task["overrides"]))
        case_keys = scn.case.sweep_metric_keys(scn)
        if task["cbf"]:
            _, filtered, _ = simulate_scenario(scn, cbf=True)
            record["filtered"] = kept_metrics(filtered, case_keys)
            interrupted = filtered["interrupted"]
        else:
            filtered, interrupted = None, False
        if not interrupted:
            _, nominal, _ = simulate_scenario(scn, cbf=False)
            record["nominal"] = kept_metrics(nominal, case_keys)
            interrupted = nominal["interrupted"]
        if interrupted:
            record["status"] = "interrupted"
        elif filtered is not None:
            a, b = nominal["max_abs_u"], filtered["max_abs_u"]
            record["comparison"] = {
                "spike_ratio": spike_ratio(nominal, filtered),
                "peak_spike_ratio": _ratio(max(a), max(b)) if a and b else None,
            }
        runs = [m for m in (record["filtered"], record["nominal"]) if m is not None]
        if record["status"] == "ok" and not all(m["complete"] for m in runs):
            record["status"] = "incomplete"
    except Exception as exc:  # noqa: BLE001 - a failed run is data; the sweep goes on
        record["status"] = "failed"
        record["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    record["wall_time_s"] = time.perf_counter() - t0
    record["pid"] = os.getpid()
    return record


def _ratio(a: float, b: float) -> float:
    return a / b if b else (math.inf if a else math.nan)
