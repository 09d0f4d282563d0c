"""Safe but stuck (issue 24): a stuck run is reported as stuck; a joint path reaches the pose
the task-space step stalls short of; the sampled-data term keeps h >= 0 between samples."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjcbf.app.runner import simulate_scenario
from mjcbf.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROOT / "scenarios" / "panda_singularities.yaml"
UR = ROOT / "scenarios" / "ur_singularities.yaml"
#: [rad] a regular pose well inside the Panda's ranges, after the shipped two waypoints
THIRD_POSE = [0.3, -0.3, 0.2, -2.0, 0.1, 1.8, 0.5]


def _panda_three_poses(tmp_path: Path, controller: dict) -> dict:
    """The shipped Panda scenario with a third, regular pose, ranges with a 0.02 rad margin
    and 2 rad/s on every joint; the metrics of its filtered run."""
    scn = yaml.safe_load(PANDA.read_text())
    scn["simulation"]["duration"] = 14.0
    scn["controller"]["waypoints"].append({"joints": THIRD_POSE, "until": 14.0})
    scn["controller"].update(controller)
    scn["barrier"]["joint_limit_margin"] = 0.02
    scn["filter"]["velocity_limit"] = 2.0
    path = tmp_path / f"panda3-{len(controller)}.yaml"
    path.write_text(yaml.safe_dump(copy.deepcopy(scn)))
    scenario = load_scenario(path)
    rollout, metrics, _ = simulate_scenario(scenario, True)
    # to the third pose itself (not to the reference, which a joint path moves)
    arm = scenario.system.arm()
    final = arm.task_error(arm.task(np.array(THIRD_POSE)), rollout.z[-1])
    metrics["final_position_error_m"] = float(np.linalg.norm(final[:3]))
    return metrics


@pytest.mark.slow
def test_a_stuck_run_is_reported_and_the_joint_path_reaches_the_pose(tmp_path: Path) -> None:
    stuck = _panda_three_poses(tmp_path, {"escape": False})
    assert stuck["final_position_error_m"] > 0.05  # the task-space step stalls short of it
    assert stuck["stuck_time_s"] > 0.5
    assert stuck["waypoints_reached"][2] is False
    assert stuck["stuck_rows"]  # which rows held it

    joint = _panda_three_poses(tmp_path, {"interpolate": "joint"})
    assert joint["final_position_error_m"] < 5e-3
    assert joint["waypoints_reached"][2] is True
    assert joint["min_sigma"] >= 0.1 - 1e-6
    assert joint["joint_range_violation_steps"] == 0


@pytest.mark.slow
def test_the_panda_case_reaches_its_third_pose_by_default(tmp_path: Path) -> None:
    """No flag: the task-space step stalls, the escape plans a detour and reaches the pose."""
    m = _panda_three_poses(tmp_path, {})
    assert m["final_position_error_m"] < 5e-3
    assert m["waypoints_reached"][2] is True
    assert m["min_sigma"] >= 0.1 - 1e-6
    assert m["joint_range_violation_steps"] == 0
    assert [e["waypoint"] for e in m["escapes"]] == [2]  # (never to the singular first pose)
    assert m["detours"] and m["detours"][0]["found"]


@pytest.mark.slow
def test_the_sampled_data_term_keeps_h_between_samples_on_the_actuated_ur_arm() -> None:
    sets = ["system.plant=actuated", "simulation.duration=4.5"]  # the dip: t = 4.03 s
    _, without, _ = simulate_scenario(load_scenario(UR, [*sets, "barrier.sample_margin=0"]), True)
    _, learned, _ = simulate_scenario(load_scenario(UR, sets), True)  # the default: auto
    assert without["min_barrier_substeps"] < 0.0  # the continuous-time rows alone dip
    assert learned["min_barrier_substeps"] >= 0.0
    assert learned["filter"]["sampled_data"]["margin_max"] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("two_link_singularity", ["system.plant=actuated"]),
        ("ur5e_singularities", ["system.plant=actuated", "simulation.duration=4.0"]),
        ("panda_singularities", ["system.plant=actuated", "simulation.duration=5.0"]),
    ],
)
def test_every_substep_holds_without_a_margin_set_by_the_user(scenario: str, sets: list) -> None:
    """(The solenoid suture, 34 s of needle, is measured in docs/robustness.md.)"""
    _, m, _ = simulate_scenario(load_scenario(ROOT / "scenarios" / f"{scenario}.yaml", sets), True)
    assert m["complete"]
    assert m["min_barrier_substeps"] >= 0.0


@pytest.mark.slow
def test_compare_targets_writes_its_table_from_seeded_targets(tmp_path: Path) -> None:
    """``mjcbf compare --targets``: one record per method and target, a table, and the same
    targets again from the same seed."""
    import json

    from mjcbf.app.cli import main

    ur5e = ROOT / "scenarios" / "ur5e_singularities.yaml"
    args = ["compare", str(ur5e), "--targets", "2", "--methods", "cbf,pinv", "--out",
            str(tmp_path), "--set", "simulation.duration=0.4"]  # fmt: skip
    assert main(args) == 0
    out = tmp_path / "ur5e_singularities-targets"
    result = json.loads((out / "targets.json").read_text())
    assert len(result["targets"]) == 2 and len(result["records"]) == 4
    assert [r["method"] for r in result["table"]] == ["cbf", "pinv"]
    assert all(r["steps_below_threshold"] == 0 for r in result["records"] if r["method"] == "cbf")
    assert (out / "targets.md").read_text().count("\n| ") == 3  # the header and two methods
    # a rerun draws the same targets (seeded)
    assert main(args) == 0
    again = json.loads((out / "targets.json").read_text())
    assert again["targets"] == result["targets"]


def test_a_stall_is_judged_per_group_of_task_rows() -> None:
    """An orientation error that converges does not hide a position held short."""
    from mjcbf.control.joint_space import StallDetector

    det = StallDetector(0.1, (5e-3, 0.02), kp=2.0)  # a window of 5 steps
    out = [det.stalled(np.array([0.2, 1.0 * 0.5**k])) for k in range(12)]
    assert not any(out[:5]) and all(out[5:])  # the position never moves
    det.reset()
    out = [det.stalled(np.array([0.2 * 0.8**k, 1.0 * 0.8**k])) for k in range(12)]
    assert not any(out)  # both shrink as the gain asks


@pytest.mark.slow
def test_the_detour_planner_finds_a_clear_path_where_the_straight_one_crosses() -> None:
    """Seeded targets whose straight joint path nears the singular set: the planner's paths
    stay inside the ranges at sigma_min >= 1.2 sqrt(eps) (sampled 800 times along the path),
    end at the goal pose, and are the same on a second call."""
    from mjcbf.app.targets import draw_targets
    from mjcbf.control.detour import PATH_CLEAR, DetourPlanner, JointPolyline

    scn = load_scenario(ROOT / "scenarios" / "ur5e_singularities.yaml")
    arm = scn.system.arm()
    lo, hi = arm.joint_limits()
    planner = DetourPlanner(arm, lo + 0.05, hi - 0.05, 0.1, speed_limit=np.full(6, np.pi))
    blocked = [t for t in draw_targets(scn, 12, 0) if not t["clear"]]
    found = 0
    for t in blocked:
        x, goal = np.array(t["start"]), np.array(t["goal"])
        plan = planner.plan(x, goal, arm.task(goal))
        if plan is None:
            continue
        found += 1
        again = planner.plan(x, goal, arm.task(goal))
        assert again is not None and all(
            np.array_equal(a, b) for a, b in zip(plan.points, again.points, strict=True)
        )
        path = JointPolyline(plan.points, 0.0, np.full(6, np.pi))
        qs = [path(s)[0] for s in np.linspace(0.0, path.duration, 800)]
        assert np.allclose(qs[0], x) and np.allclose(qs[-1], plan.points[-1])
        sig = [float(arm.phi_svd(q)[1][-1]) for q in qs]
        assert min(sig) >= min(PATH_CLEAR * 0.1, sig[0]) - 5e-3
        assert all(np.all((q >= lo + 0.05 - 1e-9) & (q <= hi - 0.05 + 1e-9)) for q in qs)
        err = arm.task_error(arm.task(goal), arm.task(plan.points[-1]))
        assert np.linalg.norm(err) < 1e-5
    assert len(blocked) >= 5 and found >= 2


@pytest.mark.slow
def test_compare_targets_reuses_the_rows_it_does_not_rerun(tmp_path: Path, capsys) -> None:
    """``--reuse``: the methods not run come from the earlier targets.json, as they are;
    another target set is refused."""
    import json

    from mjcbf.app.cli import main

    ur5e = ROOT / "scenarios" / "ur5e_singularities.yaml"
    common = ["--targets", "2", "--set", "simulation.duration=0.2"]
    first = tmp_path / "first"
    assert main(["compare", str(ur5e), *common, "--methods", "cbf,pinv", "--out", str(first)]) == 0
    earlier = first / "ur5e_singularities-targets" / "targets.json"
    old = json.loads(earlier.read_text())
    second = tmp_path / "second"
    args = ["compare", str(ur5e), *common, "--methods", "cbf_planned", "--out", str(second)]
    assert main([*args, "--reuse", str(earlier)]) == 0
    new = json.loads((second / "ur5e_singularities-targets" / "targets.json").read_text())
    assert [r["method"] for r in new["table"]] == ["cbf", "cbf_planned", "pinv"]
    assert [r for r in new["records"] if r["method"] == "pinv"] == [
        r for r in old["records"] if r["method"] == "pinv"
    ]
    assert new["reused"]["methods"] == ["cbf", "pinv"]
    other = ["compare", str(ur5e), "--targets", "2", "--seed", "1", "--methods", "pinv"]
    out = ["--out", str(tmp_path / "third"), "--reuse", str(earlier)]
    assert main([*other, *out, "--set", "simulation.duration=0.2"]) != 0
    assert "not the same target set" in capsys.readouterr().err
