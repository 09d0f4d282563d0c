"""Strict reading of scenario mappings: each error names the file, the key and what is allowed."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from mjcbf.exceptions import ScenarioError
from mjcbf.storage.files import not_regular

_REQUIRED: Any = object()

QUOTE_CHARS = 200
"""Most characters of a value an error message quotes (then '...' and what the value is)."""
REQUIRED_CUTOFF = 0.8
"""How alike (difflib's ratio) an unread key must be to a missing required key to be named as
its misspelling ('duraton' for 'duration': 0.93). Higher than for suggestions among the
allowed keys (0.6): here the message says the key was meant as the required one."""

__all__ = [
    "QUOTE_CHARS",
    "ScenarioError",
    "Section",
    "short_number",
    "short_repr",
    "short_text",
]


class Section:
    """A mapping being read; ``finish()`` rejects keys nobody asked for."""

    def __init__(self, data: Any, file: Path | str, path: str = "") -> None:
        self.file, self.path = str(file), path
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.fail("", f"must be a mapping, got {type(data).__name__}")
        self.data: dict = data
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, message: str) -> NoReturn:
        where = self.key(name) if name else (self.path or "<top level>")
        if len(where) > QUOTE_CHARS:  # a key as long as a file
            where = short_text(where)
        raise ScenarioError(f"{self.file}: {where}: {message}")

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        """The value as YAML gave it (marked as read); None counts as absent."""
        self._used.add(name)
        value = self.data.get(name)
        if value is None:
            if default is _REQUIRED:
                self._missing(name)
            return default
        return value

    def _missing(self, name: str) -> NoReturn:
        """A required key is absent: name the unread key that looks like a typo of it (alike
        by ``REQUIRED_CUTOFF``, or one slip away: 'esp' for 'eps')."""
        unread = [k for k in self.data if isinstance(k, str) and k not in self._used]
        close = None
        if name not in self.data:
            close = _close(name, unread, REQUIRED_CUTOFF) or _one_slip(name, unread)
        if close is not None:
            self.fail(close, f"unknown key (did you mean '{name}'?); {self.key(name)} is required")
        self.fail(name, "is required")

    _raw = raw

    def number(
        self,
        name: str,
        default: Any = _REQUIRED,
        *,
        min: float | None = None,
        max: float | None = None,
        strict_min: bool = False,
        unit: str = "",
    ) -> Any:
        value = self.raw(name, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(name, f"must be a number{_unit(unit)}, got {short_repr(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            self.fail(name, f"must be finite, got {_integer_size(value)}")
        if not math.isfinite(value):
            self.fail(name, f"must be finite, got {value!r}")
        if min is not None and (value <= min if strict_min else value < min):
            self.fail(
                name, f"must be {'>' if strict_min else '>='} {min:g}{_unit(unit)}, got {value:g}"
            )
        if max is not None and value > max:
            self.fail(name, f"must be <= {max:g}{_unit(unit)}, got {value:g}")
        return value

    def integer(
        self, name: str, default: Any = _REQUIRED, *, min: int | None = None, max: int | None = None
    ) -> Any:
        value = self.raw(name, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(name, f"must be an integer, got {short_repr(value)}")
        if min is not None and value < min:
            self.fail(name, f"must be >= {min}, got {short_repr(value)}")
        if max is not None and value > max:
            self.fail(name, f"must be <= {max}, got {short_repr(value)}")
        return int(value)

    def boolean(self, name: str, default: Any = _REQUIRED) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            self.fail(name, f"must be true or false, got {short_repr(value)}")
        return value

    def string(self, name: str, default: Any = _REQUIRED) -> Any:
        value = self.raw(name, default)
        if self.data.get(name) is None:
            return value  # absent: the default (a required key failed in raw)
        if not isinstance(value, str) or not value:
            self.fail(name, f"must be a non-empty string, got {short_repr(value)}")
        return value

    def choice(self, name: str, allowed: Sequence[str], default: Any = _REQUIRED) -> Any:
        value = self.raw(name, default)
        if value not in allowed:
            got = f"{short_repr(value)}{_suggest(value, allowed)}"
            self.fail(name, f"must be one of {list(allowed)}, got {got}")
        return value

    def vector(
        self,
        name: str,
        length: int | None = None,
        default: Any = _REQUIRED,
        *,
        unit: str = "",
        min: float | None = None,
        strict_min: bool = False,
    ) -> Any:
        value = self.raw(name, default)
        if value is None:
            return None
        if isinstance(value, int | float) and not isinstance(value, bool) and length is not None:
            value = [value] * length  # a scalar applies to every entry
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            self.fail(name, f"must be a list of numbers{_unit(unit)}, got {short_repr(value)}")
        if length is not None and len(value) != length:
            self.fail(name, f"must have {length} entries{_unit(unit)}, got {len(value)}")
        try:
            arr = np.array(value, dtype=float)
        except OverflowError:  # an integer beyond the float range
            self.fail(name, "must be finite, got an integer too large for a float")
        if not np.all(np.isfinite(arr)):
            self.fail(name, f"must be finite, got {short_repr(value)}")
        if min is not None and np.any(arr <= min if strict_min else arr < min):
            self.fail(
                name,
                f"entries must be {'>' if strict_min else '>='} {min:g}, got {short_repr(value)}",
            )
        return arr

    def matrix(self, name: str, cols: int, unit: str) -> np.ndarray:
        """A non-empty list of rows of ``cols`` numbers each (n, cols)."""
        rows = self.raw(name, None)
        if not isinstance(rows, list) or not rows:
            self.fail(name, f"must be a list of [{', '.join(['v'] * cols)}] rows [{unit}]")
        return np.array(
            [
                Section({f"{name}[{i}]": r}, self.file, self.path).vector(f"{name}[{i}]", cols)
                for i, r in enumerate(rows)
            ]
        )

    def strings(self, name: str, default: Any = _REQUIRED) -> list[str] | None:
        value = self.raw(name, default)
        if value is None:
            return None
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            self.fail(name, f"must be a non-empty list of strings, got {short_repr(value)}")
        return list(value)

    def section(self, name: str, default: Any = _REQUIRED) -> Section:
        value = self.raw(name, {} if default is not _REQUIRED else _REQUIRED)
        return Section(value, self.file, self.key(name))

    def sections(self, name: str) -> list[Section]:
        value = self.raw(name, _REQUIRED)
        if not isinstance(value, list) or not value:
            self.fail(name, "must be a non-empty list of mappings")
        return [Section(v, self.file, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    def path_to(self, name: str, base: Path, default: Any = _REQUIRED) -> Any:
        value = self.string(name, default)
        if value is None:
            return None
        try:
            p = (base / value).resolve() if not Path(value).is_absolute() else Path(value)
            why = not_regular(p)  # a FIFO or a device would block or never end the reader
        except (OSError, ValueError) as exc:  # e.g. a name too long, a NUL byte
            reason = getattr(exc, "strerror", None) or str(exc)
            self.fail(name, f"cannot access {short_repr(value[:80])}: {reason}")
        if why is not None:
            self.fail(name, f"{why}: {short_text(str(p))}")
        return p

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self._used]
        if unknown:
            k = unknown[0]
            self.fail(
                str(k),
                f"unknown key{_suggest(k, sorted(self._used))}; allowed: {sorted(self._used)}",
            )


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _suggest(value: Any, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    close = _close(value, allowed) or _one_slip(value, allowed)
    return f" (did you mean '{close}'?)" if close is not None else ""


def _close(value: Any, candidates: Iterable[str], cutoff: float = 0.6) -> str | None:
    """The candidate most like ``value`` (difflib's ratio at least ``cutoff``), or None."""
    if not isinstance(value, str) or len(value) > QUOTE_CHARS:  # no name is that long
        return None
    close = difflib.get_close_matches(
        value, [c for c in candidates if len(c) <= QUOTE_CHARS], 1, cutoff
    )
    return close[0] if close else None


def _one_slip(value: Any, candidates: Iterable[str]) -> str | None:
    """The first candidate one slip of the keyboard from ``value`` (two neighbouring letters
    swapped, one letter changed, added or dropped), for names of three letters or more, whose
    difflib ratio can stay under any useful cutoff ('esp' for 'eps': 0.67); or None."""
    if not isinstance(value, str) or len(value) < 3 or len(value) > QUOTE_CHARS:
        return None
    for c in candidates:
        if isinstance(c, str) and len(c) >= 3 and c != value and _slips(value, c) <= 1:
            return c
    return None


def _slips(a: str, b: str) -> int:
    """Edits from ``a`` to ``b``, a swap of neighbours counting as one (optimal string
    alignment), capped: 2 means two or more."""
    if abs(len(a) - len(b)) > 1:
        return 2
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        row = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = a[i - 1] != b[j - 1]
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                row[j] = min(row[j], prev2[j - 2] + 1)
        prev2, prev = prev, row
    return min(prev[-1], 2)


def short_repr(value: Any, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` when it has at most ``limit`` characters; else its first characters,
    '...' and what the value is ('a list of 3,000 items'). An integer of more than 20 digits is
    'an integer of N digits'. Only as much of the value is walked as is printed, so a list that
    aliases repeat a million times costs no more than a short one."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        return _integer_size(value)
    parts: list[str] = []
    _emit(value, parts, [limit + 1], set())
    text = "".join(parts)
    if len(text) <= limit:
        return text
    note = f"... ({_what(value)})"
    return text[: max(limit - len(note), 20)] + note


def short_text(text: str, limit: int = QUOTE_CHARS) -> str:
    """``text`` itself (a path, an expression) when it has at most ``limit`` characters; else
    its start, '...' and its length."""
    if len(text) <= limit:
        return text
    note = f"... ({len(text):,} characters)"
    return text[: max(limit - len(note), 20)] + note


def short_number(x: float) -> str:
    """A count or size for a message: '100,000,000' up to 10^15, else '1e+300'; never the
    hundreds of digits ``f'{x:,.0f}'`` would print."""
    if math.isfinite(x) and abs(x) < 1e15:
        return f"{x:,.0f}"
    return f"{x:.3g}"


def _emit(value: Any, parts: list[str], budget: list[int], open_ids: set[int]) -> None:
    """Append repr(value) in pieces to ``parts`` until ``budget[0]`` characters are spent."""
    if budget[0] <= 0:
        return
    if isinstance(value, list | tuple | dict):
        if id(value) in open_ids:  # a value that contains itself
            _put("[...]" if isinstance(value, list) else "{...}", parts, budget)
            return
        open_ids.add(id(value))
        brackets = "{}" if isinstance(value, dict) else "()" if isinstance(value, tuple) else "[]"
        opening, closing = brackets[0], brackets[1]
        _put(opening, parts, budget)
        items = list(value.items()) if isinstance(value, dict) else value
        for i, item in enumerate(items):
            if budget[0] <= 0:
                break
            if i:
                _put(", ", parts, budget)
            if isinstance(value, dict):
                _emit(item[0], parts, budget, open_ids)
                _put(": ", parts, budget)
                _emit(item[1], parts, budget, open_ids)
            else:
                _emit(item, parts, budget, open_ids)
        if isinstance(value, tuple) and len(value) == 1:
            _put(",", parts, budget)
        _put(closing, parts, budget)
        open_ids.discard(id(value))
    elif isinstance(value, str):
        _put(repr(value[: budget[0]]), parts, budget)
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        _put(_integer_size(value), parts, budget)
    else:
        _put(repr(value), parts, budget)


def _put(text: str, parts: list[str], budget: list[int]) -> None:
    parts.append(text[: max(budget[0], 0)])
    budget[0] -= len(text)


def _what(value: Any) -> str:
    """'a list of 3 items', 'a str of 10 characters', ... (for a cut quotation)."""
    if isinstance(value, str):
        return f"a str of {len(value):,} characters"
    if isinstance(value, dict):
        return f"a mapping of {len(value):,} keys"
    if isinstance(value, list | tuple):
        return f"a {type(value).__name__} of {len(value):,} items"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    return f"a {type(value).__name__}"


def _integer_size(value: int) -> str:
    """'an integer of 401 digits' (exact up to ~4,200 digits, within Python's str limit for
    ints; estimated from the bit length beyond)."""
    magnitude = abs(value)
    if magnitude.bit_length() <= 14_000:
        return f"an integer of {len(str(magnitude)):,} digits"
    return f"an integer of about {int(magnitude.bit_length() * math.log10(2)) + 1:,} digits"
