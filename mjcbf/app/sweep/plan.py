"""Sweep files: a base scenario and the keys to vary (grids, seeded random samples, values
derived from them), planned into runs from the file alone, so the plan is the same on every
machine and backend."""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.app.sweep.expressions import evaluate_template, names_in, plain
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.loader import apply_overrides
from mjcbf.scenario.schema import Section, short_number, short_repr, short_text
from mjcbf.scenario.shipped import resolve_sweep
from mjcbf.scenario.yaml_reader import parse_yaml_file, read_yaml, read_yaml_bytes
from mjcbf.storage.files import not_regular

DISTRIBUTIONS = ("uniform", "log_uniform", "choice")
MAX_RUNS = 1_000_000  # runs of one sweep (grid points times random samples), as for samples
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass
class Distribution:
    kind: str  # uniform | log_uniform | choice
    low: Any = None  # [low, high] range: a number, or an array per component
    high: Any = None
    vector: bool = False
    options: list | None = None
    round: int | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == "choice":
            options = self.options or []
            return copy.deepcopy(options[int(rng.integers(len(options)))])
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
    id: str  # run_hash of the base text, cbf, the overrides, the model files and mjcbf's version
    overrides: list[str]  # 'dotted.key=JSON value', as for 'mjcbf run --set'
    values: dict[str, Any]  # CSV columns of the swept values
    #: the id without the model files and the version (an id of mjcbf 0.2.0 and before): a
    #: stored run of the same content_id but another id was made with other files or version
    content_id: str = ""
    #: SHA-256 of the run's model files and mjcbf's version (see ``run_context``)
    context: str = ""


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
    units: dict[str, str] = field(default_factory=dict)  # swept value -> its unit (figures)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (or a shipped sweep by bare name, e.g.
    ``two_link_random``) and plan its runs (raises ScenarioError)."""
    path = resolve_sweep(path)
    data = read_yaml(path)
    if isinstance(data, dict) and "system" in data and "base" not in data:
        raise ScenarioError(
            f"{path}: this is a scenario file (it has 'system:', no 'base:'), not a sweep: run it "
            "with 'mjcbf run'; a sweep file names its scenario with 'base:'"
        )
    top = Section(data, path)
    name = top.string("name")
    if not _NAME.match(name):
        top.fail(
            "name",
            f"must be a plain file name (letters, digits, '_', '-', '.'), got {short_repr(name)}",
        )
    description = top.string("description", "")
    base = _base_path(top, path.resolve().parent)
    cbf = top.boolean("cbf", True)
    tol = top.number("violation_tol", 1e-6, min=0)
    plot_against = top.strings("plot_against", None)
    units_sec = top.section("units", None)
    keys = _read_keys(top, path)
    top.finish()
    _check_keys(top, keys)

    base_text = read_yaml_bytes(base)  # the bytes parsed are the bytes hashed
    fixed_overrides = [f"{k}={_dump(v)}" for k, v in keys.fixed.items()]
    base_data = apply_overrides(parse_yaml_file(base_text, base), list(fixed_overrides), base)
    digest = hashlib.sha256(base_text).hexdigest()
    runs = _plan_runs(top, keys, fixed_overrides, base_data, digest, cbf, path)
    _add_context(runs, base, base_data, digest, cbf)
    value_columns = _value_columns(runs)
    for run in runs:
        run.values = {c.removeprefix("derived:"): run.values.get(c) for c in value_columns}
    value_columns = [c.removeprefix("derived:") for c in value_columns]
    for c in plot_against or []:
        if c not in value_columns:
            top.fail("plot_against", f"'{c}' is not a swept value; columns: {value_columns}")
    units = _read_units(units_sec, value_columns)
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
        swept={k: f"{keys.origin[k]}.{k}" for k in keys.origin},
        units=units,
    )


def _base_path(top: Section, folder: Path) -> Path:
    """``base``: the scenario file, a path relative to the sweep file's folder (``folder``)."""
    value = top.string("base")
    where = folder / value
    if not Path(value).is_absolute() and not_regular(where) == "file not found":
        top.fail(
            "base",
            f"file not found: {short_text(str(where.resolve()))} (base is resolved relative to the "
            f"sweep file's folder {short_text(str(folder))}; give an absolute path, or copy the "
            "base scenario too)",
        )
    base: Path = top.path_to("base", folder)
    return base


