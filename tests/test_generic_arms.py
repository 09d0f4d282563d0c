"""Any MJCF arm: orientation task rows, the generic eigenvalue barrier on every shipped model
against finite differences, an arbitrary model through the scenario interface, the baselines and
``mjcbf compare``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from mjcbf.app.cli import main
from mjcbf.app.compare import TASK_ERROR_BOUND, compare_scenario
from mjcbf.app.runner import simulate_scenario
from mjcbf.barriers import EigenvalueBarrier
from mjcbf.control.baselines import (
    METHODS,
    AdaptiveDampedLeastSquaresController,
    BaselineSettings,
    VelocityScalingController,
    damped_solve,
    manipulability,
    manipulability_gradient,
    resolve_settings,
    sigma_min_gradient,
)
from mjcbf.exceptions import ModelError
from mjcbf.scenario import load_scenario
from mjcbf.scenario.schema import ScenarioError
from mjcbf.systems.mujoco_arm import MujocoArm
from mjcbf.systems.orientation import (
    mat_to_quat,
    orientation_error,
    quat_to_rotvec,
    rotvec_to_quat,
    rpy_to_quat,
)

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "assets"
SCENARIOS = ROOT / "scenarios"
THREE_LINK = SCENARIOS / "three_link_singularity.yaml"
UR = SCENARIOS / "ur_singularities.yaml"
UR_JOINTS = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]

# (model, site, task components): every shipped arm, and the UR with position only (d < m) and
# with its rows in a mixed order.
ARMS = {
    "two_link": ("two_link.xml", "end_effector", ["x", "y"]),
    "three_link": ("three_link.xml", "end_effector", ["x", "y"]),
    "three_link_xy_rz": ("three_link.xml", "end_effector", ["x", "y", "rz"]),
    "ur_pose": ("ur_arm.xml", "tool", ["x", "y", "z", "rx", "ry", "rz"]),
    "ur_position": ("ur_arm.xml", "tool", ["x", "y", "z"]),
    "ur_mixed": ("ur_arm.xml", "tool", ["rz", "x", "ry", "z"]),
}


def _arm(key: str) -> MujocoArm:
    model, site, comps = ARMS[key]
    return MujocoArm.from_xml(ASSETS / model, site=site, components=comps)


def _unit(n: int, k: int, h: float) -> np.ndarray:
    e = np.zeros(n)
    e[k] = h
    return e


# --- orientation helpers ---------------------------------------------------------------------
def test_rotation_conversions_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        r = axis * rng.uniform(0, np.pi - 1e-6)
        np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), r, atol=1e-12)
        q = rotvec_to_quat(r)
        np.testing.assert_allclose(quat_to_rotvec(-q), r, atol=1e-12)  # -q: same rotation
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        np.testing.assert_allclose(np.abs(mat_to_quat(mat) @ q), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_to_rotvec([1, 0, 0, 0]), 0.0)
    # rpy: R = Rz(yaw) Ry(pitch) Rx(roll)
    roll, pitch, yaw = 0.3, -0.7, 2.1
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, rpy_to_quat([roll, pitch, yaw]))

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    np.testing.assert_allclose(mat.reshape(3, 3), rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-12)


def test_orientation_error_is_the_geodesic() -> None:
    # About one axis: the wrapped angle difference, the short way round.
    e = orientation_error([0, 0, 3.0], [0, 0, -3.0])
    np.testing.assert_allclose(e, [0, 0, 6.0 - 2 * np.pi], atol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(100):
        r_ref, r = rng.uniform(-1.5, 1.5, (2, 3))
        e = orientation_error(r_ref, r)
        # exp(e) R = R_ref
        q = rotvec_to_quat(e)
        from mjcbf.systems.orientation import quat_multiply

        back = quat_multiply(q, rotvec_to_quat(r))
        np.testing.assert_allclose(np.abs(back @ rotvec_to_quat(r_ref)), 1.0, atol=1e-12)
        assert np.linalg.norm(e) <= np.pi + 1e-12


# --- the Jacobian, its derivatives and the task error, rotational rows included ---------------
@pytest.mark.parametrize("key", list(ARMS))
def test_jacobian_and_derivatives_vs_finite_differences(key: str) -> None:
    arm = _arm(key)
    n, h = arm.n_state, 1e-6
    rng = np.random.default_rng(len(key))
    for q in rng.uniform(-np.pi, np.pi, (15, n)):
        J = np.array(arm.task_jacobian(q))
        D = arm.compute_phi_derivatives(q)
        assert D.shape == (n, arm.n_task, n)
        for k in range(n):
            e = _unit(n, k, h)
            fd_D = (np.array(arm.task_jacobian(q + e)) - np.array(arm.task_jacobian(q - e))) / (
                2 * h
            )
            np.testing.assert_allclose(D[k], fd_D, rtol=0, atol=1e-8)
            if key == "ur_mixed":
                continue  # two of three rotation rows: the error convention is planar-exact only
            # Rows are rates of the task: position exactly, rotation as angular velocity (the
            # SO(3) error between the two neighbouring orientations).
            zp, zm = np.array(arm.task(q + e)), np.array(arm.task(q - e))
            fd_J = arm.task_error(zp, zm) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd_J, rtol=0, atol=1e-8)


def test_rotational_rows_are_jacr_and_the_task_is_the_rotation_vector() -> None:
    arm = _arm("ur_mixed")  # rz, x, ry, z
    q = np.array([0.3, -1.1, 1.2, -0.4, 0.8, 0.2])
    arm.set_state(q)
    d, m = arm.data, arm.model
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, arm.site_id)
    J = arm.task_jacobian(q)
    np.testing.assert_allclose(J, np.stack([jacr[2], jacp[0], jacr[1], jacp[2]]), atol=1e-15)
    rv = quat_to_rotvec(mat_to_quat(d.site_xmat[arm.site_id]))
    p = d.site_xpos[arm.site_id]
    np.testing.assert_allclose(arm.task(q), [rv[2], p[0], rv[1], p[2]], atol=1e-12)
    assert arm.position_index == [1, 3] and arm.rotation_index == [0, 2]


def test_planar_rz_error_wraps() -> None:
    arm = _arm("three_link_xy_rz")
    q = np.array([0.3, 0.4, 3.0])  # rz = 3.7 - 2 pi
    np.testing.assert_allclose(arm.task(q)[2], q.sum() - 2 * np.pi, atol=1e-12)
    err = arm.task_error(np.array([0.0, 0.0, 3.0]), np.array([0.0, 0.0, -3.0]))
    np.testing.assert_allclose(err, [0, 0, 6.0 - 2 * np.pi], atol=1e-12)


def test_bad_components_are_model_errors() -> None:
    with pytest.raises(ModelError, match="rx"):  # the allowed list names the rotation rows
        MujocoArm.from_xml(ASSETS / "ur_arm.xml", site="tool", components=["x", "q"])
    with pytest.raises(ModelError, match="repeat"):
        MujocoArm.from_xml(ASSETS / "ur_arm.xml", site="tool", components=["x", "x"])


# --- the generic barrier on every shipped model ----------------------------------------------
@pytest.mark.parametrize("key", list(ARMS))
def test_generic_barrier_vs_finite_differences(key: str) -> None:
    arm = _arm(key)
    n = arm.n_state
    barrier = EigenvalueBarrier(arm.n_task, arm.n_input, 0.01)
    rng = np.random.default_rng(7 + len(key))
    h, checked = 1e-6, 0
    for q in rng.uniform(-np.pi, np.pi, (60, n)):
        bv = barrier.evaluate(arm, q)
        lam = bv.h + 0.01
        sv = np.linalg.svd(arm.compute_phi(q), compute_uv=False)
        np.testing.assert_allclose(np.sort(lam), np.sort(sv**2), atol=1e-10)
        gaps = np.diff(np.sort(lam))
        if gaps.size and gaps.min() < 1e-3:  # near a crossing: not differentiable there
            continue
        fd = np.zeros_like(bv.grad)
        for k in range(n):
            e = _unit(n, k, h)
            fd[:, k] = (barrier.evaluate(arm, q + e).h - barrier.evaluate(arm, q - e).h) / (2 * h)
        np.testing.assert_allclose(bv.grad, fd, rtol=1e-6, atol=1e-7)
        checked += 1
    assert checked >= 30


# --- an arbitrary MJCF through the scenario interface ----------------------------------------
CHAIN_XML = """
<mujoco model="arbitrary_chain">
  <worldbody>
    <body name="b1">
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.4" size="0.04"/>
      <body name="b2" pos="0 0 0.4">
        <joint name="pitch" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03"/>
        <body name="b3" pos="0.5 0 0">
          <joint name="extend" type="slide" axis="1 0 0" range="-0.2 0.4"/>
          <geom type="box" size="0.1 0.02 0.02"/>
          <site name="gripper" pos="0.15 0 0.05"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _chain_scenario(tmp_path: Path, **edits) -> Path:
    (tmp_path / "chain.xml").write_text(CHAIN_XML)
    data = {
        "name": "arbitrary_chain",
        "system": {
            "type": "mujoco_arm",
            "model": "chain.xml",
            "site": "gripper",
            "joints": ["yaw", "pitch", "extend"],
            "task_components": ["x", "y", "z"],
            "initial_state": [0.2, -0.5, 0.1],
        },
        "simulation": {"duration": 3.0, "control_dt": 0.01},
        "controller": {
            "kp": 4.0,
            # straight up over the base: the yaw axis then passes through the site (singular)
            "waypoints": [{"target": [0.0, 0.0, 1.45], "until": 1.5}, {"target": [0.5, 0.3, 0.6]}],
        },
        "barrier": {"type": "eigenvalue", "eps": 0.01, "gamma": 2.0},
        "video": {"camera": None},
    }
    data["controller"]["waypoints"][1]["until"] = 3.0
    del data["video"]
    for key, value in edits.items():
        node = data
        *path, last = key.split(".")
        for part in path:
            node = node[part]
        node[last] = value
    path = tmp_path / "chain.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_arbitrary_mjcf_runs_through_the_scenario_interface(tmp_path: Path) -> None:
    scn = load_scenario(_chain_scenario(tmp_path))
    r, m, setup = simulate_scenario(scn, cbf=True)
    assert isinstance(setup.barriers[0], EigenvalueBarrier)
    assert setup.system.joint_names == ["yaw", "pitch", "extend"]
    assert r.complete and r.steps == 300, r.stop_reason
    assert m["qp"]["failed"] == 0 and m["qp"]["solved"] > 0  # the barrier acted
    assert r.sigma_min.min() >= math.sqrt(0.01) - 1e-6
    assert m["final_task_error"] < 1e-2
    nominal, mn, _ = simulate_scenario(scn, cbf=False)
    assert mn["min_sigma"] < 0.05  # the same reference without the barrier goes singular


