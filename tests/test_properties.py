"""Property-based tests (hypothesis).

1. Scenario values: any ``--set`` overrides of the two case studies, valid or not, either load
   or raise ScenarioError with a one-line 'FILE: key: message'; a scenario that loads builds (or
   raises ScenarioError) and simulates a few steps without raising: all of them, or up to a
   one-line stop reason; every recorded state and input finite, on the control clock; every
   filtered input within the filter's bounds, and the nominal one itself where no row binds.
2. Filter inputs: random, near-singular, very large (1e6) and very small (1e-8) phi, barrier
   gradients and nominal inputs, with and without input bounds and slack. The filter returns
   or raises NoSolutionFound, nothing else. A returned input meets every bound, and every raw row
   A u >= b within a tolerance scaled to the problem unless the step says it relaxed the rows
   (status 'relaxed', with the violation reported). NoSolutionFound is raised only for a problem
   an independent LP solver (HiGHS) confirms infeasible, or for a documented reason.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from mjcbf.barriers import Barrier, BarrierValues
from mjcbf.barriers.class_k import LinearClassK, OddQuadraticClassK
from mjcbf.exceptions import NoSolutionFound
from mjcbf.filter.safety_filter import ACCURACY, SafetyFilter
from mjcbf.qp import INF
from mjcbf.scenario import load_scenario
from mjcbf.scenario.build import build
from mjcbf.scenario.schema import ScenarioError
from mjcbf.sim.loop import simulate
from mjcbf.sim.rollout import STATUS_CODES

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
NEEDLE = ROOT / "scenarios" / "needle_suture.yaml"
SETTINGS = settings(
    deadline=None,
    derandomize=True,  # the same examples every run: a CI failure reproduces locally
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# --- 1. scenario values ----------------------------------------------------------------------
_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10, max_value=10),
    st.floats(min_value=1e-9, max_value=1e-1),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, 0.0, -0.0, 1, 0.005, 0.01, 0.02, 0.05, 1e6, 1e-12]),
)
_scalars = st.one_of(_numbers, st.booleans(), st.none(), st.text(max_size=8))
_values = st.one_of(
    _scalars,
    st.lists(_numbers, max_size=5),
    st.lists(_scalars, max_size=3),
    st.dictionaries(st.text(max_size=5), _scalars, max_size=2),
)
_COMMON = [
    "simulation.duration",
    "simulation.control_dt",
    "controller.kp",
    "system.initial_state",
    "barrier.gamma",
    "barrier.class_k",
    "filter.input_lower",
    "filter.input_upper",
    "filter.slack_penalty",
    "filter.regularization",
    "filter.weight",
    "filter.gamma_reg",
    "video.fps",
    "video.width",
    "video.duration",
    "barrier.gama",  # unknown keys
    "simulation",
    "name",
]
ARM_KEYS = [*_COMMON, "barrier.eps", "barrier.type", "controller.waypoints", "system.joints"]
NEEDLE_KEYS = [
    *_COMMON,
    "system.physics_dt",
    "system.workspace_radius",
    "system.dynamics",
    "controller.path.speed",
    "controller.path.points",
    "barrier.delta",
    "barrier.activation_distance",
    "barrier.max_rows",
]


def _yaml_text(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
    return text.removesuffix("...").strip()


def _vec(n: int, lo: float, hi: float):
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n)


def _plausible(n: int, m: int) -> dict:
    """Values near the valid range (n states, m inputs), so runs are built and simulated too:
    starts outside the safe set or singular, tight bounds, slack, extreme gains."""
    return {
        "simulation.duration": st.sampled_from([0.02, 0.05, 0.1]),
        "barrier.eps": st.floats(1e-4, 0.6),
        "barrier.gamma": st.floats(1e-3, 1e4),
        "barrier.class_k": st.sampled_from(["linear", "odd_quadratic"]),
        "controller.kp": st.one_of(st.floats(1e-3, 1e3), _vec(n, 1e-3, 1e3)),
        "system.initial_state": st.one_of(
            _vec(n, -4.0, 4.0),
            st.just([0.5, 0.0] if n == 2 else [0.0, 0.003, 1.5707963267948966]),
        ),
        "filter.input_lower": _vec(m, -10.0, -1e-4),
        "filter.input_upper": _vec(m, 1e-4, 10.0),
        "filter.slack_penalty": st.floats(1e-2, 1e6),
        "filter.regularization": st.floats(0.0, 1e-3),
    }


def _overrides(keys, n: int, m: int):
    def text(kv):
        return f"{kv[0]}={_yaml_text(kv[1])}"

    structured = st.tuples(st.sampled_from(keys), _values).map(text)
    raw = st.tuples(st.sampled_from(keys), st.text(max_size=12)).map(lambda kv: f"{kv[0]}={kv[1]}")
    near = st.sampled_from(sorted(_plausible(n, m))).flatmap(
        lambda key: _plausible(n, m)[key].map(lambda value: text((key, value)))
    )
    return st.lists(st.one_of(near, near, structured, raw), min_size=1, max_size=4)


def _check_load(path: Path, overrides: list[str]) -> None:
    pattern = re.compile(rf"^{re.escape(str(path))}: [^:\n]+: [^\n]+$")
    try:
        scn = load_scenario(path, overrides)
    except ScenarioError as exc:
        assert pattern.match(str(exc)), str(exc)
        return
    try:
        setup = build(scn)
    except ScenarioError as exc:
        assert pattern.match(str(exc)), str(exc)
        return
    # A few steps: stops (non-finite values, QP failures) are reported, never raised.
    steps = 3
    flt = setup.safety_filter
    r = simulate(setup.system, setup.controller, steps * scn.control_dt, scn.control_dt, flt)
    if r.complete:
        assert r.steps == steps and r.stop_reason == ""
    else:
        assert r.steps < steps and r.stop_reason and "\n" not in r.stop_reason
    # The recorded steps are the ones that ran: finite, at t = i * control_dt.
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u)), r.stop_reason
    np.testing.assert_allclose(r.t, np.arange(r.steps) * scn.control_dt, rtol=1e-12, atol=0)
    if flt is None:
        return
    # The filter's answer meets its bounds exactly (it clips into them), and where no row
    # needed it (status 'inactive') it is the nominal input itself.
    filtered = np.isin(
        r.filter_status, [STATUS_CODES[s] for s in ("inactive", "solved", "relaxed")]
    )
    assert np.all(r.u[filtered] >= flt.lower) and np.all(r.u[filtered] <= flt.upper)
    inactive = r.filter_status == STATUS_CODES["inactive"]
    np.testing.assert_array_equal(r.u[inactive], r.u_ref[inactive])


@settings(SETTINGS, max_examples=150)
@given(overrides=_overrides(ARM_KEYS, 2, 2))
def test_arm_overrides_load_or_give_a_user_error(overrides) -> None:
    _check_load(ARM, overrides)


@settings(SETTINGS, max_examples=40)
@given(overrides=_overrides(NEEDLE_KEYS, 3, 4))
def test_needle_overrides_load_or_give_a_user_error(overrides) -> None:
    _check_load(NEEDLE, overrides)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("barrier.eps=1" + "0" * 400, "barrier.eps: must be finite, got an integer of 401 digits"),
        ("controller.kp=[1" + "0" * 400 + ", 1]", "controller.kp: must be finite"),
        ("barrier.eps=1" + "0" * 5000, "--set barrier.eps: cannot parse value"),
        ("barrier.eps=" + "[" * 3000 + "]" * 3000, "--set barrier.eps: cannot parse value"),
        ("barrier.eps=!!timestamp x", "--set barrier.eps: cannot parse value"),
        ("barrier.eps=!!float abc", "--set barrier.eps: cannot parse value"),
        ("system.model=" + "a" * 5000, "system.model: cannot access"),
        ("simulation.duration=1.0e6", "simulation.duration: gives 100,000,000 control steps"),
        # a recursive alias: refused by the reader (it once loaded as a list that holds itself)
        ("barrier.eps=&a [*a]", "--set barrier.eps: cannot parse value '&a [*a]': invalid YAML"),
    ],
    ids=lambda v: v[:24],
)
def test_found_by_the_properties(override: str, needle: str) -> None:
    """Values that once raised OverflowError, ValueError, RecursionError or OSError."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(ARM, [override])
    assert str(info.value).startswith(f"{ARM}: ") and needle in str(info.value)
    assert "\n" not in str(info.value)


