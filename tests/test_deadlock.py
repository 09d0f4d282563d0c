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
    rollout, metrics, _ = simulate_scenario(load_scenario(path), True)
    final = rollout.z_ref[-1] - rollout.z[-1]
    metrics["final_position_error_m"] = float(np.linalg.norm(final[:3]))
    return metrics


@pytest.mark.slow
def test_a_stuck_run_is_reported_and_the_joint_path_reaches_the_pose(tmp_path: Path) -> None:
    stuck = _panda_three_poses(tmp_path, {})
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