def test_arbitrary_mjcf_with_orientation_rows(tmp_path: Path) -> None:
    """A 2-D task (x, rz) on the 3-joint chain: d < m, Gamma needed, quat-free rz target."""
    path = _chain_scenario(
        tmp_path,
        **{
            "system.task_components": ["x", "rz"],
            "controller.waypoints": [{"target": [0.6, 0.5], "until": 1.0}],
            "simulation.duration": 1.0,
            "filter": {"gamma_reg": 1e-3},
        },
    )
    scn = load_scenario(path)
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert r.complete and m["qp"]["failed"] == 0
    assert m["final_task_error"] < 0.05


def test_arbitrary_mjcf_errors_list_the_models_names(tmp_path: Path) -> None:
    # Found when the scenario is read, before anything is built.
    with pytest.raises(ScenarioError, match=r"system\.site: .*'tool'.*\['gripper'\]"):
        load_scenario(_chain_scenario(tmp_path, **{"system.site": "tool"}))
    with pytest.raises(ScenarioError, match=r"system\.joints: .*'roll'.*\['yaw', 'pitch'"):
        load_scenario(_chain_scenario(tmp_path, **{"system.joints": ["yaw", "roll", "extend"]}))


def test_waypoint_orientation_as_quat_or_rpy(tmp_path: Path) -> None:
    quat = rotvec_to_quat([0.1, -0.2, 0.3])
    base = {"system.task_components": ["x", "y", "z", "rx", "ry", "rz"]}
    wp = {"target": [0.4, 0.1, 0.8], "quat": [float(v) for v in -2 * quat], "until": 3.0}
    scn = load_scenario(_chain_scenario(tmp_path, **base, **{"controller.waypoints": [wp]}))
    np.testing.assert_allclose(scn.controller.waypoints[0].target, [0.4, 0.1, 0.8, 0.1, -0.2, 0.3])
    wp = {"target": [0.4, 0.1, 0.8], "rpy": [0.0, 0.0, 0.5], "until": 3.0}
    scn = load_scenario(_chain_scenario(tmp_path, **base, **{"controller.waypoints": [wp]}))
    np.testing.assert_allclose(scn.controller.waypoints[0].target[3:], [0, 0, 0.5], atol=1e-12)
    for bad, needle in (
        ({"target": [0.4, 0.1, 0.8], "quat": [1, 0, 0, 0], "rpy": [0, 0, 0]}, "not both"),
        ({"target": [0.4, 0.1, 0.8, 0.0], "quat": [1, 0, 0, 0]}, "3 entries"),
        ({"target": [0.4, 0.1, 0.8], "quat": [0, 0, 0, 0]}, "nonzero"),
    ):
        path = _chain_scenario(tmp_path, **base, **{"controller.waypoints": [{**bad, "until": 3}]})
        with pytest.raises(ScenarioError, match=needle):
            load_scenario(path)
    path = _chain_scenario(
        tmp_path, **{"controller.waypoints": [{"target": [0, 0, 1], "rpy": [0, 0, 1], "until": 3}]}
    )
    with pytest.raises(ScenarioError, match="rotational task components"):
        load_scenario(path)


