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


@pytest.fixture(scope="session")
def shipped_run():
    """``shipped_run(name, cbf=True)``: the shipped scenario ``name`` as shipped (no override),
    simulated once per session on the default numpy backend, as ``(rollout, metrics, setup)``.

    Several modules check the same whole run (acceptance, goldens, the kernels' reference);
    they share it and only read it.
    """
    from mjcbf import accel
    from mjcbf.app.runner import simulate_scenario
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.shipped import shipped_scenario

    cache: dict[tuple[str, bool], tuple] = {}

    def run(name: str, cbf: bool = True) -> tuple:
        if (name, cbf) not in cache:
            before = accel.get_backend()
            accel.set_backend("numpy")
            try:
                scn = load_scenario(shipped_scenario(name))
                cache[name, cbf] = simulate_scenario(scn, cbf=cbf)
            finally:
                accel.set_backend(before)
        return cache[name, cbf]

    return run
