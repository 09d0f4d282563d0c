"""Where mjcbf caches what is slow to build (the needle's singular maps)."""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """$MJCBF_CACHE_DIR, else $XDG_CACHE_HOME/mjcbf, else ~/.cache/mjcbf (not created)."""
    env = os.environ.get("MJCBF_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjcbf"


def private_folder(folder: Path) -> Path:
    """``mkdir -p folder`` with the folders it creates 0700 (only this user may add or replace
    entries); an existing folder keeps its mode. OS errors propagate."""
    missing = [p for p in (folder, *folder.parents) if not os.path.lexists(p)]
    for p in reversed(missing):
        try:
            os.mkdir(p, 0o700)
        except FileExistsError:
            pass
        else:
            os.chmod(p, 0o700)  # mkdir's mode is masked by the umask
    return folder
