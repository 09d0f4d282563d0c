"""The magnetic-needle case study: plant, distance barriers, periodicity, outputs, acceptance."""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcbf.app.cli import main
from mjcbf.app.runner import simulate_scenario
from mjcbf.cases.needle.magnetics import CoilArray, compute_actuation_matrix
from mjcbf.cases.needle.maps import scenario_obstacles as build_singular_obstacles
from mjcbf.cases.needle.singular_set import THETA_PERIOD, SingularSetBarrier, tile_periods
from mjcbf.cases.needle.system import MagneticNeedle, wrap_angle
from mjcbf.scenario import load_scenario
from mjcbf.scenario.build import build

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "needle_suture.yaml"
MODEL = ROOT / "assets" / "magnetic_needle.xml"


def make_needle(dynamics="mujoco"):
    model = mujoco.MjModel.from_xml_path(str(MODEL))
    return MagneticNeedle(model, CoilArray.planar_ring(), 0.0383, 0.151, 7e-7, dynamics=dynamics)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def runs(shipped_run):
    """The shipped scenario with and without the barrier (full length; shared, conftest.py)."""
    return shipped_run("needle_suture", cbf=True), shipped_run("needle_suture", cbf=False)


# --- plant ----------------------------------------------------------------------------------
def test_velocity_map_is_actuation_over_drag():
    s = make_needle()
    x = np.array([0.004, -0.002, 0.7])
    G = compute_actuation_matrix(s.coils, x, s.needle_moment)
    np.testing.assert_allclose(s.input_matrix(x), G / np.array([[0.151], [0.151], [7e-7]]))
    np.testing.assert_allclose(s.actuation_matrix(x), G, rtol=1e-12, atol=0)


def test_applied_wrench_accelerates_the_needle_as_newton_says():
    """From rest, the first physics step's acceleration is (F, tau) / (m, I_zz)."""
    s = make_needle()
    x = np.array([0.003, 0.002, 0.4])
    s.set_state(x)
    u = np.array([0.5, -0.3, 0.2, 0.1])
    wrench = s.actuation_matrix(x) @ u
    frc = s.data.xfrc_applied[s.needle_body]
    frc[0], frc[1], frc[5] = wrench
    mujoco.mj_forward(s.model, s.data)
    mass = s.model.body_mass[s.needle_body]
    M = np.zeros((s.model.nv, s.model.nv))
    mujoco.mj_fullM(s.model, s.data, M)
    expected = np.linalg.solve(M[np.ix_(s.dof_adr, s.dof_adr)], wrench)
    np.testing.assert_allclose(s.data.qacc[s.dof_adr], expected, rtol=1e-9)
    assert np.isclose(M[s.dof_adr[0], s.dof_adr[0]], mass)


def test_mujoco_plant_tracks_first_order_model():
    """Mass and inertia lag the paper's first-order model by ~ms: trajectories stay close."""
    a, b = make_needle("mujoco"), make_needle("first_order")
    x0 = np.array([0.003, 0.002, 0.4])
    a.set_state(x0)
    b.set_state(x0)
    u = np.array([0.05, -0.03, 0.02, 0.01])
    for _ in range(50):
        a.step(u, 0.01)
        b.step(u, 0.01)
    moved = np.linalg.norm(b.state()[:2] - x0[:2])
    assert moved > 1e-4  # it did move
    assert np.linalg.norm(a.state()[:2] - b.state()[:2]) < 0.05 * moved
    assert abs(wrap_angle(a.state()[2] - b.state()[2])) < 0.02


def test_task_error_wraps_theta():
    s = make_needle()
    e = s.task_error(np.array([0.0, 0.0, np.pi - 0.1]), np.array([0.0, 0.0, -np.pi + 0.1]))
    assert np.isclose(e[2], -0.2)


# --- singular set and barrier -----------------------------------------------------------------
def test_tiling_covers_one_period_each_side():
    pts = np.array([[0.2, 0.5, 0.1 / THETA_PERIOD], [0.3, 0.5, 3.0 / THETA_PERIOD]])
    tiled = tile_periods(pts)
    assert len(tiled) == 6
    assert tiled[:, 2].min() >= -1.0 and tiled[:, 2].max() < 2.0
    for p in pts:
        for k in (-1, 0, 1):
            assert np.any(np.all(np.isclose(tiled, p + [0, 0, k]), axis=1))


