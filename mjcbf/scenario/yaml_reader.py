"""Reading YAML safely: plain values only, numbers as numbers, no duplicate keys, bounded cost.

Every YAML mjcbf loads (scenario and sweep files, ``--set`` values) goes through here, with
these limits (each refusal is one line naming the file and the limit):

- regular files only (a FIFO, a device, a directory, also through a symbolic link, is refused
  before it is opened), of at most :data:`MAX_YAML_BYTES` (1 MiB; at most that much is read);
- at most :data:`MAX_YAML_NODES` (50,000) values after expanding aliases: an anchor may be
  reused, but ten aliases of ten aliases of ... (a 'billion laughs' bomb) are refused while
  the document is composed, before anything is built; a recursive alias is refused too;
- at most :data:`MAX_YAML_DEPTH` (32) levels of nested lists and mappings, aliases expanded.

The pure-Python reader scans about 1 MB/s at worst (a file of blank lines), so the caps keep
any file under a few seconds; the largest shipped file is ~3 kB.
"""

from __future__ import annotations

import copy
import functools
import re
from pathlib import Path
from typing import Any

import yaml

from mjcbf.exceptions import ScenarioError
from mjcbf.storage.files import FileRefused, read_capped

MAX_YAML_BYTES = 1 << 20
"""Largest YAML file (and ``--set`` value) mjcbf reads [bytes]."""
MAX_YAML_NODES = 50_000
"""Most YAML nodes (scalars, lists, mappings, keys included) of one document, aliases
expanded: the size of the values any later step may walk, copy or print."""
MAX_YAML_DEPTH = 32
"""Most levels of nested lists and mappings (aliases expanded); shipped files use 5."""


class YamlLimitError(yaml.MarkedYAMLError):
    """A YAML document over one of the limits: ``context`` says which ('too many values'),
    ``problem`` the limit; ``problem_mark`` is where it was crossed (None for the size)."""

    def __init__(self, context: str, problem: str, mark: Any = None) -> None:
        super().__init__(context=context, problem=problem, problem_mark=mark)


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader (tags that would construct Python objects are refused) that also reads
    1e6 and 1.0e-3 as numbers: YAML 1.1, which PyYAML follows, wants a dot and a signed
    exponent and would silently give the string '1.0e6'. A key given twice is an error (PyYAML
    would silently keep the last). Composing counts nodes and depth with aliases expanded
    (module docstring)."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._nodes = 0  # nodes composed so far, each alias counted as its anchor's size
        self._depth = 0  # levels of lists and mappings open at this point
        self._reached = 0  # the deepest level reached (aliases expanded) in the open anchor
        self._expanded: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, levels)

    def _count(self, nodes: int, mark: Any) -> None:
        self._nodes += nodes
        if self._nodes > MAX_YAML_NODES:
            raise YamlLimitError(
                "too many values",
                f"more than {MAX_YAML_NODES:,} YAML nodes after expanding aliases; mjcbf reads "
                f"at most {MAX_YAML_NODES:,} (an anchor may be reused, not multiplied)",
                mark,
            )

    def _reach(self, level: int, mark: Any) -> None:
        if level > MAX_YAML_DEPTH:
            raise YamlLimitError(
                "nested too deep",
                f"more than {MAX_YAML_DEPTH} levels of lists and mappings (aliases expanded); "
                f"mjcbf reads at most {MAX_YAML_DEPTH}",
                mark,
            )
        self._reached = max(self._reached, level)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event: Any = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self._expanded:
                nodes, levels = self._expanded[event.anchor]
                self._count(nodes, event.start_mark)
                self._reach(self._depth + levels, event.start_mark)
            elif event.anchor in self.anchors:  # the anchor's own value is still open
                mark: Any = event.start_mark
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"alias *{event.anchor} lies inside its own anchor: a recursive value "
                    "has no end and is refused",
                    mark,
                )
            return super().compose_node(parent, index)  # the anchored node (or PyYAML's error)
        self._count(1, event.start_mark)
        collection = isinstance(event, yaml.CollectionStartEvent)
        nodes_before, reached_outside = self._nodes - 1, self._reached
        self._reached = self._depth
        if collection:
            self._depth += 1
            self._reach(self._depth, event.start_mark)
        try:
            node = super().compose_node(parent, index)
        finally:
            if collection:
                self._depth -= 1
        if event.anchor is not None:
            self._expanded[event.anchor] = (
                self._nodes - nodes_before,
                self._reached - self._depth,
            )
        self._reached = max(self._reached, reached_outside)
        return node

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                    continue
                if key_node.value in seen:
                    raise yaml.constructor.ConstructorError(
                        None,
                        None,
                        f"duplicate key '{key_node.value}' (first given on line "
                        f"{seen[key_node.value]})",
                        key_node.start_mark,
                    )
                seen[key_node.value] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def refuse_tag(self, node: Any) -> Any:
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"tag '{tag}' is refused: scenario files hold plain YAML values only (tags that "
            "construct Python objects are never run)",
            node.start_mark,
        )


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_SafeLoader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_SafeLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
_SafeLoader.add_constructor(None, _SafeLoader.refuse_tag)  # any tag SafeLoader does not know