def _read_units(sec: Section, value_columns: list[str]) -> dict[str, str]:
    """``units``: swept value -> its unit, for the figures' axes (e.g. ``q1: rad``)."""
    units = {}
    for name in sec.data:
        key = str(name)
        if key not in value_columns:
            sec.fail(key, f"is not a swept value; columns: {value_columns}")
        units[key] = sec.string(key)  # a non-empty string
    return units


@dataclass
class _Keys:
    """What a sweep file varies and fixes, and which section each key comes from."""

    fixed: dict  # set: scenario key -> value
    grid: dict[str, list]  # grid: key -> values
    random: dict[str, Distribution]  # random: key -> distribution
    samples: int | None
    seed: int | None
    derived: dict  # derived: scenario key -> template
    origin: dict[str, str]  # key -> 'set' | 'grid' | 'random' | 'derived'


def _read_keys(top: Section, path: Path) -> _Keys:
    fixed = _mapping(top, "set")
    grid_sec = _mapping(top, "grid")
    rnd = top.section("random", None)
    derived = _mapping(top, "derived")
    origin: dict[str, str] = {}
    for section, keys in (("set", fixed), ("grid", grid_sec), ("derived", derived)):
        for k in keys:
            _claim(top, origin, section, k)
    grid: dict[str, list] = {}
    for k, values in grid_sec.items():
        if not isinstance(values, list) or not values:
            top.fail(f"grid.{k}", f"must be a non-empty list of values, got {short_repr(values)}")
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
            rnd.raw(k)
        if not random:
            rnd.fail("", "needs at least one key with a distribution besides samples and seed")
        rnd.finish()
    return _Keys(fixed, grid, random, samples, seed, derived, origin)


def _check_keys(top: Section, keys: _Keys) -> None:
    """Something varies; sweep parameters (no dot) are swept and used; no key inside another."""
    origin = keys.origin
    if not keys.grid and not keys.random:
        top.fail("grid", "a sweep needs 'grid' and/or 'random' keys to vary")
    params = {k for k in origin if "." not in k}
    for k in sorted(params):
        if origin[k] in ("set", "derived"):
            top.fail(
                f"{origin[k]}.{k}",
                "scenario keys are dotted paths (e.g. barrier.eps); a key without a dot is a "
                "sweep parameter and may only be swept (grid or random)",
            )
    used = names_in(keys.derived)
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


def _plan_runs(
    top: Section,
    keys: _Keys,
    fixed_overrides: list[str],
    base_data: dict,
    digest: str,
    cbf: bool,
    path: Path,
) -> list[RunSpec]:
    """Every grid point (last key fastest) times every random sample (drawn sample-major, so
    more samples with the same seed keep the first ones); identical runs are refused."""
    grid = keys.grid
    total = math.prod(len(v) for v in grid.values()) * (keys.samples or 1)
    if total > MAX_RUNS:  # before listing them: aliases can make a short file's grid huge
        top.fail(
            "grid" if grid else "random",
            f"gives {short_number(total)} runs; at most {MAX_RUNS:,} are allowed",
        )
    combos = list(itertools.product(*grid.values())) if grid else [()]
    draws: list[dict] = [{}]
    if keys.random:
        rng = np.random.default_rng(keys.seed)
        draws = [{k: d.draw(rng) for k, d in keys.random.items()} for _ in range(keys.samples or 0)]
    runs: list[RunSpec] = []
    seen: dict[str, int] = {}
    for combo, draw in itertools.product(combos, draws):
        swept = dict(zip(grid, combo, strict=True)) | draw
        env = {k: v for k, v in swept.items() if "." not in k}
        derived_values = {
            k: evaluate_template(v, env, base_data, path, f"derived.{k}")
            for k, v in keys.derived.items()
        }
        assigned = {k: v for k, v in swept.items() if "." in k} | derived_values
        overrides = fixed_overrides + [f"{k}={_dump(v)}" for k, v in assigned.items()]
        run_id = run_hash(digest, cbf, overrides)
        index = len(runs)
        if run_id in seen:
            top.fail(
                "grid" if grid else "random",
                f"runs {seen[run_id]} and {index} are identical (overrides "
                f"{short_repr(overrides)}); "
                "remove the duplicate values",
            )
        seen[run_id] = index
        values = {}
        for k, v in swept.items():
            values.update(_flatten(k, v))
        for k, v in derived_values.items():
            values.update({f"derived:{c}": x for c, x in _flatten(k, v).items()})
        runs.append(RunSpec(index, run_id, overrides, values))
    return runs


