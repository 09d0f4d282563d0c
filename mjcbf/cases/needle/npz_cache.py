"""Cache entries of the needle's maps (singular map, coil field map): checksummed .npz files.

One entry is a plain ``np.savez`` file whose arrays carry a SHA-256 ``checksum`` of the others.
Writers write a temp file of their own beside the entry and rename it over the entry, so
processes filling the same entry at once all succeed and a reader never sees a partial file.
Readers refuse anything that is not such a file (a FIFO, a device, a truncated or compressed
archive, a failed checksum) with :class:`BadMapFile`, whose message says why; the callers then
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
    path.parent.mkdir(parents=True, exist_ok=True)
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


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an .npz written by np.savez: a regular file (a FIFO would block the
    reader), stored members only (np.savez compresses none, so a compressed one is foreign
    and could be a decompression bomb), of bounded total size."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # returns at once even for a FIFO
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise BadMapFile(f"is {describe_kind(mode)}, not a regular file")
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