def parse_yaml_value(text: str) -> Any:
    """One YAML document (or a ``--set`` value) as plain Python values, within the limits of
    the module docstring (:class:`YamlLimitError` otherwise, a ``yaml.YAMLError``)."""
    if len(text) > MAX_YAML_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_YAML_BYTES:
        raise YamlLimitError(
            "too large", f"more than {MAX_YAML_BYTES:,} bytes; mjcbf reads at most that"
        )
    try:
        return yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        raise
    except (ValueError, TypeError, AttributeError, OverflowError, RecursionError) as exc:
        # PyYAML's constructors raise these for e.g. '!!int abc', '!!timestamp x' or a
        # 5000-digit integer: report them as the YAML errors they are.
        raise yaml.YAMLError(f"cannot read a value ({type(exc).__name__}: {exc})") from None


def read_yaml(path: Path) -> dict:
    """A YAML file whose top level is a mapping (ScenarioError otherwise). The file is read
    every time; the same bytes are parsed once per process (a sweep reads its base file once
    per run) and each caller gets its own copy."""
    data = read_yaml_bytes(path)
    try:
        return copy.deepcopy(_parsed_mapping(data))
    except _NotAMapping:
        return parse_yaml_file(data, path)  # raises the error naming ``path``


class _NotAMapping(Exception):
    pass


@functools.lru_cache(maxsize=32)
def _parsed_mapping(data: bytes) -> dict:
    try:
        value = parse_yaml_file(data, Path("<yaml>"))
    except ScenarioError:
        raise _NotAMapping from None
    return value


def read_yaml_bytes(path: Path) -> bytes:
    """The bytes of a YAML file: a regular file of at most :data:`MAX_YAML_BYTES`."""
    try:
        return read_capped(path, MAX_YAML_BYTES, "YAML files")
    except FileRefused as exc:
        raise ScenarioError(f"{path}: {exc.reason}") from None


def parse_yaml_file(data: bytes, path: Path) -> dict:
    """The mapping a YAML file's ``data`` holds; ``path`` names it in errors."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}: not a text file (line {line} is not UTF-8); a scenario is YAML text"
        ) from None
    try:
        value = parse_yaml_value(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: {yaml_problem(exc)}") from None
    if not isinstance(value, dict):
        got = "an empty file" if value is None else f"a {type(value).__name__}"
        raise ScenarioError(f"{path}: <top level>: must be a mapping of scenario keys, got {got}")
    return value


def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: 'invalid YAML (line L, column C): problem', or for a limit
    'too many values (line L, column C): more than ...'."""
    mark = getattr(exc, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if isinstance(exc, YamlLimitError):
        return f"{exc.context}{where}: {problem}"
    return f"invalid YAML{where}: {problem}"
