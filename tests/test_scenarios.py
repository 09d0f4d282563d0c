"""Every shipped scenario loads, builds and runs a short horizon, reproducibly."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjcbf.app.runner import simulate_scenario
from mjcbf.barriers import EigenvalueBarrier
from mjcbf.cases.arm.two_link import two_link_eigenvalues
from mjcbf.scenario import load_scenario
from mjcbf.scenario.build import build
from mjcbf.sim.metrics import spike_ratio
from mjcbf.sim.rollout import STATUS_CODES, Rollout

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
ARRAYS = [f.name for f in fields(Rollout) if f.name not in ("dt", "barrier_labels", "complete")]
ARRAYS.remove("stop_reason")
#: two runs of one scenario agree to this (absolute, in each array's units): rounding, not bits
RUN_TO_RUN_ATOL = 1e-12


def _assert_same_run(a: Rollout, b: Rollout) -> None:
    """Float arrays equal to RUN_TO_RUN_ATOL, integer ones (status codes, counts) exactly."""
    for name in ARRAYS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if name == "filter_time_us":  # wall-clock timings differ by nature
            assert x.shape == y.shape
        elif np.issubdtype(x.dtype, np.floating):
            np.testing.assert_allclose(y, x, rtol=0, atol=RUN_TO_RUN_ATOL, err_msg=name)
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)


def _short(path: Path, steps: int, extra: list[str] | None = None):
    """The scenario with simulation.duration set to ``steps`` control steps."""
    dt = load_scenario(path).control_dt
    scn = load_scenario(path, [f"simulation.duration={steps * dt!r}", *(extra or [])])
    assert scn.steps == steps
    return scn


def _check_finite(r: Rollout, steps: int) -> None:
    assert r.complete, r.stop_reason
    assert r.steps == steps
    for name in ("t", "x", "u", "u_ref", "z", "z_ref", "sigma_min"):
        value = getattr(r, name)
        assert len(value) == steps, name
        assert np.all(np.isfinite(value)), name
    # Unused barrier rows may be +inf by the Barrier contract; never NaN or -inf.
    assert r.h.shape[0] == steps
    assert not np.any(np.isnan(r.h)) and not np.any(r.h == -np.inf)
    assert np.all(r.sigma_min >= 0)


def test_scenarios_exist() -> None:
    assert ARM in SCENARIOS


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_loads(path: Path) -> None:
    raw = yaml.safe_load(path.read_text())  # the file read independently of mjcbf
    scn = load_scenario(path)
    assert scn.name == raw["name"] and scn.file == path
    assert scn.duration == float(raw["simulation"]["duration"])
    assert scn.control_dt == float(raw["simulation"]["control_dt"])
    assert scn.system_type == raw["system"]["type"] and scn.barrier.type == raw["barrier"]["type"]
    initial = raw["system"]["initial_state"]
    if isinstance(initial, dict):  # a keyframe of the model: one value per chosen joint
        assert len(scn.system.initial_state) == len(scn.system.chosen_joints)
    else:
        np.testing.assert_allclose(scn.system.initial_state, initial)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_with_filter_reproducibly(path: Path) -> None:
    steps = 30
    scn = _short(path, steps)
    r1, m1, setup = simulate_scenario(scn, cbf=True)
    assert setup.safety_filter is not None
    _check_finite(r1, steps)
    # The system itself was advanced 30 control periods (its own clock, not the rollout's).
    assert setup.system.data.time == pytest.approx(steps * scn.control_dt, abs=1e-9)
    assert np.all(np.isfinite(r1.filter_time_us))
    assert set(np.unique(r1.filter_status)) <= {
        STATUS_CODES[s] for s in ("inactive", "solved", "relaxed")
    }
    assert m1["steps"] == steps and m1["cbf"] is True and m1["qp"]["failed"] == 0
    # A second run from freshly built objects gives the same rollout (to RUN_TO_RUN_ATOL).
    r2, _, _ = simulate_scenario(scn, cbf=True)
    _assert_same_run(r1, r2)
    assert r1.barrier_labels == r2.barrier_labels


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_without_filter(path: Path) -> None:
    steps = 30
    r, m, setup = simulate_scenario(_short(path, steps), cbf=False)
    assert setup.safety_filter is None
    _check_finite(r, steps)
    assert np.all(r.filter_status == STATUS_CODES["nominal"])
    np.testing.assert_array_equal(r.u, r.u_ref)  # the nominal input is applied unchanged
    assert m["cbf"] is False and m["qp"]["solved"] == 0


def test_arm_full_runs_are_identical() -> None:
    """The whole arm scenario (warm-started QPs from the first step) twice."""
    scn = load_scenario(ARM)
    r1, _, _ = simulate_scenario(scn, cbf=True)
    r2, _, _ = simulate_scenario(load_scenario(ARM), cbf=True)
    assert r1.steps == scn.steps == 1000
    assert np.sum(r1.filter_status == STATUS_CODES["solved"]) > 100
    _assert_same_run(r1, r2)


def test_arm_builds_with_generic_eigenvalue_barrier() -> None:
    analytic = load_scenario(ARM)
    scn = load_scenario(ARM, ["barrier.type=eigenvalue"])
    setup = build(scn)
    assert len(setup.barriers) == 1 and isinstance(setup.barriers[0], EigenvalueBarrier)
    assert setup.safety_filter.n_rows == 2
    assert setup.safety_filter.labels == ["lambda_1", "lambda_2"]

    r, m, _ = simulate_scenario(scn, cbf=True)
    r0, _, _ = simulate_scenario(analytic, cbf=True)
    assert r.complete and r.steps == 1000
    assert r.h.shape == (1000, 2)
    assert m["qp"]["failed"] == 0
    eps = scn.barrier.eps
    assert r.h[:, 0].min() >= -1e-6
    # Row 0 is the paper's lambda_1 - eps at every recorded state.
    np.testing.assert_allclose(r.h[:, 0], two_link_eigenvalues(r.x[:, 1])[0] - eps, atol=1e-9)
    # While only lambda_1 can be active (first task), the two barriers steer identically.
    first = r.t < 5.0
    # The analytic run solves its one row exactly (closed form), the generic run through
    # ProxSuite (eps_abs 1e-9): they agree to the solver's accuracy.
    np.testing.assert_allclose(r.x[first], r0.x[first], rtol=0, atol=1e-7)
    np.testing.assert_allclose(r.u[first], r0.u[first], rtol=0, atol=1e-7)


def test_nocbf_build_still_has_monitor_barriers() -> None:
    setup = build(load_scenario(ARM), cbf=False)
    assert setup.safety_filter is None and len(setup.barriers) == 1


def test_run_stops_and_counts_a_failed_qp() -> None:
    """At q2 = 0 the barrier's gradient vanishes and h = -eps: the first QP has no solution."""
    scn = load_scenario(ARM, ["system.initial_state=[0.5, 0.0]"])
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert not r.complete and r.steps == 0
    assert r.stop_reason.startswith("QP failed at t = 0.0000 s")
    assert m["complete"] is False and m["qp"]["failed"] == 1
    assert spike_ratio({"max_abs_u": [1.0, 2.0]}, m) == []
    # A slack lets the run go on, every step counted as relaxed.
    relaxed = load_scenario(
        ARM,
        ["system.initial_state=[0.5, 0.0]", "filter.slack_penalty=1000", "simulation.duration=0.1"],
    )
    r, m, _ = simulate_scenario(relaxed, cbf=True)
    assert r.complete and m["qp"]["failed"] == 0 and m["qp"]["relaxed"] >= 1
    assert r.filter_status[0] == STATUS_CODES["relaxed"]
    assert r.slack[0] == pytest.approx(0.05, rel=1e-3)  # the whole violation, h = -eps