# --- the shipped scenarios -------------------------------------------------------------------
@pytest.mark.parametrize("path", [THREE_LINK, UR], ids=lambda p: p.stem)
def test_new_scenarios_load_and_run_a_short_horizon(path: Path) -> None:
    dt = load_scenario(path).control_dt
    scn = load_scenario(path, [f"simulation.duration={50 * dt!r}"])
    for cbf in (True, False):
        r, m, setup = simulate_scenario(scn, cbf=cbf)
        assert r.complete and r.steps == 50, r.stop_reason
        assert np.all(np.isfinite(r.u)) and m["qp"]["failed"] == 0
        assert not setup.warnings


def test_ur_scenario_targets_are_its_singular_poses() -> None:
    """Each of the first three waypoints is the pose of a wrist / elbow / shoulder singularity."""
    scn = load_scenario(UR)
    arm = MujocoArm.from_xml(ASSETS / "ur_arm.xml", site="tool", components=scn.system.components)
    singular = [
        [0.3, -1.3, 1.5, -1.8, 0.0, 0.5],
        [0.5, -0.8, 0.0, -1.2, 1.2, 0.0],
        [-0.4, -2.2, 1.5, 1.2236929495986002, 1.0, 0.3],
    ]
    a2, a3, d5 = -0.425, -0.3922, 0.0997
    for q, wp in zip(singular, scn.controller.waypoints, strict=False):
        q = np.array(q)
        np.testing.assert_allclose(arm.task_error(wp.target, arm.task(q)), 0.0, atol=2e-6)
        assert np.linalg.svd(arm.task_jacobian(q), compute_uv=False)[-1] < 1e-9
        # det J = a2 a3 s3 s5 (a2 c2 + a3 c23 + d5 s234)
        shoulder = a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2]) + d5 * np.sin(q[1:4].sum())
        det = a2 * a3 * np.sin(q[2]) * np.sin(q[4]) * shoulder
        assert np.linalg.det(arm.task_jacobian(q)) == pytest.approx(det, abs=1e-12)