def run_hash(base_digest: str, cbf: bool, overrides: list[str], context: str = "") -> str:
    """A run's id: its content (base scenario text, cbf, overrides in key order, and the
    ``context``: its model files and mjcbf's version), not its order. Without ``context``: the
    content id (the ids of mjcbf 0.2.0 and before)."""
    content: dict[str, Any] = {
        "base": base_digest,
        "cbf": bool(cbf),
        "overrides": sorted(overrides),
    }
    if context:
        content["context"] = context
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_context(model: Path | None) -> str:
    """SHA-256 of mjcbf's version and of the files the ``model`` reads (none: no model)."""
    from mjcbf import __version__
    from mjcbf.scenario.models import model_digest

    models = model_digest(model) if model is not None and not_regular(model) is None else ""
    return hashlib.sha256(f"mjcbf {__version__}\nmodels {models}".encode()).hexdigest()


def _model_of(value: Any, folder: Path) -> Path | None:
    """The MJCF file a ``system.model`` value names (as the loader resolves it), or None."""
    from mjcbf.systems.menagerie import MenagerieUnavailable, is_menagerie, menagerie_path

    if not isinstance(value, str) or not value:
        return None
    if is_menagerie(value):
        try:
            return menagerie_path(value)
        except MenagerieUnavailable:
            return None  # the run's check says so
    path = Path(value).expanduser()
    return path if path.is_absolute() else folder / path


def _add_context(runs: list[RunSpec], base: Path, data: Any, digest: str, cbf: bool) -> None:
    """Each run's ``context`` and its final id (over the model files it reads, the base's or
    the one its overrides name, and mjcbf's version); ``content_id`` keeps the id without."""
    system = data.get("system") if isinstance(data, dict) else None
    base_model = _model_of(system.get("model"), base.parent) if isinstance(system, dict) else None
    contexts: dict[Path | None, str] = {}
    for run in runs:
        model = base_model
        for o in run.overrides:
            if o.startswith("system.model="):
                model = _model_of(plain(_parse_value(o.partition("=")[2])), base.parent)
        if model not in contexts:
            contexts[model] = run_context(model)
        run.content_id, run.context = run.id, contexts[model]
        run.id = run_hash(digest, cbf, run.overrides, run.context)


def _parse_value(text: str) -> Any:
    from mjcbf.scenario.yaml_reader import parse_yaml_value

    try:
        return parse_yaml_value(text)
    except Exception:  # noqa: BLE001 - the run's own check reports a bad value
        return None


def _mapping(top: Section, name: str) -> dict:
    value = top.raw(name, None)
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
            "(e.g. {uniform: [0.01, 0.1]}), got " + (str(kinds) if kinds else short_repr(sec.data)),
        )
    kind = kinds[0]
    rounding = sec.integer("round", None, min=0, max=15)
    if kind == "choice":
        options = sec.raw("choice", None)
        if not isinstance(options, list) or not options:
            sec.fail("choice", f"must be a non-empty list of values, got {short_repr(options)}")
        sec.finish()
        return Distribution(kind, options=options, round=rounding)
    raw = sec.raw(kind, None)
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
            sec.fail(where, f"must be [low, high] (finite numbers), got {short_repr(r)}")
        if r[0] > r[1]:
            sec.fail(where, f"low must not exceed high, got {short_repr(r)}")
        if kind == "log_uniform" and r[0] <= 0:
            sec.fail(where, f"log_uniform needs low > 0, got {short_repr(r)}")
        lows.append(float(r[0]))
        highs.append(float(r[1]))
    sec.finish()
    return Distribution(
        kind, np.array(lows) if vector else lows[0], np.array(highs) if vector else highs[0],
        vector, round=rounding,
    )  # fmt: skip


def _dump(value: Any) -> str:
    """A YAML flow value that reads back exactly (JSON; floats as their shortest repr)."""
    return json.dumps(plain(value), separators=(", ", ": "))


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
