"""Derived sweep values: a small, safe expression language (``"=base('barrier.eps') * k"``).

Names are the sweep's parameters and the constants pi and e; ``base('dotted.key')`` reads the
base scenario; a few math functions are allowed. Nothing else: no attributes, no lambdas.

What one expression may cost is bounded, and what exceeds it is refused in one line before it
is computed: at most :data:`MAX_EXPR_CHARS` (1,000) characters and :data:`MAX_EXPR_DEPTH` (50)
levels of syntax; no integer above :data:`MAX_INT_BITS` (4,096 bits, about 1,233 digits: so
``9**9**9`` is refused, not computed); no string, list or array of more than
:data:`MAX_ITEMS` (50,000) characters or items (``'a' * 10**9``, a broadcast of two long
vectors); ``%`` on numbers only (no string formatting); ``round`` to at most 300 digits.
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
from mjcbf.scenario.schema import short_repr, short_text
from mjcbf.scenario.yaml_reader import MAX_YAML_NODES

MAX_EXPR_CHARS = 1_000
"""Most characters of one expression (after its '=')."""
MAX_EXPR_DEPTH = 50
"""Most levels of its syntax tree (the evaluator recurses once per level)."""
MAX_INT_BITS = 4_096
"""Largest integer any step may produce [bits]: beyond every float, ~1,233 digits."""
MAX_ITEMS = MAX_YAML_NODES
"""Most characters of a string, or items of a list or array, any step may produce: as many
values as a YAML file may hold, so ``base()`` of any key fits."""
_MAX_ROUND_DIGITS = 300  # round(x, n): |n| beyond the float range means nothing, costs 10**n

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
    "round": lambda x, *n: _round(x, *n),  # |ndigits| bounded (_round, below)
}
_CONSTANTS = {"pi": math.pi, "e": math.e}
_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: _multiply(a, b),
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: _power(a, b),
    ast.Mod: lambda a, b: _modulo(a, b),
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
            tree = _parse(template[1:].strip())
        except (SyntaxError, _ExprError):  # reported when the expression is evaluated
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
        # inf and NaN on the way are no warning lines: plain() refuses a non-finite result
        with np.errstate(all="ignore"):
            value = _Evaluator(env, base).run(expr)
            return plain(value)
    except (SyntaxError, ValueError, TypeError, IndexError, KeyError, ArithmeticError) as exc:
        # ArithmeticError: 1 / 0, 10.0 ** 400, int(inf); _ExprError is a ValueError
        if isinstance(exc, SyntaxError):
            msg = exc.msg
        elif isinstance(exc, OverflowError):
            msg = "the result is too large"
        else:
            msg = str(exc)
        raise ScenarioError(
            f"{file}: {short_text(where)}: cannot evaluate '{short_text(expr)}': {short_text(msg)}"
        ) from None


class _ExprError(ValueError):
    pass


def _parse(expr: str) -> ast.expr:
    """The syntax tree of an expression within the length and depth bounds."""
    if len(expr) > MAX_EXPR_CHARS:
        raise _ExprError(
            f"the expression has {len(expr):,} characters; at most {MAX_EXPR_CHARS:,} are allowed"
        )
    tree = ast.parse(expr, mode="eval").body
    todo: list[tuple[ast.AST, int]] = [(tree, 1)]
    while todo:  # iteratively: the depth is what must not reach the recursion limit
        node, level = todo.pop()
        if level > MAX_EXPR_DEPTH:
            raise _ExprError(
                f"the expression nests more than {MAX_EXPR_DEPTH} levels deep; at most "
                f"{MAX_EXPR_DEPTH} are allowed"
            )
        todo.extend((child, level + 1) for child in ast.iter_child_nodes(node))
    return tree


def _bounded(value: Any) -> Any:
    """``value``, if within the size bounds of the module docstring (_ExprError otherwise)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value.bit_length() > MAX_INT_BITS:
        raise _ExprError(f"an integer of more than {MAX_INT_BITS:,} bits is too large")
    if isinstance(value, complex):
        raise _ExprError(f"the result {short_repr(value)} is a complex number")
    size = value.size if isinstance(value, np.ndarray) else None
    if isinstance(value, str | list | tuple | dict):
        size = len(value)
    if size is not None and size > MAX_ITEMS:
        raise _ExprError(
            f"a result of {size:,} items or characters is too large; at most {MAX_ITEMS:,}"
        )
    return value


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _power(a: Any, b: Any) -> Any:
    # |a| >= 2: a**b has at least b * floor(log2 |a|) bits; refuse before computing it.
    if _is_int(a) and _is_int(b) and b > 0 and abs(a) >= 2:
        if b > MAX_INT_BITS or b * (abs(a).bit_length() - 1) > MAX_INT_BITS:
            raise _ExprError(
                f"{short_repr(a)} ** {short_repr(b)} has more than {MAX_INT_BITS:,} bits"
            )
    return a**b


def _multiply(a: Any, b: Any) -> Any:
    # a string or list times n: refuse a long result before building it
    for seq, n in ((a, b), (b, a)):
        if isinstance(seq, str | list | tuple) and _is_int(n) and len(seq) * n > MAX_ITEMS:
            unit = "characters" if isinstance(seq, str) else "items"
            raise _ExprError(
                f"{short_repr(seq, 40)} * {short_repr(n)} would have more than {MAX_ITEMS:,} {unit}"
            )
    return a * b


def _modulo(a: Any, b: Any) -> Any:
    if isinstance(a, str):  # '%0999999999d' % 1 would build a gigabyte
        raise _ExprError("'%' takes numbers; string formatting is not supported")
    return a % b


def _round(x: Any, *ndigits: Any) -> Any:
    if ndigits and _is_int(ndigits[0]) and abs(ndigits[0]) > _MAX_ROUND_DIGITS:
        raise _ExprError(f"round() takes at most {_MAX_ROUND_DIGITS} digits")
    return round(x, *ndigits)


def _check_broadcast(*args: Any) -> None:
    """Refuse arrays whose elementwise result would exceed MAX_ITEMS (before computing it)."""
    if sum(isinstance(a, np.ndarray) for a in args) < 2:
        return  # one array: the result is its size
    try:
        shape = np.broadcast_shapes(*(np.shape(a) for a in args))
    except ValueError:
        return  # numpy's own error follows
    if math.prod(shape) > MAX_ITEMS:
        raise _ExprError(
            f"arrays of shapes {[np.shape(a) for a in args]} give {math.prod(shape):,} items; "
            f"at most {MAX_ITEMS:,}"
        )


class _Evaluator:
    def __init__(self, env: dict, base: dict) -> None:
        self.env, self.base = env, base

    def run(self, expr: str) -> Any:
        return self.eval(_parse(expr))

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
        """The value of node ``n``, each within the size bounds."""
        return _bounded(self._eval(n))

    def _eval(self, n: ast.AST) -> Any:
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
            left, right = self.eval(n.left), self.eval(n.right)
            _check_broadcast(left, right)
            return _BINOPS[type(n.op)](left, right)
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub | ast.UAdd):
            v = self.eval(n.operand)
            return -v if isinstance(n.op, ast.USub) else +v
        if isinstance(n, ast.List | ast.Tuple):
            items = [self.eval(e) for e in n.elts]
            if sum(np.size(i) for i in items) > MAX_ITEMS:  # before numpy builds it
                raise _ExprError(f"a list of more than {MAX_ITEMS:,} numbers is too large")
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
                _check_broadcast(*args)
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
        return plain(value.item())  # np.float64(inf) is no more finite than inf
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite value {value!r}")
    return value
