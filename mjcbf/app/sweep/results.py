"""A sweep's stored runs and what is built from them alone: results.csv and summary.json."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.app.sweep.execute import case_keys
from mjcbf.app.sweep.plan import RunSpec, Sweep
from mjcbf.storage.io import atomic_path


def sweep_dir(out: Path, sweep: Sweep) -> Path:
    return Path(out) / sweep.name


def read_record(path: Path, run: RunSpec) -> dict | None:
    """A stored run, or None when absent, unreadable or not this run."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("id") != run.id or rec.get("status") == "interrupted":
        return None
    return rec


def _distribution_of(values: Iterable[Any]) -> dict | None:
    v = np.array([x for x in values if isinstance(x, int | float) and not isinstance(x, bool)])
    v = v[np.isfinite(v)] if v.size else v
    if not v.size:
        return None
    return {
        "n": int(v.size),
        "min": float(v.min()),
        "p5": float(np.percentile(v, 5)),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
        "mean": float(v.mean()),
    }


def _flat_metrics(prefix: str, m: dict | None, tol: float) -> dict:
    if m is None:
        return {}
    row: dict[str, Any] = {}
    mb = m.get("min_barrier")
    row[f"{prefix}violation"] = None if mb is None else bool(mb < -tol)
    row[f"{prefix}min_barrier"] = mb
    row[f"{prefix}initial_min_barrier"] = m.get("initial_min_barrier")
    row[f"{prefix}min_sigma"] = m.get("min_sigma")
    row[f"{prefix}rms_task_error"] = m.get("rms_task_error")
    row[f"{prefix}final_task_error"] = m.get("final_task_error")
    for k, e in enumerate(m.get("task_end_errors") or []):
        row[f"{prefix}task_end_errors[{k}]"] = e
    u = m.get("max_abs_u") or []
    row[f"{prefix}max_abs_u"] = max(u) if u else None
    for j, v in enumerate(u):
        row[f"{prefix}max_abs_u[{j}]"] = v
    for key in case_keys(m):  # the case's own metrics, in its order
        row[f"{prefix}{key}"] = m[key]
    if "qp" in m:
        row[f"{prefix}qp_relaxed"] = m["qp"]["relaxed"]
        row[f"{prefix}qp_failed"] = m["qp"]["failed"]
        row[f"{prefix}largest_constraint_violation"] = m["qp"]["largest_constraint_violation"]
    row[f"{prefix}complete"] = m.get("complete")
    row[f"{prefix}steps"] = m.get("steps")
    row[f"{prefix}warnings"] = len(m.get("warnings") or [])
    return row


def metric_row(rec: dict, tol: float) -> dict:
    row: dict[str, Any] = {"status": rec["status"]}
    comp = rec.get("comparison") or {}
    if rec.get("cbf"):
        row["spike_ratio"] = comp.get("peak_spike_ratio")
        for j, s in enumerate(comp.get("spike_ratio") or []):
            row[f"spike_ratio[{j}]"] = s
    row.update(_flat_metrics("", rec.get("filtered"), tol))
    row.update(_flat_metrics("nominal_", rec.get("nominal"), tol))
    row["error"] = rec.get("error") or ""
    return row


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int | str):
        return str(v)
    return json.dumps(v, separators=(",", ":"))


def build_table(sweep: Sweep, records: dict[str, dict]) -> tuple[list[str], list[dict]]:
    """Columns and rows (sorted by run index) from the stored records alone."""
    rows = []
    for run in sweep.runs:
        rec = records.get(run.id)
        row = {"index": run.index, "id": run.id, **run.values}
        row.update(metric_row(rec, sweep.violation_tol) if rec else {"status": "missing"})
        rows.append(row)
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    # keep 'error' last
    ordered = [c for c in columns if c != "error"] + (["error"] if "error" in columns else [])
    return ordered, rows


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([_cell(row.get(c)) for c in columns])
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())


def summarize(sweep: Sweep, columns: list[str], rows: list[dict]) -> dict:
    """summary.json: violation fractions and distributions (deterministic: no timing)."""
    status = [r["status"] for r in rows]
    out: dict[str, Any] = {
        "sweep": sweep.name,
        "description": sweep.description,
        "base": sweep.base.name,
        "base_sha256": sweep.base_digest,
        "cbf": sweep.cbf,
        "runs": {
            "total": len(rows),
            "ok": status.count("ok"),
            "incomplete": status.count("incomplete"),
            "failed": status.count("failed"),
            "missing": status.count("missing"),
        },
        "violation_tol": sweep.violation_tol,
        "barrier_violation": {},
    }
    for label, prefix in (("with_barrier", ""), ("nominal", "nominal_")):
        flags = [bool(f) for r in rows if (f := r.get(f"{prefix}violation")) is not None]
        if not flags:
            continue
        starts = [r.get(f"{prefix}initial_min_barrier") for r in rows]
        out["barrier_violation"][label] = {
            "runs": len(flags),
            "with_violation": int(sum(flags)),
            "fraction": sum(flags) / len(flags),
            "started_outside_safe_set": int(sum(1 for s in starts if s is not None and s < 0)),
        }
    skip = {"index", "id", "status", "error", "violation", "nominal_violation"}
    skip |= {c for c in columns if c.endswith(("complete", "steps", "warnings"))}
    dists = {}
    for c in columns:
        if c in skip or c in sweep.value_columns or c.endswith("]"):
            continue
        d = _distribution_of(r.get(c) for r in rows)
        if d is not None:
            dists[c] = d
    out["distributions"] = dists
    return out