def test_three_link_cbf_keeps_sigma_above_threshold() -> None:
    scn = load_scenario(THREE_LINK)
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert r.complete and r.steps == 1000
    threshold = math.sqrt(scn.barrier.eps)
    assert r.sigma_min.min() >= threshold, r.sigma_min.min()
    assert m["qp"]["failed"] == 0 and m["qp"]["solved"] > 50
    nominal, _, _ = simulate_scenario(scn, cbf=False)
    assert nominal.sigma_min.min() < 0.1 * threshold


# --- baselines -------------------------------------------------------------------------------
def test_manipulability_and_sigma_gradients_vs_finite_differences() -> None:
    for key in ("three_link", "ur_pose", "ur_position"):
        arm = _arm(key)
        n, h = arm.n_state, 1e-6
        rng = np.random.default_rng(3)
        for q in rng.uniform(-np.pi, np.pi, (10, n)):
            w, grad = manipulability_gradient(arm, q)
            assert w == pytest.approx(np.prod(np.linalg.svd(arm.compute_phi(q))[1]), rel=1e-10)
            s, sgrad = sigma_min_gradient(arm, q)
            fd = np.zeros(n)
            sfd = np.zeros(n)
            for k in range(n):
                e = _unit(n, k, h)
                w_plus = manipulability(arm.compute_phi(q + e))
                fd[k] = (w_plus - manipulability(arm.compute_phi(q - e))) / (2 * h)
                sfd[k] = (sigma_min_gradient(arm, q + e)[0] - sigma_min_gradient(arm, q - e)[0]) / (
                    2 * h
                )
            np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(sgrad, sfd, rtol=1e-6, atol=1e-7)


