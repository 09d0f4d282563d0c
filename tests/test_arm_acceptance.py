"""The paper's 2-link case study (Sec. IV.A) end to end, with and without the barrier."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjcbf.cases.arm.two_link import two_link_eigenvalues
from mjcbf.scenario import load_scenario
from mjcbf.sim.metrics import spike_ratio
from mjcbf.sim.rollout import STATUS_CODES

ARM = Path(__file__).resolve().parents[1] / "scenarios" / "two_link_singularity.yaml"


@pytest.fixture(scope="module")
def runs(shipped_run):
    """The shipped scenario with and without the barrier (shared, conftest.py)."""
    scn = load_scenario(ARM)
    filtered, m_filtered, _ = shipped_run("two_link_singularity", cbf=True)
    nominal, m_nominal, _ = shipped_run("two_link_singularity", cbf=False)
    return scn, filtered, m_filtered, nominal, m_nominal


def test_runs_complete(runs) -> None:
    scn, filtered, mf, nominal, mn = runs
    assert scn.duration == 10.0 and scn.control_dt == 0.01
    for r, m in ((filtered, mf), (nominal, mn)):
        assert r.complete and r.steps == 1000, r.stop_reason
        assert m["complete"] and m["steps"] == 1000


def test_barrier_keeps_lambda1_above_eps(runs) -> None:
    scn, filtered, mf, _, _ = runs
    eps = scn.barrier.eps
    assert filtered.h.shape == (1000, 1)
    assert filtered.h.min() >= -1e-6, filtered.h.min()
    assert mf["min_barrier"] >= -1e-6
    # h is lambda_1 - eps of the recorded states and lambda_1 = sigma_min^2.
    np.testing.assert_allclose(filtered.h[:, 0], two_link_eigenvalues(filtered.x[:, 1])[0] - eps)
    np.testing.assert_allclose(filtered.h[:, 0] + eps, filtered.sigma_min**2, atol=1e-12)
    assert filtered.sigma_min.min() >= np.sqrt(eps - 1e-6)
    qp = mf["qp"]
    assert qp["failed"] == 0 and qp["relaxed"] == 0
    assert qp["solved"] > 100  # the barrier really acted
    assert qp["solved"] + qp["inactive"] == 1000
    assert qp["largest_constraint_violation"] <= 1e-7
    assert np.all(filtered.filter_status != STATUS_CODES["failed"])


def test_nominal_reaches_the_singularity_and_spikes(runs) -> None:
    _, _, _, nominal, mn = runs
    assert nominal.h.min() < 0  # monitored only: lambda_1 < eps
    assert mn["min_barrier"] < 0
    assert nominal.sigma_min.min() < 0.01
    assert mn["min_sigma"] < 0.01
    assert np.abs(nominal.u).max() > 100  # [rad/s]: pinv(J) near the singularity


def test_spike_ratio_at_least_50_per_joint(runs) -> None:
    _, filtered, mf, nominal, mn = runs
    ratio = np.array(spike_ratio(mn, mf))
    assert ratio.shape == (2,)
    np.testing.assert_allclose(ratio, np.abs(nominal.u).max(0) / np.abs(filtered.u).max(0))
    assert np.all(ratio >= 50), ratio


def test_second_task_reaches_its_target(runs) -> None:
    scn, filtered, mf, nominal, mn = runs
    target = scn.controller.waypoints[-1].target
    for r, m in ((filtered, mf), (nominal, mn)):
        err = np.linalg.norm(r.z[-1] - target)
        assert err < 1e-3
        assert m["final_task_error"] < 1e-3
        np.testing.assert_array_equal(r.z_ref[-1], target)
        assert m["task_end_errors"][-1] == pytest.approx(m["final_task_error"])


def test_first_task_is_tracked_until_the_barrier_stops_it(runs) -> None:
    """Without the barrier the arm reaches the stretched point; with it, it stays eps away."""
    scn, filtered, mf, nominal, mn = runs
    assert mn["task_end_errors"][0] < 1e-3
    assert mf["task_end_errors"][0] > 0.01
    # The filtered arm stops near lambda_1 = eps, i.e. at |z| = 2 cos(q2 / 2) with
    # lambda_1(q2) = eps; its distance from the target is about 2 - |z|.
    i = int(np.searchsorted(filtered.t, 4.99))
    reach = np.linalg.norm(filtered.z[i])
    assert reach < 2.0 - 0.01