def test_singular_set_meshes_into_whole_tubes(scenario):
    """The cardinal rig's two singular lines, tiled over three periods: a few whole tubes."""
    _, geometry = build_singular_obstacles(scenario)
    kinds = [o.kind for o in geometry.obstacles.obstacles]
    assert 4 <= kinds.count("mesh") <= 12, kinds.count("mesh")
    assert kinds.count("point") <= 20


@pytest.fixture(scope="module")
def barrier(scenario):
    _, geometry = build_singular_obstacles(scenario)
    return SingularSetBarrier(geometry, delta=0.02, activation_distance=0.15, max_rows=4)


def test_barrier_is_pi_periodic_and_continuous_across_the_seam(barrier):
    s = make_needle()
    for x, y in [(0.004, 0.0025), (-0.006, 0.003), (0.002, -0.0022)]:  # beside the line
        for th in (0.05, 1.0, 2.0):
            a = barrier.evaluate(s, np.array([x, y, th]))
            b = barrier.evaluate(s, np.array([x, y, th + np.pi]))
            c = barrier.evaluate(s, np.array([x, y, th - 2 * np.pi]))
            np.testing.assert_allclose(a.h, b.h)
            np.testing.assert_allclose(a.h, c.h)
        # across theta = 0 = pi, where the singular line y = 0, theta = 0 lies
        lo = barrier.evaluate(s, np.array([x, y, np.pi - 1e-7])).h[0]
        hi = barrier.evaluate(s, np.array([x, y, 1e-7])).h[0]
        assert abs(lo - hi) < 1e-6