def test_damped_least_squares_and_adaptive_damping() -> None:
    rng = np.random.default_rng(4)
    for d, m in ((2, 3), (3, 3), (4, 2)):
        phi, v = rng.normal(size=(d, m)), rng.normal(size=d)
        lam2 = 0.3
        # the DLS solution minimizes |phi u - v|^2 + lam2 |u|^2
        expect = np.linalg.solve(phi.T @ phi + lam2 * np.eye(m), phi.T @ v)
        np.testing.assert_allclose(damped_solve(phi, v, lam2), expect, atol=1e-12)
        np.testing.assert_allclose(damped_solve(phi, v, 0.0), np.linalg.pinv(phi) @ v, atol=1e-12)
    arm = _arm("two_link")
    ctl = AdaptiveDampedLeastSquaresController(
        arm, lambda t: (np.zeros(2), np.zeros(2)), 1.0, 0.4, 0.5
    )
    assert ctl.damping2(arm.compute_phi(np.array([0.0, 1.5]))) == 0.0  # w = sin 1.5 > w0
    assert ctl.damping2(arm.compute_phi(np.array([0.0, 0.0]))) == pytest.approx(0.16)
    w = abs(np.sin(0.3))
    assert ctl.damping2(arm.compute_phi(np.array([0.0, 0.3]))) == pytest.approx(
        0.16 * (1 - (w / 0.5) ** 2)
    )


def test_velocity_scaling_slows_only_the_approach() -> None:
    arm = _arm("two_link")
    ctl = VelocityScalingController(arm, lambda t: (np.zeros(2), np.zeros(2)), 1.0, 0.4, 0.2)
    q = np.array([0.0, 0.6])  # sigma_min ~ 0.27
    s, grad = sigma_min_gradient(arm, q)
    assert 0.2 < s < 0.4
    toward, away = -grad / np.linalg.norm(grad), grad / np.linalg.norm(grad)
    assert ctl.scale(q, toward) == pytest.approx((s - 0.2) / 0.2)
    assert ctl.scale(q, away) == 1.0
    assert ctl.scale(np.array([0.0, 1.5]), toward) == 1.0  # far from the singularity
    with pytest.raises(ValueError):
        VelocityScalingController(arm, None, 1.0, 0.2, 0.3)


