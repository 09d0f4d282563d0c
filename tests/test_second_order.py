"""Torque-level barriers: the second-order model against MuJoCo and finite differences, and the
torque filter holding sigma_min at every physics step of a 4-joint arm."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import mjcbf
from mjcbf.barriers.second_order import (
    JointRangeBarrier,
    JointSpeedBarrier,
    SecondOrderEigenvalueBarrier,
    eigenvalue_derivatives,
)
from mjcbf.exceptions import ModelError
from mjcbf.filter.torque_filter import TorqueSafetyFilter
from mjcbf.systems.arm_dynamics import ArmDynamics
from mjcbf.systems.mujoco_arm import MujocoArm
from mjcbf.systems.orientation import split_components

# a spatial 4-joint arm with gravity, damping, motors of different gears, and an unrelated
# slide (a second tree) so that the arm's dofs are not all the model's; no contacts (the
# filter leaves constraint forces out of its model)
XML = """<mujoco><option timestep="0.002" gravity="0 0 -9.81"/>
<compiler angle="radian"/><default><geom contype="0" conaffinity="0"/></default>
<worldbody><body name="l1"><joint name="j1" axis="0 0 1" damping="0.3"/>
<geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.03"/>
<body name="l2" pos="0 0 0.3"><joint name="j2" axis="0 1 0" range="-2 2" damping="0.2"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
<body name="l3" pos="0.3 0 0"><joint name="j3" axis="0 1 0" range="-2.5 2.5" damping="0.1"/>
<geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025"/>
<body name="l4" pos="0.25 0 0"><joint name="j4" axis="1 0 0" armature="0.01"/>
<geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.02"/><site name="tip" pos="0.1 0.02 0"/>
</body></body></body></body>
<body name="box" pos="2 0 0"><joint name="slider" type="slide" axis="1 0 0"/>
<geom type="box" size=".05 .05 .05"/></body>
</worldbody>
<actuator><motor joint="j1" gear="2" ctrlrange="-4 4"/><motor joint="j2" gear="3" ctrlrange="-5 5"/>
<motor joint="j3" gear="1" ctrlrange="-6 6"/><motor joint="j4" ctrlrange="-1 1"/></actuator>
</mujoco>"""

COMPONENTS = [["x", "y", "z"], ["x", "y", "z", "rx", "ry", "rz"], ["x", "z"]]


@pytest.fixture
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(XML)


def _state(model, seed=0):
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(model)
    d.qpos[:4] = rng.uniform(-1.2, 1.2, 4)
    d.qvel[:] = rng.uniform(-2, 2, model.nv)
    mujoco.mj_forward(model, d)
    return d


def _dynamics_at(arm, data, q, qd):
    d = mujoco.MjData(arm.model)
    d.qpos[:], d.qvel[:] = data.qpos, data.qvel
    d.qpos[arm.qpos_adr], d.qvel[arm.dof_adr] = q, qd
    dyn = ArmDynamics(arm)
    dyn.update(d)
    return dyn


@pytest.mark.parametrize("components", COMPONENTS)
def test_jacobian_derivatives_against_mujoco_and_finite_differences(model, components) -> None:
    d = _state(model)
    arm = MujocoArm(model, site="tip", components=components, data=d)
    dyn = ArmDynamics(arm)
    dyn.update()
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacDot(model, d, jp, jr, d.site_xpos[0], model.site_bodyid[0])
    _, _, axes = split_components(components)
    np.testing.assert_allclose(dyn.Jdot, np.vstack([jp, jr])[axes][:, :4], atol=1e-12)
    # Jddot_0: the rate of Jdot along q + t qdot with qdot held (central differences)
    q, qd, step = dyn.q.copy(), dyn.qdot.copy(), 1e-5
    plus = _dynamics_at(arm, d, q + step * qd, qd).Jdot
    minus = _dynamics_at(arm, d, q - step * qd, qd).Jdot
    fd = (plus - minus) / (2 * step)
    assert np.abs(fd).max() > 0.1  # not a trivially zero term
    np.testing.assert_allclose(dyn.Jddot0, fd, atol=1e-7)
    # dJ/dq as the arm computes it
    np.testing.assert_allclose(dyn.dJ, arm.compute_phi_derivatives(q), atol=1e-12)


def test_joint_acceleration_is_mujocos_for_any_control(model) -> None:
    d = _state(model, seed=1)
    dyn = ArmDynamics(MujocoArm(model, site="tip", data=d))
    dyn.update()
    for u in (np.zeros(4), np.array([1.0, -2.0, 3.0, 0.5]), np.array([-4.0, 5.0, -6.0, 1.0])):
        ref = mujoco.MjData(model)
        ref.qpos[:], ref.qvel[:], ref.ctrl[:] = d.qpos, d.qvel, u
        mujoco.mj_forward(model, ref)
        # qacc_smooth: every force but the constraints' (none acts here)
        np.testing.assert_allclose(dyn.joint_acceleration(u), ref.qacc_smooth[:4], rtol=1e-10)
    np.testing.assert_allclose(dyn.input_lower, [-4, -5, -6, -1])
    np.testing.assert_allclose(dyn.input_upper, [4, 5, 6, 1])
    np.testing.assert_allclose(dyn.B[:4], np.diag([2.0, 3.0, 1.0, 1.0]))
    M = dyn.mass_matrix()
    full = np.zeros((model.nv, model.nv))
    ref = mujoco.MjData(model)
    ref.qpos[:] = d.qpos
    mujoco.mj_forward(model, ref)
    mujoco.mj_fullM(model, ref, full)
    np.testing.assert_allclose(M, full[:4, :4], rtol=1e-12)


@pytest.mark.parametrize("components", COMPONENTS)
def test_eigenvalue_rates_against_finite_differences_in_time(model, components) -> None:
    d = _state(model, seed=2)
    arm = MujocoArm(model, site="tip", components=components, data=d)
    dyn = ArmDynamics(arm)
    dyn.update()
    lam, lamdot, lamddot0, grad = eigenvalue_derivatives(dyn.J, dyn.Jdot, dyn.Jddot0, dyn.dJ)
    assert np.all(np.diff(lam) >= 0)
    q, qd = dyn.q.copy(), dyn.qdot.copy()
    qdd = np.random.default_rng(3).uniform(-3, 3, 4)

    def eig(t):
        J = _dynamics_at(arm, d, q + qd * t + 0.5 * qdd * t * t, qd + qdd * t).J
        return np.sort(np.linalg.svd(J, compute_uv=False) ** 2)

    t = 1e-4
    np.testing.assert_allclose(lam, eig(0.0), rtol=1e-12)
    np.testing.assert_allclose(lamdot, (eig(t) - eig(-t)) / (2 * t), atol=1e-7)
    np.testing.assert_allclose(lamdot, grad @ qd, atol=1e-12)
    second = (eig(t) - 2 * eig(0.0) + eig(-t)) / t**2
    np.testing.assert_allclose(lamddot0 + grad @ qdd, second, atol=2e-4 * np.abs(second).max())


def test_joint_range_and_speed_rows() -> None:
    class Stub:
        n_joint = 2
        q = np.array([0.5, -0.9])
        qdot = np.array([1.0, -2.0])

    ranges = JointRangeBarrier([-1.0, -1.0], [1.0, np.inf], margin=0.1, alpha1=2.0, alpha2=3.0)
    rows = ranges.evaluate(Stub())  # type: ignore[arg-type]
    # rows: q1 lower, q1 upper, q2 lower (q2 has no upper bound)
    np.testing.assert_allclose(rows.h, [1.4, 0.4, 0.0])
    np.testing.assert_allclose(rows.psi, [1.0 + 2 * 1.4, -1.0 + 2 * 0.4, -2.0])
    np.testing.assert_allclose(rows.b, -5 * np.array([1.0, -1.0, -2.0]) - 6 * rows.h)
    np.testing.assert_allclose(rows.a, [[1, 0], [-1, 0], [0, 1]])
    speed = JointSpeedBarrier(3.0, 2, alpha=10.0).evaluate(Stub())  # type: ignore[arg-type]
    np.testing.assert_allclose(speed.h, [2.0, 5.0, 4.0, 1.0])
    np.testing.assert_allclose(speed.b, -10 * speed.h)
    with pytest.raises(ModelError, match="alpha1"):
        JointRangeBarrier([0.0], [1.0], alpha1=0.0)
    with pytest.raises(ModelError, match="no room"):
        JointRangeBarrier([0.0], [0.1], margin=0.05)


def _stretch(model, flt, steps, control_every):
    """Drive the arm to full stretch (j2, j3 to 0) with a PD torque from a bent start; the
    least sigma_min over every physics step, and whether every control stayed in its box."""
    d = flt.dynamics.arm.data if flt is not None else mujoco.MjData(model)
    arm = MujocoArm(model, site="tip", data=d)
    d.qpos[:4] = [0.3, 0.9, -1.4, 0.2]
    mujoco.mj_forward(model, d)
    worst, inside, acted = np.inf, True, 0
    for k in range(steps):
        if k % control_every == 0:
            q, qd = d.qpos[:4], d.qvel[:4]
            u = np.array([2.0, 60.0, 60.0, 2.0]) * (np.array([1.0, 0.0, 0.0, 0.0]) - q)
            u -= np.array([0.5, 3.0, 3.0, 0.2]) * qd
            if flt is not None:
                res = flt.filter(u)
                u = res.u
                acted += res.acted
                lo, hi = flt.input_lower, flt.input_upper
                inside &= bool(np.all((u >= lo) & (u <= hi)))
            d.ctrl[:] = u
        mujoco.mj_step(model, d)
        s = np.linalg.svd(arm.task_jacobian(d.qpos[:4].copy()), compute_uv=False)[-1]
        worst = min(worst, s)
    return worst, inside, acted


def test_torque_filter_holds_sigma_min_at_every_physics_step(model) -> None:
    eps = 0.01  # sigma_min >= 0.1 m/rad
    nominal, _, _ = _stretch(model, None, 1500, 5)
    assert nominal < 0.02  # the nominal reaches the stretched singularity
    d = mujoco.MjData(model)
    arm = MujocoArm(model, site="tip", data=d)
    dyn = ArmDynamics(arm)
    # sampled at 100 Hz (5 physics steps a sample): the rows at 1.1^2 eps
    barriers = [
        SecondOrderEigenvalueBarrier(eps * 1.1**2, alpha1=5.0, alpha2=5.0),
        JointRangeBarrier.for_arm(dyn, margin=0.05),
        JointSpeedBarrier(4.0, 4),
    ]
    flt = TorqueSafetyFilter(dyn, barriers)
    worst, inside, acted = _stretch(model, flt, 1500, 5)
    print(f"least sigma_min over 1500 physics steps: nominal {nominal:.4f}, filtered {worst:.4f}")
    assert inside and acted > 10
    assert worst >= np.sqrt(eps), worst
    assert worst < 1.3 * np.sqrt(eps)  # held near the threshold, not far from it


def test_filter_meets_its_rows_and_passes_a_safe_nominal(model) -> None:
    d = _state(model, seed=4)
    d.qvel[:] = 0.0
    mujoco.mj_forward(model, d)
    dyn = ArmDynamics(MujocoArm(model, site="tip", data=d))
    flt = TorqueSafetyFilter(dyn, [SecondOrderEigenvalueBarrier(1e-4)])
    dyn.update()
    hold = dyn.gravity_and_bias() / np.diag(dyn.B[:4])  # at rest, gravity compensated
    free = flt.filter(hold)
    assert free.status == "inactive" and not free.acted
    np.testing.assert_array_equal(free.u, hold)
    # a nominal the single row forbids: the answer meets it, and no cheaper one does
    C, l = (a.copy() for a in flt.rows())
    v = hold - 0.5 * C[0]
    assert C[0] @ v < l[0]
    res = flt.filter(v)
    assert res.status == "solved" and res.acted
    assert np.all(C @ res.u - l >= -1e-9)
    assert np.all((res.u >= flt.input_lower) & (res.u <= flt.input_upper))
    # the same QP by an independent solver (quadprog: min 1/2 u^T u - v^T u, C u >= l, box)
    quadprog = pytest.importorskip("quadprog")
    G = np.vstack([C, np.eye(4), -np.eye(4)])
    b = np.concatenate([l, flt.input_lower, -flt.input_upper])
    ref = quadprog.solve_qp(np.eye(4), v, G.T, b)[0]
    np.testing.assert_allclose(res.u, ref, atol=1e-8)


def test_arm_dynamics_refuses_servos() -> None:
    servo = '<position joint="j1" kp="10"/>'
    xml = XML.replace('<motor joint="j1" gear="2" ctrlrange="-4 4"/>', servo)
    model = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(ModelError, match="is not a motor"):
        ArmDynamics(MujocoArm(model, site="tip"))


def test_names_are_exported() -> None:
    assert mjcbf.TorqueSafetyFilter is TorqueSafetyFilter
    assert mjcbf.ArmDynamics is ArmDynamics
    assert mjcbf.SecondOrderEigenvalueBarrier is SecondOrderEigenvalueBarrier


def test_torque_box_from_ctrlrange_forcerange_and_actuatorfrcrange() -> None:
    xml = XML.replace(
        '<motor joint="j2" gear="3" ctrlrange="-5 5"/>',
        '<motor joint="j2" gear="3" ctrlrange="-5 5" forcerange="-2 4"/>',
    ).replace(
        'range="-2.5 2.5" damping="0.1"', 'range="-2.5 2.5" damping="0.1" actuatorfrcrange="-3 1.5"'
    )
    dyn = ArmDynamics(MujocoArm(mujoco.MjModel.from_xml_string(xml), site="tip"))
    # j2: ctrl in [-5, 5] and force = ctrl in [-2, 4]; j3 (gear 1): joint force in [-3, 1.5]
    np.testing.assert_allclose(dyn.input_lower, [-4, -2, -3, -1])
    np.testing.assert_allclose(dyn.input_upper, [4, 4, 1.5, 1])


def test_rows_the_box_cannot_meet_are_relaxed_and_reported() -> None:
    model = mujoco.MjModel.from_xml_string(XML.replace('gravity="0 0 -9.81"', 'gravity="0 0 0"'))
    d = mujoco.MjData(model)
    d.qpos[:4] = [0.3, 0.6, -0.5, 0.2]  # near the stretched elbow (j3 = 0)
    d.qvel[:4] = [0.0, 0.0, 10.0, 0.0]  # and stretching fast, 10 times the speed limit
    mujoco.mj_forward(model, d)
    dyn = ArmDynamics(MujocoArm(model, site="tip", data=d))
    small = np.full(4, 0.05)  # a torque box far too small to brake in time
    barriers = [SecondOrderEigenvalueBarrier(0.01), JointSpeedBarrier(1.0, 4)]
    flt = TorqueSafetyFilter(dyn, barriers, input_lower=-small, input_upper=small)
    res = flt.filter(np.zeros(4))
    assert res.status == "relaxed" and res.slack > 0 and res.max_violation > 0
    assert np.all(np.abs(res.u) <= small)  # the box holds all the same
