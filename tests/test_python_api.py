"""The Python way in: the README's loop as it stands, the examples, and the constructors'
checks of shapes and units."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import quadprog
from stubs import StubSystem

import mjcbf
from mjcbf.systems.mujoco_arm import MujocoArm

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = ROOT / "assets" / "two_link.xml"
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def _readme_loop() -> str:
    text = (ROOT / "README.md").read_text()
    marker = "<!-- the README loop: tests/test_python_api.py runs this block -->"
    block = text.split(marker, 1)[1]
    return re.search(r"```python\n(.*?)```", block, re.S).group(1)


def test_the_readme_loop_runs_as_written(monkeypatch, capsys) -> None:
    monkeypatch.chdir(ROOT)  # its model path is relative to the repository
    namespace: dict = {}
    exec(compile(_readme_loop(), "README.md", "exec"), namespace)  # noqa: S102
    assert min(namespace["sigma"]) >= np.sqrt(0.05) - 1e-9
    assert "min sigma_min" in capsys.readouterr().out
    flt, arm = namespace["flt"], namespace["arm"]
    assert np.all(np.abs(flt.lower) == 2.0) and arm.data is namespace["data"]


def test_examples_are_listed() -> None:
    assert {p.name for p in EXAMPLES} >= {"own_loop.py", "menagerie_ur5e.py"}


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(path: Path, tmp_path) -> None:
    p = subprocess.run(
        [sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr
    assert "min sigma_min" in p.stdout and "Traceback" not in p.stderr


def test_arm_reads_and_writes_the_users_data() -> None:
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    data = mujoco.MjData(model)
    data.qpos[:] = [0.2, 0.7]
    arm = MujocoArm(model, site="end_effector", data=data)
    np.testing.assert_array_equal(arm.state(), [0.2, 0.7])
    before = data.qpos.copy(), data.site_xpos.copy()
    arm.compute_phi(np.array([1.0, -1.0]))  # Jacobians elsewhere: the user's data untouched
    arm.compute_phi_derivatives(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(data.qpos, before[0])
    arm.set_state(np.array([0.5, 0.5]))
    assert data.qpos.tolist() == [0.5, 0.5]
    arm.step(np.array([1.0, 0.0]), 0.1)
    np.testing.assert_allclose(data.qpos, [0.6, 0.5])
    other = mujoco.MjModel.from_xml_path(str(ROOT / "assets" / "three_link.xml"))
    with pytest.raises(mjcbf.ModelError, match=r"data must be an MjData of this model \(nq 2"):
        MujocoArm(model, site="end_effector", data=mujoco.MjData(other))


def test_a_body_point_as_the_task_point() -> None:
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    by_site = MujocoArm(model, site="end_effector")
    by_body = MujocoArm(model, body="link2", offset=[1.0, 0.0, 0.0])
    for q in np.random.default_rng(0).uniform(-3, 3, (20, 2)):
        np.testing.assert_allclose(by_body.task(q), by_site.task(q), atol=1e-12)
        np.testing.assert_allclose(by_body.compute_phi(q), by_site.compute_phi(q), atol=1e-12)
        np.testing.assert_allclose(
            by_body.compute_phi_derivatives(q), by_site.compute_phi_derivatives(q), atol=1e-12
        )
    assert by_body.joint_names == ["shoulder", "elbow"]  # the chain to link2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"site": "end_effector", "body": "link2"}, "give exactly one task point"),
        ({}, "give exactly one task point"),
        ({"body": "nope"}, r"body 'nope' does not exist. Available bodies: \['link1', 'link2'\]"),
        ({"body": "link2", "offset": [1.0, 0.0]}, r"offset must be 3 finite numbers \[m\]"),
        ({"site": "end_effector", "offset": [0, 0, 1]}, "offset applies to a body"),
        ({"site": "end_effector", "joints": ["elbow", "elbow"]}, "joint 'elbow' is given twice"),
    ],
)
def test_arm_arguments_are_checked(kwargs, message) -> None:
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    with pytest.raises(mjcbf.ModelError, match=message):
        MujocoArm(model, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gamma_reg": [1e-3, 1e-3]}, r"gamma_reg must be \(3,\) \(a diagonal\) or \(3, 3\)"),
        ({"weight": np.eye(3)}, r"weight must be \(2,\) \(a diagonal\) or \(2, 2\)"),
        ({"velocity_limit": 0.0}, "velocity_limit must be > 0"),
        ({"velocity_limit": [1.0, 2.0]}, r"velocity_limit must be one number or \(3,\) numbers"),
        ({"input_lower": 1.0, "input_upper": 0.5}, "input_lower must not exceed input_upper"),
    ],
)
def test_filter_arguments_are_checked(kwargs, message) -> None:
    system = StubSystem(2, 3)
    system.phi = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])
    barrier = mjcbf.EigenvalueBarrier(n_task=2, n_input=3, eps=0.01)
    with pytest.raises(mjcbf.ModelError, match=message):
        mjcbf.SafetyFilter(system, [barrier], **kwargs)
    with pytest.raises(mjcbf.ModelError, match="barriers must be mjcbf.Barrier objects"):
        mjcbf.SafetyFilter(system, [object()])


def test_filter_takes_a_task_velocity() -> None:
    """filter(x, task_velocity=zdot) solves min |phi u - zdot|^2 + u^T Gamma u s.t. the rows,
    checked against quadprog on the same problem written out independently."""
    model = mujoco.MjModel.from_xml_path(str(ROOT / "assets" / "three_link.xml"))
    arm = MujocoArm(model, site="end_effector")
    barrier = mjcbf.EigenvalueBarrier(arm, eps=0.05)
    gamma = 1e-2 * np.eye(3)
    flt = mjcbf.SafetyFilter(arm, [barrier], gamma_reg=gamma, velocity_limit=1.5)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-2, 2, 3)
        zdot = rng.normal(0, 2, 2)
        res = flt.filter(q, task_velocity=zdot)
        phi = arm.compute_phi(q)
        bv = barrier.evaluate(arm, q)
        H = phi.T @ phi + gamma + 1e-12 * np.eye(3)
        A = np.vstack([bv.grad, np.eye(3), -np.eye(3)])
        b = np.concatenate([-bv.h, -1.5 * np.ones(3), -1.5 * np.ones(3)])
        u = quadprog.solve_qp(H, phi.T @ zdot, A.T, b)[0]
        np.testing.assert_allclose(res.u, u, atol=1e-6)
    with pytest.raises(mjcbf.ModelError, match=r"task_velocity must be \(2,\)"):
        flt.filter(q, task_velocity=np.zeros(3))
    with pytest.raises(mjcbf.ModelError, match="not both"):
        flt.filter(q, np.zeros(3), task_velocity=np.zeros(2))


def test_state_limit_barrier_rows_and_checks() -> None:
    b = mjcbf.StateLimitBarrier([-1.0, -np.inf], [1.0, 2.0], margin=0.1, names=["a", "b"])
    assert b.labels == ["a_lower", "a_upper", "b_upper"]
    bv = b.evaluate(None, np.array([0.5, 1.0]))
    np.testing.assert_allclose(bv.h, [1.4, 0.4, 0.9])
    np.testing.assert_array_equal(bv.grad, [[1, 0], [-1, 0], [0, -1]])
    with pytest.raises(mjcbf.ModelError, match="leaves no room inside a margin of 0.6"):
        mjcbf.StateLimitBarrier([-0.5], [0.5], margin=0.6)
