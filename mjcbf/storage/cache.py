"""Where mjcbf caches what is slow to build (the needle's singular maps)."""

from __future__ import annotations

import os
from pathlib import Path


def default_cache_dir() -> Path:
    """$MJCBF_CACHE_DIR, else $XDG_CACHE_HOME/mjcbf, else ~/.cache/mjcbf."""
    env = os.environ.get("MJCBF_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjcbf"