def test_needle_physics_substeps_are_bounded() -> None:
    with pytest.raises(ScenarioError, match=r"system.physics_dt: gives 1e\+07 physics steps"):
        load_scenario(NEEDLE, ["system.physics_dt=1.0e-9"])


# --- 2. filter inputs ------------------------------------------------------------------------
from stubs import StubSystem  # noqa: E402 - shared with test_filter


class StubBarrier(Barrier):
    def __init__(self, h: np.ndarray, grad: np.ndarray) -> None:
        self.n_rows = len(h)
        self.labels = [f"row{i}" for i in range(self.n_rows)]
        self.h, self.grad = h, grad

    def evaluate(self, system, x):
        return BarrierValues(self.h.copy(), self.grad.copy())


_SCALES = st.sampled_from([1e-8, 1e-4, 1e-2, 1.0, 1e2, 1e4, 1e6])  # of phi and v
_ROW_SCALES = st.sampled_from([1e-4, 1e-2, 1.0, 1e2])  # of barrier values and gradients


@st.composite
def filter_problems(draw):
    d = draw(st.integers(1, 4))
    m = draw(st.integers(1, 4))
    k = draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # phi = U S V^T with singular values spread over (1e-8, 1e6); some exactly 0 (singular).
    r = min(d, m)
    U, _ = np.linalg.qr(rng.normal(size=(d, d)))
    V, _ = np.linalg.qr(rng.normal(size=(m, m)))
    sv = draw(st.lists(st.one_of(_SCALES, st.just(0.0)), min_size=r, max_size=r))
    S = np.zeros((d, m))
    S[range(r), range(r)] = sv
    phi = draw(_SCALES) * (U @ S @ V.T)
    # Rows: gradients of mixed scale (some exactly zero), barrier values of either sign.
    row_scales = draw(st.lists(_ROW_SCALES, min_size=k, max_size=k))
    grad = rng.normal(size=(k, m)) * np.array(row_scales)[:, None]
    zero_rows = draw(st.lists(st.booleans(), min_size=k, max_size=k))
    grad[np.array(zero_rows)] = 0.0
    h = rng.normal(size=k) * np.array(draw(st.lists(_ROW_SCALES, min_size=k, max_size=k)))
    unused = draw(st.lists(st.booleans(), min_size=k, max_size=k))
    h[np.array(unused) & (rng.uniform(size=k) < 0.3)] = np.inf  # rows not in use (Barrier API)
    v = rng.normal(size=m) * draw(_SCALES)
    gamma = draw(st.sampled_from([1e-2, 1.0, 1e2]))
    class_k = draw(st.sampled_from([LinearClassK, OddQuadraticClassK]))(gamma)
    bounds = draw(st.sampled_from([None, "wide", "tight", "one-sided"]))
    lower = upper = None
    if bounds == "wide":
        lower, upper = -np.full(m, 1e3), np.full(m, 1e3)
    elif bounds == "tight":
        lower, upper = -rng.uniform(1e-3, 1e-1, m), rng.uniform(1e-3, 1e-1, m)
    elif bounds == "one-sided":
        lower = rng.uniform(-1.0, 0.0, m)
    slack = draw(st.sampled_from([None, None, 1e3]))
    gamma_reg = np.diag(rng.uniform(1e-6, 1.0, m)) if d < m else None
    return phi, grad, h, v, class_k, lower, upper, slack, gamma_reg