def test_barrier_gradient_matches_finite_differences(barrier):
    s = make_needle()
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(200):
        x = np.array([rng.uniform(-0.01, 0.01), rng.uniform(-0.004, 0.004), rng.uniform(0, np.pi)])
        bv = barrier.evaluate(s, x)
        if not np.isfinite(bv.h[0]):
            continue
        ids = barrier.last_obstacle_ids.copy()
        step = np.array([1e-7, 1e-7, 1e-5])
        fd = np.zeros(3)
        same = True
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = step[k]
            hp = barrier.evaluate(s, x + dx).h[0]
            ids_p = barrier.last_obstacle_ids.copy()
            hm = barrier.evaluate(s, x - dx).h[0]
            same &= ids_p[:1].tolist() == ids[:1].tolist() == barrier.last_obstacle_ids[:1].tolist()
            fd[k] = (hp - hm) / (2 * step[k])
        if not same:
            continue  # the nearest obstacle switched inside the stencil
        np.testing.assert_allclose(bv.grad[0], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
        checked += 1
    assert checked > 50


def test_unused_rows_are_always_satisfied(barrier):
    s = make_needle()
    bv = barrier.evaluate(s, np.array([0.012, 0.012, 0.8]))  # far from both singular lines
    assert np.all(np.isinf(bv.h)) and np.all(bv.grad == 0)


# --- acceptance -------------------------------------------------------------------------------
@pytest.mark.slow
def test_barrier_keeps_the_needle_out_of_the_singular_set(runs, scenario):
    (r, m, _), (rn, mn, _) = runs
    assert r.complete and m["qp"]["failed"] == 0
    threshold = scenario.barrier.map.threshold
    assert r.sigma_min.min() > threshold  # never singular with the barrier
    assert rn.sigma_min.min() < threshold  # the nominal run enters the singular set
    assert np.all(r.h >= -1e-7)  # every distance barrier held (within solver tolerance)
    assert m["min_distance_barrier"] >= -1e-7
    assert m["max_current_A"] <= 4.0 + 1e-6  # current bounds are box constraints
    assert mn["max_current_A"] > 4.0  # the nominal controller asks for more than the rig has


@pytest.mark.slow
def test_needle_metrics_keys(runs):
    (_, m, _), _ = runs
    for key in ("rms_position_error_mm", "rms_orientation_error_rad", "max_current_A"):
        assert np.isfinite(m[key])
    assert m["rms_position_error_mm"] < 1.0


# --- CLI --------------------------------------------------------------------------------------
def test_map_command_writes_points_and_sigma(tmp_path, capsys):
    out = tmp_path / "map"
    assert main(["map", str(SCENARIO), "--out", str(out)]) == 0
    with np.load(out / "singular_points.npz") as d:
        pts, sigma = d["points"], d["sigma"]
    assert pts.ndim == 2 and pts.shape[1] == 3 and len(pts) == len(sigma) > 0
    assert np.all(sigma < 1e-3)
    assert np.all((pts[:, 2] >= 0) & (pts[:, 2] < np.pi))
    assert (out / "singular_points.png").stat().st_size > 1000


def test_inspect_needle_keys(capsys):
    assert main(["inspect", str(SCENARIO), "--state", "0.002", "0.001", "1.2", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["coils"]) == 4
    assert info["coils"][0]["position"] == [0.08, 0.0, 0.0]
    np.testing.assert_allclose(info["coils"][0]["moment_per_amp"], [-4.26, 0.0, 0.0])
    assert info["needle_moment"] == 0.0383
    assert info["drag"] == {"translational": 0.151, "rotational": 7e-7}
    G, V = np.array(info["actuation_matrix"]), np.array(info["velocity_map"])
    assert G.shape == V.shape == (3, 4)
    np.testing.assert_allclose(V, G / np.array([[0.151], [0.151], [7e-7]]))


def test_map_on_an_arm_scenario_is_a_user_error(capsys):
    code = main(["map", str(ROOT / "scenarios" / "two_link_singularity.yaml")])
    assert code == 2
    err = capsys.readouterr().err
    assert "system.type" in err and "magnetic_needle" in err and "Traceback" not in err


def test_short_run_is_deterministic(scenario):
    scn = load_scenario(SCENARIO, ["simulation.duration=3.0"])
    a, _, _ = simulate_scenario(scn, cbf=True)
    b, _, _ = simulate_scenario(scn, cbf=True)
    # the same run to rounding (a stated tolerance, not bit equality)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.u, a.u, rtol=1e-12, atol=1e-12)


def test_build_gives_fresh_systems(scenario):
    a, b = build(scenario), build(scenario)
    assert a.system is not b.system and a.system.model is not b.system.model


@pytest.mark.slow
def test_active_set_guess_gives_proxsuites_trajectory(runs, scenario):
    # The default filter answers most solver-calling steps from a certified active-set guess;
    # the run must be the one ProxSuite alone gives (its answers are within ~2e-9 of exact).
    # Compared over the first 20 s (the golden's window: approach, two stitches, the barrier's
    # tilt at 14-18 s); the run is causal, so they are the whole run's first 2,000 steps.
    (r, m, _), _ = runs
    guess = m["filter"]["solver"]["active_set_guess"]
    assert guess["certified_solves"] > max(100, 10 * guess["fallback_solves"])
    alone = load_scenario(SCENARIO, ["filter.active_set_guess=false", "simulation.duration=20.0"])
    ra, ma, _ = simulate_scenario(alone, cbf=True)
    assert "active_set_guess" not in ma["filter"]["solver"]
    assert ra.complete and ra.steps == 2000 < r.steps
    np.testing.assert_allclose(r.u[: ra.steps], ra.u, rtol=0, atol=1e-6)  # currents [A]
    np.testing.assert_allclose(r.x[: ra.steps], ra.x, rtol=0, atol=1e-8)  # pose [m, rad]


def test_barrier_values_at_many_states_agree_with_one_by_one(barrier):
    # The loop checks a control period's substeps together (one projection); the answers are
    # those of the states one by one, also where the states straddle the theta seam or lie far
    # apart (then the barrier falls back to one query each).
    s = make_needle()
    rng = np.random.default_rng(3)
    centre = np.array([0.0022, -0.0037, 0.1287])
    creeping = centre + np.cumsum(rng.normal(0, [1e-5, 1e-5, 1e-3], (10, 3)), axis=0)
    seam = np.array([[0.0018, -0.0019, np.pi - 1e-3 + 2e-4 * k] for k in range(10)])
    scattered = rng.uniform([-0.008, -0.008, 0.0], [0.008, 0.008, np.pi], (10, 3))
    for xs, near in ((creeping, True), (seam, True), (scattered, False)):
        one_by_one = np.array([barrier.values(s, x) for x in xs])
        batch = barrier.values_batch(s, xs)
        assert batch.shape == one_by_one.shape == (10, barrier.n_rows)
        np.testing.assert_array_equal(np.isinf(batch), np.isinf(one_by_one))
        finite = np.isfinite(one_by_one)
        assert finite.any(axis=1).all() if near else finite.any()  # obstacles in reach
        np.testing.assert_allclose(batch[finite], one_by_one[finite], rtol=1e-12, atol=1e-15)
    phis = s.compute_phi_batch(scattered)
    np.testing.assert_allclose(phis, [s.compute_phi(x) for x in scattered], rtol=1e-12, atol=0)
