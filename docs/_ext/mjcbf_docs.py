"""Reference pages generated from the code at build time.

Two directives, each parsed as reStructuredText where it stands:

``.. mjcbf-scenario-keys::``
    The scenario keys. They are not declared in one table: each key is read where it is used,
    by a typed read of :class:`mjcbf.scenario.schema.Section` (``sec.number("eps", min=0,
    strict_min=True)``, ``sec.choice("type", ...)``...), in ``mjcbf/scenario/loader.py``,
    ``mjcbf/scenario/barrier_types.py``, ``mjcbf/cases/*/config.py`` and a few more modules. So
    the table is made by running those parsers: every shipped scenario (``scenarios/*.yaml``),
    as it is and with a ``faults`` section added, is parsed with ``Section``'s reads recorded
    (dotted key, kind, default, bounds, unit, allowed values, the line that reads it), and a
    scan of the source lists the literal keys read in code that no shipped scenario reaches.
    The sweep files' own keys (``sweeps/*.yaml``, :func:`mjcbf.app.sweep.plan.load_sweep`) are
    traced the same way.

``.. mjcbf-cli::``
    The command line, from the argparse parser of ``mjcbf.app.cli.make_parser()``.

Nothing here changes mjcbf: the recording wraps ``Section``'s methods for the time of the
trace and restores them after.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import Directive
from docutils.statemachine import StringList

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "mjcbf"

#: Section's reading methods and the kind each reads
READERS = {
    "number": "number",
    "integer": "integer",
    "boolean": "boolean",
    "string": "string",
    "choice": "choice",
    "vector": "list of numbers",
    "matrix": "list of rows",
    "strings": "list of strings",
    "section": "mapping",
    "sections": "list of mappings",
    "path_to": "file path",
    "raw": "any",
}


# --- the scenario keys ------------------------------------------------------------------------
@dataclass
class Key:
    path: str
    kinds: set[str] = field(default_factory=set)
    required: bool = False
    defaults: set[str] = field(default_factory=set)
    bounds: str = ""
    unit: str = ""
    choices: str = ""
    where: set[str] = field(default_factory=set)
    comment: str = ""
    contexts: set[str] = field(default_factory=set)  # 'system.type=...' / 'barrier.type=...'
    lengths: set[int] = field(default_factory=set)  # of a vector, as the shipped files have it


def _normalize(path: str) -> str:
    return re.sub(r"\[\d+\]", "[]", path)


def _fmt(value: Any) -> str:
    import numpy as np

    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return repr(value) if isinstance(value, str) else str(value)


def _comment_at(file: str, line: int) -> str:
    try:
        text = Path(file).read_text().splitlines()[line - 1]
    except (OSError, IndexError):
        return ""
    m = re.search(r"#\s*(.+)$", text)
    if not m or "type: ignore" in m.group(1) or "noqa" in m.group(1):
        return ""
    return m.group(1).strip()


class Recorder:
    """Wraps Section's readers; records each outermost read (a read inside a read, e.g. the
    ``raw`` behind ``number``, is part of the outer one)."""

    def __init__(self) -> None:
        self.keys: dict[str, Key] = {}
        self.context: set[str] = set()
        self.only_file: str | None = None
        self._depth = 0
        self._asked: set[str] = set()  # keys whose presence was asked before they were read
        self.optional: set[str] = set()

    @contextmanager
    def active(self) -> Iterator[None]:
        from mjcbf.scenario import schema

        originals = {name: getattr(schema.Section, name) for name in [*READERS, "has"]}
        for name, fn in originals.items():
            if name == "has":
                setattr(schema.Section, name, self._wrap_has(fn))
            else:
                setattr(schema.Section, name, self._wrap(name, fn, schema._REQUIRED))
        try:
            yield
        finally:
            for name, fn in originals.items():
                setattr(schema.Section, name, fn)

    def _wrap_has(self, fn: Any) -> Any:
        """``sec.has(name)`` before a read: the key is optional (a conditional read)."""
        recorder = self

        def has(sec: Any, name: str) -> bool:
            if recorder._depth == 0:
                recorder._asked.add(_normalize(sec.key(name)))
            return fn(sec, name)

        return has

    def _wrap(self, method: str, fn: Any, required: Any) -> Any:
        recorder = self

        def reader(sec: Any, name: str, *args: Any, **kwargs: Any) -> Any:
            outer = recorder._depth == 0
            recorder._depth += 1
            try:
                if outer:
                    caller = sys._getframe(1)
                    recorder._record(sec, method, name, args, kwargs, required, caller)
                return fn(sec, name, *args, **kwargs)
            finally:
                recorder._depth -= 1

        return reader

    def _record(self, sec, method, name, args, kwargs, required, caller) -> None:
        if self.only_file is not None and sec.file != self.only_file:
            return
        path = _normalize(sec.key(name))
        key = self.keys.setdefault(path, Key(path))
        key.kinds.add(READERS[method])
        args = list(args)
        if path in self._asked:
            self.optional.add(path)
        if method == "vector" and args:  # vector(name, length, default)
            length = args.pop(0)
            if length is not None:
                key.lengths.add(length)
        if method == "path_to" and args:  # path_to(name, base, default)
            args.pop(0)
        if method == "matrix":
            key.kinds.discard("list of rows")
            key.kinds.add(f"list of [{', '.join(['v'] * args[0])}] rows")
            if len(args) > 1:
                key.unit = key.unit or args[1]
            args = []
        if method == "choice":
            allowed = args.pop(0) if args else kwargs.get("allowed", ())
            key.choices = ", ".join(_fmt(a) for a in allowed)
        default = args[0] if args else kwargs.get("default", required)
        if method in ("section",) and not args:
            default = required
        if default is required:
            key.required = True
        elif default is not None and not (method == "section" and default == {}):
            key.defaults.add(_fmt(default))
        lo, hi = kwargs.get("min"), kwargs.get("max")
        parts = []
        if lo is not None:
            parts.append(f"{'>' if kwargs.get('strict_min') else '>='} {_fmt(lo)}")
        if hi is not None:
            parts.append(f"<= {_fmt(hi)}")
        if parts:
            key.bounds = ", ".join(parts)
        if kwargs.get("unit"):
            key.unit = kwargs["unit"]
        file = caller.f_code.co_filename
        try:
            rel = str(Path(file).resolve().relative_to(ROOT))
        except ValueError:
            rel = file
        key.where.add(f"{rel}:{caller.f_lineno}")
        key.comment = key.comment or _comment_at(file, caller.f_lineno)
        key.contexts |= self.context


def _scenario_context(data: dict) -> set[str]:
    system = data.get("system") or {}
    barrier = data.get("barrier") or {}
    return {f"system.type={system.get('type')}", f"barrier.type={barrier.get('type')}"}


def trace_keys() -> tuple[Recorder, Recorder, list[str]]:
    """(scenario keys, sweep keys, notes on files that could not be traced)."""
    from mjcbf.app.sweep.plan import load_sweep
    from mjcbf.scenario.loader import apply_overrides, parse_scenario
    from mjcbf.scenario.yaml_reader import read_yaml

    scenarios, sweeps, notes = Recorder(), Recorder(), []
    with scenarios.active():
        for file in sorted((ROOT / "scenarios").glob("*.yaml")):
            for overrides in ([], ["faults.seed=0"]):
                try:
                    data = apply_overrides(read_yaml(file), overrides, file)
                    scenarios.context = _scenario_context(data)
                    parse_scenario(data, file)
                except Exception as exc:  # e.g. a Menagerie model not installed
                    notes.append(f"``{file.relative_to(ROOT)}``: {exc}")
                    break
    with sweeps.active():
        for file in sorted((ROOT / "sweeps").glob("*.yaml")):
            sweeps.only_file = str(file)
            try:
                load_sweep(file)
            except Exception as exc:
                notes.append(f"``{file.relative_to(ROOT)}``: {exc}")
    for rec in (scenarios, sweeps):
        for path in rec.optional:
            rec.keys[path].required = False
    return scenarios, sweeps, notes


def unreached_reads(seen: set[str]) -> list[tuple[str, str, str, str]]:
    """Literal keys read through a Section method in the source whose name no traced read
    has: (key, method, receiver, file:line)."""
    out = []
    for file in sorted(PACKAGE.rglob("*.py")):
        text = file.read_text()
        if "Section" not in text:
            continue
        for node in ast.walk(ast.parse(text)):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            method = node.func.attr
            if method not in READERS or not node.args:
                continue
            first = node.args[0]
            if not (isinstance(first, ast.Constant) and isinstance(first.value, str)):
                continue
            if not isinstance(node.func.value, ast.Name) or not first.value.isidentifier():
                continue
            if first.value in seen:
                continue
            rel = f"{file.relative_to(ROOT)}:{node.lineno}"
            out.append((first.value, READERS[method], node.func.value.id, rel))
    return out


def _esc(text: str) -> str:
    return re.sub(r"([\\`*_|<>\[\]])", r"\\\1", text)


def _lit(text: str) -> str:
    return f"``{text}``" if text else ""


def _table(header: list[str], rows: list[list[str]], widths: str | None = None) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1", "   :class: longtable", ""]
    if widths:
        lines.insert(2, f"   :widths: {widths}")
    for row in [header, *rows]:
        lines.append(f"   * - {row[0] or ' '}")
        lines.extend(f"     - {cell or ' '}" for cell in row[1:])
    lines.append("")
    return lines


def _key_rows(keys: list[Key]) -> list[list[str]]:
    rows = []
    for k in sorted(keys, key=lambda k: k.path):
        kinds = k.kinds - {"any"} or {"any"}
        kind = " or ".join(sorted(kinds))
        if k.lengths:
            sizes = ", ".join(str(n) for n in sorted(k.lengths))
            kind += f" ({sizes} entries in the shipped files; one number: all entries)"
        if k.unit:
            kind += f" [{_esc(k.unit)}]"
        if k.required:
            default = "**required**"
        elif k.defaults:
            default = " / ".join(_lit(d) for d in sorted(k.defaults))
        else:
            default = "optional"
        allowed = " ".join(x for x in (_lit(k.choices), _esc(k.bounds)) if x)
        note = _esc(k.comment)
        where = ", ".join(_lit(w) for w in sorted(k.where))
        rows.append([_lit(k.path), kind, default, allowed, note, where])
    return rows


HEADER = [
    "key",
    "kind [unit]",
    "default",
    "allowed",
    "note (the reading line's comment)",
    "read at",
]
WIDTHS = "18 16 10 14 22 20"
#: sweep-file keys whose last part is the user's own name (a swept value, a column)
SWEEP_NAMED = {"random": "<name>", "units": "<column>"}


def _sweep_keys(rec: Recorder) -> list[Key]:
    merged: dict[str, Key] = {}
    for k in rec.keys.values():
        parts = k.path.split(".")
        if len(parts) > 1 and parts[0] in SWEEP_NAMED and parts[1] not in ("samples", "seed"):
            parts[1] = SWEEP_NAMED[parts[0]]
        path = ".".join(parts)
        m = merged.setdefault(path, Key(path))
        m.kinds |= k.kinds
        m.required |= k.required
        m.defaults |= k.defaults
        m.where |= k.where
        m.lengths |= k.lengths
        m.bounds, m.unit = m.bounds or k.bounds, m.unit or k.unit
        m.choices, m.comment = m.choices or k.choices, m.comment or k.comment
    return list(merged.values())


def scenario_keys_rst() -> list[str]:
    scenarios, sweeps, notes = trace_keys()
    keys = list(scenarios.keys.values())
    systems = sorted({c for k in keys for c in k.contexts if c.startswith("system.type=")})
    barriers = sorted({c for k in keys for c in k.contexts if c.startswith("barrier.type=")})
    lines: list[str] = []

    def table(title: str, members: list[Key], intro: str) -> None:
        if members:
            lines.extend([title, "-" * len(title), "", intro, ""])
            lines.extend(_table(HEADER, _key_rows(members), WIDTHS))

    def names(contexts: frozenset[str]) -> str:
        return ", ".join(sorted(c.split("=", 1)[1] for c in contexts))

    def by(prefix: str, universe: list[str], members: list[Key]) -> dict[frozenset, list[Key]]:
        groups: dict[frozenset, list[Key]] = {}
        for k in members:
            ctx = frozenset(c for c in k.contexts if c.startswith(prefix))
            groups.setdefault(frozenset(universe) if ctx == set(universe) else ctx, []).append(k)
        return groups

    bar = [k for k in keys if k.path == "barrier" or k.path.startswith("barrier.")]
    rest = [k for k in keys if k not in bar]
    for ctx, members in sorted(by("system.type=", systems, rest).items(), key=lambda g: -len(g[0])):
        if ctx == set(systems):
            table("Every scenario", members, f"Read for every system type ({names(ctx)}).")
        else:
            table(
                f"system.type: {names(ctx)}",
                members,
                f"Read only when ``system.type`` is {names(ctx)}.",
            )
    for ctx, members in sorted(
        by("barrier.type=", barriers, bar).items(), key=lambda g: -len(g[0])
    ):
        if ctx == set(barriers):
            table("barrier, every type", members, f"Read for every barrier type ({names(ctx)}).")
        else:
            table(
                f"barrier.type: {names(ctx)}",
                members,
                f"Read only when ``barrier.type`` is {names(ctx)}.",
            )

    seen = {k.path.rsplit(".", 1)[-1].removesuffix("[]") for k in keys}
    seen |= {k.path.rsplit(".", 1)[-1].removesuffix("[]") for k in sweeps.keys.values()}
    missed = unreached_reads(seen)
    if missed:
        title = "Read in code, reached by no shipped scenario"
        lines.extend(
            [
                title,
                "-" * len(title),
                "",
                "These literal keys are read through a ``Section`` method in the source, but"
                " no shipped scenario takes the branch that reads them (a conditional key,"
                " an alternative form), so the trace has no dotted path for them: the line"
                " that reads each says where it belongs.",
                "",
            ]
        )
        rows = [[_lit(k), _esc(kind), _lit(recv), _lit(where)] for k, kind, recv, where in missed]
        lines.extend(
            _table(["key", "kind", "read from (variable)", "read at"], rows, "20 20 20 40")
        )

    sweep_keys = _sweep_keys(sweeps)
    if sweep_keys:
        title = "Sweep files"
        lines.extend(
            [
                title,
                "-" * len(title),
                "",
                "The keys of a sweep file (``mjcbf sweep``), traced on ``sweeps/*.yaml``; "
                "``<name>`` is a swept value's own name, ``<column>`` a value column (see "
                ":doc:`../sweeps` for what they do).",
                "",
            ]
        )
        lines.extend(_table(HEADER, _key_rows(sweep_keys), WIDTHS))
    if notes:
        lines.extend(["Not traced", "----------", ""])
        lines.extend(f"- {_esc(n)}" for n in notes)
        lines.append("")
    return lines


# --- the command line -------------------------------------------------------------------------
def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help_of(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action)


def _arguments(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
            continue
        if action.help == argparse.SUPPRESS:
            continue
        fmt = parser._get_formatter()
        if action.option_strings:
            flags = ", ".join(action.option_strings)
            if action.nargs != 0:
                flags += " " + fmt._format_args(
                    action, fmt._get_default_metavar_for_optional(action)
                )
        else:
            flags = fmt._format_args(action, fmt._get_default_metavar_for_positional(action))
        extra = []
        if action.choices is not None and not isinstance(action.choices, dict):
            extra.append("one of " + ", ".join(_lit(str(c)) for c in action.choices))
        if action.required and action.option_strings:
            extra.append("required")
        rows.append([_lit(flags), " ".join([_esc(_help_of(parser, action)), *extra])])
    return _table(["argument", "meaning"], rows, "30 70") if rows else []


def cli_rst() -> list[str]:
    from mjcbf.app.cli import make_parser

    parser, commands = make_parser()
    lines = ["The top level", "-------------", "", "::", ""]
    lines.extend("   " + ln for ln in parser.format_usage().strip().splitlines())
    lines.append("")
    if parser.description:
        lines.extend([_esc(parser.description), ""])
    lines.extend(_arguments(parser))
    for name, sub in _subparsers(parser).items():
        title = f"mjcbf {name}"
        lines.extend([title, "-" * len(title), ""])
        handler = commands.get(name)
        if handler is not None:
            lines.extend([f"Handled by ``{handler.__module__}.{handler.__qualname__}``.", ""])
        lines.extend(["::", ""])
        lines.extend("   " + ln for ln in sub.format_usage().strip().splitlines())
        lines.append("")
        if sub.description:
            lines.extend([_esc(sub.description), ""])
        lines.extend(_arguments(sub))
    return lines


# --- the directives ---------------------------------------------------------------------------
class _Generated(Directive):
    has_content = False
    sources: tuple[str, ...] = ()

    def lines(self) -> list[str]:
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        env = self.state.document.settings.env
        for pattern in self.sources:  # rebuild the page when its sources change
            for f in ROOT.glob(pattern):
                env.note_dependency(str(f))
        from sphinx.util.nodes import nested_parse_with_titles

        container = nodes.section()
        container.document = self.state.document
        nested_parse_with_titles(self.state, StringList(self.lines(), "<generated>"), container)
        return container.children


class ScenarioKeys(_Generated):
    sources = ("mjcbf/**/*.py", "scenarios/*.yaml", "sweeps/*.yaml")

    def lines(self) -> list[str]:
        return scenario_keys_rst()


class CommandLine(_Generated):
    sources = ("mjcbf/app/**/*.py", "mjcbf/cases/**/*.py")

    def lines(self) -> list[str]:
        return cli_rst()


def api_rst(module_name: str, seen: set[int]) -> list[str]:
    """autodoc directives for each name of ``module_name.__all__``, grouped by the subpackage
    that defines it; an object already documented (the same object exported twice) is given
    with ``:no-index:``."""
    import importlib
    import inspect

    module = importlib.import_module(module_name)
    groups: dict[str, list[tuple[str, Any]]] = {}
    for name in module.__all__:
        if name.startswith("__"):
            continue
        obj = getattr(module, name)
        home = getattr(obj, "__module__", module_name) or module_name
        part = home.split(".")[1] if home.count(".") >= 1 else home
        if part == "cases":
            part = ".".join(home.split(".")[1:3])
        groups.setdefault(part, []).append((name, obj))
    lines: list[str] = []
    for part, members in groups.items():
        if len(groups) > 1:
            title = f"From ``mjcbf.{part}``"
            lines.extend([title, "~" * len(title), ""])
        for name, obj in members:
            if inspect.isclass(obj):
                kind = "exception" if issubclass(obj, BaseException) else "class"
            elif callable(obj):
                kind = "function"
            else:
                kind = "data"
            lines.append(f".. auto{kind}:: {module_name}.{name}")
            if kind in ("class", "exception"):
                lines.append("   :members:")
                lines.append("   :show-inheritance:")
            if id(obj) in seen:
                lines.append("   :no-index:")
            seen.add(id(obj))
            lines.append("")
    return lines


class PublicApi(_Generated):
    """``.. mjcbf-api:: module``: every name of the module's ``__all__``."""

    required_arguments = 1
    sources = ("mjcbf/__init__.py", "mjcbf/scenario/__init__.py", "mjcbf/app/__init__.py")

    def lines(self) -> list[str]:
        env = self.state.document.settings.env
        seen = env.temp_data.setdefault("mjcbf_api_seen", set())
        return api_rst(self.arguments[0], seen)


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("mjcbf-api", PublicApi)
    app.add_directive("mjcbf-scenario-keys", ScenarioKeys)
    app.add_directive("mjcbf-cli", CommandLine)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
