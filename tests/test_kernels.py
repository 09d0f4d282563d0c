"""The numba backend's compiled functions (mjcbf.accel) against the numpy code they replace:
the same answers to rounding (stated tolerances: the backends are never compared bit for bit),
the same refusals; the planar 2x2 case stays on numpy."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from mjcbf import accel as kernels  # noqa: E402
from mjcbf.barriers.eigenvalue import EigenvalueBarrier  # noqa: E402
from mjcbf.filter.safety_filter import SafetyFilter  # noqa: E402
from mjcbf.systems.linalg import pinv_from_svd  # noqa: E402
from mjcbf.systems.mujoco_arm import MujocoArm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(7)


@pytest.fixture(autouse=True)
def _fresh_rng() -> None:
    """Each test draws its own states, whatever ran before it (pytest -n, -k, reordering)."""
    global RNG
    RNG = np.random.default_rng(7)


@pytest.fixture(autouse=True)
def numba_backend():
    """Objects built inside a test use the numba backend; the choice is restored afterwards."""
    before = kernels.get_backend()
    kernels.set_backend("numba")
    yield
    kernels.set_backend(before)


@pytest.fixture
def kernels_off():
    """Objects built inside use numpy."""
    kernels.set_backend("numpy")
    yield
    kernels.set_backend("numba")


def _numpy_and_kernel(make):
    """make() once on the numpy backend, once on numba."""
    kernels.set_backend("numpy")
    try:
        reference = make()
    finally:
        kernels.set_backend("numba")
    return reference, make()


def _arm(path: str = "assets/three_link.xml", **kwargs) -> MujocoArm:
    return MujocoArm.from_xml(ROOT / path, **kwargs)


def _six_joint_arm() -> MujocoArm:
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    return build(load_scenario(ROOT / "scenarios/ur_singularities.yaml"), cbf=True).system


# --- SVD ------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(6, 6), (7, 7), (6, 7), (3, 4), (6, 3), (3, 3)])
def test_svd_matches_lapack(shape):
    svd = kernels.SmallSvd(*shape)
    for scale in (1.0, 1e-3, 1e3):
        a = RNG.normal(size=shape) * scale
        u, s, vt = svd(a)
        s_ref = np.linalg.svd(a, compute_uv=False)
        k = min(shape)
        assert u.shape == (shape[0], k) and s.shape == (k,) and vt.shape == (k, shape[1])
        np.testing.assert_allclose(s, s_ref, rtol=1e-13, atol=1e-14 * s_ref[0])
        np.testing.assert_allclose((u * s) @ vt, a, atol=1e-13 * s_ref[0])
        np.testing.assert_allclose(u.T @ u, np.eye(k), atol=1e-13)
        np.testing.assert_allclose(vt @ vt.T, np.eye(k), atol=1e-13)
        assert np.all(np.diff(s) <= 0)


def test_svd_near_singular_keeps_the_small_value_accurate():
    """A Jacobian 1e-9 from a rank drop: the small singular value to relative accuracy."""
    u0, _, v0t = np.linalg.svd(RNG.normal(size=(6, 6)))
    s0 = np.array([3.0, 2.0, 1.0, 0.5, 0.1, 1e-9])
    a = (u0 * s0) @ v0t
    u, s, vt = kernels.SmallSvd(6, 6)(a)
    assert s[-1] == pytest.approx(1e-9, rel=1e-6)
    np.testing.assert_allclose((u * s) @ vt, a, atol=1e-14)


def test_svd_declines_to_lapack_where_it_cannot_answer():
    """A zero singular value (its vector is not the columns' direction) or a NaN: LAPACK's
    answer (numpy's LinAlgError for the NaN, as before)."""
    a = RNG.normal(size=(6, 6))
    a[:, 2] = 0.0
    u, s, vt = kernels.SmallSvd(6, 6)(a)
    u_ref, s_ref, vt_ref = np.linalg.svd(a, full_matrices=False)
    np.testing.assert_allclose(s, s_ref, rtol=1e-13, atol=1e-14 * s_ref[0])
    assert s[-1] <= 1e-14 * s_ref[0]  # the zero singular value, found
    np.testing.assert_allclose(u.T @ u, np.eye(6), atol=1e-13)
    a[0, 0] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        kernels.SmallSvd(6, 6)(a)


# --- the arm's derivatives, the barrier's rows, the pose error ------------------------------
def test_jacobian_derivatives_match_numpy():
    arm_np, arm_k = _numpy_and_kernel(_six_joint_arm)
    assert arm_k._derivatives._kernel is not None and arm_np._derivatives._kernel is None
    for _ in range(20):
        q = RNG.uniform(-3, 3, size=arm_np.n_state)
        np.testing.assert_allclose(
            arm_k.compute_phi_derivatives(q), arm_np.compute_phi_derivatives(q), atol=1e-14
        )


def test_jacobian_derivatives_of_a_task_subset_and_later_dofs():
    """Task rows out of order and a chain that does not start at dof 0 (the kernel indexes
    rows and columns itself)."""

    def make():
        return _arm(site="end_effector", joints=["j2", "j3"], components=["rz", "y", "x"])

    arm_np, arm_k = _numpy_and_kernel(make)
    for _ in range(10):
        q = RNG.uniform(-3, 3, size=2)
        a, b = arm_k._derivatives(arm_k._jac), arm_np._derivatives(arm_np._jac)
        arm_k.compute_phi_derivatives(q), arm_np.compute_phi_derivatives(q)
        # the sizes (3 rows, 2 joints) are below MIN_SIDE: the arm itself keeps numpy ...
        assert arm_k._derivatives._kernel is None
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
    # ... so the kernel is called directly on the same Jacobian here
    d = arm_np._derivatives
    out = np.empty((d.n, d.rows.size, d.n))
    kernels.compiled().jacobian_derivatives(arm_np._jac, d._dof_cols, d._turns_2d, d._rows_i64, out)
    np.testing.assert_allclose(out, d(arm_np._jac), atol=1e-15)


def test_eigenvalue_rows_match_numpy():
    arm = _six_joint_arm()
    b_np, b_k = _numpy_and_kernel(lambda: EigenvalueBarrier(arm, eps=0.01))
    assert b_k._kernel is not None and b_np._kernel is None
    for _ in range(20):
        q = RNG.uniform(-3, 3, size=arm.n_state)
        k, n = b_k.evaluate(arm, q), b_np.evaluate(arm, q)
        np.testing.assert_allclose(k.h, n.h, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(k.grad, n.grad, atol=1e-13)


def test_pose_error_matches_orientation_error():
    arm_np, arm_k = _numpy_and_kernel(_six_joint_arm)
    assert arm_k._pose_error is not None and arm_np._pose_error is None
    for angle in (0.0, 1e-13, 0.3, 3.0, math.pi - 1e-9):
        for _ in range(10):
            axis = RNG.normal(size=3)
            axis /= np.linalg.norm(axis)
            z_ref = np.concatenate([RNG.normal(size=3), RNG.normal(size=3)])
            z = np.concatenate([RNG.normal(size=3), angle * axis])
            # near angle pi the rotation log amplifies rounding by ~1 / (pi - angle)
            np.testing.assert_allclose(
                arm_k.task_error(z_ref, z), arm_np.task_error(z_ref, z), rtol=0, atol=1e-9
            )


def test_pinv_times_matches_numpy_pinv():
    pinv_times = kernels.compiled().pinv_times
    for shape in ((6, 6), (6, 7), (3, 4)):
        a = RNG.normal(size=shape)
        z = RNG.normal(size=shape[0])
        u, s, vt = kernels.SmallSvd(*shape)(a)
        np.testing.assert_allclose(
            pinv_times(u, s, vt, z, 1e-15), np.linalg.pinv(a) @ z, rtol=1e-12, atol=1e-12
        )
    # a rank drop: the cut-off singular value is left out, as numpy.linalg.pinv does
    u, s, vt = np.linalg.svd(RNG.normal(size=(6, 6)))
    s[-1] = 1e-17
    z = RNG.normal(size=6)
    np.testing.assert_allclose(
        pinv_times(u, s, vt, z, 1e-15), pinv_from_svd(u, s, vt) @ z, rtol=1e-12, atol=1e-12
    )


# --- the filter's QP -------------------------------------------------------------------------
def _filters(**kwargs):
    arm = _six_joint_arm()
    barrier = EigenvalueBarrier(arm, eps=0.01)
    return arm, *_numpy_and_kernel(lambda: SafetyFilter(arm, [barrier], **kwargs))


@pytest.mark.parametrize(
    "kwargs", [{}, {"velocity_limit": 3.0, "slack_penalty": 1e3}, {"weight": [1, 1, 1, 2, 2, 2]}]
)
def test_assembled_qp_and_answers_match_numpy(kwargs):
    arm, f_np, f_k = _filters(**kwargs)
    assert f_k._assemble is not None and f_np._assemble is None
    for _ in range(30):
        q = RNG.uniform(-3, 3, size=arm.n_state)
        v = RNG.normal(size=arm.n_input) * 3
        p_np, p_k = f_np.build_problem(q, v), f_k.build_problem(q, v)
        for key in ("H", "g", "C", "l", "row_scale"):
            np.testing.assert_allclose(
                getattr(p_k, key), getattr(p_np, key), rtol=1e-12, atol=1e-13, err_msg=key
            )
        r_np, r_k = f_np.filter(q, v), f_k.filter(q, v)
        assert r_np.status == r_k.status
        np.testing.assert_allclose(r_k.u, r_np.u, atol=1e-9)
        np.testing.assert_array_equal(r_k.active, r_np.active)


def test_non_finite_rows_are_refused_alike():
    from mjcbf.exceptions import NoSolutionFound

    arm, f_np, f_k = _filters(slack_penalty=1e3)
    q = RNG.uniform(-3, 3, size=arm.n_state)
    for v in (np.full(arm.n_input, np.nan), np.array([np.inf, 0, 0, 0, 0, 0.0])):
        reasons = []
        for f in (f_np, f_k):
            with pytest.raises(NoSolutionFound) as info:
                f.filter(q, v)
            reasons.append(info.value.solution.status)
        assert reasons[0] == reasons[1] == "non_finite_input_or_barrier_row"


def test_the_planar_case_keeps_numpy():
    """2 joints, 2 task rows: no object uses the compiled functions (they need 3 or more on each
    side: on 2x2 numpy's calls cost about what their dispatch saves)."""
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    setup = build(load_scenario(ROOT / "scenarios/two_link_singularity.yaml"), cbf=True)
    assert not kernels.wanted(2, 2) and kernels.wanted(3, 4)
    assert setup.safety_filter._assemble is None
    assert setup.controller._pinv_times is not kernels.compiled().pinv_times
    setup.system.phi_svd(setup.system.state())
    assert not isinstance(setup.system._svd_of, kernels.SmallSvd)


@pytest.mark.slow
def test_whole_run_agrees_with_numpy(shipped_run):
    """The UR-type arm's whole filtered run with and without the kernels: the same path to
    rounding (the QPs' active sets are the same at every step)."""
    from mjcbf.app.runner import simulate_scenario
    from mjcbf.scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios/ur_singularities.yaml")
    ref = shipped_run("ur_singularities")[0]  # on the numpy backend (conftest.py)
    assert kernels.get_backend() == "numba"
    run = simulate_scenario(scn, cbf=True)[0]
    assert run.steps == ref.steps and run.complete
    np.testing.assert_allclose(run.x, ref.x, atol=1e-8)
    np.testing.assert_allclose(run.u, ref.u, atol=1e-6)
    assert (run.active == ref.active).mean() > 0.999


def test_the_switch(monkeypatch):
    """The backend is what set_backend or MJCBF_BACKEND says, never what is installed."""
    kernels.set_backend("numpy")
    assert kernels.get_backend() == "numpy" and kernels.describe().startswith("numpy ")
    assert not kernels.wanted(6, 6)
    kernels.set_backend("numba")
    assert kernels.describe().startswith("numba ") and kernels.wanted(6, 6)
    with pytest.raises(kernels.BackendError, match="unknown backend 'jax'"):
        kernels.set_backend("jax")
    monkeypatch.setattr(kernels, "_backend", None)
    monkeypatch.setenv("MJCBF_BACKEND", "NumPy")
    assert kernels.get_backend() == "numpy"
    monkeypatch.setattr(kernels, "_backend", None)
    monkeypatch.delenv("MJCBF_BACKEND")
    assert kernels.get_backend() == "numpy"  # the default, numba installed or not
