"""Sweeps: the plan, the table, both backends, resuming after a kill, and user errors."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from mjcbf.app.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, main
from mjcbf.app.runner import simulate_scenario
from mjcbf.app.sweep import execute_run, load_sweep
from mjcbf.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
SHIPPED = sorted((ROOT / "sweeps").glob("*.yaml"))

TINY = {
    "name": "tiny",
    "base": str(ARM),
    "set": {"simulation.duration": 1.0},
    "grid": {"barrier.eps": [0.03, 0.05]},
    "random": {
        "samples": 3,
        "seed": 5,
        "system.initial_state": {"uniform": [[-1.0, 1.0], [0.8, 2.0]], "round": 6},
    },
}


def _stored_json(runs: Path) -> list[Path]:
    """The stored run records: pathlib's glob also matches a writer's hidden
    ``.<id>.partial-<pid>.json``, which is not a record until it is renamed."""
    return [p for p in runs.glob("*.json") if not p.name.startswith(".")]


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _ran(log: Path) -> list[list[str]]:
    """The run ids executed in each session of sweep.log."""
    sessions: list[list[str]] = []
    for line in log.read_text().splitlines():
        if " start backend=" in line:
            sessions.append([])
        elif line.startswith("ran "):
            sessions[-1].append(line.split()[2])
    return sessions


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    return _write(d / "tiny.yaml", TINY)


@pytest.fixture(scope="module")
def process_run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep_process")
    rc, stdout, stderr = _call(["sweep", tiny, "--out", out, "--workers", "2"])
    return rc, stdout, stderr, out / "tiny"


# --- the plan --------------------------------------------------------------------------------
def test_plan_is_grid_times_samples_with_content_ids(tiny, tmp_path) -> None:
    sweep = load_sweep(tiny)
    assert [r.index for r in sweep.runs] == list(range(6))
    eps = [r.values["barrier.eps"] for r in sweep.runs]
    assert eps == [0.03] * 3 + [0.05] * 3  # grid outer, samples inner
    # the same samples for every grid point (common random numbers)
    q = [r.values["system.initial_state[1]"] for r in sweep.runs]
    assert q[:3] == q[3:] and len(set(q[:3])) == 3
    assert len({r.id for r in sweep.runs}) == 6
    assert [r.id for r in load_sweep(tiny).runs] == [r.id for r in sweep.runs]
    assert sweep.runs[0].overrides[0] == "simulation.duration=1.0"
    # ids come from content, not order: reversing the grid permutes indices, keeps ids
    flipped = dict(TINY, grid={"barrier.eps": [0.05, 0.03]})
    other = load_sweep(_write(tmp_path / "flipped.yaml", flipped))
    assert {r.id for r in other.runs} == {r.id for r in sweep.runs}
    assert other.runs[0].id == sweep.runs[3].id
    # more samples with the same seed keep the first ones
    more = dict(TINY, random=dict(TINY["random"], samples=5))
    ids = {r.id for r in load_sweep(_write(tmp_path / "more.yaml", more)).runs}
    assert ids > {r.id for r in sweep.runs}


def test_derived_values_and_base_lookup(tmp_path) -> None:
    data = {
        "name": "derived",
        "base": str(ARM),
        "random": {"samples": 2, "seed": 0, "r": {"uniform": [0.5, 1.5]}, "k": {"choice": [1]}},
        "derived": {
            "controller.waypoints": [
                "=base('controller.waypoints[0]')",
                {"target": "=[r * cos(pi / 4), k * r * sin(pi / 4)]", "until": 10.0},
            ]
        },
    }
    sweep = load_sweep(_write(tmp_path / "d.yaml", data))
    run = sweep.runs[0]
    scn = load_scenario(ARM, run.overrides)
    r = run.values["r"]
    assert scn.controller.waypoints[0].target.tolist() == [2**0.5, 2**0.5]
    assert scn.controller.waypoints[1].target == pytest.approx([r / 2**0.5, r / 2**0.5])
    # varying derived leaves become columns; constant ones do not
    assert "controller.waypoints[1].target[0]" in sweep.value_columns
    assert "controller.waypoints[0].target[0]" not in sweep.value_columns


def test_shipped_sweeps_plan(tmp_path) -> None:
    assert {p.name for p in SHIPPED} >= {"two_link_random.yaml", "needle_offsets.yaml"}
    for path in SHIPPED:
        sweep = load_sweep(path)
        for run in sweep.runs[:5]:
            load_scenario(sweep.base, run.overrides)  # valid scenarios
    arm = load_sweep(ROOT / "sweeps" / "two_link_random.yaml")
    assert len(arm.runs) == 200
    for run in arm.runs:
        scn = load_scenario(arm.base, run.overrides)
        assert scn.controller.waypoints[0].target.tolist() == [2**0.5, 2**0.5]
        target = scn.controller.waypoints[1].target
        assert 0.4 <= float((target**2).sum() ** 0.5) <= 1.8  # inside the reachable annulus


# --- the process backend ---------------------------------------------------------------------
@pytest.mark.slow
def test_process_sweep_table(process_run) -> None:
    rc, stdout, stderr, out = process_run
    assert rc == EXIT_OK, stderr
    rows = _rows(out / "results.csv")
    assert [int(r["index"]) for r in rows] == list(range(6))
    assert all(r["status"] == "ok" for r in rows)
    assert all(r["violation"] == "false" for r in rows)
    assert len(list((out / "runs").glob("*.json"))) == 6
    for name in ("summary.json", "spike_ratio.png", "min_barrier.png", "task_error.png"):
        assert (out / name).stat().st_size > 0, name
    # the table holds exactly what a direct simulation of the run gives
    rec = json.loads((out / "runs" / f"{rows[4]['id']}.json").read_text())
    scn = load_scenario(ARM, rec["overrides"])
    _, filtered, _ = simulate_scenario(scn, cbf=True)
    _, nominal, _ = simulate_scenario(scn, cbf=False)
    assert rows[4]["min_barrier"] == repr(filtered["min_barrier"])
    assert rows[4]["nominal_min_barrier"] == repr(nominal["min_barrier"])
    assert rows[4]["final_task_error"] == repr(filtered["final_task_error"])
    peak = max(nominal["max_abs_u"]) / max(filtered["max_abs_u"])
    assert rows[4]["spike_ratio"] == repr(peak)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == {"total": 6, "ok": 6, "incomplete": 0, "failed": 0, "missing": 0}
    assert summary["barrier_violation"]["with_barrier"]["fraction"] == 0.0
    for key in ("spike_ratio", "rms_task_error", "final_task_error", "nominal_rms_task_error"):
        assert set(summary["distributions"][key]) >= {"min", "p5", "median", "p95", "max"}
    assert "wall_time" not in (out / "results.csv").read_text()
    assert "6/6" in stderr and "ETA" in stderr and "runs/s" in stderr
    assert "barrier violation (with barrier): 0/6" in stdout


@pytest.mark.slow
def test_ray_backend_gives_identical_table(tiny, process_run, tmp_path) -> None:
    pytest.importorskip("ray", reason="ray is not installed (pip install 'mjcbf[ray]')")
    rc, _, stderr = _call(["sweep", tiny, "--out", tmp_path, "--backend", "ray", "--workers", "2"])
    assert rc == EXIT_OK, stderr
    ref = process_run[3]
    for name in ("results.csv", "summary.json"):
        assert (tmp_path / "tiny" / name).read_bytes() == (ref / name).read_bytes(), name


# --- resuming --------------------------------------------------------------------------------
@pytest.mark.slow
def test_rerun_runs_only_missing(process_run, tmp_path) -> None:
    out = tmp_path / "tiny"
    shutil.copytree(process_run[3], out)
    files = sorted((out / "runs").glob("*.json"))
    removed = {files[1].stem, files[4].stem}
    for f in files:
        if f.stem in removed:
            f.unlink()
    kept = {f.stem: f.stat().st_mtime_ns for f in files if f.stem not in removed}
    before = (out / "results.csv").read_bytes()
    sweep_file = _write(tmp_path / "tiny.yaml", TINY)
    rc, stdout, stderr = _call(["sweep", sweep_file, "--out", tmp_path, "--workers", "2"])
    assert rc == EXIT_OK, stderr
    assert "4 already done, 2 to run" in stderr
    assert set(_ran(out / "sweep.log")[-1]) == removed
    assert {f.stem for f in (out / "runs").glob("*.json")} == set(kept) | removed
    for stem, mtime in kept.items():
        assert (out / "runs" / f"{stem}.json").stat().st_mtime_ns == mtime
    assert (out / "results.csv").read_bytes() == before
    # a finished sweep reruns nothing and rebuilds the same table
    rc, stdout, stderr = _call(["sweep", sweep_file, "--out", tmp_path])
    assert rc == EXIT_OK and "6 already done, nothing to run" in stderr
    assert (out / "results.csv").read_bytes() == before


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killed_sweep_restarts_with_missing_runs(tmp_path, sig) -> None:
    data = dict(TINY, name="killed", set={"simulation.duration": 2.0})
    data["random"] = dict(TINY["random"], samples=4)  # 8 runs, one worker
    sweep_file = _write(tmp_path / "killed.yaml", data)
    runs = tmp_path / "killed" / "runs"
    # The worker stops for good after 3 runs (tests/sweep_hooks.py): the kill lands at a known
    # point, after exactly 3 stored runs, whatever the machine's speed.
    hooks = Path(__file__).resolve().parent / "sweep_hooks.py"
    cmd = [sys.executable, str(hooks), "3", "--", "sweep", str(sweep_file), "--out", str(tmp_path)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while len(list(_stored_json(runs))) < 3 and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.02)
    if sig == signal.SIGKILL:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, without warning
    else:
        proc.send_signal(sig)  # the driver stops its workers and exits 130
    rc = proc.wait(timeout=20)
    err = proc.stderr.read().decode()
    if sig == signal.SIGTERM:
        assert rc == EXIT_INTERRUPTED, err
        assert "rerun the same command" in err
    first = {p.stem for p in _stored_json(runs)}
    assert len(first) == 3
    mtimes = {s: (runs / f"{s}.json").stat().st_mtime_ns for s in first}
    assert not (tmp_path / "killed" / "results.csv").exists()

    rc, stdout, stderr = _call(["sweep", sweep_file, "--out", tmp_path, "--workers", "2"])
    assert rc == EXIT_OK, stderr
    sweep = load_sweep(sweep_file)
    all_ids = {r.id for r in sweep.runs}
    assert f"{len(first)} already done, {8 - len(first)} to run" in stderr
    assert set(_ran(tmp_path / "killed" / "sweep.log")[-1]) == all_ids - first
    assert {p.stem for p in _stored_json(runs)} == all_ids
    assert all((runs / f"{s}.json").stat().st_mtime_ns == t for s, t in mtimes.items())
    assert not list(runs.glob(".*partial*"))
    assert len(_rows(tmp_path / "killed" / "results.csv")) == 8


# --- failures and user errors ----------------------------------------------------------------
def test_failed_run_is_recorded_not_fatal() -> None:
    rec = execute_run(
        {"id": "x", "index": 0, "base": str(ARM), "overrides": ["barrier.eps=5.0"], "cbf": True}
    )
    assert rec["status"] == "failed"
    assert "can never be satisfied" in rec["error"]


def _bad(tmp_path: Path, **changes) -> Path:
    data = dict(TINY)
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v
    return _write(tmp_path / "bad.yaml", data)


@pytest.mark.parametrize(
    "changes, where, message",
    [
        ({"grdi": {"barrier.eps": [1]}}, "grdi", "unknown key (did you mean 'grid'?)"),
        ({"name": None}, "name", "is required"),
        ({"base": "missing.yaml"}, "base", "file not found"),
        ({"grid": {"barrier.eps": 0.1}}, "grid.barrier.eps", "must be a non-empty list"),
        ({"grid": None, "random": None}, "grid", "needs 'grid' and/or 'random'"),
        (
            {"random": {"samples": 2, "seed": 0, "barrier.gamma": {"normal": [0, 1]}}},
            "random.barrier.gamma",
            "exactly one distribution",
        ),
        (
            {"random": {"samples": 2, "seed": 0, "barrier.gamma": {"uniform": [0.2, 0.1]}}},
            "random.barrier.gamma.uniform",
            "low must not exceed high",
        ),
        ({"random": {"seed": 0, "barrier.gamma": {"uniform": [1, 2]}}}, "random.samples", ""),
        (
            {"random": {"samples": 2, "seed": 0, "gamma": {"uniform": [0.1, 0.2]}}},
            "random.gamma",
            "a key without a dot is a sweep parameter",
        ),
        ({"grid": {"barrier.eps": [-1.0]}}, "grid.barrier.eps", "run 0 gives an invalid scenario"),
        ({"grid": {"barrier.epz": [0.1]}}, "grid.barrier.epz", "unknown key"),
        ({"derived": {"barrier.gamma": "=foo(1)"}}, "derived.barrier.gamma", "unknown function"),
        ({"grid": {"barrier.eps": [0.1, 0.1]}}, "grid", "are identical"),
        ({"set": {"barrier.eps": 0.1}}, "grid.barrier.eps", "is already given in 'set'"),
    ],
)
def test_bad_sweep_files_exit_2_naming_file_and_key(tmp_path, changes, where, message) -> None:
    path = _bad(tmp_path, **changes)
    rc, _, stderr = _call(["sweep", path, "--out", tmp_path / "out"])
    assert rc == EXIT_USAGE, stderr
    assert stderr.startswith(f"mjcbf: error: {path}: {where}: "), stderr
    assert message in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "tiny" / "runs").exists()  # nothing ran


def test_bad_flags_are_user_errors(tiny, tmp_path, monkeypatch) -> None:
    rc, _, stderr = _call(["sweep", tiny, "--out", tmp_path, "--workers", "0"])
    assert rc == EXIT_USAGE and "--workers: must be >= 1" in stderr
    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    rc, _, stderr = _call(["sweep", tiny, "--out", tmp_path, "--backend", "ray"])
    assert rc == EXIT_USAGE and "ray is not installed" in stderr
    assert not (tmp_path / "tiny" / "runs").exists()
