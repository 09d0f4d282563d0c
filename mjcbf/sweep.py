"""Sweeps: one base scenario, many runs (grids and seeded random samples of scenario keys).

``mjcbf sweep SWEEP.yaml`` plans the runs from the sweep file alone (so the plan is the same on
every machine and backend), runs the missing ones on a local process pool or a Ray cluster,
stores each finished run as ``DIR/<name>/runs/<id>.json`` (the id hashes the base scenario's
text, ``cbf`` and the run's overrides) and builds ``results.csv``, ``summary.json`` and summary
plots from those files only. A restart skips every run whose file exists.
"""

from __future__ import annotations

import argparse
import ast
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.io import atomic_path, write_json
from mjcbf.schema import ScenarioError, Section

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
RECORD_VERSION = 1
DISTRIBUTIONS = ("uniform", "log_uniform", "choice")
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
# Workers run one simulation each: no BLAS thread pools competing for the cores.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


# --- the sweep file --------------------------------------------------------------------------
@dataclass
class Distribution:
    kind: str  # uniform | log_uniform | choice
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    vector: bool = False
    options: list | None = None
    round: int | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == "choice":
            return copy.deepcopy(self.options[int(rng.integers(len(self.options)))])
        if self.kind == "uniform":
            value = rng.uniform(self.low, self.high)
        else:
            value = np.exp(rng.uniform(np.log(self.low), np.log(self.high)))
        if self.round is not None:
            value = np.round(value, self.round)
        value = np.asarray(value, dtype=float)
        return [float(v) for v in value] if self.vector else float(value)


@dataclass
class RunSpec:
    index: int
    id: str
    overrides: list[str]  # 'dotted.key=JSON value', as for 'mjcbf run --set'
    values: dict[str, Any]  # CSV columns of the swept values


