"""Output helpers: every file appears under its final name only once it is complete."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` only on success.

    The temporary name keeps the suffix (matplotlib and imageio pick formats by it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _strict(value):
    """Non-finite floats become null: strict JSON (jq, JavaScript) has no Infinity or NaN.
    A barrier of +inf means no obstacle was in reach; null says 'no value' just as well."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


def write_json(path: str | Path, data: dict) -> None:
    """Strict JSON (non-finite numbers written as null), atomically."""
    text = json.dumps(_strict(data), indent=2, sort_keys=False, allow_nan=False)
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
