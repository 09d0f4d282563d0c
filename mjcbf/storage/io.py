"""Output helpers: every file appears under its final name only once it is complete, with the
mode a plain ``open()`` gives (0666 less the umask), and JSON is strict (no NaN or Infinity)."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` only on success.

    The temporary name keeps the suffix (matplotlib and imageio pick formats by it). Whoever
    created the temporary file (a library may make it 0600), ``path`` gets :func:`output_mode`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        publish(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def publish(tmp: str | Path, path: str | Path) -> None:
    """Give the finished temporary file ``tmp`` the output mode and rename it over ``path``."""
    os.chmod(tmp, output_mode())
    os.replace(tmp, path)


def output_mode() -> int:
    """The mode of every file mjcbf writes: 0666 less the process's umask (0644 under the usual
    022), as ``open()`` creates files; a umask of 077 makes all of them private."""
    return 0o666 & ~_umask()


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask can only read by setting)
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _strict(value: Any) -> Any:
    """Non-finite floats become null: strict JSON (jq, JavaScript) has no Infinity or NaN.
    A barrier of +inf means no obstacle was in reach; null says 'no value' just as well.
    numpy scalars and arrays become Python numbers and lists."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


def strict_json(data: Any, indent: int | None = 2) -> str:
    """``data`` as strict JSON text (RFC 8259: non-finite numbers written as null)."""
    return json.dumps(_strict(data), indent=indent, sort_keys=False, allow_nan=False)


def write_json(path: str | Path, data: dict) -> None:
    """Strict JSON (non-finite numbers written as null), atomically."""
    text = strict_json(data)
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n")


#: Signals the CLI turned into KeyboardInterrupt. One raised while Python runs a finalizer or a
#: weakref callback (matplotlib makes many) is printed as 'Exception ignored' and lost; the
#: checkpoints in the long loops raise it again.
_PENDING: list[int] = []


def interrupt(signum, frame) -> None:
    """SIGINT / SIGTERM handler (installed by the CLI): Ctrl-C and a kill save what exists."""
    _PENDING.append(signum)
    raise KeyboardInterrupt


def pending_signals() -> list[int]:
    """The signals :func:`checkpoint` raises for (a hot loop tests this list and calls
    checkpoint only when it is not empty)."""
    return _PENDING


def checkpoint() -> None:
    """Raise KeyboardInterrupt if a signal came whose exception may have been lost."""
    if _PENDING:
        _PENDING.clear()
        raise KeyboardInterrupt


def interrupt_handled() -> None:
    """Where a KeyboardInterrupt is caught and handled: nothing is pending any more."""
    _PENDING.clear()


@contextmanager
def interrupts_held() -> Iterator[list[int]]:
    """Hold Ctrl-C (SIGINT) and SIGTERM while the block runs; yields the signals that arrived.

    For the writes that must not be cut off (rollout.npz, metrics.json: milliseconds), so that an
    interrupt saves what exists instead of losing it. Outside the main thread (where signal
    handlers cannot be set) the block runs unprotected.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda signum, frame: received.append(signum))
    try:
        yield received
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