def test_baseline_settings_defaults_and_validation(tmp_path: Path) -> None:
    arm = _arm("two_link")
    x0 = np.array([0.285, 1.0])
    s = resolve_settings(BaselineSettings(), 0.04, arm, x0)
    sv = np.linalg.svd(arm.compute_phi(x0), compute_uv=False)
    assert s["dls_damping"] == pytest.approx(0.2) and s["scaling_stop"] == pytest.approx(0.2)
    assert s["adaptive_w0"] == pytest.approx(2 * 0.2 * sv[0])
    assert resolve_settings(BaselineSettings(dls_damping=0.7), 0.04, arm, x0)["dls_damping"] == 0.7
    bad = _chain_scenario(tmp_path, baselines={"scaling_start": 0.1, "scaling_stop": 0.2})
    with pytest.raises(ScenarioError, match="baselines.scaling_stop"):
        load_scenario(bad)
    bad = _chain_scenario(tmp_path, baselines={"dls_dampin": 0.1})
    with pytest.raises(ScenarioError, match="did you mean 'dls_damping'"):
        load_scenario(bad)


# --- mjcbf compare ---------------------------------------------------------------------------
@pytest.mark.slow
def test_compare_command_writes_the_table_with_all_methods(tmp_path: Path, capsys) -> None:
    rc = main(
        ["compare", str(THREE_LINK), "--out", str(tmp_path), "--set", "simulation.duration=0.5"]
    )
    assert rc == 0
    out = tmp_path / "three_link_singularity-compare"
    for name in ("comparison.md", "comparison.json", "comparison.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    data = json.loads((out / "comparison.json").read_text())
    assert list(data["methods"]) == list(METHODS)
    md = (out / "comparison.md").read_text()
    for key in METHODS:
        entry = data["methods"][key]
        assert entry["label"] in md
        assert len(entry["max_abs_u"]) == 3
        for col in ("rms_task_error", "final_task_error", "min_sigma", "time_below_threshold_s"):
            assert entry[col] is not None and entry[col] >= 0
        assert entry["step_time_us_median"] > 0
        assert entry["metrics"]["steps"] == 50
    for col in ("max \\|u\\| per joint", "RMS task error", "min sigma", "time per step"):
        assert col in md
    assert data["threshold_sigma"] == pytest.approx(0.2)
    assert "three_link_singularity" in capsys.readouterr().out


def test_compare_errors(tmp_path: Path, capsys) -> None:
    rc = main(["compare", str(THREE_LINK), "--out", str(tmp_path), "--methods", "pinv,magic"])
    assert rc == 2 and "magic" in capsys.readouterr().err
    needle = SCENARIOS / "needle_suture.yaml"
    rc = main(["compare", str(needle), "--out", str(tmp_path)])
    assert rc == 2
    assert capsys.readouterr().err == (
        f"mjcbf: error: {needle}: barrier.type: 'mjcbf compare' needs an eigenvalue barrier "
        "(lambda_i >= barrier.eps), got 'singular_set' (system type 'magnetic_needle')\n"
    )
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_compare_acceptance_on_the_full_three_link_scenario() -> None:
    result = compare_scenario(load_scenario(THREE_LINK))
    s = result["summary"]
    assert s["pinv_goes_singular"] and s["cbf_above_threshold"]
    assert s["within_bound"] and s["cbf_to_best_ratio"] <= TASK_ERROR_BOUND
    m = result["methods"]
    # the spikes: the pseudo-inverse's at least 10x the filter's on every joint
    assert np.all(np.array(m["pinv"]["max_abs_u"]) > 10 * np.array(m["cbf"]["max_abs_u"]))
    assert m["cbf"]["time_below_threshold_s"] == 0.0
    assert m["pinv"]["time_below_threshold_s"] > 1.0


@pytest.mark.slow
def test_ur_cbf_acceptance_full_scenario() -> None:
    """The whole UR path: pinv goes singular three times, the barrier keeps sigma_min >= 0.1."""
    result = compare_scenario(load_scenario(UR), ["pinv", "cbf"])
    s = result["summary"]
    assert s["pinv_min_sigma"] < 1e-3
    assert s["cbf_above_threshold"], s["cbf_min_sigma"]
    assert s["within_bound"], s["cbf_to_best_ratio"]
