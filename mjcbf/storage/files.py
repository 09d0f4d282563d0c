"""Files a user names (scenarios, sweeps, models, meshes): regular files only, read with a cap.

A FIFO blocks a reader forever, ``/dev/zero`` never ends and a directory is no file; each is
refused by what it is, before anything opens it. Symbolic links are followed: the file they
lead to is what counts.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["FileRefused", "describe_kind", "not_regular", "read_capped"]


class FileRefused(Exception):
    """A path that is not a readable regular file, or a file over a size cap; ``reason`` is
    the short text for a one-line message ('is a directory, not a regular file')."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def describe_kind(mode: int) -> str:
    """What a file of this ``st_mode`` is, as a noun phrase ('a FIFO (named pipe)')."""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "something else"


def _via_link(path: Path) -> str:
    """' (via a link to TARGET)' when ``path`` is (or passes through) a symbolic link."""
    try:
        target = path.resolve()
    except (OSError, RuntimeError):
        return ""
    return f" (via a link to {target})" if target != path.absolute() else ""


def not_regular(path: Path) -> str | None:
    """Why ``path`` cannot be read as a regular file ('file not found', 'is a directory, not a
    regular file', 'cannot access (Permission denied)'), or None when it can. Opens nothing."""
    try:
        mode = os.stat(path).st_mode  # follows links: a link to /dev/zero is a device
    except (FileNotFoundError, NotADirectoryError):
        return "file not found"
    except OSError as exc:  # e.g. a link loop, a name too long
        return f"cannot access ({exc.strerror or exc})"
    except ValueError as exc:  # a NUL byte in the name
        return f"cannot access ({exc})"
    if stat.S_ISREG(mode):
        return None
    return f"is {describe_kind(mode)}{_via_link(path)}, not a regular file"


def read_capped(path: Path, max_bytes: int, what: str = "files") -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    Raises :class:`FileRefused` for anything but a regular file (checked before opening, and
    again on the open descriptor, so a file swapped for a FIFO in between cannot block), and
    for a file larger than ``max_bytes`` (at most ``max_bytes + 1`` bytes are read to tell).
    ``what`` names the files in the size message ('YAML files').
    """
    reason = not_regular(path)
    if reason is not None:
        raise FileRefused(reason)
    try:
        # O_NONBLOCK: opening a FIFO that appeared since the check returns at once.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise FileRefused(f"cannot read ({exc.strerror or exc})") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(f"is {describe_kind(st.st_mode)}, not a regular file")
        if st.st_size > max_bytes:
            raise FileRefused(_too_large(f"{st.st_size:,} bytes", max_bytes, what))
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:
            raise FileRefused(f"cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:  # it grew since fstat
        raise FileRefused(_too_large(f"more than {max_bytes:,} bytes", max_bytes, what))
    return data


def _too_large(size: str, max_bytes: int, what: str) -> str:
    cap = f"{max_bytes:,} bytes"
    if max_bytes >= 1 << 20 and max_bytes % (1 << 20) == 0:
        cap += f" ({max_bytes >> 20} MiB)"
    return f"file too large ({size}); mjcbf reads {what} of at most {cap}"
