"""Golden-trajectory regression of the full 2-link arm scenario with the barrier.

The golden file is written only by ``python tests/regenerate_goldens.py``; this test only reads.
Tolerances: the default solver (ProxSuite, eps_abs 1e-9) and exact active-set solvers (DAQP,
quadprog) agree on this run to about 1.5e-8 in x, 4.3e-8 in u and 3e-9 in h, so the tolerances
below leave a margin of 20x or more for platform differences while catching any change of the
method.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ATOL = {"t": 1e-12, "x": 1e-6, "u": 1e-5, "h": 1e-6}
#: The needle's state is in metres and its barrier in squared unit-cube units: tighter.
ATOL_BY_NAME = {"needle_suture": {"t": 1e-12, "x": 1e-8, "u": 1e-6, "h": 1e-9}}
REGENERATE = "python tests/regenerate_goldens.py"


def _regen_module():
    spec = importlib.util.spec_from_file_location(
        "regenerate_goldens", HERE / "regenerate_goldens.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REGEN = _regen_module()
#: the needle's golden is a whole 2,000-step run with the distance barrier: in the slow set
GOLDEN_NAMES = [
    pytest.param(name, marks=pytest.mark.slow) if name == "needle_suture" else name
    for name in sorted(REGEN.GOLDENS)
]


def _load_golden(name: str) -> dict[str, np.ndarray]:
    path = REGEN.golden_path(name)
    if not path.is_file():
        pytest.fail(f"golden file {path} is missing; regenerate it with `{REGENERATE}`")
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _compare(name: str, actual: dict, golden: dict) -> None:
    assert int(actual["steps"]) == int(golden["steps"])
    assert int(actual["stride"]) == int(golden["stride"])
    assert float(actual["dt"]) == float(golden["dt"])
    for key, atol in ATOL_BY_NAME.get(name, ATOL).items():
        a, g = actual[key], golden[key]
        assert a.shape == g.shape, f"{name}: {key} shape {a.shape} != golden {g.shape}"
        # Unused barrier rows are +inf in both: they must agree exactly, the rest within atol.
        same_inf = np.isinf(a) & np.isinf(g) & (np.sign(a) == np.sign(g))
        assert np.array_equal(np.isinf(a), np.isinf(g)), f"{name}: {key} unused rows moved"
        diff = np.abs(np.where(same_inf, 0.0, a) - np.where(same_inf, 0.0, g))
        err = float(np.max(diff)) if a.size else 0.0
        assert err <= atol, (
            f"{name}: {key} differs from the golden by {err:.3g} (tolerance {atol:g}); if the "
            f"change is intended, regenerate with `{REGENERATE}`"
        )


@pytest.mark.parametrize("name", GOLDEN_NAMES)
def test_golden_trajectory(name: str, shipped_run) -> None:
    """The shipped scenario's filtered run (shared with the acceptance tests, conftest.py) over
    the golden's steps: the needle's golden is the first 20 s of its 34 s run, and a run is
    causal (its first 2,000 steps are those of a 20 s run, measured to 3e-11 m)."""
    path, overrides = REGEN.GOLDENS[name]
    assert path.stem == name and all(o.startswith("simulation.duration=") for o in overrides)
    golden = _load_golden(name)
    rollout, _, _ = shipped_run(name)
    assert rollout.complete and rollout.steps >= int(golden["steps"])
    _compare(name, REGEN.golden_arrays(rollout, int(golden["steps"])), golden)


@pytest.mark.parametrize("name", GOLDEN_NAMES)
def test_golden_is_solver_independent(name: str) -> None:
    """An exact active-set backend reproduces the golden within the same tolerances."""
    golden = _load_golden(name)
    actual = REGEN.compute_golden(name, ["filter.solver=qpsolvers:daqp"])
    _compare(name, actual, golden)


def test_golden_file_is_small_and_plausible() -> None:
    path = REGEN.golden_path("two_link_singularity")
    golden = _load_golden("two_link_singularity")
    assert path.stat().st_size < 100_000
    assert golden["x"].shape == (200, 2) and golden["h"].shape == (200, 1)
    assert golden["h"].min() >= -1e-6  # the stored run is safe
    np.testing.assert_allclose(np.diff(golden["t"]), 5 * 0.01, atol=1e-12)


def test_missing_golden_fails_with_instructions(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(REGEN, "GOLDEN_DIR", tmp_path)
    with pytest.raises(pytest.fail.Exception, match="regenerate_goldens.py"):
        _load_golden("two_link_singularity")
    assert not any(tmp_path.iterdir())  # and nothing was written
