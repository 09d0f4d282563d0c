"""The compiled calls into numpy's own LAPACK and BLAS (mjcbf.exact_kernels) against numpy:
the same bits, everywhere they are used, and the planar arm's whole run unchanged."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")
if os.environ.get("MJCBF_KERNELS", "").strip().lower() == "numpy":
    pytest.skip("MJCBF_KERNELS=numpy: the kernels are off", allow_module_level=True)

from mjcbf import exact_kernels, kernels  # noqa: E402
from mjcbf.exceptions import NoSolutionFound  # noqa: E402
from mjcbf.linalg import PINV_RCOND, pinv_from_svd, svd_thin  # noqa: E402

if exact_kernels.compiled() is None:
    pytest.skip("numpy's library does not export the calls by these names", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
SHAPES = [(2, 2), (2, 3), (3, 2), (2, 7), (5, 2)]


def _matrices(shape, n=400, seed=3):
    """Random matrices over eight decades, with nearly and exactly dependent rows among them."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        a = rng.standard_normal(shape) * 10.0 ** rng.uniform(-4, 4)
        if i % 5 == 1:
            a[1] = a[0] * (1 + 1e-12 * rng.standard_normal(shape[1]))
        elif i % 5 == 2:
            a[1] = 3.0 * a[0]  # rank 1: a zero singular value, the cut-off branch of pinv
        elif i % 50 == 3:
            a[:] = 0.0
        yield a


def _same(x, y) -> bool:
    return all(np.array_equal(p, q) for p, q in zip(x, y, strict=True))


@pytest.mark.parametrize("shape", SHAPES)
def test_svd_and_pseudo_inverse_are_numpys(shape):
    assert exact_kernels.usable(*shape)
    svd = exact_kernels.ExactSvd(*shape)
    rng = np.random.default_rng(5)
    for a in _matrices(shape):
        ours, theirs = svd(a), svd_thin(a)
        assert _same(ours, theirs)
        v, zdot_ref, kp, z_ref, z = rng.standard_normal((5, shape[0]))
        assert np.array_equal(exact_kernels.pinv_times(*ours, v), pinv_from_svd(*theirs) @ v)
        tracking = pinv_from_svd(*theirs) @ (zdot_ref + kp * (z_ref - z))
        ours_tracking = exact_kernels.pinv_times_tracking(*ours, zdot_ref, kp, z_ref, z)
        assert np.array_equal(ours_tracking, tracking)


