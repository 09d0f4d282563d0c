"""Cache entries of the needle's maps (singular map, coil field map): checksummed .npz files.

One entry is a plain ``np.savez`` file whose arrays carry a SHA-256 ``checksum`` of the others.
Writers write a temp file of their own beside the entry and rename it over the entry, so
processes filling the same entry at once all succeed and a reader never sees a partial file.
Readers refuse anything that is not such a file (a FIFO, a device, a truncated or compressed
archive, a failed checksum, a file owned by another user or writable by others: the checksum
covers only the file's own arrays, so only the file's owner can vouch for it) with
:class:`BadMapFile`, whose message says why; the callers then
rebuild the entry with one warning line, so a bad entry heals itself.
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from mjcbf.storage.cache import private_folder
from mjcbf.storage.files import describe_kind
from mjcbf.storage.io import publish

__all__ = [
    "BadMapFile",
    "atomic_temp",
    "cached",
    "check_layout",
    "checksum",
    "load_entry",
    "read_npz",
    "verify_checksum",
    "write_npz",
]

T = TypeVar("T")


class Entry(Protocol):
    """What a cached map offers: its full key and a writer."""

    key: str

    def save(self, path: str | os.PathLike[str]) -> Path: ...


E = TypeVar("E", bound=Entry)
MAX_ENTRY_BYTES = 1 << 30  # an entry's arrays, uncompressed: above any map's (sanity bound)


class BadMapFile(ValueError):
    """A file that is not a complete, consistent map (the message says why)."""


def checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 of every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}:".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def atomic_temp(path: Path, suffix: str) -> tuple[int, str]:
    """A temp file beside ``path`` (same filesystem, so os.replace is atomic)."""
    private_folder(path.parent)  # created 0700: only this user adds entries
    return tempfile.mkstemp(prefix=f".{path.stem}-", suffix=suffix, dir=path.parent)


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray]) -> Path:
    """Write ``arrays`` and their ``checksum`` atomically (temp file, then os.replace)."""
    target = Path(path)
    fd, tmp = atomic_temp(target, ".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            members: dict[str, Any] = {**arrays, "checksum": np.array(checksum(arrays))}
            np.savez(fh, **members)
        publish(tmp, target)  # the mode of every output, not mkstemp's 0600
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def untrusted_entry(st: os.stat_result) -> str | None:
    """Why a cache file of this ``stat`` is not believed, or None: an entry must be owned by
    this user and writable by nobody else (a checksum covers only the file's own arrays, so
    whoever can write the file could forge it)."""
    if st.st_uid != os.geteuid():
        return f"is owned by uid {st.st_uid}, not by this user (uid {os.geteuid()}); not trusted"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by others (mode {stat.S_IMODE(st.st_mode):04o}); not trusted"
    return None


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an .npz written by np.savez: a regular file (a FIFO would block the
    reader), stored members only (np.savez compresses none, so a compressed one is foreign
    and could be a decompression bomb), of bounded total size."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # returns at once even for a FIFO
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise BadMapFile(f"is {describe_kind(st.st_mode)}, not a regular file")
    untrusted = untrusted_entry(st)
    if untrusted is not None:
        os.close(fd)
        raise BadMapFile(untrusted)
    with os.fdopen(fd, "rb") as fh:
        with zipfile.ZipFile(fh) as zf:
            infos = zf.infolist()
        if any(i.compress_type != zipfile.ZIP_STORED for i in infos):
            raise BadMapFile("has compressed members (np.savez writes none)")
        if sum(i.file_size for i in infos) > MAX_ENTRY_BYTES:
            raise BadMapFile(f"holds more than {MAX_ENTRY_BYTES >> 20} MiB")
        fh.seek(0)
        with np.load(fh, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}


def check_layout(arrays: Mapping[str, np.ndarray], layout: Mapping[str, tuple[str, int]]) -> None:
    """Every array of ``layout`` (name -> (dtype kind, ndim)) is there with that kind and ndim;
    :class:`BadMapFile` otherwise."""
    for name, (dtype, ndim) in layout.items():
        if name not in arrays:
            raise BadMapFile(f"has no '{name}'")
        if arrays[name].dtype.kind != dtype or arrays[name].ndim != ndim:
            raise BadMapFile(
                f"'{name}' is {arrays[name].dtype} of shape {arrays[name].shape}, not the layout's"
            )


def verify_checksum(arrays: Mapping[str, np.ndarray]) -> None:
    """The stored ``checksum`` is that of the other arrays; :class:`BadMapFile` otherwise."""
    stored = str(arrays["checksum"])
    if stored != checksum({k: v for k, v in arrays.items() if k != "checksum"}):
        raise BadMapFile("fails its integrity check (SHA-256 of the arrays)")


def load_entry(path: str | os.PathLike[str], parse: Callable[[dict[str, np.ndarray]], T]) -> T:
    """``parse`` of the arrays of the entry at ``path``; :class:`BadMapFile` (a ValueError)
    says why a file is not a good entry, whatever failed."""
    try:
        return parse(read_npz(Path(path)))
    except BadMapFile:
        raise
    except (OSError, EOFError, ValueError, KeyError, TypeError, OverflowError) as exc:
        raise BadMapFile(f"unreadable ({type(exc).__name__}: {exc})") from None
    except zipfile.BadZipFile as exc:
        raise BadMapFile(f"not a complete .npz file ({exc})") from None


def _unlink_unless_regular(path: Path) -> None:
    """Remove a link, FIFO or device at a cache entry's name (never followed): writes replace
    only regular files, and this name is the cache's own."""
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            os.unlink(path)
    except OSError:
        pass  # a folder, or gone: the write that follows says what it can


def cached(
    cache_file: Path | None,
    key: str,
    load: Callable[[Path], E],
    build: Callable[[], E],
    warn: Callable[[str], None] | None = None,
) -> tuple[E, bool]:
    """(the entry, whether it came from the cache): ``load(cache_file)`` when the file holds
    the entry of ``key``, else ``build()`` written to ``cache_file``. A bad entry is rebuilt
    and one that cannot be written is not cached, each with one ``warn`` line."""
    if cache_file is not None and os.path.lexists(cache_file):
        try:
            entry = load(cache_file)
            # The file name holds only a key prefix; the stored full key rules out collisions.
            if entry.key != key:
                raise BadMapFile("holds the map of other inputs (its stored key differs)")
        except BadMapFile as exc:
            if warn is not None:
                warn(f"{cache_file}: {exc}; rebuilt")
            _unlink_unless_regular(cache_file)
        else:
            return entry, True
    entry = build()
    if cache_file is not None:
        try:
            entry.save(cache_file)
        except OSError as exc:  # e.g. a read-only or full cache: the map is still good
            if warn is not None:
                warn(f"{cache_file}: cannot write ({exc.strerror or exc}); the map is not cached")
    return entry, False
