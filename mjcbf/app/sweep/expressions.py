"""Derived sweep values: a small, safe expression language (``"=base('barrier.eps') * k"``).

Names are the sweep's parameters and the constants pi and e; ``base('dotted.key')`` reads the
base scenario; a few math functions are allowed. Nothing else: no attributes, no lambdas.
"""

from __future__ import annotations

import ast
import copy
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.exceptions import ScenarioError

_FUNCTIONS: dict[str, Callable[..., Any]] = {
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
_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
    ast.Mod: lambda a, b: a % b,
}
_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
    ast.Eq: lambda a, b: a == b,
    ast.NotEq: lambda a, b: a != b,
}
_PATH_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def names_in(template: Any) -> set[str]:
    """The sweep parameters a derived template refers to."""
    names: set[str] = set()
    if isinstance(template, dict):
        for v in template.values():
            names |= names_in(v)
    elif isinstance(template, list):
        for v in template:
            names |= names_in(v)
    elif isinstance(template, str) and template.startswith("="):
        try:
            tree = ast.parse(template[1:], mode="eval")
        except SyntaxError:
            return names
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    return names


def evaluate_template(template: Any, env: dict, base: dict, file: Path, where: str) -> Any:
    """A derived value: strings starting with '=' are expressions, everything else literal."""
    if isinstance(template, dict):
        return {
            k: evaluate_template(v, env, base, file, f"{where}.{k}") for k, v in template.items()
        }
    if isinstance(template, list):
        return [
            evaluate_template(v, env, base, file, f"{where}[{i}]") for i, v in enumerate(template)
        ]
    if not (isinstance(template, str) and template.startswith("=")):
        return template
    expr = template[1:].strip()
    try:
        value = _Evaluator(env, base).run(expr)
        return plain(value)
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


def plain(value: Any) -> Any:
    """Plain JSON-able Python values (numpy arrays and scalars converted; no inf or NaN)."""
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite value {value!r}")
    return value
