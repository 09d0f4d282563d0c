"""Shared test setup: a private singular-map cache per test session.

MUJOCO_GL is left as the environment has it: unset, mjcbf's renderer asks for EGL itself.
"""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_map_cache(tmp_path_factory):
    """Tests never read or write the user's ~/.cache/mjcbf."""
    old = os.environ.get("MJCBF_CACHE_DIR")
    os.environ["MJCBF_CACHE_DIR"] = str(tmp_path_factory.mktemp("mjcbf-cache"))
    yield
    if old is None:
        os.environ.pop("MJCBF_CACHE_DIR", None)
    else:
        os.environ["MJCBF_CACHE_DIR"] = old
