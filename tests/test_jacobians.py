"""MujocoArm kinematics: task Jacobian, its derivatives (from the Jacobian's columns, checked
against MuJoCo's mj_jacDot), the per-state cache."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcbf.exceptions import ModelError
from mjcbf.systems.mujoco_arm import MujocoArm

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "two_link.xml"


@pytest.fixture
def arm() -> MujocoArm:
    return MujocoArm.from_xml(MODEL, site="end_effector", joints=["shoulder", "elbow"])


def _fk(q: np.ndarray) -> np.ndarray:
    return np.array([np.cos(q[0]) + np.cos(q[0] + q[1]), np.sin(q[0]) + np.sin(q[0] + q[1])])


def _jacobian(q: np.ndarray) -> np.ndarray:
    """The paper's J for l1 = l2 = 1."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-s1 - s12, -s12], [c1 + c12, c12]])


def _jacobian_derivatives(q: np.ndarray) -> np.ndarray:
    """dJ/dq_k (2, 2, 2), analytic."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    d_q1 = np.array([[-c1 - c12, -c12], [-s1 - s12, -s12]])
    d_q2 = np.array([[-c12, -c12], [-s12, -s12]])
    return np.stack([d_q1, d_q2])


def _states(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (n, 2))


def test_dimensions_and_flags(arm: MujocoArm) -> None:
    assert (arm.n_state, arm.n_input, arm.n_task) == (2, 2, 2)
    assert arm.driftless and arm.identity_input
    x = np.array([0.2, -0.4])
    np.testing.assert_array_equal(arm.drift(x), np.zeros(2))
    np.testing.assert_array_equal(arm.input_matrix(x), np.eye(2))
    np.testing.assert_array_equal(arm.compute_phi(x), arm.task_jacobian(x))


def test_default_joints_are_the_hinges() -> None:
    arm = MujocoArm.from_xml(MODEL, site="end_effector")
    assert arm.joint_names == ["shoulder", "elbow"]


def test_task_matches_forward_kinematics(arm: MujocoArm) -> None:
    for q in _states(200, seed=1):
        np.testing.assert_allclose(arm.task(q), _fk(q), rtol=0, atol=1e-12)


def test_task_jacobian_matches_paper(arm: MujocoArm) -> None:
    for q in _states(200, seed=2):
        J = arm.task_jacobian(q)
        assert J.shape == (2, 2)
        np.testing.assert_allclose(J, _jacobian(q), rtol=0, atol=1e-12)
        # det J = l1 l2 sin q2: singular exactly at q2 = 0, pi
        assert np.linalg.det(J) == pytest.approx(np.sin(q[1]), abs=1e-12)


def test_task_jacobian_vs_finite_differences(arm: MujocoArm) -> None:
    h = 1e-6
    for q in _states(100, seed=3):
        fd = np.zeros((2, 2))
        for k in range(2):
            e = np.zeros(2)
            e[k] = h
            fd[:, k] = (np.array(arm.task(q + e)) - np.array(arm.task(q - e))) / (2 * h)
        np.testing.assert_allclose(arm.task_jacobian(q), fd, rtol=0, atol=1e-8)


def test_phi_derivatives_vs_finite_differences(arm: MujocoArm) -> None:
    h = 1e-6
    for q in _states(100, seed=4):
        D = arm.compute_phi_derivatives(q)
        assert D.shape == (2, 2, 2)  # (n, d, m)
        np.testing.assert_allclose(D, _jacobian_derivatives(q), rtol=0, atol=1e-12)
        for k in range(2):
            e = np.zeros(2)
            e[k] = h
            fd = (np.array(arm.task_jacobian(q + e)) - np.array(arm.task_jacobian(q - e))) / (2 * h)
            np.testing.assert_allclose(D[k], fd, rtol=0, atol=1e-8)


def test_phi_derivatives_on_a_three_link_model() -> None:
    """mj_jacDot with unit velocities on a spatial chain (slide joint, offset site, z task)."""
    xml = """
    <mujoco>
      <worldbody>
        <body>
          <joint name="a" type="hinge" axis="0 0 1"/>
          <geom type="capsule" fromto="0 0 0 0.7 0 0" size="0.03"/>
          <body pos="0.7 0 0">
            <joint name="b" type="hinge" axis="0 1 0"/>
            <geom type="capsule" fromto="0 0 0 0.5 0 0.2" size="0.03"/>
            <body pos="0.5 0 0.2">
              <joint name="c" type="slide" axis="1 0 0"/>
              <geom type="sphere" size="0.05"/>
              <site name="tip" pos="0.1 0.2 0.05"/>
            </body>
          </body>
        </body>
      </worldbody>
    </mujoco>
    """
    arm = MujocoArm(mujoco.MjModel.from_xml_string(xml), site="tip", components=["x", "y", "z"])
    assert (arm.n_state, arm.n_task) == (3, 3)
    h = 1e-6
    for q in np.random.default_rng(5).uniform(-1.5, 1.5, (30, 3)):
        D = arm.compute_phi_derivatives(q)
        J = np.array(arm.task_jacobian(q))
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd_task = (np.array(arm.task(q + e)) - np.array(arm.task(q - e))) / (2 * h)
            np.testing.assert_allclose(J[:, k], fd_task, atol=1e-8)
            fd = (np.array(arm.task_jacobian(q + e)) - np.array(arm.task_jacobian(q - e))) / (2 * h)
            np.testing.assert_allclose(D[k], fd, rtol=0, atol=1e-8)


BRANCHED = """
<mujoco>
  <worldbody>
    <body name="b1">
      <joint name="s0" type="slide" axis="1 0 0"/>
      <geom size=".1"/>
      <body name="b2" pos="0 0 .5">
        <joint name="h1" axis="0 0 1"/>
        <joint name="h2" axis="0 1 0" pos="0 .1 0"/>
        <geom size=".1"/>
        <body name="b3" pos=".4 0 .2">
          <joint name="s3" type="slide" axis="0 1 1"/>
          <joint name="h4" axis="1 1 0"/>
          <geom size=".1"/>
          <site name="tip" pos=".3 .1 .2"/>
        </body>
      </body>
      <body name="side" pos="1 0 0">
        <joint name="off" axis="0 0 1"/>
        <geom size=".1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("components", [["x", "y", "z", "rx", "ry", "rz"], ["x", "y"], ["rz", "x"]])
