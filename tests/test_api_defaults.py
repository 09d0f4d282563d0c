"""Defaults a newcomer meets first: MujocoArm's task follows the model (3-D for a spatial arm,
the plane's two components for a planar one), the eigenvalue barrier's eps is required, and
scenario key errors suggest the key meant."""

from __future__ import annotations

import inspect
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

import mjcbf
from mjcbf.scenario import load_scenario
from mjcbf.scenario.schema import Section
from mjcbf.systems.planar import default_components

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"


def _chain(axes: list[tuple[str, str]]) -> mujoco.MjModel:
    """A serial chain of 0.5 m links, one joint (type, axis) per link, a site at the tip."""
    xml, close = "", ""
    for k, (kind, axis) in enumerate(axes):
        pos = "0 0 0" if k == 0 else "0.5 0.1 0.2"
        xml += (
            f'<body name="b{k}" pos="{pos}"><joint name="j{k}" type="{kind}" axis="{axis}"/>'
            f'<geom type="sphere" size="0.05" mass="1"/>'
        )
        close += "</body>"
    xml += '<site name="tip" pos="0.5 0.1 0.2"/>' + close
    return mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{xml}</worldbody></mujoco>")


def test_a_menagerie_ur5e_gets_the_3d_position_task() -> None:
    model = mujoco.MjModel.from_xml_path(
        str(mjcbf.menagerie_path("universal_robots_ur5e/ur5e.xml"))
    )
    data = mujoco.MjData(model)
    arm = mjcbf.MujocoArm(model, site="attachment_site", data=data)
    assert arm.components == ["x", "y", "z"] and not arm.components_given
    assert (arm.n_task, arm.n_input) == (3, 6)
    q = model.key_qpos[0][arm.qpos_adr]
    arm.set_state(q)
    np.testing.assert_allclose(arm.task(q), arm.point_position(data), atol=1e-12)
    assert arm.compute_phi(q).shape == (3, 6)


def test_a_menagerie_panda_gets_the_3d_position_task() -> None:
    model = mujoco.MjModel.from_xml_path(str(mjcbf.menagerie_path("franka_emika_panda/panda.xml")))
    arm = mjcbf.MujocoArm(model, body="hand", offset=[0.0, 0.0, 0.1034])
    assert arm.components == ["x", "y", "z"] and len(arm.joint_names) == 7


@pytest.mark.parametrize(
    ("model", "site", "expected"),
    [
        ("two_link.xml", "end_effector", ["x", "y"]),
        ("three_link.xml", "end_effector", ["x", "y"]),
        ("ur_arm.xml", "tool", ["x", "y", "z"]),
    ],
)
def test_the_shipped_models_defaults(model: str, site: str, expected: list[str]) -> None:
    arm = mjcbf.MujocoArm(mujoco.MjModel.from_xml_path(str(ASSETS / model)), site=site)
    assert arm.components == expected


@pytest.mark.parametrize(
    ("axes", "expected"),
    [
        ([("hinge", "0 0 1")] * 3, ["x", "y"]),
        ([("hinge", "0 1 0")] * 2, ["x", "z"]),
        ([("hinge", "1 0 0")] * 2, ["y", "z"]),
        ([("hinge", "0 0.6 0.8")] * 2, ["x", "y"]),  # a tilted plane: the largest normal axis out
        ([("hinge", "0.8 0.6 0")] * 2, ["y", "z"]),
        ([("hinge", "0 0 1"), ("slide", "1 0 0"), ("hinge", "0 0 1")], ["x", "y"]),
        ([("hinge", "0 0 1"), ("slide", "0 0 1")], ["x", "y", "z"]),  # lifts out of the plane
        ([("hinge", "0 0 1"), ("hinge", "0 1 0")], ["x", "y", "z"]),
        ([("slide", "1 0 0"), ("slide", "0 1 0"), ("slide", "0 0 1")], ["x", "y", "z"]),
        ([("slide", "1 0 0"), ("slide", "0 0 1")], ["x", "z"]),
        ([("slide", "0 0 1")], ["z"]),
    ],
)
def test_the_default_follows_the_joint_axes(axes, expected) -> None:
    arm = mjcbf.MujocoArm(_chain(axes), site="tip")
    assert arm.components == expected
    # the chosen rows are the ones the joints move the point in: full rank somewhere
    q = np.random.default_rng(1).uniform(-1.0, 1.0, arm.n_state)
    rank = np.linalg.matrix_rank(arm.compute_phi(q))
    assert rank == min(len(expected), arm.n_input)


def test_a_planar_chain_stays_planar_at_every_configuration() -> None:
    """The rule reads the axes at qpos0 only; a rotation about the common axis keeps it."""
    model = _chain([("hinge", "0 1 0")] * 3)
    spatial = mjcbf.MujocoArm(model, site="tip", components=["x", "y", "z"])
    for q in np.random.default_rng(2).uniform(-3, 3, (20, 3)):
        assert np.allclose(spatial.compute_phi(q)[1], 0.0, atol=1e-12)  # y never moves


