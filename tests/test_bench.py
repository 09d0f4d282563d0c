"""``mjcbf bench --quick``: every section is produced, with finite numbers (no timing limits)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjcbf.app import bench
from mjcbf.app.bench import qp_replay, report, runs
from mjcbf.app.bench.command import default_scenarios
from mjcbf.scenario.shipped import shipped_scenario

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # the whole quick bench runs once for the module

#: the default list but one of the two Menagerie arms: the Panda (7 joints, fingers, joint
#: ranges and a velocity box) takes every path the UR5e takes, and costs 40 % less
BENCHED = ["two_link_singularity", "needle_suture", "panda_singularities"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    parser = argparse.ArgumentParser()
    bench.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        ["bench", "--quick", "--json", str(out / "b.json"), "--markdown", str(out / "b.md"),
         "--scenarios", *(str(shipped_scenario(n)) for n in BENCHED)]
    )  # fmt: skip
    assert bench.run_bench(args) == 0
    return json.loads((out / "b.json").read_text()), (out / "b.md").read_text()


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def test_meta(quick) -> None:
    results, _ = quick
    meta = results["meta"]
    assert meta["date"] and meta["machine"]["cpu"] and meta["machine"]["logical_cores"] >= 1
    for name in ("mjcbf", "mujoco", "proxsuite", "numpy"):
        assert meta["versions"][name] not in ("", "unavailable")
    assert isinstance(meta["machine"]["openblas_coretype_set"], bool)
    assert results["quick"] is True


def test_default_scenarios_are_the_case_studies_and_the_menagerie_arms() -> None:
    # the Menagerie arms too: their models come with the test extras
    assert [p.stem for p in default_scenarios()] == [
        "two_link_singularity",
        "needle_suture",
        "ur5e_singularities",
        "panda_singularities",
    ]


def test_every_scenario_section(quick) -> None:
    results, _ = quick
    assert [s["name"] for s in results["scenarios"]] == BENCHED
    assert results["command"].startswith("mjcbf bench --quick --scenarios ")
    for s in results["scenarios"]:
        fr = s["filter_in_rollout"]
        assert fr["solver_calls"] > 0
        for key in ("all", "solving", "qp_solve"):
            assert _finite(fr[key]["median_us"]) and _finite(fr[key]["p99_us"])
        pieces = s["filter_breakdown"]["pieces"]
        for key in ("phi_jacobian", "barrier", "qp_assembly", "physics_step", "filter_call_replay"):
            assert _finite(pieces[key]["median_us"]) and _finite(pieces[key]["p99_us"])
            assert pieces[key]["n"] > 0
        if s["system_type"] == "magnetic_needle":
            assert _finite(pieces["closest_points"]["median_us"])
        else:
            assert pieces["closest_points"] is None
        for key in ("simulation", "run_with_video"):
            assert _finite(s[key]["real_time_factor"]) and s[key]["real_time_factor"] > 0
        assert s["run_with_video"]["video_frames"] > 0
        step = s["control_step"]
        assert _finite(step["median_us"]) and step["steps"] > 0 and step["runs"] >= 1


def test_peer_tools_on_the_6d_arms(quick) -> None:
    """mink's step on the Panda's path (the UR5e's is the same code), alone and with
    SingularityLimit."""
    results, md = quick
    by_name = {s["name"]: s for s in results["scenarios"]}
    for name in ("two_link_singularity", "needle_suture"):
        assert by_name[name]["peers"] is None  # no 6-D pose task: no peer
    for name in ("panda_singularities",):
        peers = by_name[name]["peers"]
        for key in ("mink", "mink_singularity_limit"):
            assert _finite(peers[key]["median_us"]) and _finite(peers[key]["min_sigma"])
        assert "SingularityLimit" in peers["mink_singularity_limit"]["limits"]
        assert "VelocityLimit" in peers["mink"]["limits"]
        # the torque-level step in the same lockstep: the filter kept sigma_min
        torque = peers["mjcbf_torque"]
        assert _finite(torque["median_us"]) and _finite(torque["filter_median_us"])
        assert torque["filter_median_us"] < torque["median_us"]
        assert torque["min_sigma"] >= 0.1  # the scenario's sqrt(eps)
    targets = [t for t in results["targets"] if "mink step median" in t["target"]]
    assert len(targets) == 1 and all(_finite(t["measured"]) for t in targets)
    torque_targets = [t for t in results["targets"] if "torque-level filter" in t["target"]]
    assert len(torque_targets) == 1 and _finite(torque_targets[0]["measured"])
    assert "### Control step, and peer tools on the same path" in md


def test_every_solver_answer_is_checked(quick) -> None:
    results, _ = quick
    for s in results["scenarios"]:
        sv = s["solvers"]
        assert sv["problems"] > 0
        assert sv["reference"]["max_kkt_residual"] < 1e-9
        rows = {r["key"]: r for r in sv["solvers"]}
        for key in ("mjcbf_default", "proxsuite", "qpsolvers:proxqp", "qpsolvers:daqp"):
            assert rows[key]["available"]
        assert rows["mjcbf_default"]["ratio_to_default"] == pytest.approx(1.0)
        # The default path and filter.solver: qpsolvers:<exact or tightened backend> are exact.
        for key in ("mjcbf_default", "proxsuite", "qpsolvers:proxqp", "qpsolvers:quadprog"):
            assert rows[key]["within_tol"], rows[key]
        for r in sv["solvers"]:
            if not (r["available"] and r["applicable"]):
                assert r["median_us"] is None and r["note"]
                continue
            assert _finite(r["median_us"]) and _finite(r["p99_us"])
            assert isinstance(r["within_tol"], bool)
            if r["failures"] < r["problems"]:
                assert _finite(r["max_abs_error"])  # the error is computed where it answered
            if r["within_tol"]:
                assert r["failures"] == 0 and r["max_abs_error"] <= qp_replay.EXACT_TOL
        closed = rows["closed_form"]  # one row, no bounds, no slack: the 2-link arm
        assert closed["applicable"] == (s["name"] == "two_link_singularity")


def test_render_and_targets(quick) -> None:
    results, md = quick
    rend = results["render"]["results"]
    combos = {(r["quality"], r["width"], r["height"]) for r in rend}
    assert combos == {(q, w, h) for q in ("fast", "high") for w, h in runs.RESOLUTIONS}
    for r in rend:
        for key in ("render_fps", "video_render_fps", "encode_fps", "encode_ms_per_frame"):
            assert _finite(r[key]) and r[key] > 0
    assert {t["target"].split(":")[0] for t in results["targets"]} >= {
        "two_link_singularity",
        "needle_suture",
    }
    assert all(isinstance(t["met"], bool) for t in results["targets"])
    for title in ("### Targets", "### Filter step", "### Solvers", "### Rendering"):
        assert title in md


def test_closed_form_matches_an_exact_solver() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        M = rng.normal(size=(2, 2))
        H = M @ M.T + 0.1 * np.eye(2)
        g, C, l = rng.normal(size=2), rng.normal(size=(1, 2)), rng.normal(size=1)
        x_num = qp_replay.closed_form_numpy(H, g, C, l)
        x_flt = qp_replay.closed_form_floats(H, g, C, l)
        (x_ref,), _ = qp_replay.exact_reference([(H, g, C, l, None, None)])
        np.testing.assert_allclose(x_num, x_ref, atol=1e-10)
        np.testing.assert_allclose(x_flt, x_ref, atol=1e-10)


def test_markdown_keeps_text_outside_the_markers(tmp_path: Path) -> None:
    path = tmp_path / "b.md"
    report.write_markdown(path, "first\n")
    text = path.read_text().replace(report.END, report.END + "\n\n## Analysis\n\nkept")
    path.write_text(text)
    report.write_markdown(path, "second\n")
    out = path.read_text()
    assert "second" in out and "first" not in out and "## Analysis\n\nkept" in out
