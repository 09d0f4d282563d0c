"""Reading YAML safely: plain values only, numbers as numbers, no duplicate keys."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from mjcbf.exceptions import ScenarioError


class _SafeLoader(yaml.SafeLoader):
    """SafeLoader (tags that would construct Python objects are refused) that also reads
    1e6 and 1.0e-3 as numbers: YAML 1.1, which PyYAML follows, wants a dot and a signed
    exponent and would silently give the string '1.0e6'. A key given twice is an error (PyYAML
    would silently keep the last)."""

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
    """One YAML document (or a ``--set`` value) as plain Python values."""
    try:
        return yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError:
        raise
    except (ValueError, TypeError, AttributeError, OverflowError, RecursionError) as exc:
        # PyYAML's constructors raise these for e.g. '!!int abc', '!!timestamp x', a
        # 5000-digit integer or a nesting too deep: report them as the YAML errors they are.
        raise yaml.YAMLError(f"cannot read a value ({type(exc).__name__}: {exc})") from None


def read_yaml(path: Path) -> dict:
    """A YAML file whose top level is a mapping (ScenarioError otherwise)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: file not found") from None
    except UnicodeDecodeError as exc:
        line = exc.object[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}: not a text file (line {line} is not UTF-8); a scenario is YAML text"
        ) from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = parse_yaml_value(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: invalid YAML{where}: {problem}") from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ScenarioError(f"{path}: <top level>: must be a mapping of scenario keys, got {got}")
    return data
