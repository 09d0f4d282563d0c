"""``mjcbf sweep SWEEP.yaml``: plan, run what is missing, write results.csv, summary.json and
plots.

Each finished run is stored as ``DIR/<name>/runs/<id>.json`` (the id hashes the base
scenario's text, ``cbf``, the run's overrides, every model file it reads and mjcbf's version);
the table, summary and plots are built from those files only, so a restart skips every run
whose file exists and gives the same table, and reruns (saying so) a run stored with other
model files or another mjcbf version.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from mjcbf import __version__
from mjcbf.app.presenters.base import presenter_for
from mjcbf.app.sweep.backends import ProcessBackend, RayBackend
from mjcbf.app.sweep.execute import execute_run
from mjcbf.app.sweep.plan import RunSpec, Sweep, load_sweep
from mjcbf.app.sweep.plots import scenario_units, write_plots
from mjcbf.app.sweep.progress import Progress
from mjcbf.app.sweep.results import build_table, read_record, summarize, sweep_dir, write_csv
from mjcbf.exceptions import OutputError, ScenarioError
from mjcbf.scenario.budgets import MAX_CHECKED_RUNS, memory_budget, run_bytes
from mjcbf.scenario.model import Scenario
from mjcbf.storage.io import open_append, write_json
from mjcbf.storage.lock import FolderLock

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        help="many runs of one scenario (grid / random overrides): table, summary, plots",
    )
    p.add_argument(
        "sweep",
        type=Path,
        metavar="SWEEP.yaml",
        help="sweep file (YAML: a base scenario and the keys to vary; see sweeps/), or a "
        "shipped sweep by name (e.g. two_link_random)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/sweeps"),
        metavar="DIR",
        help="output root (default runs/sweeps/): writes DIR/<sweep name>/",
    )
    p.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where the runs execute: a local process pool (default) or a Ray cluster",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: the usable cores)"
    )
    p.add_argument(
        "--ray-address",
        dest="ray_head",
        default=None,
        help="Ray cluster to join (default: start a local one)",
    )
    p.add_argument("--retry-failed", action="store_true", help="rerun runs stored as failed")
    p.add_argument("--dry-run", action="store_true", help="list the planned runs and stop")
    p.add_argument(
        "--limit",
        type=int,
        default=None,
        metavar="N",
        help="run only the first N planned runs (resumable: a later call with a larger N or "
        "none runs the rest)",
    )
    return p


def _usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def check_runs(sweep: Sweep) -> list[Scenario]:
    """Every planned run must give a valid scenario before the first one starts; returns them."""
    from mjcbf.scenario import load_scenario

    prefix = f"{sweep.base}: "
    scenarios = []
    for run in sweep.runs:
        try:
            scenarios.append(load_scenario(sweep.base, run.overrides))
        except ScenarioError as exc:
            msg = str(exc)
            key = msg[len(prefix) :].split(": ", 1)[0] if msg.startswith(prefix) else ""
            key = key.removeprefix("--set ")
            where = "base"
            for skey, origin in sweep.swept.items():
                if key == skey or key.startswith((skey + ".", skey + "[")):
                    where = origin
            raise ScenarioError(
                f"{sweep.file}: {where}: run {run.index} gives an invalid scenario: {msg}"
            ) from None
    return scenarios


def _lock(out_dir: Path) -> FolderLock:
    """One sweep at a time writes a sweep directory."""
    return FolderLock(out_dir / ".lock", f"{out_dir}: another sweep is writing this directory")


def run_sweep(args: argparse.Namespace, log: TextIO | None = None) -> int:
    """``mjcbf sweep``: plan, run what is missing, write results.csv, summary.json, plots."""
    log = log or sys.stderr
    sweep = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    limit = getattr(args, "limit", None)
    if limit is not None and limit < 1:
        raise ScenarioError(f"--limit: must be >= 1, got {limit}")
    planned = [r.id for r in sweep.runs]
    if limit is not None:  # the first N of the plan: the same ids, so a later call resumes
        sweep = dataclasses.replace(sweep, runs=sweep.runs[:limit])
    count = _count(len(sweep.runs), len(planned), limit)
    out_dir = sweep_dir(args.out, sweep)
    runs_dir = out_dir / "runs"
    # every run not stored yet is checked before the first starts (and the first run, for the
    # table's units): a bounded number per call
    stored = {p.stem for p in runs_dir.glob("*.json")} if runs_dir.is_dir() else set()
    unchecked = [r for r in sweep.runs if r.id not in stored] or sweep.runs[:1]
    if len(unchecked) > MAX_CHECKED_RUNS:
        raise ScenarioError(
            f"{sweep.file}: {count}: {len(unchecked):,} runs to check before the first starts "
            f"(~0.6 ms and ~7 kB each); at most {MAX_CHECKED_RUNS:,} per call: pass --limit "
            f"{MAX_CHECKED_RUNS} (a later call with a larger --limit resumes)"
        )
    checked_list = check_runs(replace(sweep, runs=unchecked))
    checked = dict(zip((r.id for r in unchecked), checked_list, strict=True))
    scenarios = [checked[r.id] for r in sweep.runs if r.id in checked]
    if args.dry_run:
        _print_plan(sweep, count)
        return EXIT_OK
    workers = _workers(args, sweep, scenarios, log)
    backend = (
        RayBackend(workers, args.ray_head, args.workers is not None)
        if args.backend == "ray"
        else ProcessBackend(workers)
    )
    with _lock(out_dir):
        records, todo = _stored_runs(sweep, runs_dir, args.retry_failed)
        _write_plan(sweep, out_dir / "sweep.json", len(planned), limit)
        extra = [p for p in runs_dir.glob("*.json") if p.stem not in set(planned)]
        changed = _changed_runs(todo, extra)
        print(
            f"sweep {sweep.name}: {count}, {len(records)} already done, "
            + (
                f"{len(todo)} to run on {backend.name} ({min(workers, len(todo))} workers)"
                if todo
                else "nothing to run"
            )
            + (
                f"; {len(extra) - len(changed)} run files of other plans ignored"
                if len(extra) > len(changed)
                else ""
            )
            + (
                f"; {len(changed)} stored runs were made with other model files or another "
                "mjcbf version: run again"
                if changed
                else ""
            ),
            file=log,
        )
        t0 = time.perf_counter()
        stopped = None
        if todo:
            for r in todo:  # stored but to rerun (failed, unreadable): checked now
                if r.id not in checked:
                    checked[r.id] = check_runs(replace(sweep, runs=[r]))[0]
            todo_scenarios = [checked[r.id] for r in todo]
            todo_scenarios[0].case.prewarm(todo_scenarios, log)
            stopped = _run_missing(sweep, todo, records, backend, workers, out_dir, log)
        elapsed = time.perf_counter() - t0
        ran = len(records) - (len(sweep.runs) - len(todo))
        if stopped is not None:
            print(
                f"mjcbf: sweep {stopped}: {len(records)} of {len(sweep.runs)} runs stored in "
                f"{runs_dir}/; rerun the same command to finish the missing ones",
                file=log,
            )
            return EXIT_INTERRUPTED if stopped == "interrupted" else EXIT_INTERNAL
        columns, rows = build_table(sweep, records)
        write_csv(out_dir / "results.csv", columns, rows)
        summary = summarize(sweep, columns, rows)
        if limit is not None:
            summary["runs"].update(planned=len(planned), limit=limit)
        write_json(out_dir / "summary.json", summary)
        units = scenario_units(scenarios[0]) if scenarios else None
        plots = write_plots(sweep, columns, rows, out_dir, units)
    print(f"ran {ran} runs in {elapsed:.1f} s; {len(sweep.runs) - len(todo)} kept from before")
    print(
        f"wrote {out_dir}/results.csv ({count}), summary.json, " + ", ".join(p.name for p in plots)
    )
    _print_summary(
        summary, [k for k, _ in presenter_for(scenarios[0].case).summary_keys] if scenarios else []
    )
    return EXIT_INTERNAL if summary["runs"]["failed"] else EXIT_OK


def _workers(args: argparse.Namespace, sweep: Sweep, scenarios: list[Scenario], log: TextIO) -> int:
    """--workers, or the usable cores; on the process pool at most the usable cores, and no more
    than fit in the memory budget together (each with a note)."""
    cores = _usable_cores()
    workers = args.workers or cores
    if args.backend != "process":
        return workers
    if workers > cores:
        print(f"mjcbf: --workers {workers}: clamped to the {cores} usable cores", file=log)
        workers = cores
    if scenarios and workers > 1:
        from mjcbf.scenario.build import build

        longest = max(scenarios, key=lambda s: s.duration / s.control_dt)
        setup = build(longest, cbf=sweep.cbf)  # refuses a run beyond the budget alone
        k = sum(b.n_rows for b in setup.barriers)
        per_run = max(1, run_bytes(longest, setup.system, k, True))  # a run: both simulations
        fit = max(1, memory_budget() // per_run)
        if workers > fit:
            print(
                f"mjcbf: {workers} workers of ~{per_run / (1 << 20):.0f} MiB each exceed the "
                f"memory budget ({memory_budget() >> 20} MiB): {fit} workers",
                file=log,
            )
            workers = fit
    return workers


def _changed_runs(todo: list[RunSpec], extra: list[Path]) -> list[Path]:
    """The stored run files of ``extra`` (not of this plan) that hold a run of ``todo`` made
    with other model files or another mjcbf version: same content id, another id (a file of
    mjcbf 0.2.0 and before is named by its content id)."""
    content = {r.content_id for r in todo}
    changed = []
    for path in extra:
        if path.stem in content:
            changed.append(path)
            continue
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and rec.get("content_id") in content:
            changed.append(path)
    return changed


def _count(runs: int, planned: int, limit: int | None) -> str:
    """'200 runs', or with --limit '5 of 200 runs (--limit)'."""
    return f"{runs} runs" if limit is None else f"{runs} of {planned} runs (--limit)"


def _print_plan(sweep: Sweep, count: str) -> None:
    for run in sweep.runs:
        sets = " ".join(f"--set {shlex.quote(o)}" for o in run.overrides)
        print(f"{run.index}\t{run.id}\tmjcbf run {shlex.quote(str(sweep.base))} {sets}")
    print(f"{count} of {sweep.base} (cbf {str(sweep.cbf).lower()})")


def _stored_runs(
    sweep: Sweep, runs_dir: Path, retry_failed: bool
) -> tuple[dict[str, dict], list[RunSpec]]:
    """The runs stored before (by id) and the ones still to run."""
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".*.partial-*"):
        stale.unlink(missing_ok=True)  # left by a kill mid-write
    records: dict[str, dict] = {}
    todo: list[RunSpec] = []
    for run in sweep.runs:
        rec = read_record(runs_dir / f"{run.id}.json", run)
        if rec is None or (retry_failed and rec["status"] == "failed"):
            todo.append(run)
        else:
            records[run.id] = rec
    return records, todo


def _write_plan(sweep: Sweep, path: Path, planned: int, limit: int | None) -> None:
    """sweep.json: the runs of this call (with --limit, the first N and how many are planned)."""
    plan: dict[str, Any] = {
        "name": sweep.name,
        "file": str(sweep.file),
        "base": str(sweep.base),
        "base_sha256": sweep.base_digest,
        "cbf": sweep.cbf,
        "mjcbf_version": __version__,
    }
    if limit is not None:
        plan.update(planned_runs=planned, limit=limit)
    plan["runs"] = [
        {"index": r.index, "id": r.id, "overrides": r.overrides, "content_id": r.content_id}
        for r in sweep.runs
    ]
    write_json(path, plan)


def _run_missing(
    sweep: Sweep,
    todo: list[RunSpec],
    records: dict[str, dict],
    backend: ProcessBackend | RayBackend,
    workers: int,
    out_dir: Path,
    log: TextIO,
) -> str | None:
    """Run ``todo``, storing each record as it arrives; None, or why the sweep stopped."""
    from mjcbf.scenario.registry import in_process_registrations

    runs_dir = out_dir / "runs"
    registrations = in_process_registrations()
    specs = {r.id: r for r in todo}
    tasks = [
        {
            "id": r.id,
            "index": r.index,
            "base": str(sweep.base),
            "overrides": r.overrides,
            "cbf": sweep.cbf,
            "registrations": registrations,
        }
        for r in todo
    ]
    progress = Progress(sweep.name, len(sweep.runs), len(records), log)
    progress.update(len(records), force=True)
    try:
        with open_append(out_dir / "sweep.log") as slog:
            slog.write(
                f"{time.strftime('%Y-%m-%dT%H:%M:%S')} start backend={backend.name} "
                f"workers={workers} done={len(records)} todo={len(todo)}\n"
            )
            slog.flush()
            for rec in backend.map(execute_run, tasks):
                if rec["status"] == "interrupted":
                    continue
                spec = specs.get(rec["id"])
                if spec is not None:  # what the id covers, for a later resume to compare
                    rec.update(content_id=spec.content_id, context=spec.context)
                    rec.setdefault("mjcbf_version", __version__)
                write_json(runs_dir / f"{rec['id']}.json", rec)
                records[rec["id"]] = rec
                slog.write(
                    f"ran {rec['index']} {rec['id']} {rec['status']} {rec['wall_time_s']:.3f}s\n"
                )
                slog.flush()
                if rec["status"] == "failed":
                    progress.message(f"run {rec['index']} ({rec['id']}) failed: {rec['error']}")
                progress.update(len(records))
    except KeyboardInterrupt:
        return "interrupted"
    except OutputError:  # a record or the log cannot be written: the user's to fix (exit 2)
        raise
    except Exception as exc:  # a worker died (killed, out of memory) or Ray failed
        return f"stopped: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    finally:
        progress.close()
    return None


def _print_summary(s: dict, case_keys: list[str]) -> None:
    r = s["runs"]
    print(
        f"  runs: {r['ok']} ok, {r['incomplete']} incomplete, {r['failed']} failed "
        f"(of {r['total']})"
    )
    for label, v in s["barrier_violation"].items():
        print(
            f"  barrier violation ({label.replace('_', ' ')}): {v['with_violation']}/{v['runs']} "
            f"runs = {v['fraction']:.3g} (min h < -{s['violation_tol']:g})"
        )
    common = ["spike_ratio", "rms_task_error", "final_task_error"]
    common += ["nominal_rms_task_error", "nominal_final_task_error"]
    for c in common + case_keys:
        d = s["distributions"].get(c)
        if d:
            print(
                f"  {c}: median {d['median']:.4g} (p5 {d['p5']:.4g}, p95 {d['p95']:.4g}; "
                f"min {d['min']:.4g}, max {d['max']:.4g})"
            )
