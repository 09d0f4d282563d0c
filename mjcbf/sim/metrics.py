"""Numbers that summarize a rollout (metrics.json)."""

from __future__ import annotations

import numpy as np

from mjcbf.sim.rollout import STATUS_CODES, Rollout


def _percentile(values: np.ndarray, q: float) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.percentile(values, q)) if values.size else None


def compute_metrics(
    r: Rollout, scenario_name: str, cbf: bool, segment_ends=(), task_error=None
) -> dict:
    """The public metrics of one run (the keys are a stable interface; ``metrics.json``).

    Args:
        r: The run's record.
        scenario_name: The name stored under ``"scenario"``.
        cbf: Whether the run was filtered (stored under ``"cbf"``).
        segment_ends: The waypoints' end times [s]: the task error at each is reported;
            default ``()``.
        task_error: The task error per step, shape (N, d), for systems that wrap angles;
            default None: z_ref - z.

    Returns:
        A mapping of metric names to numbers, strings or None (a metric without a value, e.g.
        a percentile of no finite sample).
    """
    diff = r.z_ref - r.z if task_error is None else task_error
    err = np.linalg.norm(diff, axis=1) if r.steps else np.zeros(0)
    status = r.filter_status
    counts = {name: int(np.sum(status == code)) for name, code in STATUS_CODES.items()}
    if not r.complete and r.stop_reason.startswith("QP failed") and counts["failed"] == 0:
        # simulate() stops at the failed step and keeps only the steps before it, so the
        # failed step's status is not in the arrays: count it from the stop reason.
        counts["failed"] = 1
    ends: list[float | None] = []
    for t_end in segment_ends:
        idx = np.searchsorted(r.t, t_end - 1e-9 - r.dt / 2, side="right") - 1
        if 0 <= idx < r.steps and r.t[idx] + r.dt >= t_end - 1e-9:
            ends.append(float(err[idx]))
        else:
            ends.append(None)
    return {
        "scenario": scenario_name,
        "cbf": bool(cbf),
        "complete": bool(r.complete),
        "stop_reason": r.stop_reason,
        "steps": int(r.steps),
        "dt": float(r.dt),
        "max_abs_u": np.abs(r.u).max(axis=0).tolist() if r.steps else [],
        "max_abs_u_ref": np.abs(r.u_ref).max(axis=0).tolist() if r.steps else [],
        "min_sigma": float(r.sigma_min.min()) if r.steps else None,
        "min_barrier": float(r.h.min()) if r.h.size else None,
        # between control samples too: over every physics substep (= the samples' values where
        # the plant has no substeps)
        "min_barrier_substeps": float(np.nanmin(r.substep_min_h)) if r.substep_min_h.size else None,
        "min_sigma_substeps": float(np.nanmin(r.substep_min_sigma))
        if r.substep_min_sigma.size
        else None,
        "barrier_labels": list(r.barrier_labels),
        "rms_task_error": float(np.sqrt(np.mean(err**2))) if r.steps else None,
        "final_task_error": float(err[-1]) if r.steps else None,
        "task_end_errors": ends,
        "qp": {
            "solved": counts["solved"] + counts["relaxed"],
            "inactive": counts["inactive"],
            "relaxed": counts["relaxed"],
            "failed": counts["failed"],
            "largest_constraint_violation": float(r.max_violation.max()) if r.steps else 0.0,
        },
        "filter_time_us": {
            "median": _percentile(r.filter_time_us, 50),
            "p99": _percentile(r.filter_time_us, 99),
            "median_when_solving": _percentile(
                np.where(status >= STATUS_CODES["solved"], r.filter_time_us, np.nan), 50
            ),
        },
    }


def spike_ratio(nominal: dict, filtered: dict) -> list[float]:
    """max |u_j| without the barrier / with it, per input."""
    a, b = np.array(nominal["max_abs_u"]), np.array(filtered["max_abs_u"])
    if a.size == 0 or b.size == 0:  # a run that stopped before its first step
        return []
    with np.errstate(divide="ignore", invalid="ignore"):  # 0 / 0: an input unused by both
        return (a / b).tolist()


#: metrics.json keys of :func:`effect_metrics` (each run's; the comparison repeats the
#: nominal run's with the prefix ``nominal_``)
EFFECT_KEYS = (
    "singular_threshold",
    "steps_below_threshold",
    "state_limit_violation_steps",
    "max_state_limit_violation",
    "peak_input_over_limit",
)


def effect_metrics(
    r: Rollout,
    threshold: float | None,
    state_limits: tuple[np.ndarray, np.ndarray] | None,
    input_limit: np.ndarray | None,
) -> dict:
    """What a filter changes, per run: steps with sigma_min below ``threshold`` (its unit),
    steps with a state outside ``state_limits`` (lower, upper) and the largest excursion
    beyond them (the state's unit, e.g. rad), and the peak |u_j| / ``input_limit``_j
    (1 = at the limit). Keys absent where their input is None."""
    out: dict = {}
    if not r.steps:
        return out
    if threshold is not None and threshold > 0:
        out["singular_threshold"] = float(threshold)
        out["steps_below_threshold"] = int((r.sigma_min < threshold).sum())
    if state_limits is not None:
        lo, hi = (np.asarray(v, dtype=float) for v in state_limits)
        x = r.x[:, : len(lo)]
        with np.errstate(invalid="ignore"):
            beyond = np.maximum(np.maximum(lo - x, x - hi), 0.0).max(axis=1)
        out["state_limit_violation_steps"] = int((beyond > 0).sum())
        out["max_state_limit_violation"] = float(beyond.max())
    if input_limit is not None:
        limit = np.broadcast_to(np.asarray(input_limit, dtype=float), (r.u.shape[1],))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.abs(r.u).max(axis=0) / limit
        finite = ratio[np.isfinite(ratio)]
        if finite.size:
            out["peak_input_over_limit"] = float(finite.max())
    return out