@dataclass
class Sweep:
    name: str
    description: str
    file: Path
    base: Path
    cbf: bool
    violation_tol: float
    plot_against: list[str] | None
    runs: list[RunSpec]
    value_columns: list[str]
    base_digest: str
    swept: dict[str, str] = field(default_factory=dict)  # scenario key -> sweep-file key


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file and plan its runs (raises ScenarioError)."""
    from mjcbf.scenario import apply_overrides, read_yaml

    path = Path(path)
    data = read_yaml(path)
    top = Section(data, path)
    name = top.string("name")
    if not _NAME.match(name):
        top.fail(
            "name", f"must be a plain file name (letters, digits, '_', '-', '.'), got {name!r}"
        )
    description = top.string("description", "")
    base = top.path_to("base", path.resolve().parent)
    cbf = top.boolean("cbf", True)
    tol = top.number("violation_tol", 1e-6, min=0)
    plot_against = top.strings("plot_against", None)

    fixed = _mapping(top, "set")
    grid_sec = _mapping(top, "grid")
    rnd = top.section("random", None)
    derived = _mapping(top, "derived")

    # Every key: where it comes from (for messages) and whether it is a scenario key.
    origin: dict[str, str] = {}
    for section, keys in (("set", fixed), ("grid", grid_sec), ("derived", derived)):
        for k in keys:
            _claim(top, origin, section, k)

    grid: dict[str, list] = {}
    for k, values in grid_sec.items():
        if not isinstance(values, list) or not values:
            top.fail(f"grid.{k}", f"must be a non-empty list of values, got {values!r}")
        grid[k] = values

    random: dict[str, Distribution] = {}
    samples = seed = None
    if rnd.data:
        samples = rnd.integer("samples", min=1, max=1_000_000)
        seed = rnd.integer("seed", min=0)
        for k in rnd.data:
            if k in ("samples", "seed"):
                continue
            _claim(top, origin, "random", k)
            random[k] = _distribution(Section(rnd.data[k], path, f"random.{k}"))
            rnd._used.add(k)
        if not random:
            rnd.fail("", "needs at least one key with a distribution besides samples and seed")
        rnd.finish()
    top.finish()
    if not grid and not random:
        top.fail("grid", "a sweep needs 'grid' and/or 'random' keys to vary")

    params = {k for k in origin if "." not in k}
    for k in sorted(params):
        if origin[k] in ("set", "derived"):
            top.fail(
                f"{origin[k]}.{k}",
                "scenario keys are dotted paths (e.g. barrier.eps); a key without a dot is a "
                "sweep parameter and may only be swept (grid or random)",
            )
    used = _names_in(derived)
    for k in sorted(params - used):
        top.fail(
            f"{origin[k]}.{k}",
            "a key without a dot is a sweep parameter, but no derived value uses it; scenario "
            "keys are dotted paths (e.g. barrier.eps)",
        )
    scenario_keys = [k for k in origin if "." in k]
    for a, b in itertools.permutations(scenario_keys, 2):
        if b.startswith(a + "."):
            top.fail(f"{origin[b]}.{b}", f"lies inside '{a}' ({origin[a]}.{a}): sweep one of them")

    base_text = base.read_bytes()
    fixed_overrides = [f"{k}={_dump(v)}" for k, v in fixed.items()]
    base_data = apply_overrides(read_yaml(base), list(fixed_overrides), base)

    # Plan: every grid point (last key fastest) times every random sample (drawn sample-major,
    # so more samples with the same seed keep the first ones).
    combos = list(itertools.product(*grid.values())) if grid else [()]
    draws: list[dict] = [{}]
    if random:
        rng = np.random.default_rng(seed)
        draws = [{k: d.draw(rng) for k, d in random.items()} for _ in range(samples)]
    digest = hashlib.sha256(base_text).hexdigest()
    runs: list[RunSpec] = []
    seen: dict[str, int] = {}
    for combo, draw in itertools.product(combos, draws):
        swept = dict(zip(grid, combo, strict=True)) | draw
        env = {k: v for k, v in swept.items() if "." not in k}
        derived_values = {
            k: _evaluate_template(v, env, base_data, path, f"derived.{k}")
            for k, v in derived.items()
        }
        assigned = {k: v for k, v in swept.items() if "." in k} | derived_values
        overrides = fixed_overrides + [f"{k}={_dump(v)}" for k, v in assigned.items()]
        run_id = run_hash(digest, cbf, overrides)
        index = len(runs)
        if run_id in seen:
            top.fail(
                "grid" if grid else "random",
                f"runs {seen[run_id]} and {index} are identical (overrides {overrides}); "
                "remove the duplicate values",
            )
        seen[run_id] = index
        values = {}
        for k, v in swept.items():
            values.update(_flatten(k, v))
        for k, v in derived_values.items():
            values.update({f"derived:{c}": x for c, x in _flatten(k, v).items()})
        runs.append(RunSpec(index, run_id, overrides, values))

    value_columns = _value_columns(runs)
    for run in runs:
        run.values = {c.removeprefix("derived:"): run.values.get(c) for c in value_columns}
    value_columns = [c.removeprefix("derived:") for c in value_columns]
    if plot_against:
        for c in plot_against:
            if c not in value_columns:
                top.fail("plot_against", f"'{c}' is not a swept value; columns: {value_columns}")
    return Sweep(
        name=name,
        description=description,
        file=path,
        base=base,
        cbf=cbf,
        violation_tol=tol,
        plot_against=plot_against,
        runs=runs,
        value_columns=value_columns,
        base_digest=digest,
        swept={k: f"{origin[k]}.{k}" for k in origin},
    )


def run_hash(base_digest: str, cbf: bool, overrides: list[str]) -> str:
    """A run's id: its content (base scenario text, cbf, overrides in key order), not its order."""
    text = json.dumps(
        {"base": base_digest, "cbf": bool(cbf), "overrides": sorted(overrides)},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _mapping(top: Section, name: str) -> dict:
    value = top._raw(name, None)
    if value is None:
        return {}
    if not isinstance(value, dict):
        top.fail(name, f"must be a mapping of scenario keys, got {type(value).__name__}")
    for k in value:
        if not isinstance(k, str) or not _KEY.match(k):
            top.fail(f"{name}.{k}", "keys must be dotted scenario keys, e.g. barrier.eps")
    return value


def _claim(top: Section, origin: dict, section: str, key: Any) -> None:
    if not isinstance(key, str) or not _KEY.match(key):
        top.fail(f"{section}.{key}", "keys must be dotted scenario keys, e.g. barrier.eps")
    if key in origin:
        top.fail(f"{section}.{key}", f"is already given in '{origin[key]}'")
    origin[key] = section


def _distribution(sec: Section) -> Distribution:
    kinds = [k for k in DISTRIBUTIONS if sec.has(k)]
    if len(kinds) != 1:
        sec.fail(
            "",
            f"must give exactly one distribution of {list(DISTRIBUTIONS)} "
            "(e.g. {uniform: [0.01, 0.1]}), got " + (str(kinds) if kinds else repr(sec.data)),
        )
    kind = kinds[0]
    rounding = sec.integer("round", None, min=0, max=15)
    if kind == "choice":
        options = sec._raw("choice", None)
        if not isinstance(options, list) or not options:
            sec.fail("choice", f"must be a non-empty list of values, got {options!r}")
        sec.finish()
        return Distribution(kind, options=options, round=rounding)
    raw = sec._raw(kind, None)
    ranges, vector = raw, False
    if isinstance(raw, list) and raw and any(isinstance(r, list) for r in raw):
        vector = True  # per component: [lo, hi] or a fixed number
        ranges = [r if isinstance(r, list) else [r, r] for r in raw]
    else:
        ranges = [raw]
    lows, highs = [], []
    for i, r in enumerate(ranges):
        where = f"{kind}[{i}]" if vector else kind
        if (
            not isinstance(r, list)
            or len(r) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in r)
            or not all(math.isfinite(v) for v in r)
        ):
            sec.fail(where, f"must be [low, high] (finite numbers), got {r!r}")
        if r[0] > r[1]:
            sec.fail(where, f"low must not exceed high, got {r!r}")
        if kind == "log_uniform" and r[0] <= 0:
            sec.fail(where, f"log_uniform needs low > 0, got {r!r}")
        lows.append(float(r[0]))
        highs.append(float(r[1]))
    sec.finish()
    return Distribution(
        kind, np.array(lows) if vector else lows[0], np.array(highs) if vector else highs[0],
        vector, round=rounding,
    )  # fmt: skip


