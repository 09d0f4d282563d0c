"""mjcbf.integrations.mink: the singularity barrier as a mink Limit, in mink's own loop."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

mink = pytest.importorskip("mink")
pytest.importorskip("daqp")

from mjcbf import EigenvalueBarrier, ModelError, menagerie_path  # noqa: E402
from mjcbf.integrations.mink import SingularityLimit  # noqa: E402

DT = 0.002  # [s] 500 Hz
EPS = 0.01  # sigma_min >= 0.1
WRIST = [0.3, -1.3, 1.5, -1.8, 0.0, 0.5]  # [rad] wrist_2 = 0: the UR5e's wrist singularity


@pytest.fixture(scope="module")
def ur5e() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(menagerie_path("universal_robots_ur5e/ur5e.xml")))


def _ik_loop(model: mujoco.MjModel, extra_limits: list, steps: int = 2000) -> np.ndarray:
    """mink's differential IK toward the wrist-singular flange pose; sigma_min per step."""
    wrist = mink.Configuration(model)
    wrist.update(np.array(WRIST))
    cfg = mink.Configuration(model)
    cfg.update_from_keyframe("home")
    task = mink.FrameTask(
        "attachment_site", "site", position_cost=1.0, orientation_cost=1.0, gain=2.0 * DT
    )
    task.set_target(wrist.get_transform_frame_to_world("attachment_site", "site"))
    names = [model.joint(j).name for j in range(model.njnt)]
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict.fromkeys(names, np.pi)),
    ]
    probe = SingularityLimit(model, "attachment_site", eps=EPS)
    sigma = np.empty(steps)
    for i in range(steps):
        v = mink.solve_ik(cfg, [task], DT, solver="daqp", limits=[*limits, *extra_limits])
        cfg.integrate_inplace(v, DT)
        sigma[i] = probe.sigma_min(cfg)
    return sigma


@pytest.mark.slow  # two whole 2,000-step IK runs
def test_singularity_limit_keeps_sigma_through_the_wrist_singularity(ur5e) -> None:
    without = _ik_loop(ur5e, [])
    with_limit = _ik_loop(ur5e, [SingularityLimit(ur5e, "attachment_site", eps=EPS, gamma=1.0)])
    assert without.min() < 0.01  # mink's limits alone drive the wrist into the singularity
    assert with_limit.min() >= np.sqrt(EPS) - 1e-6


def test_rows_are_the_eigenvalue_barrier_in_minks_form(ur5e) -> None:
    cfg = mink.Configuration(ur5e)
    cfg.update(np.array([0.3, -1.3, 1.5, -1.8, 0.2, 0.5]))
    limit = SingularityLimit(ur5e, "attachment_site", eps=EPS, gamma=2.0)
    c = limit.compute_qp_inequalities(cfg, DT)
    values = EigenvalueBarrier(limit.arm, eps=EPS).evaluate(limit.arm, cfg.q)
    np.testing.assert_array_equal(c.G, -values.grad)
    np.testing.assert_allclose(c.h, 2.0 * DT * values.h)
    # finite differences of lambda_1 along a joint direction: the row is its gradient
    dq = np.array([0.1, -0.2, 0.3, 0.1, 0.5, -0.4]) * 1e-6
    moved = EigenvalueBarrier(limit.arm, eps=EPS).evaluate(limit.arm, cfg.q + dq)
    np.testing.assert_allclose((moved.h - values.h)[0], -c.G[0] @ dq, rtol=1e-4)


def test_geom_and_body_frames_and_their_errors(ur5e) -> None:
    body = ur5e.body(int(ur5e.site("attachment_site").bodyid[0])).name
    assert SingularityLimit(ur5e, body, "body", eps=EPS).barrier.n_rows == 6
    with pytest.raises(TypeError, match="eps"):
        SingularityLimit(ur5e, "attachment_site")
    with pytest.raises(ModelError, match="eps must be > 0"):
        SingularityLimit(ur5e, "attachment_site", eps=0.0)
    with pytest.raises(ModelError, match="frame_type must be one of"):
        SingularityLimit(ur5e, "attachment_site", "joint", eps=EPS)
    with pytest.raises(ModelError, match="site 'nowhere' does not exist"):
        SingularityLimit(ur5e, "nowhere", eps=EPS)


def test_a_geom_frame_is_its_centre() -> None:
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint name='a' axis='0 0 1'/><geom size='.1'/>"
        "<body name='forearm' pos='1 0 0'><joint name='b' axis='0 0 1'/>"
        "<geom name='tip' pos='1 0 0' size='.1'/>"
        "<site name='tip_site' pos='1 0 0'/></body></body></worldbody></mujoco>"
    )
    cfg = mink.Configuration(model)
    cfg.update(np.array([0.3, 0.8]))
    rows = ("x", "y")
    by_geom = SingularityLimit(model, "tip", "geom", eps=EPS, components=rows)
    by_site = SingularityLimit(model, "tip_site", eps=EPS, components=rows)
    a, b = (lim.compute_qp_inequalities(cfg, DT) for lim in (by_geom, by_site))
    np.testing.assert_allclose(a.G, b.G, atol=1e-12)
    np.testing.assert_allclose(a.h, b.h, atol=1e-12)


def test_a_free_joint_on_the_chain_is_refused() -> None:
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body name='b'><freejoint/><geom size='.1'/>"
        "<site name='s' pos='.1 0 0'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ModelError, match="only hinge and slide joints"):
        SingularityLimit(model, "s", eps=EPS)
