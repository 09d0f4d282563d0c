"""Strict reading of scenario mappings: each error names the file, the key and what is allowed."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from mjcbf.exceptions import ScenarioError

_REQUIRED: Any = object()

__all__ = ["ScenarioError", "Section"]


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
        raise ScenarioError(f"{self.file}: {where}: {message}")

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        """The value as YAML gave it (marked as read); None counts as absent."""
        self._used.add(name)
        value = self.data.get(name)
        if value is None:
            if default is _REQUIRED:
                self.fail(name, "is required")
            return default
        return value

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
            self.fail(name, f"must be a number{_unit(unit)}, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            self.fail(name, f"must be finite, got an integer of {len(str(value))} digits")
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
            self.fail(name, f"must be an integer, got {value!r}")
        if min is not None and value < min:
            self.fail(name, f"must be >= {min}, got {value}")
        if max is not None and value > max:
            self.fail(name, f"must be <= {max}, got {value}")
        return int(value)

    def boolean(self, name: str, default: Any = _REQUIRED) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            self.fail(name, f"must be true or false, got {value!r}")
        return value

    def string(self, name: str, default: Any = _REQUIRED) -> Any:
        value = self.raw(name, default)
        if self.data.get(name) is None:
            return value  # absent: the default (a required key failed in raw)
        if not isinstance(value, str) or not value:
            self.fail(name, f"must be a non-empty string, got {value!r}")
        return value

    def choice(self, name: str, allowed: Sequence[str], default: Any = _REQUIRED) -> Any:
        value = self.raw(name, default)
        if value not in allowed:
            self.fail(
                name, f"must be one of {list(allowed)}, got {value!r}{_suggest(value, allowed)}"
            )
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
            self.fail(name, f"must be a list of numbers{_unit(unit)}, got {value!r}")
        if length is not None and len(value) != length:
            self.fail(name, f"must have {length} entries{_unit(unit)}, got {len(value)}")
        try:
            arr = np.array(value, dtype=float)
        except OverflowError:  # an integer beyond the float range
            self.fail(name, "must be finite, got an integer too large for a float")
        if not np.all(np.isfinite(arr)):
            self.fail(name, f"must be finite, got {value!r}")
        if min is not None and np.any(arr <= min if strict_min else arr < min):
            self.fail(name, f"entries must be {'>' if strict_min else '>='} {min:g}, got {value!r}")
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
            self.fail(name, f"must be a non-empty list of strings, got {value!r}")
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
            found = p.is_file()
        except (OSError, ValueError) as exc:  # e.g. a name too long, a NUL byte
            reason = getattr(exc, "strerror", None) or str(exc)
            self.fail(name, f"cannot access {value[:80]!r}: {reason}")
        if not found:
            self.fail(name, f"file not found: {p}")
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
    if not isinstance(value, str):
        return ""
    close = difflib.get_close_matches(value, list(allowed), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""
