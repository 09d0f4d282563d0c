"""Output helpers: every file appears under its final name only once it is complete, with the
mode a plain ``open()`` gives (0666 less the umask), and JSON is strict (no NaN or Infinity).

A file is written under a random name in its own folder (created ``O_EXCL`` by
:func:`tempfile.mkstemp`, so nothing planted at a guessable name is followed), its mode is set on
an open descriptor, and it is renamed over its final name only when that is a regular file or
nothing: a link, a device, a FIFO or a folder there is refused (:class:`OutputError`), never
replaced. Every OS error on an output is an :class:`OutputError` naming the path.
"""

from __future__ import annotations

import json
import math
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, Any

import numpy as np

from mjcbf.exceptions import OutputError
from mjcbf.storage.files import describe_kind

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_target(path: str | Path) -> None:
    """Refuse (:class:`OutputError`) an output path that exists and is not a regular file, or
    whose folder is a file. Follows no link at ``path`` itself: a link is refused."""
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    except NotADirectoryError:
        blocker = next(
            (p for p in path.parents if os.path.lexists(p) and not os.path.isdir(p)), None
        )
        raise OutputError(
            f"{path}: cannot write ({blocker or 'a folder on its path'} is not a folder)"
        ) from None
    except (OSError, ValueError) as exc:
        raise OutputError(
            f"{path}: cannot write ({_why(exc) if isinstance(exc, OSError) else exc})"
        ) from None
    if mode is None:
        parent = _existing_ancestor(path.parent)
        if parent is not None and not os.path.isdir(parent):
            raise OutputError(f"{path}: cannot write ({parent} is not a folder)")
        return
    if stat.S_ISLNK(mode):
        kind = "a symbolic link"
    elif not stat.S_ISREG(mode):
        kind = describe_kind(mode)
    else:
        return
    reason = "Is a directory" if stat.S_ISDIR(mode) else f"Is {kind}"
    raise OutputError(
        f"{path}: is {kind}; mjcbf writes only over a regular file or nothing", reason
    )


def _existing_ancestor(folder: Path) -> Path | None:
    """The nearest of ``folder`` and its parents that exists (as anything), or None."""
    for p in (folder, *folder.parents):
        if os.path.lexists(p):
            return p
    return None


def make_folder(folder: str | Path) -> Path:
    """``mkdir -p folder``; an OS error (a file in the way, a read-only disk) is an
    :class:`OutputError` naming it."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{folder}: cannot write into it (it is not a folder)") from None
    except OSError as exc:
        raise OutputError(f"{folder}: cannot make the folder ({_why(exc)})") from None
    return folder


def temp_beside(path: Path) -> Path:
    """A new empty file ``.<stem>.partial-<random><suffix>`` in the folder of ``path`` (created
    ``O_EXCL``, mode :func:`output_mode` set on its descriptor); the suffix is kept because
    matplotlib and imageio pick formats by it."""
    make_folder(path.parent)
    try:
        fd, name = tempfile.mkstemp(
            prefix=f".{path.stem}.partial-", suffix=path.suffix, dir=path.parent
        )
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_why(exc)})") from None
    try:
        os.fchmod(fd, output_mode())
    finally:
        os.close(fd)
    return Path(name)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary path beside ``path``; rename it over ``path`` only on success.

    ``path`` is checked first (:func:`check_target`); an OSError raised by the block (a full
    disk) becomes an :class:`OutputError` naming ``path``. The temporary file is removed
    whatever happens.
    """
    path = Path(path)
    check_target(path)
    tmp = temp_beside(path)
    try:
        try:
            yield tmp
        except OutputError:
            raise
        except OSError as exc:
            raise OutputError(f"{path}: cannot write ({_why(exc)})") from None
        publish(tmp, path)
    finally:
        with suppress(OSError):
            os.unlink(tmp)


def publish(tmp: str | Path, path: str | Path) -> None:
    """Give the finished temporary file ``tmp`` the output mode (on its descriptor, opened
    without following a link) and rename it over ``path``, which must be a regular file or
    nothing (:class:`OutputError` otherwise)."""
    try:
        fd = os.open(tmp, os.O_RDONLY | os.O_NONBLOCK | _NOFOLLOW)
    except OSError as exc:
        raise OutputError(
            f"{path}: its temporary file {tmp} is gone or a link ({_why(exc)})"
        ) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise OutputError(f"{path}: its temporary file {tmp} is {describe_kind(mode)}")
        os.fchmod(fd, output_mode())
    finally:
        os.close(fd)
    check_target(path)
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_why(exc)})") from None


def open_append(path: str | Path) -> IO[str]:
    """``path`` opened for appending text (a log), created with :func:`output_mode`; a link or
    anything but a regular file there is refused (:class:`OutputError`), never followed."""
    path = Path(path)
    check_target(path)
    try:
        fd = os.open(
            path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NONBLOCK | _NOFOLLOW, output_mode()
        )
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_why(exc)})") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise OutputError(f"{path}: is {describe_kind(mode)}; mjcbf writes only to a regular file")
    return os.fdopen(fd, "a")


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