def test_dgesdds_own_steps_give_its_factors_and_its_values_alone():
    """On a 2 x 2 phi the SVD makes dgesdd's own steps (path 5, no workspace queries): the
    factors equal dgesdd('S')'s and the values dgesdd('N')'s (numpy's svd without vectors,
    which the record's sigma_min is), bit for bit; matrices dgesdd would scale go to dgesdd."""
    from mjcbf.linalg import singular_values

    svd = exact_kernels.ExactSvd(2, 2)
    assert svd._ints[exact_kernels.SVD_INTS.index("steps")] == 1
    f, values = exact_kernels.compiled().svd_steps_into, np.empty(2)
    taken = 0
    scales = [1e-160, 1e-135, 1e135, 1e160]  # around dgesdd's scaling thresholds
    for i, a in enumerate(_matrices((2, 2), n=3000, seed=11)):
        if i % 300 == 7:
            a = a / np.abs(a).max() * scales[(i // 300) % 4] if a.any() else a
        u, s, vt = np.empty((2, 2)), np.empty(2), np.empty((2, 2))
        assert f(a, svd._scratch, svd._iwork, svd._ints, u, s, vt, values) == 0
        assert _same((u, s, vt), svd_thin(a))
        if not np.isnan(values).any():
            taken += 1
            assert np.array_equal(values, singular_values(a))
        else:  # dgesdd itself: a zero matrix or one it scales
            assert not (1e-130 <= np.abs(a).max() <= 1e130)
    assert taken > 2900
    for shape in [(2, 3), (3, 2), (5, 2)]:  # not dgesdd's path 5: dgesdd itself
        assert exact_kernels.ExactSvd(*shape)._ints[exact_kernels.SVD_INTS.index("steps")] == 0


def test_svd_results_are_fresh_and_refuse_what_numpy_refuses():
    svd = exact_kernels.ExactSvd(2, 2)
    a = np.array([[1.0, 2.0], [3.0, 4.0]])
    first = svd(a)
    second = svd(a + 1.0)
    assert not any(np.shares_memory(p, q) for p, q in zip(first, second, strict=True))
    assert _same(first, svd_thin(a))  # the second call did not overwrite the first's arrays
    with pytest.raises(np.linalg.LinAlgError):  # as numpy: NaN does not converge
        svd(np.array([[1.0, np.nan], [0.0, 1.0]]))
    inf = np.array([[1.0, np.inf], [0.0, 1.0]])
    with np.errstate(invalid="ignore"):  # as numpy: an inf gives NaN factors
        ours, theirs = svd(inf), svd_thin(inf)
    assert all(np.array_equal(p, q, equal_nan=True) for p, q in zip(ours, theirs, strict=True))


def test_products_for_the_filter_are_numpys():
    k = exact_kernels.compiled()
    rng = np.random.default_rng(11)
    for a in _matrices((2, 2)):
        gram = np.empty((2, 2))
        k.gram(a, gram)
        assert np.array_equal(gram, a.T @ a)
        row, v = rng.standard_normal((1, 2)) * 1e3, rng.standard_normal(2)
        assert k.dot(row[0], v) == float((row @ v)[0])
        assert k.dot(row[0], row[0]) == float(row[0] @ row[0])


def test_only_two_sided_shapes_that_passed_the_check():
    assert not exact_kernels.usable(3, 3)  # the Jacobi kernels' (mjcbf.kernels)
    assert not exact_kernels.usable(1, 4)
    kernels.set_enabled(False)
    try:
        assert not exact_kernels.usable(2, 2)  # MJCBF_KERNELS=numpy turns these off too
    finally:
        kernels.set_enabled(None)


def test_a_shape_that_fails_the_check_stays_on_numpy(monkeypatch):
    from mjcbf.app.build import build
    from mjcbf.scenario import load_scenario

    monkeypatch.setitem(exact_kernels._CHECKED, (2, 2), False)
    setup = build(load_scenario(ROOT / "scenarios/two_link_singularity.yaml"), cbf=True)
    x = setup.system.state()
    setup.system.phi_svd(x)
    assert setup.system._svd_of is svd_thin
    assert setup.controller._tracking is None and setup.controller._pinv_times is None
    assert setup.safety_filter._exact_one_row is None


def _two_link(cbf_on: bool):
    from mjcbf.app.build import build
    from mjcbf.scenario import load_scenario

    kernels.set_enabled(cbf_on)
    try:
        return build(load_scenario(ROOT / "scenarios/two_link_singularity.yaml"), cbf=True)
    finally:
        kernels.set_enabled(None)


def test_the_one_row_filter_step_is_numpys():
    """Random states and nominal inputs on the planar arm, both of the compiled step's answers
    (v meets the row; the projection) and the general path's refusals, against numpy's path."""
    ref, fast = _two_link(False), _two_link(True)
    assert ref.safety_filter._exact_one_row is None
    assert fast.safety_filter._exact_one_row is not None
    rng = np.random.default_rng(2)
    statuses = set()
    for i in range(3000):
        q = rng.uniform(-np.pi, np.pi, 2)
        if i % 3 == 0:
            q[1] = rng.normal(0.0, 0.05)  # near the singular elbow
        v = rng.standard_normal(2) * 10.0 ** rng.uniform(-2, 2)
        a, b = ref.safety_filter.filter(q, v), fast.safety_filter.filter(q, v)
        assert np.array_equal(a.u, b.u) and a.status == b.status
        assert np.array_equal(a.active, b.active) and np.array_equal(a.h, b.h)
        statuses.add(a.status)
    assert statuses == {"inactive", "solved"}
    for v in (np.array([np.nan, 1.0]), np.array([np.inf, 0.0])):
        reasons = []
        for f in (ref.safety_filter, fast.safety_filter):
            with pytest.raises(NoSolutionFound) as info, np.errstate(invalid="ignore"):
                f.filter(np.array([0.3, 0.01]), v)
            reasons.append(info.value.solution.status)
        assert reasons[0] == reasons[1] == "non_finite_input_or_barrier_row"


def test_a_layout_it_does_not_reproduce_is_left_to_numpy():
    k = exact_kernels.compiled()
    phi = np.asfortranarray(np.array([[1.0, 2.0], [3.0, 4.0]]))
    answer, _ = k.one_row_two_inputs(
        np.array([[1.0, 0.0]]), np.array([5.0]), np.zeros(2), phi, np.zeros((2, 2)), False,
        1e-9, np.empty(2),
    )  # fmt: skip
    assert answer == exact_kernels.NOT_HANDLED


def test_the_planar_arms_run_is_numpys_bit_for_bit():
    """The paper's case with and without the compiled calls: every recorded array equal."""
    from mjcbf.sim.loop import simulate

    runs = []
    for on in (False, True):
        setup = _two_link(on)
        runs.append(
            simulate(
                setup.system,
                setup.controller,
                10.0,
                0.01,
                safety_filter=setup.safety_filter,
            )
        )
    ref, ours = runs
    for name in ("x", "u", "u_ref", "z", "h", "sigma_min", "qpos", "active", "filter_status"):
        assert np.array_equal(getattr(ref, name), getattr(ours, name)), name
    assert (ref.filter_status == 2).sum() > 100  # the barrier was active for a good part


def test_pinv_cutoff_matches_numpy_for_a_tiny_singular_value():
    u, s, vt = svd_thin(np.array([[1.0, 0.0], [0.0, 1e-17]]))
    v = np.array([1.0, 1.0])
    assert s[-1] <= PINV_RCOND * s[0]
    assert np.array_equal(exact_kernels.pinv_times(u, s, vt, v), pinv_from_svd(u, s, vt) @ v)


@pytest.mark.parametrize(
    "path, kwargs",
    [
        ("assets/two_link.xml", {"site": "end_effector"}),
        ("assets/three_link.xml", {"site": "end_effector", "components": ["y", "x"]}),
        ("assets/three_link.xml", {"site": "end_effector", "joints": ["j3", "j1"]}),
        ("assets/ur_arm.xml", {"site": "tool", "components": ["x", "y", "z"]}),
    ],
)
def test_the_arms_compiled_state_is_mujocos_bit_for_bit(path, kwargs):
    """A site's position rows: J and z from the compiled MuJoCo calls equal the Python path's,
    whatever the joints' order or the rows' order."""
    from mjcbf.cases.arm.system import MujocoArm

    fast = MujocoArm.from_xml(ROOT / path, **kwargs)
    kernels.set_enabled(False)
    try:
        ref = MujocoArm.from_xml(ROOT / path, **kwargs)
        rng = np.random.default_rng(4)
        states = [rng.uniform(-np.pi, np.pi, ref.n_state) for _ in range(300)]
        expected = [(ref.task_jacobian(q).copy(), ref.task(q).copy()) for q in states]
    finally:
        kernels.set_enabled(None)
    assert ref._site_state is False
    for q, (J, z) in zip(states, expected, strict=True):
        assert np.array_equal(fast.task_jacobian(q), J) and np.array_equal(fast.task(q), z)
    assert fast._site_state  # the compiled path answered
    assert not fast.task(states[0]).flags.writeable  # cached results stay read-only


def test_the_arms_compiled_state_leaves_rotation_and_body_points_to_python():
    from mjcbf.cases.arm.system import MujocoArm

    rot = MujocoArm.from_xml(ROOT / "assets/ur_arm.xml", site="tool", components=["x", "rz"])
    rot.task(np.zeros(rot.n_state))
    assert rot._site_state is False
    body = MujocoArm.from_xml(ROOT / "assets/two_link.xml", body="link2", offset=[1.0, 0, 0])
    body.task(np.zeros(2))
    assert body._site_state is False


def test_a_copied_arm_computes_on_its_own_data():
    """The compiled state holds its arm's MuJoCo addresses: a copy or an unpickled arm must
    not write into (or read) the original's scratch data."""
    import copy
    import pickle

    from mjcbf.cases.arm.system import MujocoArm

    arm = MujocoArm.from_xml(ROOT / "assets/two_link.xml", site="end_effector")
    q, q2 = np.array([0.3, 0.5]), np.array([1.0, -0.4])
    z = arm.task(q).copy()
    for other in (copy.deepcopy(arm), pickle.loads(pickle.dumps(arm))):
        assert not np.array_equal(other.task(q2), z)
        assert other._site_state_ints[1] == other._scratch._address
        arm._cached_key = b""
        assert np.array_equal(arm.task(q), z)


def test_libraries_without_these_names_leave_everything_to_numpy(monkeypatch):
    """A numpy built against another BLAS (other symbol names): no addresses, no compiled
    calls."""
    monkeypatch.setitem(exact_kernels.SYMBOLS, "dgesdd", ("numpy.linalg._umath_linalg", "nope_"))
    assert exact_kernels._addresses() is None


def test_a_short_run_alone_does_not_load_numba():
    """``mjcbf run``'s case: one short run in a fresh process keeps numpy's wrappers and the
    Python loop (no ~0.8 s of loading numba to save milliseconds); after preload() (a sweep's
    worker, the bench) the same build uses the compiled calls."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from mjcbf import exact_kernels\n"
        "from mjcbf.app.build import build\n"
        "from mjcbf.scenario import load_scenario\n"
        f"scn = load_scenario({str(ROOT / 'scenarios/two_link_singularity.yaml')!r})\n"
        "from mjcbf.app.runner import simulate_scenario\n"
        "simulate_scenario(scn, cbf=True)\n"
        "s = build(scn, cbf=True)\n"
        "s.system.phi_svd(s.system.state())\n"
        "print('numba' in sys.modules, s.safety_filter._exact_one_row is None)\n"
        "exact_kernels.preload()\n"
        "s = build(scn, cbf=True)\n"
        "print(s.safety_filter._exact_one_row is None, s.controller._tracking is None)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True", "False", "False"], out.stderr


def test_a_long_run_loads_them(monkeypatch):
    monkeypatch.setattr(exact_kernels, "_K", None)  # as in a process that has not loaded them
    with exact_kernels.run_of(exact_kernels.MIN_STEPS - 1):
        assert exact_kernels.deferred() and not exact_kernels.usable(2, 2)
    with exact_kernels.run_of(exact_kernels.MIN_STEPS):
        assert not exact_kernels.deferred() and exact_kernels.usable(2, 2)
    assert not exact_kernels.deferred()


def test_wrong_sizes_are_refused_as_on_numpys_path():
    """The compiled calls do not check bounds themselves: a state, nominal input or reference
    of the wrong size must still raise (numba would read past the end), as numpy's path does."""
    setup = _two_link(True)
    arm, flt, ctl = setup.system, setup.safety_filter, setup.controller
    assert arm._site_state is None or arm._site_state  # compiled (now or on first use)
    with pytest.raises(ValueError):
        arm.task(np.zeros(3))
    with pytest.raises(ValueError):
        arm.task(np.zeros((2, 1)))
    x = np.array([0.3, 0.2])
    with pytest.raises(ValueError):
        flt.filter(x, np.zeros(3))
    k = exact_kernels.compiled()
    u, s, vt = svd_thin(np.array([[1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(ValueError):
        k.pinv_times(u, s, vt, np.zeros(3), PINV_RCOND)
    with pytest.raises(ValueError):
        k.pinv_times_tracking(u, s, vt, np.zeros(3), np.ones(2), np.zeros(2), x, PINV_RCOND)
    assert ctl._tracking is not None
    ctl.reference = lambda t: (np.zeros(3), np.zeros(3))  # a reference of the wrong size
    with pytest.raises(ValueError):
        ctl.compute(0.0, x)


def test_kernels_turned_off_then_on_again(monkeypatch):
    monkeypatch.setattr(exact_kernels, "_K", None)  # not loaded yet
    kernels.set_enabled(False)
    try:
        assert exact_kernels.compiled() is None and not exact_kernels.preload()
    finally:
        kernels.set_enabled(None)
    assert exact_kernels.compiled() is not None  # the first refusal was not remembered
