"""Real robots as users have them: MuJoCo Menagerie's UR5e and Panda, offline (the registry
packages of the test extra ship their files), with joint ranges and velocity limits."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import mjcbf
import mjcbf.app
import mjcbf.scenario
from mjcbf.app.compare import compare_scenario
from mjcbf.app.runner import simulate_scenario
from mjcbf.scenario import load_scenario
from mjcbf.systems.menagerie import MenagerieUnavailable, bundled_roots, menagerie_path

ROOT = Path(__file__).resolve().parents[1]
UR5E = ROOT / "scenarios" / "ur5e_singularities.yaml"
PANDA = ROOT / "scenarios" / "panda_singularities.yaml"


def test_menagerie_models_resolve_offline(monkeypatch) -> None:
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    assert len(bundled_roots()) == 2
    ur5e = menagerie_path("menagerie:universal_robots_ur5e/ur5e.xml")
    panda = menagerie_path("franka_emika_panda/panda.xml")
    for path in (ur5e, panda):
        assert path.is_file() and (path.parent / "LICENSE").is_file()
    m = mujoco.MjModel.from_xml_path(str(ur5e))
    assert (m.njnt, m.nu, m.nkey) == (6, 6, 1) and m.site("attachment_site").id >= 0
    m = mujoco.MjModel.from_xml_path(str(panda))
    assert (m.njnt, m.nu, m.neq, m.ntendon, m.nsite) == (9, 8, 1, 1, 0)


def test_menagerie_root_comes_first_and_errors_say_what_to_do(tmp_path, monkeypatch) -> None:
    (tmp_path / "my_arm").mkdir()
    (tmp_path / "my_arm" / "arm.xml").write_text("<mujoco/>")
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    assert menagerie_path("menagerie:my_arm/arm.xml") == tmp_path / "my_arm" / "arm.xml"
    with pytest.raises(
        MenagerieUnavailable, match=r"my_arm/ has no scene\.xml; it has \['arm\.xml'\]"
    ):
        menagerie_path("my_arm/scene.xml")
    monkeypatch.delenv("MENAGERIE_ROOT")
    with pytest.raises(MenagerieUnavailable, match="did you mean 'franka_emika_panda'"):
        menagerie_path("franka_emika_pand/panda.xml")
    with pytest.raises(MenagerieUnavailable, match="must name <robot>/<file>.xml"):
        menagerie_path("menagerie:panda")


def _check_run(scn, r, m) -> None:
    """Every step: sigma_min >= sqrt(eps), every joint inside the model's own range (read from
    jnt_range here, not from mjcbf), |u| within the velocity limit."""
    model = mujoco.MjModel.from_xml_path(str(scn.system.model))
    jids = [model.joint(n).id for n in scn.system.chosen_joints]
    lo, hi = model.jnt_range[jids, 0], model.jnt_range[jids, 1]
    assert all(model.jnt_limited[j] for j in jids)
    assert r.complete and r.steps == scn.steps
    assert r.sigma_min.min() >= np.sqrt(scn.barrier.eps)
    assert np.all(r.x >= lo) and np.all(r.x <= hi)
    assert np.all(np.abs(r.u) <= scn.filter.velocity_limit + 1e-12)
    assert m["joint_range_violation_steps"] == 0 and m["qp"]["failed"] == 0


@pytest.mark.slow
def test_ur5e_through_its_singularities_inside_ranges_and_speeds() -> None:
    scn = load_scenario(UR5E)
    r, m, setup = simulate_scenario(scn, cbf=True)
    _check_run(scn, r, m)
    assert setup.notes and "shoulder_pan_joint" in setup.notes[0]  # the chain it chose
    assert "6 actuators are not simulated" in setup.notes[1] and not setup.warnings
    assert m["task_end_errors"][-1] < 2e-3  # the regular pose is reached
    rn, mn, _ = simulate_scenario(scn, cbf=False)
    assert mn["min_sigma"] < 1e-3 and max(mn["max_abs_u"]) > 100  # the nominal spikes


@pytest.mark.slow
def test_panda_with_its_hand_by_body_inside_ranges() -> None:
    scn = load_scenario(PANDA)
    assert scn.system.site is None and scn.system.body == "hand"
    assert scn.system.chosen_joints == [f"joint{i}" for i in range(1, 8)]  # not the fingers
    r, m, setup = simulate_scenario(scn, cbf=True)
    _check_run(scn, r, m)
    assert "equality constraints" in setup.notes[-1] and "tendons" in setup.notes[-1]
    assert m["task_end_errors"][-1] < 1e-3  # the pose given with joint7 = 3.2, reached inside
    # The nominal run leaves joint7's range by the 0.30 rad the target asks for; it is reported.
    rn, mn, _ = simulate_scenario(scn, cbf=False)
    assert mn["joint_range_violation_steps"] > 100
    assert mn["max_joint_range_violation"] == pytest.approx(3.2 - 2.8973, abs=0.01)
    assert mn["min_sigma"] < 0.1


def test_default_joints_keyframe_and_joint_waypoints() -> None:
    scn = load_scenario(PANDA, ["simulation.duration=0.01"])
    home = mujoco.MjModel.from_xml_path(str(scn.system.model)).key("home").qpos[:7]
    np.testing.assert_allclose(scn.system.initial_state, home)
    arm = scn.system.arm()
    q = np.array([0.0, 0.0, 0.0, -1.5708, 0.0, 1.5708, 3.2])
    np.testing.assert_allclose(scn.controller.waypoints[1].target, arm.task(q))
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert r.barrier_labels[:6] == [f"lambda_{i}" for i in range(1, 7)]
    assert r.barrier_labels[6:8] == ["joint1_lower", "joint1_upper"] and len(r.barrier_labels) == 20
    off = load_scenario(PANDA, ["simulation.duration=0.01", "barrier.joint_limits=false"])
    assert simulate_scenario(off, cbf=True)[0].h.shape[1] == 6


@pytest.mark.slow
def test_compare_holds_every_method_to_the_same_velocity_bounds(tmp_path) -> None:
    scn = load_scenario(UR5E, ["simulation.duration=2.0"])
    result = compare_scenario(scn)
    for method, entry in result["methods"].items():
        assert max(entry["max_abs_u"]) <= np.pi + 1e-9, method
    assert result["input_bounds"]["upper"] == pytest.approx([3.14159] * 6)
    assert "Every method's input is held in the same bounds" in result["markdown"]
    assert "the baselines' commands saturate at them" in result["markdown"]


@pytest.mark.slow
def test_every_run_reports_joint_range_violations(tmp_path) -> None:
    from mjcbf.app.runner import run_scenario

    scn = load_scenario(PANDA, ["simulation.duration=0.2"])
    out = run_scenario(scn, tmp_path, make_video=False)
    for name in ("panda_singularities", "panda_singularities-nocbf"):
        m = json.loads((tmp_path / name / "metrics.json").read_text())
        assert m["joint_range_violation_steps"] == 0 and m["max_joint_range_violation"] == 0.0
    assert out.metrics["complete"]
    assert mjcbf.scenario.get_case("mujoco_arm").sweep_metric_keys(scn) == (
        "joint_range_violation_steps",
        "max_joint_range_violation",
    )
