"""Folder locks: one writer at a time for a sweep folder (``<folder>/.lock``) or a run folder
(the folder itself, so a run adds no file to it).

The lock file is opened without following a link, without truncating and without blocking
(``O_NOFOLLOW | O_NONBLOCK``, no ``O_TRUNC``); anything but a regular file at its name is
refused, so a planted link or device is never written through; a locked folder is opened
``O_DIRECTORY | O_NOFOLLOW``. The lock is ``flock``'s: it goes with the process, a killed
holder leaves no stale lock.
"""

from __future__ import annotations

import fcntl
import os
import stat
from pathlib import Path

from mjcbf.exceptions import OutputError, ScenarioError
from mjcbf.storage.files import describe_kind
from mjcbf.storage.io import check_target, make_folder

__all__ = ["FolderLock"]

_NOFOLLOW_CLOEXEC = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_FLAGS = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | _NOFOLLOW_CLOEXEC


class FolderLock:
    """Hold ``path`` (a lock file) exclusively for a ``with`` block.

    Args:
        path: The lock file, e.g. ``runs/two_link_singularity/.lock``; its folder is made.
        busy: The one-line message of the :class:`~mjcbf.exceptions.ScenarioError` raised at
            once when another process holds the lock.
    """

    def __init__(self, path: str | Path, busy: str) -> None:
        self.path, self.busy = Path(path), busy
        self.fd: int | None = None

    @classmethod
    def on_folder(cls, folder: str | Path, busy: str) -> FolderLock:
        """A lock on ``folder`` itself (made if missing; a link there is refused)."""
        lock = cls(folder, busy)
        lock.folder = True
        return lock

    folder = False  # lock the folder ``path`` itself, not a file in it

    def __enter__(self) -> FolderLock:
        if self.folder:
            if os.path.islink(self.path):
                raise OutputError(f"{self.path}: is a symbolic link; a run folder must be a folder")
            make_folder(self.path)
            try:
                fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY | _NOFOLLOW_CLOEXEC)
            except OSError as exc:
                raise OutputError(
                    f"{self.path}: cannot lock the folder ({exc.strerror or exc})"
                ) from None
            return self._hold(fd)
        make_folder(self.path.parent)
        check_target(self.path)  # a device or FIFO is not even opened
        try:
            fd = os.open(self.path, _FLAGS, 0o666)  # less the umask, as every output
        except OSError as exc:
            raise OutputError(
                f"{self.path}: cannot open the lock file ({exc.strerror or exc})"
            ) from None
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):  # swapped since the check
            os.close(fd)
            raise OutputError(f"{self.path}: is {describe_kind(mode)}, not a lock file")
        return self._hold(fd)

    def _hold(self, fd: int) -> FolderLock:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ScenarioError(self.busy) from None
        self.fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