def _feasibility_margin(C, l, lb, ub) -> float:
    """max t s.t. C u - t >= l, lb <= u <= ub (normalized rows), by HiGHS: > 0 is feasible."""
    k, m = C.shape
    finite = l > -INF / 2
    if not finite.any():
        return np.inf
    C, l = C[finite], l[finite]
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    A_ub = np.hstack([-C, np.ones((len(l), 1))])  # -C u + t <= -l
    bnds = [
        (None if lo <= -INF / 2 else lo, None if hi >= INF / 2 else hi)
        for lo, hi in zip(lb, ub, strict=True)
    ] + [(None, 1.0)]
    res = linprog(cost, A_ub=A_ub, b_ub=-l, bounds=bnds, method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


@settings(SETTINGS, max_examples=150)
@given(problem=filter_problems())
def test_filter_holds_every_row_and_bound_or_reports_why(problem) -> None:
    phi, grad, h, v, class_k, lower, upper, slack, gamma_reg = problem
    d, m = phi.shape
    system = StubSystem(d, m)
    system.phi = phi
    barrier = StubBarrier(h, grad)
    flt = SafetyFilter(
        system,
        [barrier],
        class_k=class_k,
        gamma_reg=gamma_reg,
        input_lower=lower,
        input_upper=upper,
        slack_penalty=slack,
    )
    x = np.zeros(m)
    lb, ub = flt.lower, flt.upper
    try:
        res = flt.filter(x, v)
    except NoSolutionFound as exc:
        _check_failure(exc, flt, grad, slack)
        return
    u = res.u
    assert res.status in ("inactive", "solved", "relaxed")
    assert u.shape == (m,) and np.all(np.isfinite(u))
    # Bounds hold exactly (the filter clips the solver's answer into them).
    assert np.all(u >= lb) and np.all(u <= ub)
    # Rows, A u >= b in raw units, normalized by each row's gradient norm as the filter does:
    # they hold to the slack tolerance (1e-7) plus ACCURACY relative to the answer's size.
    b = -class_k(h)
    scale = np.linalg.norm(grad, axis=1)
    norm = np.where(scale < 1e-12, 1.0, scale)
    viol = np.where(np.isfinite(b), (b - grad @ u) / norm, -np.inf)
    size = max(1.0, np.abs(v).max(), np.where(np.isfinite(b), b / norm, 0).max())
    tol = flt.active_tolerance + ACCURACY * size
    if res.status == "relaxed":
        assert slack is not None and res.slack > flt.active_tolerance
        # The reported violation is the real one, and no row fails by more than the slack.
        assert res.max_violation == pytest.approx(max(viol.max(), 0.0), rel=1e-6, abs=1e-9)
        assert viol.max() <= res.slack + tol
    else:
        assert viol.max() <= tol, (res.status, viol, tol)
        if res.status == "inactive":
            np.testing.assert_array_equal(u, v)


def _check_failure(exc: NoSolutionFound, flt: SafetyFilter, grad, slack) -> None:
    """NoSolutionFound only for a documented reason, each checked independently."""
    status, p, m = exc.solution.status, exc.problem, flt.system.n_input
    assert not exc.solution.solved
    # With the slack the relaxed problem is always feasible, and a failed solve falls back to
    # the least violation (LP): the filter always answers.
    assert slack is None, status
    if status == "row_without_input_gradient":
        violated = (np.linalg.norm(grad, axis=1) < 1e-12) & (p.l > 1e-9)
        assert violated.any()  # a violated row no input changes: infeasible, exactly
        return
    # Otherwise (rows unattainable within the bounds, or the LP's least violation > 0):
    # HiGHS, on its own, agrees that no input meets every row within the bounds.
    margin = _feasibility_margin(p.C[:, :m], p.l, flt.lower, flt.upper)
    assert margin < 1e-7, (status, margin)