def _dump(value: Any) -> str:
    """A YAML flow value that reads back exactly (JSON; floats as their shortest repr)."""
    return json.dumps(_plain(value), separators=(", ", ": "))


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite value {value!r}")
    return value


def _flatten(prefix: str, value: Any) -> dict[str, Any]:
    """Columns of a swept value: numbers and strings as is, lists and mappings by leaf."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            out.update(_flatten(f"{prefix}.{k}", v))
        return out
    if isinstance(value, list):
        out = {}
        for i, v in enumerate(value):
            out.update(_flatten(f"{prefix}[{i}]", v))
        return out
    return {prefix: value}


def _value_columns(runs: list[RunSpec]) -> list[str]:
    """Swept columns in order of first appearance; derived leaves only where they vary."""
    columns: dict[str, None] = {}
    for run in runs:
        columns.update(dict.fromkeys(run.values))
    keep = []
    for c in columns:
        if c.startswith("derived:"):
            first = runs[0].values.get(c)
            if all(r.values.get(c) == first for r in runs):
                continue
        keep.append(c)
    return keep


# --- derived values: a small, safe expression language ---------------------------------------
_FUNCTIONS: dict[str, Callable] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "atan2": np.arctan2,
    "sqrt": np.sqrt,
    "hypot": np.hypot,
    "exp": np.exp,
    "log": np.log,
    "abs": np.abs,
    "radians": np.radians,
    "degrees": np.degrees,
    "min": min,
    "max": max,
    "round": round,
}
_CONSTANTS = {"pi": math.pi, "e": math.e}
_BINOPS = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
    ast.Mod: lambda a, b: a % b,
}
_COMPARE = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
    ast.Eq: lambda a, b: a == b,
    ast.NotEq: lambda a, b: a != b,
}
_PATH_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _names_in(template: Any) -> set[str]:
    """The sweep parameters a derived template refers to."""
    names: set[str] = set()
    if isinstance(template, dict):
        for v in template.values():
            names |= _names_in(v)
    elif isinstance(template, list):
        for v in template:
            names |= _names_in(v)
    elif isinstance(template, str) and template.startswith("="):
        try:
            tree = ast.parse(template[1:], mode="eval")
        except SyntaxError:
            return names
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    return names


def _evaluate_template(template: Any, env: dict, base: dict, file: Path, where: str) -> Any:
    """A derived value: strings starting with '=' are expressions, everything else literal."""
    if isinstance(template, dict):
        return {
            k: _evaluate_template(v, env, base, file, f"{where}.{k}") for k, v in template.items()
        }
    if isinstance(template, list):
        return [
            _evaluate_template(v, env, base, file, f"{where}[{i}]") for i, v in enumerate(template)
        ]
    if not (isinstance(template, str) and template.startswith("=")):
        return template
    expr = template[1:].strip()
    try:
        value = _Evaluator(env, base).run(expr)
        return _plain(value)
    except (_ExprError, SyntaxError, ValueError, TypeError, IndexError, KeyError) as exc:
        msg = exc.msg if isinstance(exc, SyntaxError) else str(exc)
        raise ScenarioError(f"{file}: {where}: cannot evaluate '{expr}': {msg}") from None


class _ExprError(ValueError):
    pass


class _Evaluator:
    def __init__(self, env: dict, base: dict) -> None:
        self.env, self.base = env, base

    def run(self, expr: str) -> Any:
        return self.eval(ast.parse(expr, mode="eval").body)

    def lookup_base(self, path: Any) -> Any:
        if not isinstance(path, str) or not path:
            raise _ExprError("base() takes a scenario key in quotes, e.g. base('barrier.eps')")
        node: Any = self.base
        pos = 0
        for part in path.split("."):
            for m in _PATH_PART.finditer(part):
                name, idx = m.group(1), m.group(2)
                pos += 1
                if name is not None:
                    if not isinstance(node, dict) or name not in node:
                        raise _ExprError(f"the base scenario has no key '{path}'")
                    node = node[name]
                else:
                    if not isinstance(node, list) or int(idx) >= len(node):
                        raise _ExprError(f"the base scenario has no key '{path}'")
                    node = node[int(idx)]
        if pos == 0:
            raise _ExprError(f"the base scenario has no key '{path}'")
        node = copy.deepcopy(node)
        try:
            arr = np.array(node, dtype=float)
        except (TypeError, ValueError):
            return node
        return arr if isinstance(node, list) else node

    def eval(self, n: ast.AST) -> Any:
        if isinstance(n, ast.Constant) and isinstance(n.value, int | float | str):
            return n.value
        if isinstance(n, ast.Name):
            if n.id in self.env:
                v = self.env[n.id]
                return np.array(v, dtype=float) if isinstance(v, list) else v
            if n.id in _CONSTANTS:
                return _CONSTANTS[n.id]
            known = sorted(self.env) + sorted(_CONSTANTS)
            raise _ExprError(f"unknown name '{n.id}' (sweep parameters and constants: {known})")
        if isinstance(n, ast.BinOp) and type(n.op) in _BINOPS:
            return _BINOPS[type(n.op)](self.eval(n.left), self.eval(n.right))
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub | ast.UAdd):
            v = self.eval(n.operand)
            return -v if isinstance(n.op, ast.USub) else +v
        if isinstance(n, ast.List | ast.Tuple):
            items = [self.eval(e) for e in n.elts]
            return np.array(items, dtype=float)
        if isinstance(n, ast.Subscript):
            return self.eval(n.value)[int(self.eval(n.slice))]
        if isinstance(n, ast.Compare) and len(n.ops) == 1 and type(n.ops[0]) in _COMPARE:
            return bool(_COMPARE[type(n.ops[0])](self.eval(n.left), self.eval(n.comparators[0])))
        if isinstance(n, ast.IfExp):
            return self.eval(n.body) if self.eval(n.test) else self.eval(n.orelse)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and not n.keywords:
            args = [self.eval(a) for a in n.args]
            if n.func.id == "base":
                if len(args) != 1:
                    raise _ExprError("base() takes one scenario key")
                return self.lookup_base(args[0])
            if n.func.id in _FUNCTIONS:
                return _FUNCTIONS[n.func.id](*args)
            raise _ExprError(
                f"unknown function '{n.func.id}' (allowed: base, {', '.join(_FUNCTIONS)})"
            )
        raise _ExprError(f"unsupported syntax '{ast.unparse(n)}'")


# --- one run (the same function on every backend) --------------------------------------------
#: metrics.json keys only needle runs have (scalars, one column each in results.csv)
NEEDLE_KEYS = (
    "rms_position_error_mm",
    "max_position_error_mm",
    "rms_orientation_error_rad",
    "max_current_A",
    "min_obstacle_distance",
    "min_distance_barrier",
    "barrier_rows_truncated",
)
FILTERED_KEYS = (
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
    *NEEDLE_KEYS,
    "warnings",
)
QP_KEYS = ("solved", "inactive", "relaxed", "failed", "largest_constraint_violation")


def _kept(metrics: dict) -> dict:
    """The deterministic metrics of one simulation (no wall-clock timing)."""
    out = {k: metrics[k] for k in FILTERED_KEYS if k in metrics}
    if metrics.get("cbf") and "qp" in metrics:
        out["qp"] = {k: metrics["qp"][k] for k in QP_KEYS}
    return out


def execute_run(task: dict) -> dict:
    """Simulate one run of a sweep and return its record (the pool and Ray both call this).

    ``task``: ``id``, ``index``, ``base`` (scenario path), ``overrides``, ``cbf``. Errors become
    a record with status 'failed'; a run interrupted mid-way is marked 'interrupted' (never
    stored).
    """
    from mjcbf.metrics import spike_ratio
    from mjcbf.runner import simulate_scenario
    from mjcbf.scenario import load_scenario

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
        scn = load_scenario(task["base"], list(task["overrides"]))
        if task["cbf"]:
            _, filtered, _ = simulate_scenario(scn, cbf=True)
            record["filtered"] = _kept(filtered)
            interrupted = filtered["interrupted"]
        else:
            filtered, interrupted = None, False
        if not interrupted:
            _, nominal, _ = simulate_scenario(scn, cbf=False)
            record["nominal"] = _kept(nominal)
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


# --- backends: map execute_run over tasks, yielding records as they finish -------------------
def _worker_init(driver_pid: int) -> None:
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle

    def watch() -> None:  # a driver killed outright (kill -9) must not leave workers behind
        while os.getppid() == driver_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


class ProcessBackend:
    name = "process"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def map(self, fn: Callable[[dict], dict], tasks: list[dict]) -> Iterator[dict]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=mp.get_context("spawn"),  # fresh interpreters, like Ray's workers
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )
        saved = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)  # inherited by the workers, started by the first submit
        try:
            pending = {pool.submit(fn, task) for task in tasks}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        ok = False
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()  # BrokenProcessPool if a worker died
            ok = True
        finally:
            if not ok:  # interrupted or broken: stop the runs in flight now
                for future in pending:
                    future.cancel()
                procs = getattr(pool, "_processes", None) or {}  # no public way in 3.11
                for proc in list(procs.values()):
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)


class RayBackend:
    name = "ray"

    def __init__(self, workers: int, address: str | None, explicit_workers: bool = True) -> None:
        try:
            import ray
        except ImportError:
            raise ScenarioError(
                "--backend: ray is not installed (pip install 'mjcbf[ray]')"
            ) from None
        self.ray, self.workers, self.address = ray, workers, address
        self.explicit_workers = explicit_workers

    def map(self, fn: Callable[[dict], dict], tasks: list[dict]) -> Iterator[dict]:
        import logging

        ray = self.ray
        started = not ray.is_initialized()
        if started:
            env = dict(THREAD_ENV)
            options: dict[str, Any] = {}
            if self.address is None:  # a local instance: sized for this machine
                options = {"num_cpus": self.workers, "object_store_memory": 200 * 1024**2}
                for k in ("MJCBF_CACHE_DIR", "MUJOCO_GL", "XDG_CACHE_HOME"):
                    if k in os.environ:
                        env[k] = os.environ[k]
            ray.init(
                address=self.address,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.ERROR,
                runtime_env={"env_vars": env},
                **options,
            )
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        slots = self.workers
        if self.address is not None and not self.explicit_workers:
            slots = int(ray.cluster_resources().get("CPU", slots))  # the cluster's cores
        window = max(4, 4 * slots)  # runs in flight
        queue = list(tasks)
        pending: list = []
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    pending.append(remote.remote(queue.pop(0)))
                ready, pending = ray.wait(pending, num_returns=1)
                yield ray.get(ready[0])
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


# --- storage, table, summary, plots ----------------------------------------------------------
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


def _distribution_of(values: Iterable) -> dict | None:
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
    for k in NEEDLE_KEYS:
        if k in m:
            row[f"{prefix}{k}"] = m[k]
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
        flags = [r.get(f"{prefix}violation") for r in rows]
        flags = [f for f in flags if f is not None]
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


def write_plots(sweep: Sweep, columns: list[str], rows: list[dict], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def col(name):
        return np.array(
            [
                r.get(name) if isinstance(r.get(name), int | float) else np.nan
                for r in rows
            ],
            dtype=float,
        )  # fmt: skip

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        files.append(path)

    files: list[Path] = []
    if sweep.cbf:
        s = col("spike_ratio")
        s = s[np.isfinite(s) & (s > 0)]
        if s.size:
            fig, ax = plt.subplots(figsize=(6, 4))
            bins = np.geomspace(s.min(), s.max(), 30) if s.max() > s.min() else 10
            ax.hist(s, bins=bins, color="tab:blue")
            if s.max() > s.min():
                ax.set_xscale("log")
            ax.set_xlabel("spike ratio: peak |u| without / with the barrier")
            ax.set_ylabel("runs")
            ax.set_title(f"{sweep.name}: spike ratio ({s.size} runs)")
            save(fig, "spike_ratio.png")

    against = (
        sweep.plot_against
        or [
            c
            for c in sweep.value_columns
            if np.isfinite(col(c)).all() and np.unique(col(c)).size > 1
        ][:6]
    )
    if against:
        n = len(against)
        ncol = min(3, n)
        nrow = math.ceil(n / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False)
        for ax, c in zip(axes.flat, against, strict=False):
            x = col(c)
            if sweep.cbf:
                ax.scatter(x, col("min_barrier"), s=9, label="with barrier", color="tab:blue")
            ax.scatter(x, col("nominal_min_barrier"), s=9, label="nominal", color="tab:red")
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xlabel(c)
            ax.set_ylabel("min barrier h over the run")
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(f"{sweep.name}: barrier margin against the swept values")
        save(fig, "min_barrier.png")

    errs = [(c, c.removeprefix("nominal_")) for c in ("rms_task_error", "final_task_error")]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (c, label) in zip(axes, errs, strict=True):
        series = [("with barrier", col(c)), ("nominal", col(f"nominal_{c}"))]
        series = [(n, v[np.isfinite(v)]) for n, v in series if np.isfinite(v).any()]
        if sweep.cbf is False:
            series = [s for s in series if s[0] == "nominal"]
        if series:
            ax.hist([v for _, v in series], bins=30, label=[n for n, _ in series])
            ax.legend(fontsize=8)
        ax.set_xlabel(f"{label} [task units]")
        ax.set_ylabel("runs")
    fig.suptitle(f"{sweep.name}: tracking error distribution")
    save(fig, "task_error.png")
    return files


# --- progress --------------------------------------------------------------------------------
class Progress:
    """'[name] [#####.....] 57/200  3.4 runs/s  ETA 0:42' on stderr (in place on a terminal)."""

    def __init__(self, name: str, total: int, done: int, stream=None) -> None:
        self.name, self.total, self.start_done = name, total, done
        self.done = done
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_write = -math.inf
        self.t_first: float | None = None
        self.last_decile = -1
        self.width = 0

    def line(self) -> str:
        n = 30
        filled = int(n * self.done / self.total) if self.total else n
        now = time.perf_counter()
        elapsed = now - self.t0
        ran = self.done - self.start_done
        # Throughput from the first finished run on: start-up (workers, Ray) is not the rate.
        if ran >= 2 and now > self.t_first:
            rate = (ran - 1) / (now - self.t_first)
        else:
            rate = ran / elapsed if elapsed > 0 and ran else 0.0
        left = self.total - self.done
        eta = _clock(left / rate) if rate > 0 else ("0:00" if not left else "--:--")
        skipped = f" ({self.start_done} kept)" if self.start_done else ""
        return (
            f"[{self.name}] [{'#' * filled}{'.' * (n - filled)}] {self.done}/{self.total}"
            f"{skipped}  {rate:.2f} runs/s  elapsed {_clock(elapsed)}  ETA {eta}"
        )

    def update(self, done: int, force: bool = False) -> None:
        now = time.perf_counter()
        if done > self.start_done and self.t_first is None:
            self.t_first = now
        self.done = done
        if self.tty:
            if force or now - self.last_write >= 0.1 or done == self.total:
                text = self.line()
                pad = max(0, self.width - len(text))
                self.stream.write("\r" + text + " " * pad)
                self.width = len(text)
                self.stream.flush()
                self.last_write = now
        else:  # a log: one line per 10 %
            decile = int(10 * done / self.total) if self.total else 10
            if force or decile != self.last_decile:
                self.last_decile = decile
                self.stream.write(self.line() + "\n")
                self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + " " * self.width + "\r")
        self.stream.write(text + "\n")
        self.update(self.done, force=True)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# --- command line ----------------------------------------------------------------------------
def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        help="many runs of one scenario (grid / random overrides): table, summary, plots",
    )
    p.add_argument("sweep", type=Path, metavar="SWEEP.yaml")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/sweeps"),
        help="output root (default runs/sweeps/): writes DIR/<sweep name>/",
    )
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: the usable cores)"
    )
    p.add_argument(
        "--ray-address", default=None, help="Ray cluster to join (default: start a local one)"
    )
    p.add_argument("--retry-failed", action="store_true", help="rerun runs stored as failed")
    p.add_argument("--dry-run", action="store_true", help="list the planned runs and stop")
    return p


def _usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _check_runs(sweep: Sweep) -> None:
    """Every planned run must give a valid scenario before the first one starts."""
    from mjcbf.scenario import load_scenario

    prefix = f"{sweep.base}: "
    for run in sweep.runs:
        try:
            load_scenario(sweep.base, run.overrides)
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


def _prewarm_maps(sweep: Sweep, runs: list[RunSpec], log) -> None:
    """Needle sweeps sharing one singular map: build it once here (workers read the cache)."""
    from mjcbf.scenario import load_scenario

    scns = [load_scenario(sweep.base, r.overrides) for r in runs]
    if not scns or scns[0].system_type != "magnetic_needle":
        return
    from mjcbf.build import build_singular_map, coils_of
    from mjcbf.singular_map import MapGrid, map_cache_key

    def key(s):
        cfg, mc = s.system, s.barrier.map
        grid = MapGrid(cfg.workspace_radius, mc.nx, mc.ny, mc.ntheta)
        return map_cache_key(coils_of(s), cfg.needle_moment, cfg.c_t, cfg.c_r, grid, mc.threshold)

    if len({key(s) for s in scns}) == 1:
        t0 = time.perf_counter()
        build_singular_map(scns[0])
        print(f"singular map ready ({time.perf_counter() - t0:.1f} s)", file=log)


class _Lock:
    """One sweep at a time writes a sweep directory."""

    def __init__(self, path: Path) -> None:
        self.path, self.fh = path, None

    def __enter__(self):
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "w")  # noqa: SIM115 - held for the sweep's lifetime
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise ScenarioError(
                f"{self.path.parent}: another sweep is writing this directory"
            ) from None
        return self

    def __exit__(self, *exc):
        self.fh.close()


def run_sweep(args, log=None) -> int:
    """``mjcbf sweep``: plan, run what is missing, write results.csv, summary.json, plots."""
    log = log or sys.stderr
    sweep = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    workers = args.workers or _usable_cores()
    _check_runs(sweep)
    out_dir = sweep_dir(args.out, sweep)
    runs_dir = out_dir / "runs"

    if args.dry_run:
        for run in sweep.runs:
            sets = " ".join(f"--set {shlex.quote(o)}" for o in run.overrides)
            print(f"{run.index}\t{run.id}\tmjcbf run {shlex.quote(str(sweep.base))} {sets}")
        print(f"{len(sweep.runs)} runs of {sweep.base} (cbf {str(sweep.cbf).lower()})")
        return EXIT_OK

    backend = (
        RayBackend(workers, args.ray_address, args.workers is not None)
        if args.backend == "ray"
        else ProcessBackend(workers)
    )
    with _Lock(out_dir / ".lock"):
        runs_dir.mkdir(parents=True, exist_ok=True)
        for stale in runs_dir.glob(".*.partial-*"):
            stale.unlink(missing_ok=True)  # left by a kill mid-write
        records: dict[str, dict] = {}
        todo: list[RunSpec] = []
        for run in sweep.runs:
            rec = read_record(runs_dir / f"{run.id}.json", run)
            if rec is None or (args.retry_failed and rec["status"] == "failed"):
                todo.append(run)
            else:
                records[run.id] = rec
        planned = {r.id for r in sweep.runs}
        extra = [p for p in runs_dir.glob("*.json") if p.stem not in planned]
        write_json(
            out_dir / "sweep.json",
            {
                "name": sweep.name,
                "file": str(sweep.file),
                "base": str(sweep.base),
                "base_sha256": sweep.base_digest,
                "cbf": sweep.cbf,
                "runs": [
                    {"index": r.index, "id": r.id, "overrides": r.overrides} for r in sweep.runs
                ],
            },
        )
        print(
            f"sweep {sweep.name}: {len(sweep.runs)} runs, {len(records)} already done, "
            + (
                f"{len(todo)} to run on {backend.name} ({min(workers, len(todo))} workers)"
                if todo
                else "nothing to run"
            )
            + (f"; {len(extra)} run files of other plans ignored" if extra else ""),
            file=log,
        )
        interrupted = False
        lost: str | None = None
        t0 = time.perf_counter()
        if todo:
            _prewarm_maps(sweep, todo, log)
            tasks = [
                {
                    "id": r.id,
                    "index": r.index,
                    "base": str(sweep.base),
                    "overrides": r.overrides,
                    "cbf": sweep.cbf,
                }
                for r in todo
            ]
            progress = Progress(sweep.name, len(sweep.runs), len(records), log)
            progress.update(len(records), force=True)
            session_log = out_dir / "sweep.log"
            try:
                with open(session_log, "a") as slog:
                    slog.write(
                        f"{time.strftime('%Y-%m-%dT%H:%M:%S')} start backend={backend.name} "
                        f"workers={workers} done={len(records)} todo={len(todo)}\n"
                    )
                    slog.flush()
                    for rec in backend.map(execute_run, tasks):
                        if rec["status"] == "interrupted":
                            continue
                        write_json(runs_dir / f"{rec['id']}.json", rec)
                        records[rec["id"]] = rec
                        slog.write(
                            f"ran {rec['index']} {rec['id']} {rec['status']} "
                            f"{rec['wall_time_s']:.3f}s\n"
                        )
                        slog.flush()
                        if rec["status"] == "failed":
                            progress.message(
                                f"run {rec['index']} ({rec['id']}) failed: {rec['error']}"
                            )
                        progress.update(len(records))
            except KeyboardInterrupt:
                interrupted = True
            except Exception as exc:  # a worker died (killed, out of memory) or Ray failed
                lost = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            finally:
                progress.close()
        elapsed = time.perf_counter() - t0
        ran = len(records) - (len(sweep.runs) - len(todo))
        if interrupted or lost:
            what = "interrupted" if interrupted else f"stopped: {lost}"
            print(
                f"mjcbf: sweep {what}: {len(records)} of {len(sweep.runs)} runs stored in "
                f"{runs_dir}/; rerun the same command to finish the missing ones",
                file=log,
            )
            return EXIT_INTERRUPTED if interrupted else EXIT_INTERNAL

        columns, rows = build_table(sweep, records)
        write_csv(out_dir / "results.csv", columns, rows)
        summary = summarize(sweep, columns, rows)
        write_json(out_dir / "summary.json", summary)
        plots = write_plots(sweep, columns, rows, out_dir)
    print(f"ran {ran} runs in {elapsed:.1f} s; {len(sweep.runs) - len(todo)} kept from before")
    print(
        f"wrote {out_dir}/results.csv ({len(rows)} runs), summary.json, "
        + ", ".join(p.name for p in plots)
    )
    _print_summary(summary)
    return EXIT_INTERNAL if summary["runs"]["failed"] else EXIT_OK


def _print_summary(s: dict) -> None:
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
    for c in (
        "spike_ratio",
        "rms_task_error",
        "final_task_error",
        "nominal_rms_task_error",
        "nominal_final_task_error",
        "rms_position_error_mm",
        "rms_orientation_error_rad",
    ):
        d = s["distributions"].get(c)
        if d:
            print(
                f"  {c}: median {d['median']:.4g} (p5 {d['p5']:.4g}, p95 {d['p95']:.4g}; "
                f"min {d['min']:.4g}, max {d['max']:.4g})"
            )