@pytest.mark.parametrize(
    "joints",
    [None, ["h4", "s0", "off", "h1", "h2", "s3"], ["off", "h2"]],
    ids=["chain", "all-shuffled", "one-off-the-chain"],
)
@pytest.mark.parametrize("point", [{"site": "tip"}, {"body": "b3", "offset": [0.1, 0.2, 0.3]}])
def test_phi_derivatives_equal_mj_jacdot(components, joints, point) -> None:
    """Two joints in one body, slides, a joint off the chain, joints in any order, any rows."""
    model = mujoco.MjModel.from_xml_string(BRANCHED)
    arm = MujocoArm(model, joints=joints, components=components, **point)
    for q in np.random.default_rng(7).uniform(-2, 2, (10, arm.n_state)):
        np.testing.assert_allclose(
            arm.compute_phi_derivatives(q), arm.compute_phi_derivatives_jacdot(q), atol=1e-13
        )


def test_cached_results_are_not_changed_by_later_queries(arm: MujocoArm) -> None:
    q1, q2 = np.array([0.3, 1.1]), np.array([-2.0, 0.4])
    J1 = arm.task_jacobian(q1)
    z1 = arm.task(q1)
    J1_copy, z1_copy = np.array(J1), np.array(z1)
    J2 = arm.task_jacobian(q2)
    arm.task(q2)
    D1 = arm.compute_phi_derivatives(q1)
    D1_copy = np.array(D1)
    arm.compute_phi_derivatives(q2)
    arm.phi_svd(q2)
    arm.step(np.array([1.0, -1.0]), 0.1)
    np.testing.assert_array_equal(D1, D1_copy)
    np.testing.assert_array_equal(J1, J1_copy)
    np.testing.assert_array_equal(z1, z1_copy)
    np.testing.assert_allclose(J2, _jacobian(q2), atol=1e-12)
    np.testing.assert_allclose(arm.task_jacobian(q1), _jacobian(q1), atol=1e-12)
    # Returned arrays are read-only: callers cannot corrupt the cache.
    with pytest.raises(ValueError):
        J1[0, 0] = 5.0
    with pytest.raises(ValueError):
        z1[0] = 5.0
    with pytest.raises(ValueError):
        D1[0, 0, 0] = 5.0
    with pytest.raises(ValueError):
        arm.phi_svd(q1)[1][0] = 5.0


def test_cache_is_never_stale_for_a_mutated_argument(arm: MujocoArm) -> None:
    q = np.array([0.3, 1.1])
    J_before = np.array(arm.task_jacobian(q))
    q[1] += 0.5  # the same array object, new values
    np.testing.assert_allclose(arm.task_jacobian(q), _jacobian(q), atol=1e-12)
    np.testing.assert_allclose(arm.task(q), _fk(q), atol=1e-12)
    assert not np.allclose(arm.task_jacobian(q), J_before)
    # Lists and other dtypes are keyed by value too.
    np.testing.assert_allclose(arm.task_jacobian([0.3, 1.1]), J_before, atol=1e-12)
    q32 = np.array([0.25, -0.5], dtype=np.float32)
    np.testing.assert_allclose(arm.task_jacobian(q32), _jacobian(q32.astype(float)), atol=1e-12)


def test_state_step_is_exact_zero_order_hold(arm: MujocoArm) -> None:
    x0 = np.array([0.285, 1.0])
    arm.set_state(x0)
    np.testing.assert_array_equal(arm.state(), x0)
    u = np.array([0.7, -1.3])
    arm.step(u, 0.01)
    np.testing.assert_allclose(arm.state(), x0 + 0.01 * u, rtol=0, atol=1e-15)
    # The simulated data's kinematics follow the state.
    np.testing.assert_allclose(arm.data.site_xpos[arm.site_id][:2], _fk(arm.state()), atol=1e-12)
    s = arm.state()
    s[0] = 99.0  # state() is a copy
    assert arm.state()[0] != 99.0


def test_model_errors_name_what_exists() -> None:
    with pytest.raises(ModelError, match="end_effector"):
        MujocoArm.from_xml(MODEL, site="tool")
    with pytest.raises(ModelError, match="shoulder"):
        MujocoArm.from_xml(MODEL, site="end_effector", joints=["shoulder", "wrist"])
    with pytest.raises(ModelError, match="allowed"):
        MujocoArm.from_xml(MODEL, site="end_effector", components=["x", "w"])