def test_joints_off_the_chain_do_not_count() -> None:
    xml = """<mujoco><worldbody>
      <body name="a"><joint name="a1" axis="0 0 1"/><geom size="0.05" mass="1"/>
        <body name="a2" pos="0.5 0 0"><joint name="a2" axis="0 0 1"/><geom size="0.05" mass="1"/>
          <site name="tip" pos="0.5 0 0"/></body></body>
      <body name="other" pos="0 1 0"><joint name="o" axis="1 0 0"/><geom size="0.05" mass="1"/>
      </body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    assert default_components(model, [0, 1, 2], model.body("a2").id) == ["x", "y"]


def test_given_components_win() -> None:
    model = mujoco.MjModel.from_xml_path(str(ASSETS / "two_link.xml"))
    arm = mjcbf.MujocoArm(model, site="end_effector", components=["x", "y", "rz"])
    assert arm.components == ["x", "y", "rz"] and arm.components_given
    assert inspect.signature(mjcbf.MujocoArm).parameters["components"].default is None


def _scenario(tmp_path: Path, system: dict, target: list[float]) -> Path:
    data = {
        "name": "defaults",
        "system": {"type": "mujoco_arm", **system},
        "simulation": {"duration": 0.1, "control_dt": 0.01},
        "controller": {"kp": 2.0, "waypoints": [{"target": target, "until": 0.1}]},
        "barrier": {"type": "eigenvalue", "eps": 1e-4},
    }
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _notes(path: Path) -> tuple[list[str], list[str]]:
    scn = load_scenario(path)
    system = scn.case.build_system(scn)
    assert system.components == scn.system.components
    return list(scn.system.components), scn.case.setup_notes(scn, system)


def test_a_scenario_without_task_components_takes_the_models_and_says_so(tmp_path) -> None:
    planar = {
        "model": str(ASSETS / "two_link.xml"),
        "site": "end_effector",
        "initial_state": [0.3, 1.0],
    }
    comps, notes = _notes(_scenario(tmp_path, planar, [1.0, 1.0]))
    assert comps == ["x", "y"]
    assert any(n.startswith("system.task_components: ['x', 'y'] (not given") for n in notes)

    given = {**planar, "task_components": ["x", "y"]}
    comps, notes = _notes(_scenario(tmp_path, given, [1.0, 1.0]))
    assert comps == ["x", "y"] and not any("task_components" in n for n in notes)

    spatial = {
        "model": str(ASSETS / "ur_arm.xml"),
        "site": "tool",
        "initial_state": [0.0, -1.3, 1.6, -1.9, 1.3, 0.2],
    }
    comps, notes = _notes(_scenario(tmp_path, spatial, [-0.5, -0.4, 0.5]))
    assert comps == ["x", "y", "z"]
    assert any(n.startswith("system.task_components: ['x', 'y', 'z'] (not given") for n in notes)


@pytest.mark.parametrize(
    "name",
    [
        "two_link_singularity",
        "three_link_singularity",
        "ur_singularities",
        "ur5e_singularities",
        "panda_singularities",
    ],
)
def test_the_shipped_scenarios_name_their_task(name: str) -> None:
    """Each shipped arm scenario declares task_components, so the new default changes none."""
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    assert scn.system.components_given
    assert scn.system.components == (
        ["x", "y"] if "link" in name else ["x", "y", "z", "rx", "ry", "rz"]
    )


# --- the eigenvalue barrier's eps -----------------------------------------------------------
def test_eigenvalue_barrier_eps_is_required() -> None:
    arm = mjcbf.MujocoArm(
        mujoco.MjModel.from_xml_path(str(ASSETS / "two_link.xml")), site="end_effector"
    )
    with pytest.raises(TypeError, match="needs eps"):
        mjcbf.EigenvalueBarrier(arm)
    with pytest.raises(TypeError, match="needs eps"):
        mjcbf.EigenvalueBarrier(n_task=2, n_input=3)
    with pytest.raises(ValueError, match="eps must be > 0"):
        mjcbf.EigenvalueBarrier(arm, eps=0.0)
    assert mjcbf.EigenvalueBarrier(arm, eps=0.01).eps == 0.01
    assert mjcbf.EigenvalueBarrier(2, 3, 0.02).eps == 0.02  # positional, as before


# --- scenario key errors ---------------------------------------------------------------------
def test_a_misspelt_required_key_is_named() -> None:
    with pytest.raises(
        mjcbf.ScenarioError,
        match=r"barrier\.esp: unknown key \(did you mean "
        r"'eps'\?\); barrier\.eps is required",
    ):
        Section({"type": "eigenvalue", "esp": 0.05}, "f.yaml", "barrier").number("eps")


def test_a_misspelt_optional_key_is_named() -> None:
    sec = Section({"esp": 0.05}, "f.yaml", "barrier")
    sec.number("eps", None)
    sec.number("gamma", 1.0)
    with pytest.raises(
        mjcbf.ScenarioError,
        match=r"barrier\.esp: unknown key \(did you mean "
        r"'eps'\?\); allowed: \['eps', 'gamma'\]",
    ):
        sec.finish()


def test_the_top_level_allowed_keys_include_faults(tmp_path) -> None:
    planar = {
        "model": str(ASSETS / "two_link.xml"),
        "site": "end_effector",
        "initial_state": [0.3, 1.0],
    }
    path = _scenario(tmp_path, planar, [1.0, 1.0])
    data = yaml.safe_load(path.read_text())
    data["fautls"] = {"seed": 1}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(mjcbf.ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert "fautls: unknown key (did you mean 'faults'?)" in message
    allowed = eval(message.split("allowed: ", 1)[1])  # noqa: S307 - a list literal
    assert allowed == sorted(
        [
            "barrier",
            "baselines",
            "controller",
            "description",
            "faults",
            "filter",
            "name",
            "simulation",
            "system",
            "video",
        ]
    )
    del data["fautls"]
    data["faults"] = {"seed": 1}
    path.write_text(yaml.safe_dump(data))
    assert load_scenario(path).faults is not None
